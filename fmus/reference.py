"""Reference FMU: a set-point trajectory and its first three derivatives (for IOFL controllers)."""

from __future__ import annotations

import math

from kneecosim.fmus.base import BlockAdapter, Var
from kneecosim.models import reference as trajectories

_R = trajectories.Reference()


def parse_moves(text: str) -> tuple[tuple[float, float, float], ...]:
    """'t0 duration target; ...' (s, s, rad) -> moves of a segments reference."""
    moves = []
    for chunk in filter(None, (c.strip() for c in text.split(";"))):
        parts = chunk.replace(",", " ").split()
        if len(parts) != 3:
            raise ValueError(f"moves entry '{chunk}' must be 't_start duration target'")
        moves.append(tuple(float(p) for p in parts))
    return tuple(moves)  # type: ignore[return-value]


class Reference(BlockAdapter):
    """The knee angle reference (step, point-to-point, sinusoid, segments) as an FMU.

    Outputs: the reference angle and its derivatives up to the third; the trajectories are
    :mod:`kneecosim.models.reference`.
    """

    MODEL_DESCRIPTION = (
        "Knee angle reference: step, smooth point-to-point (jerk-continuous), sinusoid or "
        "segments, with derivatives up to third order ("
        + ", ".join(trajectories.REFERENCE_KINDS)
        + ")."
    )
    VARIABLES = (
        Var(
            "kind",
            "parameter",
            _R.kind,
            description="One of " + ", ".join(trajectories.REFERENCE_KINDS),
        ),
        Var("initial", "parameter", _R.initial, "rad", "Value before the move (step, smooth)"),
        Var("final", "parameter", _R.final, "rad", "Value after the move (step, smooth)"),
        Var("t_start", "parameter", _R.t_start, "s", "Time the move or sinusoid starts"),
        Var("duration", "parameter", _R.duration, "s", "Duration of a smooth move", 1e-3, 1e4),
        Var("offset", "parameter", _R.offset, "rad", "Sinusoid mean"),
        Var("amplitude", "parameter", _R.amplitude, "rad", "Sinusoid amplitude"),
        Var("frequency", "parameter", _R.frequency, "Hz", "Sinusoid frequency", 0, 100),
        Var("phase", "parameter", _R.phase, "rad", "Sinusoid phase"),
        Var(
            "moves",
            "parameter",
            "",
            description="segments: 't_start duration target; ...' in s, s, rad",
        ),
        Var("phi_ref", "output", _R.initial, "rad", "Reference angle y_d"),
        Var("dphi_ref", "output", 0.0, "rad/s", "y_d'"),
        Var("ddphi_ref", "output", 0.0, "rad/s2", "y_d''"),
        Var("dddphi_ref", "output", 0.0, "rad/s3", "y_d'''"),
    )

    def setup(self) -> None:
        """Build the trajectory from the parameters."""
        self._ref = trajectories.Reference(
            kind=self.kind,
            initial=self.initial,
            final=self.final,
            t_start=self.t_start,
            duration=self.duration,
            offset=self.offset,
            amplitude=self.amplitude,
            frequency=self.frequency,
            phase=self.phase,
            moves=parse_moves(self.moves),
        )

    def setup_experiment(self, start_time: float, stop_time, tolerance) -> None:
        """fmi2SetupExperiment: keep the start time, at which the initial outputs are taken."""
        self._start = start_time

    def _publish(self, t: float) -> None:
        y0, y1, y2, y3 = self._ref.evaluate(t)
        isfinite = math.isfinite  # one step per base step: no generator on this hot path
        if not (isfinite(y0) and isfinite(y1) and isfinite(y2) and isfinite(y3)):
            raise ValueError(f"reference is not finite at t={t}")
        self.phi_ref, self.dphi_ref, self.ddphi_ref, self.dddphi_ref = y0, y1, y2, y3

    def initial_outputs(self) -> None:
        """Publish the reference at the start time."""
        self._publish(getattr(self, "_start", 0.0))

    def advance(self, t: float, h: float) -> None:
        """Publish the reference at the end of the step."""
        self._publish(t + h)
