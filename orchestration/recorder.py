"""Results streamed to CSV (whole rows only) and kept in memory for metrics and figures."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np


class Recorder:
    """Writes ``time`` then one ``instance.variable`` column per recorded variable (SI units).

    Each row is written with one ``write`` call and flushed in blocks, so the file holds whole
    rows whatever stops the run; :meth:`close` flushes the rest.
    """

    def __init__(self, path: Path | None, names: list[str], flush_every: int = 500) -> None:
        self.names = ["time", *names]
        self.rows: list[list[float]] = []
        self._file = None
        self._flush_every = flush_every
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(path, "w", encoding="utf-8", newline="\n")  # noqa: SIM115
            self._file.write(",".join(self.names) + "\n")

    def __call__(self, row: list[float]) -> None:
        self.rows.append(row)
        if self._file is not None:
            self._file.write(",".join(map(repr, row)) + "\n")
            if len(self.rows) % self._flush_every == 0:
                self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def arrays(self) -> dict[str, np.ndarray]:
        data = np.array(self.rows, dtype=float) if self.rows else np.zeros((0, len(self.names)))
        return {name: data[:, i] for i, name in enumerate(self.names)}


def read_results(path: Path) -> dict[str, np.ndarray]:
    """Read a results.csv written by :class:`Recorder`."""
    with open(path, encoding="utf-8") as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: data[:, i] for i, name in enumerate(header)}


def _clean(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, np.generic):
        return _clean(value.item())
    return value


def write_summary(path: Path, summary: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(_clean(summary), indent=2, default=str) + "\n")
