"""FesController FMU: IOFL + MPC or pole placement choosing the stimulation ([FES] section 3).

Sample-and-hold: every output (alpha, pulse_width, v, solve_time, fault) is computed in the step
(the MPC solve at each controller sample) and held until the next one. fmi2GetReal returns the held
values, so no output declares a direct dependency on an input (ModelStructure ``dependencies=""``).
"""

from __future__ import annotations

import math

from kneecosim.fmus.base import BlockAdapter, Var, dataclass_from_vars, knee_parameter_vars
from kneecosim.models.fes_controller import FesControlLaw
from kneecosim.models.parameters import (
    DEFAULT_DEMAR,
    DEFAULT_GEOMETRY,
    DEFAULT_MPC,
    DEFAULT_POLE_PLACEMENT,
    DEFAULT_STIMULATION,
    FES_BIAS_TIME_CONSTANT,
    FES_HEALTHY,
    DemarParams,
    KneeParams,
    MpcParams,
    PolePlacementParams,
    QuadricepsGeometry,
    StimulationParams,
)

_K, _D, _G, _S, _M = FES_HEALTHY, DEFAULT_DEMAR, DEFAULT_GEOMETRY, DEFAULT_STIMULATION, DEFAULT_MPC
_P = DEFAULT_POLE_PLACEMENT.poles


#: The command is computed in the step from these inputs (direct feedthrough).


class FesController(BlockAdapter):
    """The [FES] stimulation controller (IOFL with MPC or pole placement) as an FMU.

    Inputs: the knee state and the reference; outputs: the recruitment command ``alpha``, the
    linearised input ``v`` and a fault flag. Stepped at its control period ``Ts``; the law is
    :class:`kneecosim.models.fes_controller.FesControlLaw`.
    """

    MODEL_DESCRIPTION = (
        "[FES] stimulation controller: exact input-output feedback linearisation of the "
        "simplified knee-quadriceps model (eq. 8) with MPC (eqs. 19-20, DAQP QP solver) or pole "
        "placement (eqs. 16-18) on y''' = v. Uses true muscle states or an EKF on the measured "
        "angle. Outputs the recruitment alpha in [0, 1] and the pulse width; fail-safe: invalid "
        "input gives zero stimulation and fault = true. Parameters J..b_l are the controller's "
        "MODEL of the subject (may differ from the plant)."
    )
    STATE_OWNER = "_law"
    VARIABLE_STEP = False  # sampled at Ts: advance() refuses any other step
    VARIABLES = (
        Var("mode", "parameter", "mpc", description="Outer loop: 'mpc' or 'pole_placement'"),
        Var(
            "use_observer",
            "parameter",
            False,
            description="true: estimate Kc, Fc, phi' from phi with an EKF; false: true states",
        ),
        Var(
            "Ts",
            "parameter",
            _M.Ts,
            "s",
            "Control period (the FMU's communication step)",
            1e-4,
            1.0,
        ),
        Var(
            "Np", "parameter", _M.Np, description="MPC prediction horizon (samples)", min=1, max=500
        ),
        Var("Nu", "parameter", _M.Nu, description="MPC control horizon (samples)", min=1, max=500),
        Var("Q", "parameter", _M.Q, "1", "MPC output weight (y in degrees)", 0, 1e6),
        Var("R", "parameter", _M.R, "1", "MPC move weight (v normalised)", 1e-9, 1e6),
        Var(
            "v_scale",
            "parameter",
            _M.v_scale,
            "rad/s3",
            "MPC normalisation of v in R's term",
            1e-6,
            1e9,
        ),
        Var(
            "reference_time_constant",
            "parameter",
            _M.reference_time_constant,
            "s",
            "MPC horizon reference joins the set point with this time constant (0: set point)",
            0,
            10,
        ),
        Var(
            "offset_free",
            "parameter",
            False,
            description="Extension (not [FES]'s law): estimate a flexion-acceleration bias, "
            "our stand-in for the MATLAB MPC Toolbox's default output-disturbance integrator",
        ),
        Var(
            "bias_time_constant",
            "parameter",
            FES_BIAS_TIME_CONSTANT,
            "s",
            "Bias filter time constant of offset_free in the true-state mode",
            1e-3,
            100,
        ),
        Var("pole1", "parameter", _P[0], "1/s", "Pole placement closed-loop pole 1", -1e3, 0),
        Var("pole2", "parameter", _P[1], "1/s", "Pole placement closed-loop pole 2", -1e3, 0),
        Var("pole3", "parameter", _P[2], "1/s", "Pole placement closed-loop pole 3", -1e3, 0),
        *knee_parameter_vars(_K, "Model: "),
        Var("u_ch", "parameter", _D.u_ch, "1/s", "Model: chemical control", 0.01, 1e3),
        Var("Fm", "parameter", _D.Fm, "N", "Model: maximal force", 1e-3, 1e5),
        Var("Km", "parameter", _D.Km, "N/m", "Model: maximal stiffness", 1e-3, 1e8),
        Var("Lc0", "parameter", _D.Lc0, "m", "Model: contractile rest length", 1e-3, 2),
        Var("r_p", "parameter", _G.r_p, "m", "Model: quadriceps moment arm", 1e-3, 0.2),
        Var("L0", "parameter", _G.L0, "m", "Model: thigh length", 0.05, 1),
        Var("L_iq", "parameter", _G.L_iq, "m", "Model: insertion on the shank", 1e-3, 0.5),
        Var("b_l", "parameter", _G.b_l, "1", "Model: force-length width", 1e-3, 10),
        Var("pw_max", "parameter", _S.pw_max, "s", "Maximal pulse width", 1e-6, 1e-3),
        Var("pw_threshold", "parameter", _S.pw_threshold, "s", "Recruitment threshold", 0, 1e-3),
        Var("pw_half", "parameter", _S.pw_half, "s", "Recruitment sigmoid midpoint", 0, 1e-3),
        Var("pw_slope", "parameter", _S.pw_slope, "s", "Recruitment sigmoid width", 1e-7, 1e-3),
        Var(
            "measure_solve_time",
            "parameter",
            False,
            description="true: output the MPC solve wall time (makes results non-repeatable)",
        ),
        Var("phi0", "parameter", math.pi / 2, "rad", "Initial angle for the observer", -0.5, 2.5),
        Var("phi_ref", "input", math.pi / 2, "rad", "Set point y_d"),
        Var("dphi_ref", "input", 0.0, "rad/s", "y_d'"),
        Var("ddphi_ref", "input", 0.0, "rad/s2", "y_d''"),
        Var("dddphi_ref", "input", 0.0, "rad/s3", "y_d'''"),
        Var("phi", "input", math.pi / 2, "rad", "Measured knee flexion angle"),
        Var("dphi", "input", 0.0, "rad/s", "Knee angular velocity (true-state mode)"),
        Var("Kc", "input", 0.0, "N/m", "Muscle contractile stiffness (true-state mode)"),
        Var("Fc", "input", 0.0, "N", "Muscle contractile force (true-state mode)"),
        Var(
            "alpha",
            "output",
            0.0,
            "1",
            "Recruitment command",
            0.0,
            1.0,
        ),
        Var(
            "pulse_width",
            "output",
            0.0,
            "s",
            "Pulse width from the inverse recruitment curve",
            0.0,
            1e-3,
        ),
        Var(
            "alpha_command",
            "output",
            0.0,
            "1",
            "Linearising input before the [0, 1] limit (alpha is this clipped)",
        ),
        Var("v", "output", 0.0, "rad/s3", "Linearised input v = y'''"),
        Var(
            "solve_time",
            "output",
            0.0,
            "s",
            "Wall time of the last MPC solve (0 unless measure_solve_time)",
        ),
        Var("fault", "output", False, description="true when the last input was invalid"),
    )

    def setup(self) -> None:
        """Build the control law from the parameters."""
        self._law = FesControlLaw(
            mode=self.mode,
            use_observer=bool(self.use_observer),
            knee=dataclass_from_vars(self, KneeParams),
            demar=dataclass_from_vars(self, DemarParams),
            geom=dataclass_from_vars(self, QuadricepsGeometry),
            stim=dataclass_from_vars(self, StimulationParams),
            mpc=dataclass_from_vars(self, MpcParams),
            pp=PolePlacementParams(poles=(self.pole1, self.pole2, self.pole3)),
            offset_free=bool(self.offset_free),
            bias_time_constant=self.bias_time_constant,
        )
        self._law.reset(self.phi0)

    def advance(self, t: float, h: float) -> None:
        """One control period: read the inputs, solve, publish the stimulation."""
        if abs(h - self.Ts) > 1e-9 * max(1.0, self.Ts):
            raise ValueError(
                f"communication step {h} s differs from the control period Ts = {self.Ts} s; "
                "step the controller at Ts"
            )
        cmd = self._law.update(
            t,
            self.phi,
            self.dphi,
            self.Kc,
            self.Fc,
            self.phi_ref,
            self.dphi_ref,
            self.ddphi_ref,
            self.dddphi_ref,
        )
        self.alpha, self.pulse_width, self.v = cmd.alpha, cmd.pulse_width, cmd.v
        self.alpha_command = cmd.alpha_command
        self.solve_time = cmd.solve_time if self.measure_solve_time else 0.0
        self.fault = cmd.fault
