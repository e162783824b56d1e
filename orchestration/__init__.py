"""FMI master algorithm, scenario loading, recording and CLI. Knows FMI, not knees."""
