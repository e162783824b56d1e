"""Run outputs: the recorder, result file formats, metrics, figures and the --out folder."""
