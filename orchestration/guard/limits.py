"""Documented limits of a run, checked before it starts.

- results kept in memory: a run's rows stream to results.csv as they come; a copy is kept in
  memory only for what needs the whole run at its end (metrics, criteria, the figure, the .mat
  and .parquet formats, the Python API). That copy is bounded: at most
  :data:`DEFAULT_MAX_VALUES` values (rows x columns, ``KNEECOSIM_MAX_VALUES`` overrides), about
  2 GB of Python floats. A run that needs more is refused before it starts (exit 2) with what
  to change; a run that needs none streams to results.csv only, whatever its length;
- disk: when results.csv would not fit the free space of its disk, a warning says so before
  the run (a full disk still ends a run cleanly, see ``recorder.RecordingError``).

Other limits live where they are enforced: ``--workers`` is capped at the core count
(``sweep_cluster.worker_count``), a sweep expands to at most ``sweep_schema.MAX_RUNS`` runs, an
archive unpacks within the caps of ``safe_archive``.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Any

from kneecosim.orchestration.scenario.base import ScenarioError

#: Values (rows x columns, time included) a run may keep in memory by default.
DEFAULT_MAX_VALUES = 50_000_000
#: Bytes a value takes in results.csv, for the disk estimate (a float's repr and its comma).
CSV_BYTES_PER_VALUE = 20


def max_values() -> int:
    """The in-memory cap (``KNEECOSIM_MAX_VALUES``, default :data:`DEFAULT_MAX_VALUES`)."""
    text = os.environ.get("KNEECOSIM_MAX_VALUES", "")
    try:
        value = int(float(text)) if text else DEFAULT_MAX_VALUES
    except ValueError:
        raise ScenarioError(
            f"environment variable KNEECOSIM_MAX_VALUES={text!r} is not a number"
        ) from None
    return max(1, value)


def expected_rows(scenario: Any) -> int:
    """Rows a run records: the start, then one per output interval up to the stop time."""
    span = scenario.stop_time - scenario.start_time
    return int(span / scenario.output_interval + 1e-9) + 1


def needs_memory(scenario: Any, output_format: str, out_dir: Path | None) -> list[str]:
    """What needs the run's rows in memory at its end (empty: results.csv is enough)."""
    reasons = []
    if scenario.metrics:
        reasons.append("[[metrics]]")
    if scenario.criteria:
        reasons.append("[[criteria]]")
    if scenario.plot.panels:
        reasons.append("[plot]")
    if output_format != "csv":
        reasons.append(f"--format {output_format}")
    if out_dir is None:
        reasons.append("the Python caller (no output folder)")
    return reasons


def plan_recording(scenario: Any, columns: int, output_format: str, out_dir: Path | None) -> bool:
    """Whether to keep the rows in memory; a ScenarioError when the run needs more than the
    cap. Warns (stderr) when results.csv would not fit its disk."""
    rows = expected_rows(scenario)
    values = rows * (columns + 1)
    limit = max_values()
    reasons = needs_memory(scenario, output_format, out_dir)
    if values > limit and reasons:
        raise ScenarioError(
            f"{scenario.where}: the run records {rows:,} rows of {columns + 1} columns "
            f"({values:,} values), more than the {limit:,} kept in memory for "
            f"{', '.join(reasons)}; raise simulation.output_interval, shorten the run, or drop "
            "those to stream results.csv only (KNEECOSIM_MAX_VALUES raises the limit)"
        )
    if out_dir is not None and output_format == "csv":
        _warn_disk(out_dir, values * CSV_BYTES_PER_VALUE)
    return values <= limit


def _warn_disk(out_dir: Path, needed: int) -> None:
    try:
        free = shutil.disk_usage(out_dir if out_dir.exists() else out_dir.parent).free
    except OSError:
        return
    if needed > free:
        from kneecosim.orchestration.runner import warn

        warn(
            f"results.csv will take about {needed / 1e9:.3g} GB; the disk of {out_dir} has "
            f"{free / 1e9:.3g} GB free (the run stops with whole rows when it is full)"
        )
