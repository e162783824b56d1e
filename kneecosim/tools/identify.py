"""``kneecosim identify ...``: the identification procedures of docs/physics.md §6 on CSV files.

Input files are CSV with a header row; lines starting with ``#`` are comments. Units SI:

- ``identify pendulum``: ``time`` (s) and ``phi`` (knee flexion, rad) or ``phi_deg`` (deg).
  A free swing after releasing the shank ([FES] 2.6.1); samples before the release may be there.
- ``identify orthosis``: ``time``, ``phi``/``phi_deg`` and ``tau_e`` (orthosis motor torque,
  N m, extension-positive): static holds (still >= 1 s) and a chirp ([AAN] III.A step I).
- ``identify muscles``: ``time``, ``phi``/``phi_deg``, the wearer's torque ``tau_h`` (N m,
  extension-positive) or ``tau_e`` with ``--knee-params FILE`` (then tau_h is inverse dynamics
  minus tau_e), and EMG: raw ``emg_1``..``emg_N`` (mV) or normalised ``c_1``..``c_N`` (0..1).

Time must increase strictly; a slightly irregular step is resampled linearly at the median
step. Each command writes a parameter file of ``"instance.variable" = value`` lines (TOML) that
``kneecosim run SCENARIO --params FILE`` applies as start values (``--set`` wins).
``identify emg-torque`` runs the EMG torque estimator on a UCI lower-limb recording.
"""

from __future__ import annotations

import argparse
import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import tomllib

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


# ------------------------------------------------------------------ parameter files
def _fmt(value: float, digits: int = 6) -> str:
    return f"{value:.{digits}g}" if math.isfinite(value) else "nan"


def _se(value: float) -> str:
    return _fmt(value, 2)


def write_params(
    path: Path, entries: Sequence[tuple[str, float, str]], header: Sequence[str]
) -> None:
    """TOML of ``"instance.variable" = value  # comment`` lines (read by ``run --params``)."""
    lines = [f"# {h}" for h in header]
    lines += ["# apply with: kneecosim run SCENARIO --params " + path.name, ""]
    for key, value, comment in entries:
        tail = f"  # {comment}" if comment else ""
        lines.append(f'"{key}" = {_fmt(value, 10)}{tail}')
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


def _default_out(data: Path, kind: str) -> Path:
    return Path.cwd() / f"{data.stem}.{kind}.toml"


def _pm(value: float, se: float) -> str:
    return f"{_fmt(value)} +- {_se(se)}"


# ------------------------------------------------------------------ pendulum
def _cmd_pendulum(args: argparse.Namespace) -> int:
    from kneecosim.models.anthropometry import shank_foot_inertia
    from kneecosim.models.identification import identify_pendulum
    from kneecosim.models.parameters import DEFAULT_IDENTIFICATION

    settings = replace(DEFAULT_IDENTIFICATION, pendulum_cutoff=args.cutoff)
    if not (args.mass > 0 and args.height > 0):
        raise IdentifyError(f"--mass and --height must be positive, got {args.mass}, {args.height}")
    seg = shank_foot_inertia(args.mass, args.height, args.sex, not args.shank_only)
    table = read_csv(args.data)
    phi = angle_column(table)
    need = 2 * settings.filter_edge / args.cutoff + 1.0
    t, sig, fs = uniform(table, {"phi": phi}, need, "the pendulum test")
    if args.cutoff >= 0.5 * fs:
        raise IdentifyError(f"--cutoff {args.cutoff} Hz must be below half the rate {fs:g} Hz")
    phi_r = math.radians(args.phi_r_deg)
    try:
        res = identify_pendulum(
            t, sig["phi"], seg.J, seg.tau_g, phi_r, settings, args.start, args.end
        )
    except ValueError as exc:
        raise IdentifyError(f"{table.path}: {exc}") from None
    part = "shank only" if args.shank_only else "shank + foot"
    print(
        f"[FES] 2.6.1 pendulum test on {table.path}: free swing {res.t_start:.2f}-"
        f"{res.t_end:.2f} s ({res.fit.n_samples} samples), zero-lag Butterworth "
        f"{args.cutoff:g} Hz"
    )
    print(
        f"De Leva (1996) Table 4, {args.sex} {args.mass:g} kg {args.height:g} m, {part}: "
        f"m = {seg.mass:.4g} kg, l_c = {seg.com_distance:.4g} m"
    )
    out = Path(args.out) if args.out else _default_out(table.path, "pendulum")
    entries = []
    for inst in args.instance or ["knee"]:
        entries += [
            (f"{inst}.J", seg.J, "kg m^2, De Leva (1996)"),
            (f"{inst}.tau_g", seg.tau_g, "N m, m g l_c from De Leva (1996)"),
            (f"{inst}.B", res.B, f"N m s/rad, pendulum test, +- {_se(res.B_std)} (1 s.e.)"),
            (f"{inst}.K", res.K, f"N m/rad, pendulum test, +- {_se(res.K_std)} (1 s.e.)"),
            (f"{inst}.phi_r", phi_r, "rad, rest angle of the elastic term (given)"),
        ]
    inst = (args.instance or ["knee"])[0]
    print(f"  {inst}.J     = {_fmt(seg.J)} kg m^2 (De Leva)")
    print(f"  {inst}.tau_g = {_fmt(seg.tau_g)} N m (De Leva, m g l_c)")
    print(f"  {inst}.B     = {_pm(res.B, res.B_std)} N m s/rad (1 s.e.)")
    print(f"  {inst}.K     = {_pm(res.K, res.K_std)} N m/rad (1 s.e.)")
    print(f"  {inst}.phi_r = {_fmt(phi_r)} rad (given)")
    print(f"  fit: residual rms {res.fit.residual_rms:.3g} N m, R^2 {res.fit.r2:.4f}")
    write_params(
        out,
        entries,
        [
            f"kneecosim identify pendulum {table.path.name} ([FES] 2.6.1, docs/physics.md §6)",
            f"De Leva (1996): {args.sex}, {args.mass:g} kg, {args.height:g} m, {part}",
        ],
    )
    print(f"wrote {out} (kneecosim run SCENARIO --params {out})")
    return 0


# ------------------------------------------------------------------ orthosis (step I)
def _cmd_orthosis(args: argparse.Namespace) -> int:
    from kneecosim.models.identification import identify_orthosis
    from kneecosim.models.parameters import DEFAULT_IDENTIFICATION

    settings = replace(DEFAULT_IDENTIFICATION, orthosis_cutoff=args.cutoff)
    table = read_csv(args.data, ("time", "tau_e"))
    phi = angle_column(table)
    t, sig, fs = uniform(
        table,
        {"phi": phi, "tau_e": table.columns["tau_e"]},
        2 * settings.filter_edge / args.cutoff + 2.0,
        "step I",
    )
    if args.cutoff >= 0.5 * fs:
        raise IdentifyError(f"--cutoff {args.cutoff} Hz must be below half the rate {fs:g} Hz")
    phi_r = math.radians(args.phi_r_deg)
    try:
        res = identify_orthosis(t, sig["phi"], sig["tau_e"], phi_r, args.tau_g, settings)
    except ValueError as exc:
        raise IdentifyError(f"{table.path}: {exc}") from None
    angles = ", ".join(f"{math.degrees(h.phi):.0f}" for h in res.holds)
    print(
        f"[AAN] step I on {table.path}: {len(res.holds)} static holds at {angles} deg "
        f"(eq. 20), {res.dynamic_fit.n_samples} moving samples (eq. 21), "
        f"zero-lag Butterworth {args.cutoff:g} Hz"
    )
    s, d = res.static_fit, res.dynamic_fit
    tau_g_note = (
        f"N m, static holds, +- {_se(s.std_error('tau_g'))} (1 s.e.)"
        if res.tau_g_identified
        else "N m (given)"
    )
    entries = []
    for inst in args.instance or ["knee"]:
        entries += [
            (f"{inst}.J", res.J, f"kg m^2, chirp (eq. 21), +- {_se(d.std_error('J'))}"),
            (f"{inst}.B", res.B, f"N m s/rad, chirp (eq. 21), +- {_se(d.std_error('B'))}"),
            (f"{inst}.K", res.K, f"N m/rad, static holds (eq. 20), +- {_se(s.std_error('K'))}"),
            (f"{inst}.tau_g", res.tau_g, tau_g_note),
            (f"{inst}.phi_r", phi_r, "rad (given)"),
        ]
    inst = (args.instance or ["knee"])[0]
    print(f"  {inst}.J     = {_pm(res.J, d.std_error('J'))} kg m^2 (1 s.e.)")
    print(f"  {inst}.B     = {_pm(res.B, d.std_error('B'))} N m s/rad")
    print(f"  {inst}.K     = {_pm(res.K, s.std_error('K'))} N m/rad")
    if res.tau_g_identified:
        print(f"  {inst}.tau_g = {_pm(res.tau_g, s.std_error('tau_g'))} N m (static holds)")
    else:
        print(f"  {inst}.tau_g = {_fmt(res.tau_g)} N m (given)")
    print(
        f"  fits: static residual rms {s.residual_rms:.3g} N m; dynamic residual rms "
        f"{d.residual_rms:.3g} N m, R^2 {d.r2:.4f}"
    )
    out = Path(args.out) if args.out else _default_out(table.path, "orthosis")
    write_params(
        out,
        entries,
        [f"kneecosim identify orthosis {table.path.name} ([AAN] III.A step I, docs/physics.md §6)"],
    )
    print(f"wrote {out} (kneecosim run SCENARIO --params {out})")
    return 0


# ------------------------------------------------------------------ muscles (step II)
CHANNEL_MAPS = {"aan": "AAN_CHANNEL_MAP", "uci": "UCI_CHANNEL_MAP"}


def parse_channel_map(text: str) -> tuple[int, ...]:
    from kneecosim.models import emg_estimator

    if text.lower() in CHANNEL_MAPS:
        return getattr(emg_estimator, CHANNEL_MAPS[text.lower()])
    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 8 or min(values) < 0:
        raise IdentifyError(
            f"--channel-map {text!r}: 'aan', 'uci' or 8 comma-separated "
            "channel indices (0-based) for RF,VL,VM,VI,SM,ST,BL,BS"
        )
    return values


def _floats(text: str | None, n: int, what: str) -> np.ndarray | None:
    if text is None:
        return None
    try:
        values = np.array([float(v) for v in text.split(",")])
    except ValueError:
        values = np.array([])
    if len(values) == 1:
        values = np.repeat(values, n)
    if len(values) != n or not np.all(np.isfinite(values)):
        raise IdentifyError(f"{what} {text!r}: one number or {n} comma-separated numbers")
    return values


def _emg_columns(table: Table) -> tuple[str, np.ndarray]:
    for prefix in ("emg", "c"):
        k = 1
        cols = []
        while f"{prefix}_{k}" in table.columns:
            cols.append(table.columns[f"{prefix}_{k}"])
            k += 1
        if cols:
            return prefix, np.column_stack(cols)
    raise IdentifyError(
        f"{table.path}: no EMG columns: expected emg_1..emg_N (raw, mV) or "
        f"c_1..c_N (normalised) (header: {', '.join(table.columns)})"
    )


def _cmd_muscles(args: argparse.Namespace) -> int:
    from kneecosim.models import identification as ident
    from kneecosim.models.emg import envelope_offline
    from kneecosim.models.parameters import (
        AAN_IDENTIFIED,
        AAN_LITERATURE,
        DEFAULT_EMG_FILTER,
        DEFAULT_IDENTIFICATION,
    )

    settings = DEFAULT_IDENTIFICATION
    table = read_csv(args.data)
    phi = angle_column(table)
    kind, emg = _emg_columns(table)
    if table.has("tau_h"):
        torque_name = "tau_h"
    elif table.has("tau_e"):
        if not args.knee_params:
            raise IdentifyError(
                f"{table.path}: column tau_e needs --knee-params FILE (from "
                "identify orthosis) to compute tau_h by inverse dynamics"
            )
        torque_name = "tau_e"
    else:
        raise IdentifyError(
            f"{table.path}: missing column 'tau_h' (wearer torque) or 'tau_e' "
            f"(orthosis torque) (header: {', '.join(table.columns)})"
        )
    signals = {"phi": phi, "tau": table.columns[torque_name]}
    signals.update({f"ch{k}": emg[:, k] for k in range(emg.shape[1])})
    t, sig, fs = uniform(
        table, signals, 2 * settings.filter_edge / settings.orthosis_cutoff + 2.0, "step II"
    )
    emg = np.column_stack([sig[f"ch{k}"] for k in range(emg.shape[1])])
    channel_map = parse_channel_map(args.channel_map)
    if max(channel_map) >= emg.shape[1]:
        raise IdentifyError(
            f"--channel-map {args.channel_map}: uses channel "
            f"{max(channel_map) + 1}, the file has {emg.shape[1]} EMG columns"
        )
    fc, order = settings.orthosis_cutoff, settings.filter_order
    phi_f, dphi, ddphi = ident.filtered_kinematics(sig["phi"], fs, fc, order)
    tau = ident.zero_lag_lowpass(sig["tau"], fs, fc, order)
    if torque_name == "tau_e":
        k = knee_from_params(args.knee_params)
        tau = (
            ident.inverse_dynamics_torque(phi_f, dphi, ddphi, k.J, k.B, k.K, k.tau_g, k.phi_r) - tau
        )
    if kind == "emg":
        if fs < 2.5 * DEFAULT_EMG_FILTER.highpass_hz:
            raise IdentifyError(
                f"{table.path}: raw EMG sampled at {fs:g} Hz; the 30 Hz "
                "high-pass needs at least 100 Hz (give c_k columns instead)"
            )
        emg_filter = replace(DEFAULT_EMG_FILTER, fs=fs)
        env = envelope_offline(emg, emg_filter)
        mvc = _floats(args.mvc, emg.shape[1], "--mvc")
        rest = _floats(args.rest, emg.shape[1], "--rest")
        mvc = env.max(axis=0) if mvc is None else mvc
        rest = np.zeros(emg.shape[1]) if rest is None else rest
        if np.any(mvc <= rest):
            raise IdentifyError("--mvc must exceed --rest on every channel")
        c_channels = np.clip((env - rest) / (mvc - rest), 0.0, 1.0)
        norm = "MVC levels " + ("given" if args.mvc else "= the envelope maxima (no --mvc)")
    else:
        c_channels = np.clip(emg, 0.0, 1.0)
        norm = "normalised EMG given (c_k)"
    start = AAN_IDENTIFIED if args.start == "identified" else AAN_LITERATURE
    activation = ident.activation_series(
        c_channels[:, list(channel_map)], fs, start.tau_act, start.tau_deact
    )
    edge = settings.filter_edge / fc
    inside = (t >= t[0] + edge) & (t <= t[-1] - edge)
    split = t[0] + (1.0 - args.test_fraction) * (t[-1] - t[0])
    train = inside & (t < split)
    test = inside & (t >= split) if args.test_fraction > 0 else None
    groups = tuple(g.strip() for g in args.groups.split(",") if g.strip())
    unknown = [g for g in groups if g not in ident.MUSCLE_GROUPS]
    if unknown or not groups:
        raise IdentifyError(f"--groups {args.groups!r}: one or both of extensors, flexors")
    f_max = (
        None
        if args.f_max_bounds is None
        else tuple(_floats(args.f_max_bounds, 2, "--f-max-bounds"))
    )
    try:
        res = ident.identify_muscles(
            fs,
            phi_f,
            dphi,
            activation,
            tau,
            train,
            test,
            start,
            groups=groups,
            settings=settings,
            f_max_bounds=f_max,
            method=args.method,
        )
    except ValueError as exc:
        raise IdentifyError(f"{table.path}: {exc}") from None
    print(
        f"[AAN] step II (eq. 22) on {table.path}: groups {', '.join(groups)}, start "
        f"{start.label}, method {args.method}; {norm}"
    )
    _print_muscles(res)
    print(
        f"  torque fit: R^2 {res.r2_train:.4f} on {res.n_train} training samples"
        + (
            f"; held-out last {args.test_fraction:.0%}: R^2 {res.r2_test:.4f}, correlation "
            f"{res.correlation_test:.4f}, rms error {res.rmse_test:.3g} N m"
            if test is not None
            else ""
        )
    )
    if res.at_bounds:
        print(f"  at a bound: {', '.join(res.at_bounds)}")
    out = Path(args.out) if args.out else _default_out(table.path, "muscles")
    write_params(
        out,
        muscle_entries(res.params, args.instance),
        [
            f"kneecosim identify muscles {table.path.name} "
            "([AAN] III.A step II, docs/physics.md §6)",
            f"start {start.label}; held-out R^2 {res.r2_test:.4f}",
            "Read with kneecosim.tools.identify.muscles_from_params (Python).",
        ],
    )
    print(f"wrote {out}")
    return 0


def _print_muscles(res) -> None:
    from kneecosim.models.geometry import MUSCLE_NAMES
    from kneecosim.models.identification import STEP_II_PARAMETERS

    print("  muscle  l_s_t (m)        l_o_m (m)        F_max (N)        S_c     (+- relative s.e.)")
    for j, m in enumerate(MUSCLE_NAMES):
        cells = []
        for name in STEP_II_PARAMETERS:
            rel = res.relative_std[name][j]
            shown = "fixed" if math.isnan(rel) else (">100%" if rel > 1 else f"{rel:.0%}")
            cells.append(f"{getattr(res.params, name)[j]:8.4g} {shown:>6}")
        print(f"  {m:6s}  " + "  ".join(cells))


# ------------------------------------------------------------------ UCI emg-torque
def _cmd_emg_torque(args: argparse.Namespace) -> int:
    from kneecosim.models.anthropometry import shank_foot_inertia
    from kneecosim.models.parameters import DEFAULT_IDENTIFICATION, FES_HEALTHY, KneeParams
    from kneecosim.models.uci_emg import UCI_CREDIT, UciFormatError, analyse_emg_torque, read_uci

    try:
        rec = read_uci(args.recording)
    except UciFormatError as exc:
        raise IdentifyError(str(exc)) from None
    if not (args.mass > 0 and args.height > 0):
        raise IdentifyError(f"--mass and --height must be positive, got {args.mass}, {args.height}")
    seg = shank_foot_inertia(args.mass, args.height, args.sex)
    knee = KneeParams(J=seg.J, tau_g=seg.tau_g, B=FES_HEALTHY.B, K=FES_HEALTHY.K)
    res = analyse_emg_torque(
        rec, knee, fit_half=args.fit_half, support_margin=math.radians(args.support_margin_deg)
    )
    out_dir = Path(args.out_dir) if args.out_dir else Path("runs") / f"emg-torque-{rec.path.stem}"
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise IdentifyError(f"--out-dir {out_dir}: cannot create: {exc.strerror or exc}") from None
    chosen = " (chosen defaults: the data set gives none)" if args.defaults_used else ""
    held = "second" if args.fit_half == "first" else "first"
    m = res.metrics
    print(f"EMG torque estimate vs inverse dynamics on {rec.path} ({rec.duration:.2f} s)")
    print(f"  data: {UCI_CREDIT}")
    print(
        f"  shank + foot (De Leva 1996), {args.sex} {args.mass:g} kg {args.height:g} m"
        f"{chosen}: J = {knee.J:.4g} kg m^2, tau_g = {knee.tau_g:.4g} N m; B = {knee.B:g}, "
        f"K = {knee.K:g} ([FES] Table 4 healthy)"
    )
    limit = math.degrees(res.rest_angle) - args.support_margin_deg
    print(
        f"  foot supported (excluded) beyond {limit:.1f} deg flexion: "
        f"{res.supported.mean():.0%} of samples; EMG MVC/rest = envelope max/min per "
        "channel; channel map UCI (vasti<-VM, SM<-ST, BL/BS<-BF)"
    )
    rate = DEFAULT_IDENTIFICATION.muscle_fit_rate
    print(
        f"  step II fitted on the {args.fit_half} half ({res.fit.n_train} samples at "
        f"{rate:g} Hz), evaluated on the {held} half (reference {m['reference_mean_test']:.2f} "
        f"+- {m['reference_std_test']:.2f} N m):"
    )
    rows = (
        ("real-time estimator, literature set", "estimator_start"),
        ("real-time estimator, fitted set", "estimator_fitted"),
        ("offline step II model, fitted set", "offline_fitted"),
    )
    for label, key in rows:
        print(
            f"    {label:37s} R^2 {m[key + '_r2_test']:9.3f}  correlation "
            f"{m[key + '_corr_test']:6.3f}  rms error {m[key + '_rmse_test']:7.3g} N m  "
            f"(fit half: R^2 {m[key + '_r2_train']:.3f}, r {m[key + '_corr_train']:.3f})"
        )
    _print_muscles(res.fit)
    figure = out_dir / "emg_torque.png"
    plot_emg_torque(res, rec, figure, args.fit_half)
    params = out_dir / "muscles.toml"
    write_params(
        params,
        muscle_entries(res.fit.params, "estimator"),
        [
            f"kneecosim identify emg-torque {rec.path.name}: [AAN] step II on the {args.fit_half} "
            "half",
            f"data: {UCI_CREDIT}",
            "Read with kneecosim.tools.identify.muscles_from_params (Python).",
        ],
    )
    print(f"wrote {figure} and {params}")
    return 0


def plot_emg_torque(res, rec, path: Path, fit_half: str) -> Path:
    """Angle, torques (inverse dynamics vs EMG-driven) and normalised EMG, with the credit."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from kneecosim.models.uci_emg import UCI_CREDIT

    t = res.time
    split = 0.5 * (t[0] + t[-1])
    fig, axes = plt.subplots(
        4, 1, figsize=(11, 10), sharex=True, gridspec_kw={"height_ratios": [1, 2, 1.2, 1]}
    )
    ax = axes[0]
    ax.plot(t, np.degrees(res.phi), "k")
    ax.set_ylabel("knee flexion (deg)")
    for a in axes:
        a.fill_between(
            t, 0, 1, where=res.supported, transform=a.get_xaxis_transform(), color="0.9", lw=0
        )
        a.axvline(split, color="0.4", ls=":")
    ax = axes[1]
    shown = np.where(res.supported, np.nan, 1.0)
    ax.plot(t, res.tau_id * shown, "k", lw=2, label="inverse dynamics (reference)")
    ax.plot(t, res.tau_fit * shown, "C0", label="step II model, fitted (offline, zero-lag)")
    ax.plot(t, res.tau_estimator_fitted * shown, "C1", label="real-time estimator, fitted set")
    ax.set_ylabel("knee extension torque (N m)")
    ax.legend(loc="upper right", fontsize=8)
    m = res.metrics
    held = "2nd" if fit_half == "first" else "1st"
    ax.set_title(
        f"held-out {held} half: step II model R² {m['offline_fitted_r2_test']:.2f}, "
        f"r {m['offline_fitted_corr_test']:.2f}; real-time fitted R² "
        f"{m['estimator_fitted_r2_test']:.2f}, r {m['estimator_fitted_corr_test']:.2f}",
        fontsize=9,
    )
    ax = axes[2]
    ax.plot(
        t,
        res.tau_estimator * shown,
        "C3",
        label="real-time estimator, [AAN] literature set (MVC = recording max)",
    )
    ax.plot(t, res.tau_id * shown, "k", lw=1, label="inverse dynamics")
    ax.set_ylabel("torque (N m)")
    ax.legend(loc="upper right", fontsize=8)
    ax = axes[3]
    for k, name in enumerate(rec.channels):
        ax.plot(t, res.c[:, k], label=name)
    ax.set_ylabel("EMG / max")
    ax.set_xlabel("time (s)")
    ax.legend(loc="upper right", fontsize=8, ncol=4)
    fig.suptitle(
        f"{rec.path.name}: EMG-driven knee torque vs inverse dynamics "
        f"(fit on the {fit_half} half; grey: foot supported, excluded)",
        fontsize=10,
    )
    fig.text(0.01, 0.005, f"Data: {UCI_CREDIT}", fontsize=7)
    fig.tight_layout(rect=(0, 0.02, 1, 0.97))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ------------------------------------------------------------------ registration
def _wrap(func):
    def run(args: argparse.Namespace) -> int:
        from kneecosim.orchestration.cli import UsageError

        try:
            return func(args)
        except IdentifyError as exc:
            raise UsageError(str(exc)) from None

    return run


def _add_common(p: argparse.ArgumentParser, instance: str) -> None:
    p.add_argument("--out", help="parameter file to write (default: ./<DATA>.<kind>.toml)")
    p.add_argument(
        "--instance",
        action="append",
        default=None,
        metavar="NAME",
        help=f"scenario component the parameters are for (default: {instance}; repeatable)",
    )


def register(sub: argparse._SubParsersAction) -> None:
    from kneecosim.models.parameters import (
        UCI_SUBJECT_HEIGHT,
        UCI_SUBJECT_MASS,
        UCI_SUBJECT_SEX,
        UCI_SUPPORT_MARGIN,
    )

    top = sub.add_parser(
        "identify",
        help="identify knee, orthosis or muscle parameters from measurements (docs/physics.md §6)",
    )
    cmds = top.add_subparsers(dest="identify_command", required=True)

    p = cmds.add_parser(
        "pendulum", help="[FES] pendulum test: B, K of the knee (CSV: time,phi or time,phi_deg)"
    )
    p.add_argument("data", help="CSV with columns time (s), phi (rad) or phi_deg (deg)")
    p.add_argument("--mass", type=float, required=True, help="body mass, kg")
    p.add_argument("--height", type=float, required=True, help="body height, m")
    p.add_argument("--sex", choices=("male", "female"), default="male")
    p.add_argument("--shank-only", action="store_true", help="De Leva shank without the foot")
    p.add_argument("--phi-r-deg", type=float, default=90.0, help="rest angle of K, deg")
    p.add_argument("--cutoff", type=float, default=3.0, help="zero-lag filter cut-off, Hz")
    p.add_argument("--start", type=float, default=None, help="fit window start, s")
    p.add_argument("--end", type=float, default=None, help="fit window end, s")
    _add_common(p, "knee")
    p.set_defaults(func=_wrap(_cmd_pendulum), kind="pendulum")

    p = cmds.add_parser(
        "orthosis",
        help="[AAN] step I: K, tau_g from static holds, J, B from a chirp (CSV: time,phi,tau_e)",
    )
    p.add_argument("data", help="CSV with columns time (s), phi (rad) or phi_deg, tau_e (N m)")
    p.add_argument(
        "--tau-g",
        type=float,
        default=None,
        help="gravity torque m g l_c, N m (default: identified from the holds)",
    )
    p.add_argument("--phi-r-deg", type=float, default=90.0, help="rest angle of K, deg")
    p.add_argument("--cutoff", type=float, default=3.0, help="zero-lag filter cut-off, Hz")
    _add_common(p, "knee")
    p.set_defaults(func=_wrap(_cmd_orthosis), kind="orthosis")

    p = cmds.add_parser(
        "muscles",
        help="[AAN] step II: Hill muscle parameters from EMG and "
        "torque (CSV: time,phi,tau_h,emg_1..)",
    )
    p.add_argument(
        "data",
        help="CSV: time, phi|phi_deg, tau_h (or tau_e + --knee-params), "
        "emg_1..emg_N (mV) or c_1..c_N",
    )
    p.add_argument(
        "--channel-map",
        default="aan",
        help="EMG channel per muscle RF..BS: aan, uci or 8 indices (default aan)",
    )
    p.add_argument("--mvc", help="envelope level(s) at MVC per channel (default: maxima)")
    p.add_argument("--rest", help="envelope level(s) at rest per channel (default: 0)")
    p.add_argument("--knee-params", help="parameter file with knee.J, B, K, tau_g (for tau_e)")
    p.add_argument(
        "--start",
        choices=("literature", "identified"),
        default="literature",
        help="[AAN] Table II start set (default: literature, as [AAN])",
    )
    p.add_argument("--groups", default="extensors,flexors", help="muscle groups to fit")
    p.add_argument(
        "--method",
        choices=("trf", "lm", "dogbox"),
        default="trf",
        help="least_squares method (trf: bounded; lm: unbounded Levenberg-Marquardt)",
    )
    p.add_argument("--f-max-bounds", help="F_max bounds as factors of the start, 'lo,hi'")
    p.add_argument(
        "--test-fraction",
        type=float,
        default=0.25,
        help="fraction at the end held out for R^2 (default 0.25; 0: none)",
    )
    p.add_argument("--out", help="parameter file to write (default: ./<DATA>.muscles.toml)")
    p.add_argument("--instance", default="estimator", help="component name in the file")
    p.set_defaults(func=_wrap(_cmd_muscles), kind="muscles")

    p = cmds.add_parser(
        "emg-torque",
        help="EMG torque estimator vs inverse dynamics on a UCI "
        "lower-limb recording, with step II on one half",
    )
    p.add_argument("recording", help="UCI lower-limb EMG file (e.g. 5Nsen.txt)")
    p.add_argument(
        "--mass",
        type=float,
        default=None,
        help=f"body mass, kg (default {UCI_SUBJECT_MASS:g}, chosen)",
    )
    p.add_argument(
        "--height",
        type=float,
        default=None,
        help=f"body height, m (default {UCI_SUBJECT_HEIGHT:g}, chosen)",
    )
    p.add_argument("--sex", choices=("male", "female"), default=UCI_SUBJECT_SEX)
    p.add_argument("--fit-half", choices=("first", "second"), default="first")
    p.add_argument(
        "--support-margin-deg",
        type=float,
        default=math.degrees(UCI_SUPPORT_MARGIN),
        help="foot counted as supported within this of the lowest rest angle, deg",
    )
    p.add_argument(
        "--out-dir", help="folder for the plot and parameter file (default: runs/emg-torque-<name>)"
    )
    p.set_defaults(func=_wrap(_emg_torque_defaults), kind="emg-torque")


def _emg_torque_defaults(args: argparse.Namespace) -> int:
    from kneecosim.models.parameters import UCI_SUBJECT_HEIGHT, UCI_SUBJECT_MASS

    args.defaults_used = args.mass is None or args.height is None
    args.mass = UCI_SUBJECT_MASS if args.mass is None else args.mass
    args.height = UCI_SUBJECT_HEIGHT if args.height is None else args.height
    return _cmd_emg_torque(args)
