"""User-written files: the scenario, metric, report and --params schemas, and their reference."""
