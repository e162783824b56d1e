"""The co-simulation master and what surrounds a run: scenario files, sweeps, SSP packages,
guards and outputs. It knows FMI, not knees, and never imports the app layer."""
