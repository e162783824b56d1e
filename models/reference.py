"""Knee-angle reference trajectories with derivatives up to 3rd order ([FES] section 4 scenarios).

Each evaluator returns (y, y', y'', y''') in rad, rad/s, rad/s^2, rad/s^3. ``Reference`` selects
one by a kind string: "step" (Fig. 14), "smooth" (point-to-point, jerk-continuous), "sinusoid"
(Fig. 17) and "segments" (a chain of smooth moves / steps, Fig. 12).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

RefSample = tuple[float, float, float, float]

REFERENCE_KINDS = ("step", "smooth", "sinusoid", "segments")


def step_reference(t: float, before: float, after: float, t_step: float) -> RefSample:
    """y = before for t < t_step, after from t_step on; all derivatives 0."""
    return (after if t >= t_step else before), 0.0, 0.0, 0.0


def smooth_reference(
    t: float, start: float, end: float, t_start: float, duration: float
) -> RefSample:
    """Point-to-point move by the 7th-order polynomial s = 35u^4 - 84u^5 + 70u^6 - 20u^7.

    u = (t - t_start)/duration in [0, 1]: velocity, acceleration and jerk are zero at both ends,
    so the jerk (the chain's y''' = v) is continuous. duration <= 0 degenerates to a step.
    """
    if duration <= 0.0:
        return step_reference(t, start, end, t_start)
    u = (t - t_start) / duration
    if u <= 0.0:
        return start, 0.0, 0.0, 0.0
    if u >= 1.0:
        return end, 0.0, 0.0, 0.0
    d = end - start
    u2, u3 = u * u, u * u * u
    s = u2 * u2 * (35.0 - 84.0 * u + 70.0 * u2 - 20.0 * u3)
    ds = u3 * (140.0 - 420.0 * u + 420.0 * u2 - 140.0 * u3)
    dds = u2 * (420.0 - 1680.0 * u + 2100.0 * u2 - 840.0 * u3)
    ddds = u * (840.0 - 5040.0 * u + 8400.0 * u2 - 4200.0 * u3)
    return (start + d * s, d * ds / duration, d * dds / duration**2, d * ddds / duration**3)


def sinusoid_reference(
    t: float,
    offset: float,
    amplitude: float,
    frequency: float,
    phase: float = 0.0,
    t_start: float = 0.0,
) -> RefSample:
    """y = offset + amplitude sin(2 pi f (t - t_start) + phase) from t_start on; before t_start,
    the value at t_start held (derivatives 0)."""
    w = 2.0 * math.pi * frequency
    if t < t_start:
        return offset + amplitude * math.sin(phase), 0.0, 0.0, 0.0
    a = w * (t - t_start) + phase
    s, c = math.sin(a), math.cos(a)
    return (
        offset + amplitude * s,
        amplitude * w * c,
        -amplitude * w * w * s,
        -amplitude * w * w * w * c,
    )


@dataclass(frozen=True)
class Reference:
    """A reference trajectory selected by ``kind`` (one of REFERENCE_KINDS); angles in rad.

    step: ``initial`` -> ``final`` at ``t_start``. smooth: ``initial`` -> ``final`` over
    ``duration`` from ``t_start``. sinusoid: ``offset``, ``amplitude``, ``frequency``,
    ``phase`` from ``t_start``. segments: start at ``initial``, then each (t_start, duration,
    target) of ``moves`` in time order (duration 0 = step).
    """

    kind: str = "step"
    initial: float = math.pi / 2
    final: float = math.pi / 4
    t_start: float = 2.0
    duration: float = 1.0
    offset: float = math.radians(60.0)
    amplitude: float = math.radians(20.0)
    frequency: float = 0.2
    phase: float = 0.0
    moves: tuple[tuple[float, float, float], ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in REFERENCE_KINDS:
            raise ValueError(
                f"unknown reference kind {self.kind!r}; valid: {', '.join(REFERENCE_KINDS)}"
            )
        if self.kind == "segments":
            starts = [m[0] for m in self.moves]
            if starts != sorted(starts):
                raise ValueError("segments moves must be in time order")

    def evaluate(self, t: float) -> RefSample:
        """(y_d, y_d', y_d'', y_d''') at time t."""
        k = self.kind
        if k == "step":
            return step_reference(t, self.initial, self.final, self.t_start)
        if k == "smooth":
            return smooth_reference(t, self.initial, self.final, self.t_start, self.duration)
        if k == "sinusoid":
            return sinusoid_reference(
                t, self.offset, self.amplitude, self.frequency, self.phase, self.t_start
            )
        # segments: the last move that has started; its start value is the previous target
        value = self.initial
        for t0, dur, target in self.moves:
            if t < t0:
                break
            if t < t0 + dur:
                return smooth_reference(t, value, target, t0, dur)
            value = target
        return value, 0.0, 0.0, 0.0


def evaluate(ref: Reference, t: float) -> RefSample:
    """Functional form of ``Reference.evaluate``."""
    return ref.evaluate(t)
