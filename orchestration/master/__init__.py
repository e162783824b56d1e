"""The co-simulation master: FMUs loaded, wired, initialised and stepped (libcosim's execution)."""
