"""``kneecosim identify pendulum`` ([FES] 2.6.1) and ``identify orthosis`` ([AAN] step I)."""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from pathlib import Path

from kneecosim.tools.identify_io import (
    IdentifyError,
    angle_column,
    default_out,
    fmt,
    fmt_pm,
    fmt_se,
    read_csv,
    require_motion,
    uniform,
    write_params,
)


# ------------------------------------------------------------------ pendulum
def cmd_pendulum(args: argparse.Namespace) -> int:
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
    require_motion(table, sig["phi"], "the pendulum test")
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
    out = Path(args.out) if args.out else default_out(table.path, "pendulum")
    entries = []
    for inst in args.instance or ["knee"]:
        entries += [
            (f"{inst}.J", seg.J, "kg m^2, De Leva (1996)"),
            (f"{inst}.tau_g", seg.tau_g, "N m, m g l_c from De Leva (1996)"),
            (f"{inst}.B", res.B, f"N m s/rad, pendulum test, +- {fmt_se(res.B_std)} (1 s.e.)"),
            (f"{inst}.K", res.K, f"N m/rad, pendulum test, +- {fmt_se(res.K_std)} (1 s.e.)"),
            (f"{inst}.phi_r", phi_r, "rad, rest angle of the elastic term (given)"),
        ]
    inst = (args.instance or ["knee"])[0]
    print(f"  {inst}.J     = {fmt(seg.J)} kg m^2 (De Leva)")
    print(f"  {inst}.tau_g = {fmt(seg.tau_g)} N m (De Leva, m g l_c)")
    print(f"  {inst}.B     = {fmt_pm(res.B, res.B_std)} N m s/rad (1 s.e.)")
    print(f"  {inst}.K     = {fmt_pm(res.K, res.K_std)} N m/rad (1 s.e.)")
    print(f"  {inst}.phi_r = {fmt(phi_r)} rad (given)")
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
def cmd_orthosis(args: argparse.Namespace) -> int:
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
    require_motion(table, sig["phi"], "step I")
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
        f"N m, static holds, +- {fmt_se(s.std_error('tau_g'))} (1 s.e.)"
        if res.tau_g_identified
        else "N m (given)"
    )
    entries = []
    for inst in args.instance or ["knee"]:
        entries += [
            (f"{inst}.J", res.J, f"kg m^2, chirp (eq. 21), +- {fmt_se(d.std_error('J'))}"),
            (f"{inst}.B", res.B, f"N m s/rad, chirp (eq. 21), +- {fmt_se(d.std_error('B'))}"),
            (f"{inst}.K", res.K, f"N m/rad, static holds (eq. 20), +- {fmt_se(s.std_error('K'))}"),
            (f"{inst}.tau_g", res.tau_g, tau_g_note),
            (f"{inst}.phi_r", phi_r, "rad (given)"),
        ]
    inst = (args.instance or ["knee"])[0]
    print(f"  {inst}.J     = {fmt_pm(res.J, d.std_error('J'))} kg m^2 (1 s.e.)")
    print(f"  {inst}.B     = {fmt_pm(res.B, d.std_error('B'))} N m s/rad")
    print(f"  {inst}.K     = {fmt_pm(res.K, s.std_error('K'))} N m/rad")
    if res.tau_g_identified:
        print(f"  {inst}.tau_g = {fmt_pm(res.tau_g, s.std_error('tau_g'))} N m (static holds)")
    else:
        print(f"  {inst}.tau_g = {fmt(res.tau_g)} N m (given)")
    print(
        f"  fits: static residual rms {s.residual_rms:.3g} N m; dynamic residual rms "
        f"{d.residual_rms:.3g} N m, R^2 {d.r2:.4f}"
    )
    out = Path(args.out) if args.out else default_out(table.path, "orthosis")
    write_params(
        out,
        entries,
        [f"kneecosim identify orthosis {table.path.name} ([AAN] III.A step I, docs/physics.md §6)"],
    )
    print(f"wrote {out} (kneecosim run SCENARIO --params {out})")
    return 0
