"""Stimulator FMU: an open-loop recruitment schedule turned into pulse widths ([FES] Fig. 4)."""

from __future__ import annotations

from kneecosim.fmus.base import BlockAdapter, Var, dataclass_from_vars
from kneecosim.models.demar import pulse_width_for, recruitment
from kneecosim.models.parameters import DEFAULT_STIMULATION as _S
from kneecosim.models.parameters import StimulationParams


class Stimulator(BlockAdapter):
    """An open-loop stimulator as an FMU: a recruitment step turned into a pulse width."""

    MODEL_DESCRIPTION = (
        "Open-loop stimulator: recruitment alpha_before until t_on, alpha_after from t_on "
        "(until t_off), converted to a pulse width by the inverse recruitment curve."
    )
    VARIABLES = (
        Var("alpha_before", "parameter", 0.0, "1", "Recruitment before t_on", 0, 1),
        Var("alpha_after", "parameter", 0.25, "1", "Recruitment from t_on to t_off", 0, 1),
        Var("t_on", "parameter", 0.0, "s", "Time the stimulation level changes"),
        Var("t_off", "parameter", 1e9, "s", "Time the stimulation returns to alpha_before"),
        Var("pw_max", "parameter", _S.pw_max, "s", "Maximal pulse width", 1e-6, 1e-3),
        Var("pw_threshold", "parameter", _S.pw_threshold, "s", "Recruitment threshold", 0, 1e-3),
        Var("pw_half", "parameter", _S.pw_half, "s", "Recruitment sigmoid midpoint", 0, 1e-3),
        Var("pw_slope", "parameter", _S.pw_slope, "s", "Recruitment sigmoid width", 1e-7, 1e-3),
        Var("alpha", "output", 0.0, "1", "Recruitment commanded", 0, 1),
        Var("pulse_width", "output", 0.0, "s", "Pulse width commanded", 0, 1e-3),
    )

    def setup(self) -> None:
        """Read the stimulation parameters."""
        self._stim = dataclass_from_vars(self, StimulationParams)

    def _publish(self, t: float) -> None:
        level = self.alpha_after if self.t_on <= t < self.t_off else self.alpha_before
        self.pulse_width = pulse_width_for(level, self._stim)
        self.alpha = recruitment(self.pulse_width, self._stim)

    def initial_outputs(self) -> None:
        """Publish the stimulation at t = 0."""
        self._publish(0.0)

    def advance(self, t: float, h: float) -> None:
        """Publish the stimulation at the end of the step."""
        self._publish(t + h)
