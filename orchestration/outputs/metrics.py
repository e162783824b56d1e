"""Generic signal metrics and pass/fail criteria declared in a scenario (no physics here).

A metric is a table in the scenario::

    [[metrics]]
    name = "settling_time"
    kind = "settling_time"        # see KINDS
    signal = "knee.phi"           # a recorded column
    reference = "reference.phi_ref"   # or target = 0.785 (a constant)
    scale = 57.29577951308232     # applied to signal, reference and target first (rad -> deg)
    band = 2.0                    # in scaled units
    start = 2.0                   # window [start, end] in s (defaults: whole run)

Criteria compare a metric with bounds: ``[[criteria]] metric = "settling_time", max = 1.0``.
The declarations are validated by :mod:`kneecosim.orchestration.scenario.metric_tables` before
the run;
this module only evaluates them (``run``, ``sweep`` and ``report`` share it).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from kneecosim.orchestration.scenario.metric_tables import Criterion, Metric

Arrays = dict[str, np.ndarray]


class MetricError(ValueError):
    """A metric declaration that does not fit the recorded data."""


def _window(spec: Metric, t: np.ndarray) -> np.ndarray:
    start = -math.inf if spec.start is None else spec.start
    end = math.inf if spec.end is None else spec.end
    return (t >= start - 1e-12) & (t <= end + 1e-12)


def _column(data: Arrays, name: str, metric: str) -> np.ndarray:
    if name not in data:
        raise MetricError(f"metric '{metric}': column '{name}' was not recorded")
    return data[name]


def _signals(spec: Metric, data: Arrays) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    name = spec.name
    scale = spec.scale
    mask = _window(spec, data["time"])
    t = data["time"][mask]
    y = _column(data, spec.signal, name)[mask] * scale
    ref = None
    if spec.reference is not None:
        ref = _column(data, spec.reference, name)[mask] * scale
    elif spec.target is not None:
        ref = np.full_like(y, spec.target * scale)
    if t.size == 0:
        raise MetricError(f"metric '{name}': no samples in its time window")
    return t, y, ref


def _need_ref(spec: Metric, ref: np.ndarray | None) -> np.ndarray:
    if ref is None:
        raise MetricError(f"metric '{spec.name}' needs a reference or a target")
    return ref


def settling_time(spec: Metric, data: Arrays) -> float:
    """Time after ``start`` from which |signal - reference| stays within ``band``; inf if never."""
    t, y, ref = _signals(spec, data)
    err = np.abs(y - _need_ref(spec, ref))
    outside = np.nonzero(err > spec.band)[0]
    t0 = float(t[0]) if spec.start is None else spec.start
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if last == t.size - 1:
        return math.inf
    return float(t[last + 1] - t0)


def settling_time_final(spec: Metric, data: Arrays) -> float:
    """Time after ``start`` from which the signal stays within ``band`` of its final value (the
    control textbook's settling time: finite even where a steady-state error remains)."""
    t, y, _ = _signals(spec, data)
    outside = np.nonzero(np.abs(y - y[-1]) > spec.band)[0]
    t0 = float(t[0]) if spec.start is None else spec.start
    if outside.size == 0:
        return 0.0
    return float(t[outside[-1] + 1] - t0)


def overshoot(spec: Metric, data: Arrays) -> float:
    """Largest excursion past the final reference, in the direction of the move (>= 0)."""
    t, y, ref = _signals(spec, data)
    ref = _need_ref(spec, ref)
    direction = np.sign(ref[-1] - y[0]) or 1.0
    return float(max(0.0, np.max(direction * (y - ref[-1]))))


def rms_error(spec: Metric, data: Arrays) -> float:
    """Root mean square of ``signal - reference`` over the run."""
    _, y, ref = _signals(spec, data)
    return float(np.sqrt(np.mean((y - _need_ref(spec, ref)) ** 2)))


def max_abs_error(spec: Metric, data: Arrays) -> float:
    """Largest ``|signal - reference|`` over the run."""
    _, y, ref = _signals(spec, data)
    return float(np.max(np.abs(y - _need_ref(spec, ref))))


def final_error(spec: Metric, data: Arrays) -> float:
    """``|signal - reference|`` at the last row."""
    _, y, ref = _signals(spec, data)
    return float(abs(y[-1] - _need_ref(spec, ref)[-1]))


def maximum(spec: Metric, data: Arrays) -> float:
    """Largest value of the signal."""
    return float(np.max(_signals(spec, data)[1]))


def minimum(spec: Metric, data: Arrays) -> float:
    """Smallest value of the signal."""
    return float(np.min(_signals(spec, data)[1]))


def max_abs(spec: Metric, data: Arrays) -> float:
    """Largest ``|signal|``."""
    return float(np.max(np.abs(_signals(spec, data)[1])))


def mean(spec: Metric, data: Arrays) -> float:
    """Mean of the signal over the rows."""
    return float(np.mean(_signals(spec, data)[1]))


def final_value(spec: Metric, data: Arrays) -> float:
    """Value of the signal at the last row."""
    return float(_signals(spec, data)[1][-1])


def _bounds(spec: Metric) -> tuple[float, float]:
    lo = -math.inf if spec.lower is None else spec.lower
    return lo, math.inf if spec.upper is None else spec.upper


def violations(spec: Metric, data: Arrays) -> float:
    """Number of samples outside [lower, upper] (scaled units)."""
    _, y, _ = _signals(spec, data)
    lo, hi = _bounds(spec)
    return float(np.count_nonzero((y < lo) | (y > hi) | ~np.isfinite(y)))


def correlation(spec: Metric, data: Arrays) -> float:
    """Pearson correlation of signal and reference over the window."""
    _, y, ref = _signals(spec, data)
    ref = _need_ref(spec, ref)
    if np.std(y) == 0 or np.std(ref) == 0:
        return 0.0
    return float(np.corrcoef(y, ref)[0, 1])


def total_variation(spec: Metric, data: Arrays) -> float:
    """Sum of |signal[k+1] - signal[k]| over the window: how much an input moves."""
    return float(np.sum(np.abs(np.diff(_signals(spec, data)[1]))))


def saturated_fraction(spec: Metric, data: Arrays) -> float:
    """Fraction of samples at (within 1e-9 of) ``lower`` or ``upper``."""
    _, y, _ = _signals(spec, data)
    lo, hi = _bounds(spec)
    return float(np.mean((y <= lo + 1e-9) | (y >= hi - 1e-9)))


def time_at_limit(spec: Metric, data: Arrays) -> float:
    """Time (s) the signal spends at (within 1e-9 of) ``lower`` or ``upper`` in the window."""
    t, y, _ = _signals(spec, data)
    lo, hi = _bounds(spec)
    dt = np.diff(t, append=t[-1])
    return float(np.sum(dt[(y <= lo + 1e-9) | (y >= hi - 1e-9)]))


def value_range(spec: Metric, data: Arrays) -> float:
    """max - min of the signal over the window: how far it still moves."""
    return float(np.ptp(_signals(spec, data)[1]))


def ripple(spec: Metric, data: Arrays) -> float:
    """Median, over whole ``period``s of the window, of the peak-to-peak of the signal minus
    its one-period moving average: the ripple at that period, the slow swing removed."""
    t, y, _ = _signals(spec, data)
    n = int(round(float(spec.period) / float(np.median(np.diff(t))))) if t.size > 1 else 0
    if n < 2 or y.size < 3 * n:
        raise MetricError(f"metric '{spec.name}': window shorter than 3 periods")
    residual = (y - np.convolve(y, np.ones(n) / n, mode="same"))[n:-n]
    periods = residual[: residual.size // n * n].reshape(-1, n)
    return float(np.median(np.ptp(periods, axis=1)))


KINDS: dict[str, Callable[[Metric, Arrays], float]] = {
    "settling_time": settling_time,
    "settling_time_final": settling_time_final,
    "overshoot": overshoot,
    "rms_error": rms_error,
    "max_abs_error": max_abs_error,
    "final_error": final_error,
    "max": maximum,
    "min": minimum,
    "max_abs": max_abs,
    "mean": mean,
    "final_value": final_value,
    "violations": violations,
    "correlation": correlation,
    "saturated_fraction": saturated_fraction,
    "total_variation": total_variation,
    "time_at_limit": time_at_limit,
    "range": value_range,
    "ripple": ripple,
}


def compute_metrics(specs: list[Metric], data: Arrays) -> dict[str, float]:
    """Evaluate validated metric declarations; a ``ratio`` divides two earlier ones."""
    values: dict[str, float] = {}
    for spec in specs:
        if spec.kind == "ratio":
            num, den = values[spec.numerator], values[spec.denominator]
            values[spec.name] = num / den if den else math.inf
        else:
            values[spec.name] = KINDS[spec.kind](spec, data)
    return values


def passes(
    value: float | None, low: float | None, high: float | None, strict: bool = False
) -> bool:
    """True when value lies within [low, high] (open bounds when strict); None or NaN fails."""
    if value is None or math.isnan(value):
        return False
    if low is not None and not (value > low if strict else value >= low):
        return False
    return bool(high is None or (value < high if strict else value <= high))


def criteria_for_case(criteria: list[Criterion], case: str | None) -> list[Criterion]:
    """The criteria that apply to one case (None: a run outside any case): those without
    ``cases`` and those naming it, as plain criteria."""
    return [
        c.model_copy(update={"cases": None})
        for c in criteria
        if c.cases is None or (case is not None and case in c.cases)
    ]


def evaluate_criteria(criteria: list[Criterion], metrics: dict[str, float]) -> list[dict[str, Any]]:
    """Each criterion with its measured value and a pass flag."""
    return [
        {
            "metric": crit.metric,
            "label": crit.label or crit.metric,
            "source": crit.source or "",
            "value": metrics.get(crit.metric),
            "min": crit.min,
            "max": crit.max,
            "passed": passes(metrics.get(crit.metric), crit.min, crit.max),
        }
        for crit in criteria
    ]
