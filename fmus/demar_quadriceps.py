"""DemarQuadriceps FMU: the stimulated quadriceps of docs/physics.md §2 ([FES] eqs. 4, 8).

Sample-and-hold: every output (force, torque, Kc, Fc, alpha, u_ch_now) is the state or the value at
the end of the last step; fmi2GetReal after setting pulse_width returns it unchanged, so no output
declares a direct dependency on an input.
"""

from __future__ import annotations

from kneecosim.fmus.base import BlockAdapter, Var, dataclass_from_vars
from kneecosim.models.demar import DemarMuscle
from kneecosim.models.parameters import (
    DEFAULT_DEMAR as _D,
)
from kneecosim.models.parameters import (
    DEFAULT_GEOMETRY as _G,
)
from kneecosim.models.parameters import (
    DEFAULT_STIMULATION as _S,
)
from kneecosim.models.parameters import (
    DemarParams,
    QuadricepsGeometry,
    StimulationParams,
)


class DemarQuadriceps(BlockAdapter):
    """The quadriceps under electrical stimulation (DEMAR, [FES] eqs. 4 and 8) as an FMU.

    Inputs: the pulse width and the knee state; output: the muscle torque. The variables,
    with units and bounds, are the ``VARIABLES`` below; the model is
    :class:`kneecosim.models.demar.DemarMuscle`.
    """

    MODEL_DESCRIPTION = (
        "DEMAR (Bestel-Sorine) quadriceps under pulse-train electrical stimulation, [FES] eq. (4) "
        "(model='full': chemical control from each pulse) or eq. (8) (model='simplified'). "
        "Input: pulse width at fixed current and frequency; output: force and extension torque."
    )
    STATE_OWNER = "_muscle"
    VARIABLES = (
        Var(
            "model", "parameter", "full", description="'full' ([FES] eq. 4) or 'simplified' (eq. 8)"
        ),
        Var("Ks", "parameter", _D.Ks, "N/m", "Serial element stiffness (Table 5)", 1.0, 1e7),
        Var("Lc0", "parameter", _D.Lc0, "m", "Contractile element rest length (Table 5)", 1e-3, 2),
        Var("Ls0", "parameter", _D.Ls0, "m", "Serial element rest length (Table 5)", 1e-3, 2),
        Var(
            "u_ch",
            "parameter",
            _D.u_ch,
            "1/s",
            "Chemical control of the simplified model",
            0.01,
            1e3,
        ),
        Var("Fm", "parameter", _D.Fm, "N", "Maximal force, simplified model", 0, 1e5),
        Var("Km", "parameter", _D.Km, "N/m", "Maximal stiffness, simplified model", 0, 1e8),
        Var("U_c", "parameter", _D.U_c, "1/s", "Contraction rate after each pulse (full)", 0, 1e4),
        Var("U_r", "parameter", _D.U_r, "1/s", "Relaxation rate between pulses (full)", 0, 1e4),
        Var("T_c", "parameter", _D.T_c, "s", "Contraction time after each pulse (full)", 0, 1),
        Var("Fm_full", "parameter", _D.Fm_full, "N", "Maximal force, full model", 0, 1e5),
        Var("Km_full", "parameter", _D.Km_full, "N/m", "Maximal stiffness, full model", 0, 1e8),
        Var("L0", "parameter", _G.L0, "m", "Thigh length (Table 1)", 0.05, 1),
        Var("r_p", "parameter", _G.r_p, "m", "Quadriceps moment arm (Table 1)", 1e-3, 0.2),
        Var("L_iq", "parameter", _G.L_iq, "m", "Insertion on the shank (Table 1)", 1e-3, 0.5),
        Var("b_l", "parameter", _G.b_l, "1", "Force-length width, eq. (10)", 1e-3, 10),
        Var("frequency", "parameter", _S.frequency, "Hz", "Stimulation pulse frequency", 1, 200),
        Var("current", "parameter", _S.current, "A", "Stimulation current", 0, 0.2),
        Var("pw_max", "parameter", _S.pw_max, "s", "Maximal pulse width", 1e-6, 1e-3),
        Var("pw_threshold", "parameter", _S.pw_threshold, "s", "Recruitment threshold", 0, 1e-3),
        Var("pw_half", "parameter", _S.pw_half, "s", "Recruitment sigmoid midpoint", 0, 1e-3),
        Var("pw_slope", "parameter", _S.pw_slope, "s", "Recruitment sigmoid width", 1e-7, 1e-3),
        Var("Kc0", "parameter", 0.0, "N/m", "Initial contractile stiffness", 0, 1e8),
        Var("Fc0", "parameter", 0.0, "N", "Initial contractile force", 0, 1e5),
        Var("pulse_width", "input", 0.0, "s", "Stimulation pulse width (current, frequency fixed)"),
        Var("phi", "input", 1.5707963267948966, "rad", "Knee flexion angle"),
        Var("dphi", "input", 0.0, "rad/s", "Knee flexion angular velocity"),
        Var("force", "output", 0.0, "N", "Quadriceps force Fc"),
        Var("torque", "output", 0.0, "N.m", "Extension torque r_p*Fc on the knee"),
        Var("Kc", "output", 0.0, "N/m", "Contractile element stiffness (state)"),
        Var("Fc", "output", 0.0, "N", "Contractile element force (state)"),
        Var(
            "alpha",
            "output",
            0.0,
            "1",
            "Recruited fraction acting now",
            0,
            1,
        ),
        Var("u_ch_now", "output", 0.0, "1/s", "Chemical control acting now"),
    )

    def setup(self) -> None:
        """Build the muscle model from the parameters."""
        self._muscle = DemarMuscle(
            self.model,
            dataclass_from_vars(self, DemarParams),
            dataclass_from_vars(self, QuadricepsGeometry),
            dataclass_from_vars(self, StimulationParams),
        )
        self._muscle.reset(self.Kc0, self.Fc0)

    def _publish(self) -> None:
        m = self._muscle
        self.force, self.torque, self.Kc, self.Fc = m.force, m.torque, m.Kc, m.Fc
        self.alpha, self.u_ch_now = m.alpha, m.u_ch

    initial_outputs = _publish

    def advance(self, t: float, h: float) -> None:
        """Advance the muscle by one step and publish its torque."""
        self._muscle.step(t, h, self.pulse_width, self.phi, self.dphi)
        self._publish()
