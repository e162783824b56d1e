"""The FMI master and its surroundings: scenarios, sweeps, SSP, outputs. Knows FMI, not knees."""
