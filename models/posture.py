"""Inverse dynamics of the knee in the two postures of the UCI recordings (docs/identification.md).

Sign conventions (docs/physics.md 0 and 1): phi is knee flexion (rad), 0 at full extension; a
torque is extension-positive (it drives phi down). The shank's gravity torque depends on the
thigh's orientation. With theta_thigh the angle of the thigh below the horizontal (0 seated,
pi/2 standing), the shank's axis points theta_thigh + phi below the horizontal and the
plant of docs/physics.md 1 becomes

    J phi'' = tau_g cos(phi + theta_thigh) - B phi' - K (phi - phi_r) - tau_ext

- sitting (thigh horizontal, hip flexed 90 deg): gravity term tau_g cos(phi), largest at full
  extension (shank horizontal, gravity flexes the knee), zero with the shank hanging (phi = pi/2);
  the quadriceps hold the shank up (tau_ext > 0).
- standing (thigh vertical, hip straight): gravity term -tau_g sin(phi), zero with the shank
  hanging (phi = 0), extending the knee whenever it is flexed; the hamstrings lift the shank
  (tau_ext < 0).

The passive terms B phi' and K (phi - phi_r) are the knee's own ([FES] Table 4 healthy by default);
``uci_analysis`` puts the elastic rest phi_r at the posture's hanging shank (pi/2 sitting, as
[FES]; 0 standing). K (phi - phi_r) stays below 0.4 N m over the range.
Inverse dynamics: tau_ext = tau_g cos(phi + theta_thigh) - K (phi - phi_r) - J phi'' - B phi'.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kneecosim.models.geometry import HIP_STRAIGHT, SEATED, KneeMuscleGeometry
from kneecosim.models.parameters import KneeParams


@dataclass(frozen=True)
class Posture:
    """A posture: the thigh's angle below the horizontal and the muscle geometry (hip angle)."""

    name: str
    thigh_angle: float  # rad below the horizontal
    geometry: KneeMuscleGeometry
    description: str


POSTURES: dict[str, Posture] = {
    "sitting": Posture(
        "sitting", 0.0, SEATED, "thigh horizontal, hip flexed 90 deg: gravity tau_g cos(phi)"
    ),
    "standing": Posture(
        "standing",
        0.5 * math.pi,
        HIP_STRAIGHT,
        "thigh vertical, hip straight: gravity -tau_g sin(phi)",
    ),
}


def gravity_torque(phi: np.ndarray, tau_g: float, posture: Posture) -> np.ndarray:
    """Gravity torque on the shank in the plant's sign (flexing positive): tau_g cos(phi +
    theta_thigh)."""
    return tau_g * np.cos(np.asarray(phi, dtype=float) + posture.thigh_angle)


def inverse_dynamics(
    phi: np.ndarray,
    dphi: np.ndarray,
    ddphi: np.ndarray,
    knee: KneeParams,
    posture: Posture,
) -> np.ndarray:
    """Extension torque the muscles must give (N m): tau_g cos(phi + theta_thigh)
    - K (phi - phi_r) - J phi'' - B phi' (module docstring)."""
    phi = np.asarray(phi, dtype=float)
    return (
        gravity_torque(phi, knee.tau_g, posture)
        - knee.K * (phi - knee.phi_r)
        - knee.J * np.asarray(ddphi, dtype=float)
        - knee.B * np.asarray(dphi, dtype=float)
    )
