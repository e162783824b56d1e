"""KneeJoint FMU: the shank pendulum of docs/physics.md §1, stepped with RK4."""

from __future__ import annotations

import math

from kneecosim.fmus.base import BlockAdapter, Var, knee_parameter_vars
from kneecosim.models import knee
from kneecosim.models.parameters import FES_HEALTHY, KneeParams

_P = FES_HEALTHY


class KneeJoint(BlockAdapter):
    """The knee joint plant (docs/physics.md §1) as an FMU.

    Inputs: the muscle, orthosis and disturbance torques; outputs: the knee angle and
    velocity. The model is :mod:`kneecosim.models.knee` (RK4, hard stops).
    """

    MODEL_DESCRIPTION = (
        "Knee joint plant J phi'' = tau_g cos(phi) - B phi' - K (phi - phi_r) - tau_ext with hard "
        "stops (docs/physics.md §1). phi is knee flexion (0 = full extension); torques are "
        "extension-positive. Defaults: [FES] healthy subject (Tables 3-4)."
    )
    VARIABLES = (
        *knee_parameter_vars(_P, ""),
        Var("phi_stop_low", "parameter", _P.phi_stop_low, "rad", "Extension hard stop", -1, 1),
        Var("phi_stop_high", "parameter", _P.phi_stop_high, "rad", "Flexion hard stop", 1, 3),
        Var("k_stop", "parameter", _P.k_stop, "N.m/rad", "Stiffness of the hard stops", 0, 1e5),
        Var("b_stop", "parameter", _P.b_stop, "N.m.s/rad", "Damping of the hard stops", 0, 1e4),
        Var("phi0", "parameter", math.pi / 2, "rad", "Initial knee flexion angle", -0.5, 2.5),
        Var("dphi0", "parameter", 0.0, "rad/s", "Initial knee angular velocity", -50, 50),
        Var("max_substep", "parameter", 1e-3, "s", "Longest internal RK4 step", 1e-6, 0.1),
        Var("tau_muscle", "input", 0.0, "N.m", "Extension torque of the muscles"),
        Var("tau_orthosis", "input", 0.0, "N.m", "Extension torque of the orthosis motor"),
        Var("tau_disturbance", "input", 0.0, "N.m", "External extension torque (disturbance)"),
        Var("phi", "output", math.pi / 2, "rad", "Knee flexion angle"),
        Var("dphi", "output", 0.0, "rad/s", "Knee flexion angular velocity"),
    )

    def setup(self) -> None:
        """Build the plant from the parameters."""
        self._params = KneeParams(
            J=self.J,
            tau_g=self.tau_g,
            B=self.B,
            K=self.K,
            phi_r=self.phi_r,
            phi_stop_low=self.phi_stop_low,
            phi_stop_high=self.phi_stop_high,
            k_stop=self.k_stop,
            b_stop=self.b_stop,
        )

    def initial_outputs(self) -> None:
        """Publish the initial state ``phi0`` and ``dphi0``."""
        self.phi, self.dphi = float(self.phi0), float(self.dphi0)

    def advance(self, t: float, h: float) -> None:
        """Integrate the plant over one step with the summed input torque."""
        tau = self.tau_muscle + self.tau_orthosis + self.tau_disturbance
        if not math.isfinite(tau):
            raise ValueError(f"non-finite input torque {tau} N m")
        self.phi, self.dphi = knee.integrate(
            self._params, self.phi, self.dphi, tau, h, self.max_substep
        )
