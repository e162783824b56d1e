"""pythonfmu adapters: one FMI 2.0 co-simulation block per module, calling kneecosim.models."""
