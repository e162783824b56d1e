"""The FMUs: one pythonfmu adapter per block (FMI 2.0 and 3.0 co-simulation), the builder,
the Python-FMU loader, the native C twins and the host checks of ``kneecosim doctor``."""
