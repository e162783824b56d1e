"""Input and output of ``kneecosim identify``: CSV records, parameter files, the one-line error.

Input files are CSV with a header row; lines starting with ``#`` are comments; SI units.
Parameter files are TOML lines ``"instance.variable" = value  # comment`` that
``kneecosim run SCENARIO --params FILE`` applies as start values.
"""

from __future__ import annotations

import argparse
import csv
import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

MAX_GAP_FACTOR = 5.0  # a time step above 5 x the median step is a gap, not jitter (chosen)


class IdentifyError(ValueError):
    """Bad input to an identify command: one line for the user (exit status 2)."""


# ------------------------------------------------------------------ CSV input
@dataclass(frozen=True)
class Table:
    path: Path
    columns: dict[str, np.ndarray]

    def has(self, name: str) -> bool:
        return name in self.columns


def read_csv(path: str | Path, required: Sequence[str] = ("time",)) -> Table:
    """Numeric CSV with a header row -> columns; ``IdentifyError`` with file:line on problems."""
    path = Path(path)
    if not path.is_file():
        raise IdentifyError(f"{path}: no such file")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise IdentifyError(f"{path}: not a UTF-8 text file") from None
    except OSError as exc:
        raise IdentifyError(f"{path}: cannot read: {exc.strerror or exc}") from None
    rows = [
        (i, r)
        for i, r in enumerate(csv.reader(text.splitlines()), start=1)
        if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")
    ]
    if not rows:
        raise IdentifyError(f"{path}: empty file (expected a header row such as 'time,phi')")
    header_line, header = rows[0]
    names = [h.strip() for h in header]
    if any(not n for n in names) or len(set(names)) != len(names):
        raise IdentifyError(
            f"{path}:{header_line}: header must name every column once, got {','.join(names)}"
        )
    missing = [n for n in required if n not in names]
    if missing:
        raise IdentifyError(
            f"{path}: missing column(s) {', '.join(missing)} (header: {', '.join(names)})"
        )
    if len(rows) == 1:
        raise IdentifyError(f"{path}: a header ({','.join(names)}) but no data rows")
    values = np.empty((len(rows) - 1, len(names)))
    for k, (line, row) in enumerate(rows[1:]):
        if len(row) != len(names):
            raise IdentifyError(f"{path}:{line}: {len(row)} fields, the header has {len(names)}")
        for j, cell in enumerate(row):
            try:
                v = float(cell)
            except ValueError:
                raise IdentifyError(
                    f"{path}:{line}: column '{names[j]}': {cell.strip()!r} is not a number"
                ) from None
            if not math.isfinite(v):
                raise IdentifyError(
                    f"{path}:{line}: column '{names[j]}': {cell.strip()} is not finite"
                )
            values[k, j] = v
    table = Table(path, {n: values[:, j] for j, n in enumerate(names)})
    if "time" in table.columns:
        t = table.columns["time"]
        back = np.nonzero(np.diff(t) <= 0.0)[0]
        if len(back):
            i = int(back[0])
            raise IdentifyError(
                f"{path}:{rows[i + 2][0]}: time {t[i + 1]:g} s is not after "
                f"the previous {t[i]:g} s (time must increase)"
            )
    return table


def angle_column(table: Table) -> np.ndarray:
    """``phi`` (rad) or ``phi_deg`` (deg) -> rad."""
    if table.has("phi") and table.has("phi_deg"):
        raise IdentifyError(f"{table.path}: give either 'phi' (rad) or 'phi_deg' (deg), not both")
    if table.has("phi"):
        return table.columns["phi"]
    if table.has("phi_deg"):
        return np.radians(table.columns["phi_deg"])
    raise IdentifyError(
        f"{table.path}: missing column 'phi' (rad) or 'phi_deg' (deg) "
        f"(header: {', '.join(table.columns)})"
    )


def uniform(
    table: Table, signals: dict[str, np.ndarray], min_duration: float, what: str
) -> tuple[np.ndarray, dict[str, np.ndarray], float]:
    """(time, signals, fs) on a uniform grid; errors for gaps and records that are too short."""
    t = table.columns["time"]
    if len(t) < 20 or t[-1] - t[0] < min_duration:
        raise IdentifyError(
            f"{table.path}: too short: {len(t)} samples over {t[-1] - t[0]:.3g} s; {what} "
            f"needs at least 20 samples over {min_duration:g} s"
        )
    dt = np.diff(t)
    step = float(np.median(dt))
    if dt.max() > MAX_GAP_FACTOR * step:
        i = int(np.argmax(dt))
        raise IdentifyError(
            f"{table.path}: gap of {dt[i]:.3g} s after t = {t[i]:g} s "
            f"(median step {step:.3g} s): give one continuous record"
        )
    if np.max(np.abs(dt - step)) > 0.01 * step:
        from kneecosim.models.identification import resample_uniform

        names = list(signals)
        out = resample_uniform(t, *(signals[n] for n in names))
        t, signals = out[0], dict(zip(names, out[1:]))
    return t, signals, 1.0 / step


def require_motion(table: Table, phi: np.ndarray, what: str, min_range_deg: float = 1.0) -> None:
    """The angle must move: a constant angle identifies nothing (it would give a fit of noise)."""
    span = math.degrees(float(np.ptp(phi))) if len(phi) else 0.0
    if not span >= min_range_deg:
        raise IdentifyError(
            f"{table.path}: the knee angle spans only {span:.3g} deg; {what} needs it to move "
            f"(at least {min_range_deg:g} deg)"
        )


def positive_hz(text: str) -> float:
    """argparse type: a finite frequency > 0 (Hz)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"{text} Hz: must be a finite frequency above 0")
    return value


def fraction(text: str) -> float:
    """argparse type: a number in [0, 1)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0.0 <= value < 1.0:
        raise argparse.ArgumentTypeError(f"{text}: must be at least 0 and below 1")
    return value


# ------------------------------------------------------------------ parameter files
def fmt(value: float, digits: int = 6) -> str:
    return f"{value:.{digits}g}" if math.isfinite(value) else "nan"


def fmt_se(value: float) -> str:
    return fmt(value, 2)


def write_params(
    path: Path, entries: Sequence[tuple[str, float, str]], header: Sequence[str]
) -> None:
    """TOML of ``"instance.variable" = value  # comment`` lines (read by ``run --params``)."""
    lines = [f"# {h}" for h in header]
    lines += ["# apply with: kneecosim run SCENARIO --params " + path.name, ""]
    for key, value, comment in entries:
        tail = f"  # {comment}" if comment else ""
        lines.append(f'"{key}" = {fmt(value, 10)}{tail}')
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    except OSError as exc:
        raise IdentifyError(f"--out {path}: cannot write: {exc.strerror or exc}") from None


def read_params(path: str | Path) -> dict[str, Any]:
    """A parameter file -> {"instance.variable": value} (quoted dotted keys or tables)."""
    path = Path(path)
    if not path.is_file():
        raise IdentifyError(f"{path}: no such parameter file")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise IdentifyError(f"{path}: not a TOML parameter file: {exc}") from None
    out: dict[str, Any] = {}

    def walk(prefix: str, table: dict[str, Any]) -> None:
        for key, value in table.items():
            name = f"{prefix}.{key}" if prefix else key
            if isinstance(value, dict):
                walk(name, value)
            else:
                out[name] = value

    walk("", data)
    return out


def knee_from_params(path: str | Path, instance: str = "knee"):
    """KneeParams from a parameter file's ``instance.J, .B, .K, .tau_g[, .phi_r]``."""
    from kneecosim.models.parameters import KneeParams

    values = read_params(path)
    try:
        kw = {k: float(values[f"{instance}.{k}"]) for k in ("J", "B", "K", "tau_g")}
    except KeyError as exc:
        raise IdentifyError(
            f"{path}: needs {instance}.J, .B, .K and .tau_g (missing {exc.args[0]})"
        ) from None
    if f"{instance}.phi_r" in values:
        kw["phi_r"] = float(values[f"{instance}.phi_r"])
    return KneeParams(**kw)


def muscle_entries(params, instance: str) -> list[tuple[str, float, str]]:
    from kneecosim.models.geometry import MUSCLE_NAMES
    from kneecosim.models.identification import STEP_II_PARAMETERS

    units = {"l_s_t": "m", "l_o_m": "m", "F_max": "N", "S_c": "-"}
    return [
        (f"{instance}.{name}_{m}", getattr(params, name)[j], units[name])
        for name in STEP_II_PARAMETERS
        for j, m in enumerate(MUSCLE_NAMES)
    ]


def muscles_from_params(path: str | Path, instance: str = "estimator", base=None):
    """HillMuscleParams from a file written by ``identify muscles`` (missing entries: base)."""
    from kneecosim.models.geometry import MUSCLE_NAMES
    from kneecosim.models.identification import STEP_II_PARAMETERS
    from kneecosim.models.parameters import AAN_LITERATURE

    base = AAN_LITERATURE if base is None else base
    values = read_params(path)
    changes = {}
    for name in STEP_II_PARAMETERS:
        seq = list(getattr(base, name))
        for j, m in enumerate(MUSCLE_NAMES):
            seq[j] = float(values.get(f"{instance}.{name}_{m}", seq[j]))
        changes[name] = tuple(seq)
    return replace(base, label=f"from {Path(path).name}", **changes)


def default_out(data: Path, kind: str) -> Path:
    return Path.cwd() / f"{data.stem}.{kind}.toml"


def fmt_pm(value: float, se: float) -> str:
    return f"{fmt(value)} +- {fmt_se(se)}"
