"""Results streamed to CSV (whole rows only) and kept in memory for metrics and figures.

Numbers are written with ``repr`` (floats round-trip exactly; 64-bit integers stay integers);
String columns are CSV-quoted text.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

#: Rows kept as Python lists before they are moved into the float array.
_LIST_ROWS = 4096


class RecordingError(OSError):
    """results.csv could not take another row (a full disk, a file-size limit): the run stops
    there, with the whole rows written so far."""


class Recorder:
    """Writes ``time`` then one ``instance.variable`` column per recorded variable (SI units).

    Each row goes to the file with one unbuffered ``write`` (about 0.5 us more than a buffered
    one), so whatever ends the process, even a crash inside an FMU, the file holds every row
    recorded before it. A write that fails (ENOSPC, EFBIG) is cut back to the last whole row and
    raised as :class:`RecordingError`.
    """

    def __init__(
        self,
        path: Path | None,
        names: list[str],
        flush_every: int = 500,
        keep: bool = True,
        expected_rows: int = 0,
    ) -> None:
        self.names = ["time", *names]
        self.rows: list[list[float]] = []  # in memory when ``keep`` (see ``limits``)
        # rows kept before ``rows``, as one float array grown by doubling: 8 bytes per value
        # (at most 16 with the room not yet used) instead of a Python float and its pointer
        self._data = np.empty((0, len(self.names)))
        self._n = 0  # rows in _data
        self._expected = expected_rows  # rows the run should record: the first allocation
        self._exact: bool | None = None  # rows that need object columns (text, big integers)
        self.count = 0  # rows recorded
        self._keep = keep
        self.path = path
        self._fd: int | None = None
        self._size = 0  # bytes of whole rows in the file
        self._text = False
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            # never through a link (run_folder refuses one before the run; this closes the race)
            nofollow = getattr(os, "O_NOFOLLOW", 0)
            self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | nofollow, 0o666)
            self._write((",".join(self.names) + "\n").encode())

    def _write(self, data: bytes) -> None:
        fd = self._fd
        try:
            done = os.write(fd, data)
            while done < len(data):  # a short write: the rest, or the error that stopped it
                done += os.write(fd, data[done:])
        except OSError as exc:
            try:
                os.ftruncate(fd, self._size)  # no partial row
            except OSError:
                pass
            raise RecordingError(
                exc.errno,
                f"cannot write {self.path}: {exc.strerror} (after {self.count} whole rows)",
            ) from None
        self._size += len(data)

    def __call__(self, row: list) -> None:
        """Record one row: append it to results.csv as one whole line (and keep it if asked).

        Parameters
        ----------
        row : list
            The time, then one value per recorded variable.

        Raises
        ------
        RecordingError
            When the row cannot be written (a full disk, a file size limit); the file keeps its
            whole rows only.
        """
        if not self.count:
            self._text = any(isinstance(v, str) for v in row)
        if self._fd is not None:
            if self._text:
                self._write(_text_row(row).encode())
            else:
                self._write((",".join(map(repr, row)) + "\n").encode())
        self.count += 1
        if self._keep:
            self.rows.append(row)
            if len(self.rows) >= _LIST_ROWS:
                self._flush_rows()

    @property
    def kept(self) -> int:
        """Rows kept in memory (0 when ``keep`` is off)."""
        return len(self.rows) + self._n

    @property
    def streams(self) -> bool:
        """Rows go to a file as they come (each must be there before the next step)."""
        return self._fd is not None

    def add_rows(self, block: np.ndarray) -> None:
        """Many float rows at once (the compiled stepping kernel's), written and kept exactly
        as by calling the recorder with each: the same text, and on a failed write the whole
        rows before it (the block is then written again row by row, to fail where it fails)."""
        if self._fd is not None:
            rows = block.tolist()
            text = "".join([",".join(map(repr, row)) + "\n" for row in rows])
            try:
                self._write(text.encode())
            except RecordingError:  # the file is back at its last whole row
                if self._keep:
                    self._flush_rows()
                for row in rows:  # row by row: the error comes at the row that does not fit
                    self(row)
                return
        self.count += len(block)
        if self._keep:  # kept as an array (Python floats would cost ~50 ns each)
            self._flush_rows()
            self._append(np.asarray(block, dtype=float))

    def _append(self, block: np.ndarray) -> None:
        end = self._n + len(block)
        if end > len(self._data):
            rows = max(end, len(self._data) * 3 // 2, self._expected + 8 if not self._n else 0)
            grown = np.empty((max(rows, 1024), len(self.names)))
            grown[: self._n] = self._data[: self._n]
            self._data = grown
        self._data[self._n : end] = block
        self._n = end

    def _flush_rows(self) -> None:
        """The rows kept one by one so far, into the float array (unless a row holds text or
        an integer a float would round: those stay Python objects)."""
        if not self.rows:
            return
        if self._exact is None:
            self._exact = any(
                isinstance(v, str) or (type(v) is int and abs(v) > 2**53) for v in self.rows[0]
            )
        if not self._exact:
            self._append(np.array(self.rows, dtype=float))
            self.rows = []

    def close(self) -> None:
        """Close results.csv."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def arrays(self) -> dict[str, np.ndarray]:
        """One array per column: float, except String columns (object) and integers a float
        would round (int64 / uint64)."""
        self._flush_rows()
        if self._n:
            data = self._data[: self._n]
            if self.rows:  # rows of objects after float rows: cannot happen with one kind
                data = np.concatenate([data, np.array(self.rows, dtype=float)])
            return {name: data[:, i] for i, name in enumerate(self.names)}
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
    """summary.json, best effort: a full disk gets a warning on stderr, not an internal error
    (the run's exit status says what happened)."""
    text = json.dumps(_clean(summary), indent=2, default=str) + "\n"
    try:
        from kneecosim.orchestration.outputs.run_folder import write_new_file

        path.parent.mkdir(parents=True, exist_ok=True)
        write_new_file(path, text)  # whole or not at all, and never through a link
    except OSError as exc:
        import sys

        print(
            f"kneecosim: warning: cannot write {path}: {exc.strerror or exc}",
            file=sys.stderr,
            flush=True,
        )
