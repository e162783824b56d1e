"""Knee joint plant, docs/physics.md §1 ([FES] eq. 3, [AAN] eqs. 1-3), with joint hard stops."""

from __future__ import annotations

import math

from kneecosim.models.parameters import KneeParams


def stop_torque(p: KneeParams, phi: float, dphi: float) -> float:
    """Flexion-positive torque of the hard stops (docs/physics.md §1, chosen spring-damper)."""
    if phi < p.phi_stop_low:
        return -p.k_stop * (phi - p.phi_stop_low) - p.b_stop * min(dphi, 0.0)
    if phi > p.phi_stop_high:
        return -p.k_stop * (phi - p.phi_stop_high) - p.b_stop * max(dphi, 0.0)
    return 0.0


def acceleration(p: KneeParams, phi: float, dphi: float, tau_ext: float) -> float:
    """phi'' from J phi'' = tau_g cos(phi) - B phi' - K (phi - phi_r) - tau_ext (+ stops).

    ``tau_ext`` is extension-positive (docs/physics.md §0): it drives phi down.
    """
    flexion = (
        p.tau_g * math.cos(phi) - p.B * dphi - p.K * (phi - p.phi_r) + stop_torque(p, phi, dphi)
    )
    return (flexion - tau_ext) / p.J


def step_rk4(
    p: KneeParams, phi: float, dphi: float, tau_ext: float, h: float
) -> tuple[float, float]:
    """One classical RK4 step of length h with tau_ext held (zero-order hold)."""
    k1p, k1v = dphi, acceleration(p, phi, dphi, tau_ext)
    k2p, k2v = (
        dphi + 0.5 * h * k1v,
        acceleration(p, phi + 0.5 * h * k1p, dphi + 0.5 * h * k1v, tau_ext),
    )
    k3p, k3v = (
        dphi + 0.5 * h * k2v,
        acceleration(p, phi + 0.5 * h * k2p, dphi + 0.5 * h * k2v, tau_ext),
    )
    k4p, k4v = dphi + h * k3v, acceleration(p, phi + h * k3p, dphi + h * k3v, tau_ext)
    phi_next = phi + h / 6.0 * (k1p + 2 * k2p + 2 * k3p + k4p)
    dphi_next = dphi + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
    return phi_next, dphi_next


def integrate(
    p: KneeParams, phi: float, dphi: float, tau_ext: float, h: float, max_substep: float = 1e-3
) -> tuple[float, float]:
    """Advance the plant by h (any length) in equal RK4 substeps no longer than max_substep."""
    n = max(1, math.ceil(h / max_substep - 1e-9))
    sub = h / n
    for _ in range(n):
        phi, dphi = step_rk4(p, phi, dphi, tau_ext, sub)
    return phi, dphi


def potential_energy(p: KneeParams, phi: float) -> float:
    """E_p with dE_p/dphi = -(tau_g cos(phi) - K (phi - phi_r)), [AAN] eq. (2) in phi."""
    return 0.5 * p.K * (phi - p.phi_r) ** 2 - p.tau_g * math.sin(phi)


def equilibrium_torque(p: KneeParams, phi: float) -> float:
    """Extension torque that holds the knee still at phi (inside the stops)."""
    return p.tau_g * math.cos(phi) - p.K * (phi - p.phi_r)
