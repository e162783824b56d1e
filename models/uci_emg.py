"""Reader of the UCI "EMG dataset in Lower Limb" recordings (Sanchez and Sotelo, CC BY 4.0),
docs/physics.md 4b; the file variants are listed in docs/identification.md.

A header, a blank line, then tab-separated columns at 1000 Hz: raw EMG (mV) of four muscles and
the goniometer knee angle in degrees (this project's flexion), sampled at 50 Hz and brought to
1000 Hz ("extrapolated", says the header)::

    File Name: 5Nsen.log
    Channel 1: 'RF', 13480 values, engineering units: mV, no filters.
    ...
    Channel 5: 'FX', 674 values, engineering units: deg, no filters, extrapolated from 50 to
    1000 samples per second.
    <blank line>
    0.0007<TAB>-0.0015<TAB>-0.0008<TAB>0.003<TAB>64.1

Channels are mapped by name, whatever their numbers (some files number them 4-8) and order:
short names (RF, BF, VM, ST, FX) or the long Spanish ones ('Recto Femoral', 'Biceps Femoral',
'Vasto Medial', 'EMG Semitendinoso', 'Flexo-Extension'), case, accents and spacing ignored.
Rows at the end that carry the angle only (the EMG channels ended earlier, as in 5Nmar) are
dropped. A file name ending in sen / pie / mar (sentado, de pie, marcha) names the exercise.
Files may be gzip-compressed (``.gz``), as the excerpt shipped in ``kneecosim.data``.
"""

from __future__ import annotations

import gzip
import math
import re
import unicodedata
from dataclasses import dataclass
from pathlib import Path

import numpy as np

UCI_CHANNELS = ("RF", "BF", "VM", "ST")
UCI_RATE = 1000.0  # Hz
UCI_CREDIT = (
    "UCI 'EMG dataset in Lower Limb', O. Sanchez and J. Sotelo, CC BY 4.0 (archive.ics.uci.edu)"
)
# Accepted channel names (casefolded, accents removed, spaces and '-' collapsed to one space).
CHANNEL_ALIASES: dict[str, str] = {
    "rf": "RF",
    "recto femoral": "RF",
    "rectus femoris": "RF",
    "emg recto femoral": "RF",
    "bf": "BF",
    "biceps femoral": "BF",
    "biceps femoris": "BF",
    "emg biceps femoral": "BF",
    "vm": "VM",
    "vasto medial": "VM",
    "vastus medialis": "VM",
    "emg vasto medial": "VM",
    "st": "ST",
    "semitendinoso": "ST",
    "semitendinosus": "ST",
    "emg semitendinoso": "ST",
    "fx": "FX",
    "flexo extension": "FX",
    "flexoextension": "FX",
}
# Exercise from the file name's suffix (the data set's own naming).
EXERCISES = {"sen": "sitting", "pie": "standing", "mar": "gait"}
_CHANNEL_LINE = re.compile(r"^\s*Channel\s+(\d+)\s*:\s*'([^']*)'", re.IGNORECASE)
_HOLD = re.compile(r"from\s+(\d+(?:\.\d+)?)\s+to\s+(\d+(?:\.\d+)?)\s+samples", re.IGNORECASE)


class UciFormatError(ValueError):
    """A file that is not in the UCI lower-limb format (one line for the user)."""


@dataclass(frozen=True)
class UciRecording:
    """One recording: raw EMG (N, 4) in mV in ``UCI_CHANNELS`` order, goniometer angle (N,) in
    deg as stored, the exercise named by the file (``EXERCISES``) or None."""

    path: Path
    channels: tuple[str, ...]
    emg: np.ndarray
    angle_deg: np.ndarray
    fs: float = UCI_RATE
    angle_rate: float = 50.0  # Hz, the goniometer's own rate
    exercise: str | None = None
    dropped_rows: int = 0  # trailing rows with the angle only

    @property
    def time(self) -> np.ndarray:
        return np.arange(len(self.angle_deg)) / self.fs

    @property
    def duration(self) -> float:
        return len(self.angle_deg) / self.fs

    @property
    def subject(self) -> str:
        """Subject code of the file name (``5N`` of ``5Nsen.txt``), or the whole stem."""
        m = re.match(r"^(\d+[NA])", recording_stem(self.path), re.IGNORECASE)
        return m.group(1).upper() if m else recording_stem(self.path)


def recording_stem(path: Path) -> str:
    """File name without ``.txt`` / ``.txt.gz`` / ``.log``."""
    name = path.name
    for suffix in (".gz", ".txt", ".log"):
        if name.lower().endswith(suffix):
            name = name[: -len(suffix)]
    return name


def exercise_from_name(path: str | Path) -> str | None:
    """'sitting', 'standing' or 'gait' from a sen / pie / mar suffix, else None."""
    stem = recording_stem(Path(path)).lower()
    for suffix, exercise in EXERCISES.items():
        if stem.endswith(suffix):
            return exercise
    return None


def canonical_channel(name: str) -> str | None:
    """RF, BF, VM, ST or FX for a known channel name, else None."""
    plain = unicodedata.normalize("NFKD", name).encode("ascii", "ignore").decode()
    key = " ".join(re.sub(r"[-_.]", " ", plain).casefold().split())
    return CHANNEL_ALIASES.get(key)


def _read_text(path: Path) -> str:
    try:
        if path.name.lower().endswith(".gz"):
            with gzip.open(path, "rt", encoding="utf-8", errors="strict") as handle:
                return handle.read()
        return path.read_text(encoding="utf-8", errors="strict")
    except FileNotFoundError:
        raise UciFormatError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise UciFormatError(f"{path}: is a directory, not a recording") from None
    except (UnicodeDecodeError, gzip.BadGzipFile, EOFError):
        raise UciFormatError(f"{path}: not a text file") from None
    except OSError as exc:
        raise UciFormatError(f"{path}: cannot read: {exc.strerror or exc}") from None


def _channel_columns(path: Path, header: list[str]) -> list[str]:
    """Canonical channel name of each data column, from the header's channel lines in order."""
    columns = []
    for number, line in enumerate(header, start=1):
        if not line.lower().lstrip().startswith("channel"):
            continue
        m = _CHANNEL_LINE.search(line)
        if not m:
            raise UciFormatError(f"{path}:{number}: channel line without a quoted name: {line!r}")
        name = canonical_channel(m.group(2))
        if name is None:
            raise UciFormatError(
                f"{path}:{number}: unknown channel '{m.group(2)}' (expected RF, BF, VM, ST, FX "
                "or 'Recto Femoral', 'Biceps Femoral', 'Vasto Medial', 'EMG Semitendinoso', "
                "'Flexo-Extension')"
            )
        if name in columns:
            raise UciFormatError(f"{path}:{number}: channel {name} named twice")
        columns.append(name)
    if not columns:
        return [*UCI_CHANNELS, "FX"]
    missing = [c for c in (*UCI_CHANNELS, "FX") if c not in columns]
    if missing:
        raise UciFormatError(f"{path}: the header names no channel {', '.join(missing)}")
    return columns


def read_uci(path: str | Path) -> UciRecording:
    """Read a UCI lower-limb EMG file; ``UciFormatError`` (one line, with the line number) on a
    malformed file."""
    path = Path(path)
    lines = _read_text(path).splitlines()
    try:
        blank = next(i for i, line in enumerate(lines) if not line.strip())
    except StopIteration:
        raise UciFormatError(
            f"{path}: no blank line after a header: not a UCI lower-limb EMG file"
        ) from None
    header = lines[:blank]
    columns = _channel_columns(path, header)
    order = [columns.index(c) for c in UCI_CHANNELS]
    angle_col = columns.index("FX")
    angle_rate, fs = 50.0, UCI_RATE
    for line in header:
        hold = _HOLD.search(line)
        if hold:
            angle_rate, fs = float(hold.group(1)), float(hold.group(2))
    rows: list[list[float]] = []
    partial: list[int] = []  # line numbers of rows with the angle only
    n = len(columns)
    for number, line in enumerate(lines[blank + 1 :], start=blank + 2):
        if not line.strip():
            continue
        parts = [p.strip() for p in line.replace(",", ".").split("\t")]
        if len(parts) == 1:
            parts = line.replace(",", ".").split()
        if len(parts) != n:
            raise UciFormatError(
                f"{path}:{number}: expected {n} tab-separated columns "
                f"({', '.join(columns)}), got {len(parts)}"
            )
        if all(parts[k] == "" for k in range(n) if k != angle_col) and parts[angle_col]:
            partial.append(number)
            continue
        if partial:
            raise UciFormatError(
                f"{path}:{partial[0]}: EMG values missing (only the angle) before full rows"
            )
        try:
            values = [float(p) for p in parts]
        except ValueError:
            raise UciFormatError(
                f"{path}:{number}: non-numeric value in {line.strip()!r}"
            ) from None
        if not all(math.isfinite(v) for v in values):
            raise UciFormatError(f"{path}:{number}: non-finite value in {line.strip()!r}")
        rows.append(values)
    if len(rows) < 2 * fs:
        raise UciFormatError(f"{path}: only {len(rows)} samples (< 2 s at {fs:g} Hz)")
    data = np.array(rows)
    return UciRecording(
        path,
        UCI_CHANNELS,
        data[:, order],
        data[:, angle_col],
        fs,
        angle_rate,
        exercise_from_name(path),
        len(partial),
    )


def angle_is_held(rec: UciRecording) -> bool:
    """True when the angle is constant over every block of fs / angle_rate samples."""
    block = max(1, int(round(rec.fs / rec.angle_rate)))
    n = block * (len(rec.angle_deg) // block)
    blocks = rec.angle_deg[:n].reshape(-1, block)
    return bool(np.all(blocks == blocks[:, :1]))


def knee_angle(rec: UciRecording) -> np.ndarray:
    """Flexion angle (rad) at every sample. A held angle (``angle_is_held``) is resampled from
    the first sample of each block, linearly interpolated (no staircase, no half-block
    delay); an already interpolated angle is only converted to rad."""
    if not angle_is_held(rec):
        return np.radians(rec.angle_deg)
    block = max(1, int(round(rec.fs / rec.angle_rate)))
    idx = np.arange(0, len(rec.angle_deg), block)
    t = rec.time
    return np.radians(np.interp(t, t[idx], rec.angle_deg[idx]))


def shipped_recordings() -> dict[str, Path]:
    """The excerpt of the data set shipped as package data (``kneecosim.data``), by stem."""
    from importlib.resources import files

    folder = files("kneecosim.data").joinpath("uci_lower_limb")
    out = {}
    for entry in folder.iterdir():
        if entry.name.endswith(".txt.gz"):
            out[recording_stem(Path(entry.name))] = Path(str(entry))
    return dict(sorted(out.items()))
