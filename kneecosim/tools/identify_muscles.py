"""``kneecosim identify muscles``: [AAN] step II on a CSV of angle, torque and EMG."""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from kneecosim.tools.identify_io import (
    IdentifyError,
    Table,
    angle_column,
    default_out,
    knee_from_params,
    muscle_entries,
    read_csv,
    require_motion,
    uniform,
    write_params,
)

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


def cmd_muscles(args: argparse.Namespace) -> int:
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
    require_motion(table, sig["phi"], "step II")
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
    print_muscles(res)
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
    out = Path(args.out) if args.out else default_out(table.path, "muscles")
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


def print_muscles(res, indent: str = "  ") -> None:
    """Per-muscle table of the step II values with their relative standard errors."""
    from kneecosim.models.geometry import MUSCLE_NAMES
    from kneecosim.models.identification import STEP_II_PARAMETERS

    print(
        f"{indent}muscle  l_s_t (m)        l_o_m (m)        F_max (N)        S_c     (+- rel. s.e.)"
    )
    for j, m in enumerate(MUSCLE_NAMES):
        cells = []
        for name in STEP_II_PARAMETERS:
            rel = res.relative_std[name][j]
            shown = "fixed" if math.isnan(rel) else (">100%" if rel > 1 else f"{rel:.0%}")
            cells.append(f"{getattr(res.params, name)[j]:8.4g} {shown:>6}")
        print(f"{indent}{m:6s}  " + "  ".join(cells))
