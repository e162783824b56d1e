"""Pole placement on the linearised chain y''' = v, [FES] eqs. (16)-(18); docs/physics.md §3."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PolePlacementGains:
    """Gains of e''' + k2 e'' + k1 e' + km e = 0 (eq. 17)."""

    k2: float
    k1: float
    km: float


def pole_placement_gains(poles: Sequence[float]) -> PolePlacementGains:
    """(k2, k1, km) placing the error chain's poles, via python-control on the triple integrator.

    State [e, e', e''], input v - y_d''': u = -K x with K = [km, k1, k2] gives the
    characteristic polynomial s^3 + k2 s^2 + k1 s + km. ``control.place`` needs distinct poles;
    repeated ones go through ``control.acker``. Raises ValueError for a non-Hurwitz set.
    """
    poles = [complex(p) for p in poles]
    if len(poles) != 3 or any(p.real >= 0.0 for p in poles):
        raise ValueError(f"need 3 poles with negative real part, got {poles}")
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    B = np.array([[0.0], [0.0], [1.0]])
    distinct = len({(round(p.real, 12), round(p.imag, 12)) for p in poles}) == 3
    import control  # python-control is slow to import: only when gains are computed

    K = control.place(A, B, poles) if distinct else control.acker(A, B, poles)
    K = np.real(np.asarray(K, dtype=complex)).ravel()
    return PolePlacementGains(k2=float(K[2]), k1=float(K[1]), km=float(K[0]))


def pole_placement_v(
    e: float, de: float, dde: float, yd3: float, gains: PolePlacementGains
) -> float:
    """v = y_d''' - k2 e'' - k1 e' - km e with e = y - y_d, [FES] eq. (16)."""
    return yd3 - gains.k2 * dde - gains.k1 * de - gains.km * e
