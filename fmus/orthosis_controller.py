"""OrthosisController FMU: [AAN] assistance-as-needed passivity-based law (eqs. 10-11).

Sample-and-hold: every output (tau_e, lam, s, error, fault) is computed in the step from that step's
inputs and held until the next (the controller of a real orthosis samples at 1 kHz); fmi2GetReal
does not recompute them, so they declare no direct dependency on an input.
"""

from __future__ import annotations

from kneecosim.fmus.base import BlockAdapter, Var, dataclass_from_vars, knee_parameter_vars
from kneecosim.models.aan import AanController
from kneecosim.models.parameters import AAN_SUBJECT as _K
from kneecosim.models.parameters import AAN_TAU_MAX, DEFAULT_AAN_GAINS, AanGains, KneeParams

_G = DEFAULT_AAN_GAINS


class OrthosisController(BlockAdapter):
    """The [AAN] assistance-as-needed orthosis controller (eq. 11) as an FMU.

    Inputs: the knee state, the reference and the wearer's estimated torque; output: the
    orthosis torque. The law is :class:`kneecosim.models.aan.AanController`.
    """

    MODEL_DESCRIPTION = (
        "[AAN] assistance-as-needed orthosis controller: passivity-based law with the adaptive "
        "lambda of eq. (11), lambda = lambda0 (1 + K1|e|) / (1 + K2|tau_h - tau_hd|), "
        "compensating the wearer's EMG-estimated torque tau_h. Motor torque bounded by tau_max; "
        "invalid input gives zero torque and fault = true. J..phi_r are the controller's model "
        "of subject + orthosis ([AAN] Table I)."
    )
    STATE_OWNER = "_law"
    VARIABLES = (
        *knee_parameter_vars(_K, "Model (subject + orthosis): "),
        Var("lambda0", "parameter", _G.lambda0, "1/s", "lambda at zero error and effort", 0, 1e4),
        Var("Kd", "parameter", _G.Kd, "N.m.s/rad", "Damping gain on s", 0, 1e4),
        Var("K1", "parameter", _G.K1, "1/rad", "Error gain of lambda, eq. (11)", 0, 1e4),
        Var("K2", "parameter", _G.K2, "1/(N.m)", "Effort gain of lambda, eq. (11)", 0, 1e4),
        Var(
            "tau_derivative",
            "parameter",
            _G.tau_derivative,
            "s",
            "Filter time constant of d|tau_h - tau_hd|/dt (0: raw difference)",
            0,
            10,
        ),
        Var("tau_max", "parameter", AAN_TAU_MAX, "N.m", "Motor torque limit", 1e-3, 1e3),
        Var("phi", "input", 1.2217304763960306, "rad", "Measured knee flexion angle"),
        Var("dphi", "input", 0.0, "rad/s", "Knee flexion angular velocity"),
        Var("phi_ref", "input", 1.2217304763960306, "rad", "Desired knee angle"),
        Var("dphi_ref", "input", 0.0, "rad/s", "Desired angular velocity"),
        Var("ddphi_ref", "input", 0.0, "rad/s2", "Desired angular acceleration"),
        Var("tau_h", "input", 0.0, "N.m", "Wearer's estimated muscle torque (extension +)"),
        Var("tau_hd", "input", 0.0, "N.m", "Passive damping part of tau_h"),
        Var(
            "tau_e",
            "output",
            0.0,
            "N.m",
            "Orthosis motor torque (extension +)",
            -1e3,
            1e3,
        ),
        Var(
            "tau_e_command",
            "output",
            0.0,
            "N.m",
            "Torque the law asks for, before the tau_max limit (tau_e is this clipped)",
        ),
        Var(
            "lam",
            "output",
            _G.lambda0,
            "1/s",
            "Adaptive lambda of eq. (11)",
        ),
        Var(
            "s",
            "output",
            0.0,
            "rad/s",
            "Sliding variable s = e' + lambda e ([AAN] theta)",
        ),
        Var(
            "error",
            "output",
            0.0,
            "rad",
            "Tracking error phi - phi_ref",
        ),
        Var("fault", "output", False, description="true when the last input was invalid"),
    )

    def setup(self) -> None:
        """Build the control law from the parameters."""
        self._law = AanController(
            dataclass_from_vars(self, KneeParams),
            dataclass_from_vars(self, AanGains),
            self.tau_max,
        )

    def advance(self, t: float, h: float) -> None:
        """One step of the law: publish the torque, lambda, the sliding variable, the fault flag."""
        self.tau_e, self.lam, self.s, self.fault = self._law.update(
            t,
            h,
            self.phi,
            self.dphi,
            self.phi_ref,
            self.dphi_ref,
            self.ddphi_ref,
            self.tau_h,
            self.tau_hd,
        )
        self.tau_e_command = self._law.last_command
        self.error = self.phi - self.phi_ref
