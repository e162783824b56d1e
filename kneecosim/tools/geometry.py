"""``kneecosim geometry --osim MODEL.osim``: refit the knee muscle geometry (docs/physics.md §4a).

Geometry is subject-specific: this samples l_mt of RF, VL, VM, VI, SM, ST, BL, BS over knee
flexion in the user's OpenSim model (hip flexed as when seated, or straight), fits the quartic
l_mt(phi) of docs/physics.md §4a and prints the table (and writes it with ``--out``).
"""

from __future__ import annotations

import argparse
from pathlib import Path


class GeometryError(ValueError):
    """Bad input to the geometry command (one line for the user)."""


def _cmd_geometry(args: argparse.Namespace) -> int:
    from kneecosim.errors import UsageError

    path = Path(args.osim)
    if not path.exists():
        raise UsageError(f"{path}: no such OpenSim model file")
    try:
        import opensim  # noqa: F401
    except ImportError:
        raise UsageError(
            "the geometry refit needs OpenSim: pip install 'kneecosim[opensim]' (Python 3.11)"
        ) from None
    from kneecosim.models.geometry_fit import fit_from_osim, format_table

    try:
        geometry = fit_from_osim(
            path,
            hip_flexion_deg=args.hip_flexion,
            knee_range_deg=(args.knee_min, args.knee_max),
            step_deg=args.step,
        )
    except Exception as exc:  # noqa: BLE001 - OpenSim raises its own types
        raise UsageError(f"{path}: cannot fit the knee muscle geometry: {exc}") from None
    table = format_table(geometry)
    print(table)
    if args.out:
        Path(args.out).write_text(table + "\n")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("geometry", help="refit the knee muscle geometry from an OpenSim model")
    p.add_argument("--osim", required=True, help="OpenSim model (.osim)")
    p.add_argument("--hip-flexion", type=float, default=90.0, help="hip flexion, deg (90: seated)")
    p.add_argument("--knee-min", type=float, default=0.0, help="knee flexion range start, deg")
    p.add_argument("--knee-max", type=float, default=120.0, help="knee flexion range end, deg")
    p.add_argument("--step", type=float, default=2.0, help="sampling step, deg")
    p.add_argument("--out", help="also write the table to this file")
    p.set_defaults(func=_cmd_geometry)
