"""SSP 1.0 packages: reading, writing, and running one in libcosim."""
