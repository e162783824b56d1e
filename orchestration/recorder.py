"""Results streamed to CSV (whole rows only) and kept in memory for metrics and figures.

Numbers are written with ``repr`` (floats round-trip exactly; 64-bit integers stay integers);
String columns are CSV-quoted text.
"""

from __future__ import annotations

import csv
import io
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
        self._text = False
        self._flush_every = flush_every
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(path, "w", encoding="utf-8", newline="\n")  # noqa: SIM115
            self._file.write(",".join(self.names) + "\n")

    def __call__(self, row: list) -> None:
        if not self.rows:
            self._text = any(isinstance(v, str) for v in row)
        self.rows.append(row)
        if self._file is not None:
            if self._text:
                self._file.write(_text_row(row))
            else:
                self._file.write(",".join(map(repr, row)) + "\n")
            if len(self.rows) % self._flush_every == 0:
                self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def arrays(self) -> dict[str, np.ndarray]:
        """One array per column: float, except String columns (object) and integers a float
        would round (int64 / uint64)."""
        if not self.rows:
            return {name: np.zeros(0) for name in self.names}
        first = self.rows[0]
        exact = [isinstance(v, str) or (type(v) is int and abs(v) > 2**53) for v in first]
        if not any(exact):
            data = np.array(self.rows, dtype=float)
            return {name: data[:, i] for i, name in enumerate(self.names)}
        return {name: _column([r[i] for r in self.rows]) for i, name in enumerate(self.names)}


def _column(values: list) -> np.ndarray:
    if any(isinstance(v, str) for v in values):
        return np.array(values, dtype=object)
    if all(type(v) is int for v in values):
        return np.array(values)  # int64, or uint64 beyond the int64 range
    return np.array(values, dtype=float)


def _text_row(row: list) -> str:
    """One CSV line: numbers by ``repr``, strings quoted as CSV needs."""
    out = io.StringIO()
    cells = [v if isinstance(v, str) else repr(v) for v in row]
    csv.writer(out, lineterminator="\n").writerow(cells)
    return out.getvalue()


def read_results(path: Path) -> dict[str, np.ndarray]:
    """Read a results.csv written by :class:`Recorder` (String columns as text)."""
    with open(path, encoding="utf-8", newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    columns: dict[str, np.ndarray] = {}
    for i, name in enumerate(header):
        cells = [r[i] for r in body]
        try:
            columns[name] = np.array([float(c) for c in cells], dtype=float)
        except ValueError:  # deliberate: a column of text (an FMI String output)
            columns[name] = np.array(cells, dtype=object)
    return columns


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
