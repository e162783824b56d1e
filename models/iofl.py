"""Input-output feedback linearisation of the simplified knee-muscle model, docs/physics.md §3.

State x = [Kc, Fc, phi, phi'] (eq. 8), input u = alpha, output y = phi; relative degree 3
([FES] Appendix C.1). All functions take plain float sequences and return floats.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from kneecosim.models.demar import rest_length
from kneecosim.models.parameters import (
    DEFAULT_DEMAR,
    DEFAULT_GEOMETRY,
    DemarParams,
    KneeParams,
    QuadricepsGeometry,
)


@dataclass(frozen=True)
class SimplifiedCoefficients:
    """a1..a9 of [FES] eq. (8) with docs/physics.md §2's signs, plus what F(x3), the spring need."""

    a1: float
    a2: float
    a3: float
    a4: float
    a5: float
    a6: float
    a7: float
    a8: float
    a9: float
    phi_r: float  # rad, rest angle of the joint spring
    r_p: float  # m, for F(x3)
    L_q0: float  # m, quadriceps rest length L_q(pi/2)
    b_l: float  # -, force-length width

    @classmethod
    def from_params(
        cls,
        knee: KneeParams,
        demar: DemarParams = DEFAULT_DEMAR,
        geom: QuadricepsGeometry = DEFAULT_GEOMETRY,
    ) -> SimplifiedCoefficients:
        """a1 = -u_ch, a2 = r_p/Lc0, a3 = u_ch*Km, a4 = r_p, a5 = u_ch*Fm, a6 = -r_p/J,
        a7 = tau_g/J, a8 = -B/J, a9 = -K/J (docs/physics.md §2)."""
        return cls(
            a1=-demar.u_ch,
            a2=geom.r_p / demar.Lc0,
            a3=demar.u_ch * demar.Km,
            a4=geom.r_p,
            a5=demar.u_ch * demar.Fm,
            a6=-geom.r_p / knee.J,
            a7=knee.tau_g / knee.J,
            a8=-knee.B / knee.J,
            a9=-knee.K / knee.J,
            phi_r=knee.phi_r,
            r_p=geom.r_p,
            L_q0=rest_length(geom),
            b_l=geom.b_l,
        )

    def force_length(self, phi: float) -> float:
        """F(x3), eq. (10) (L_q is affine in phi, so L_q/L_q0 - 1 = r_p (phi - pi/2)/L_q0)."""
        rel = self.r_p * (phi - math.pi / 2) / self.L_q0 / self.b_l
        return math.exp(-rel * rel)

    def force_length_slope(self, phi: float) -> float:
        """dF/dphi (used by the observer's Jacobian)."""
        c = self.r_p / self.L_q0 / self.b_l
        rel = c * (phi - math.pi / 2)
        return -2.0 * rel * c * math.exp(-rel * rel)


def simplified_rhs(
    x: Sequence[float], u: float, c: SimplifiedCoefficients
) -> tuple[float, float, float, float]:
    """x' = f(x) + g(x) u of [FES] eq. (8) (docs/physics.md §2)."""
    x1, x2, x3, x4 = x
    Fu = c.force_length(x3) * u
    return (
        c.a1 * x1 + c.a2 * x1 * x4 + c.a3 * Fu,
        c.a4 * x1 * x4 + c.a1 * x2 + c.a2 * x2 * x4 + c.a5 * Fu,
        x4,
        c.a6 * x2 + c.a7 * math.cos(x3) + c.a9 * (x3 - c.phi_r) + c.a8 * x4,
    )


def lie_derivatives(
    x: Sequence[float], c: SimplifiedCoefficients
) -> tuple[float, float, float, float]:
    """(L_f h, L_f^2 h, L_f^3 h, L_g L_f^2 h) for y = x3, docs/physics.md §3 / [FES] Appendix C.1.

    L_f^3 h = grad(L_f^2 h) . f = a6*f2 + (a9 - a7 sin x3)*x4 + a8*f4, L_g L_f^2 h = a6 a5 F(x3).
    """
    x1, x2, x3, x4 = x
    f2 = c.a4 * x1 * x4 + c.a1 * x2 + c.a2 * x2 * x4
    lf2 = c.a6 * x2 + c.a7 * math.cos(x3) + c.a9 * (x3 - c.phi_r) + c.a8 * x4
    lf3 = c.a6 * f2 + (c.a9 - c.a7 * math.sin(x3)) * x4 + c.a8 * lf2
    lglf2 = c.a6 * c.a5 * c.force_length(x3)
    return x4, lf2, lf3, lglf2


def linearising_input(x: Sequence[float], v: float, c: SimplifiedCoefficients) -> float:
    """u = (v - L_f^3 h)/(L_g L_f^2 h), which gives y''' = v (docs/physics.md §3). Not clipped."""
    _, _, lf3, lglf2 = lie_derivatives(x, c)
    return (v - lf3) / lglf2


def v_bounds(x: Sequence[float], c: SimplifiedCoefficients) -> tuple[float, float]:
    """(v_lo, v_hi): the v that alpha in [0, 1] can produce at x (docs/physics.md §3).

    v = L_f^3 h + L_g L_f^2 h * alpha with L_g L_f^2 h = a6 a5 F < 0, so alpha = 0 gives v_hi
    and alpha = 1 gives v_lo.
    """
    _, _, lf3, lglf2 = lie_derivatives(x, c)
    return lf3 + lglf2, lf3


def internal_state(x: Sequence[float], c: SimplifiedCoefficients) -> float:
    """eta = (a5/a3) x1 - x2, [FES] Appendix C.2; eta' = a1 eta + a2 x4 eta - a4 x1 x4."""
    return c.a5 / c.a3 * x[0] - x[1]


def equilibrium_alpha(phi: float, c: SimplifiedCoefficients) -> float:
    """alpha holding the knee still at phi on eq. (8): x4 = 0, x1' = x2' = x4' = 0 give
    x2 = -(a7 cos phi + a9 (phi - phi_r))/a6 and x2 = (a5/-a1) F(phi) alpha."""
    x2 = -(c.a7 * math.cos(phi) + c.a9 * (phi - c.phi_r)) / c.a6
    return x2 * (-c.a1) / (c.a5 * c.force_length(phi))
