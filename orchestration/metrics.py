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

Criteria compare a metric with bounds: ``[[criteria]] metric = "settling_time", max = 1.0``;
``cases = ["mpc"]`` restricts a criterion to the named cases of a multi-case scenario.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

Arrays = dict[str, np.ndarray]


class MetricError(ValueError):
    """A metric declaration that does not fit the recorded data."""


def _window(spec: dict[str, Any], t: np.ndarray) -> np.ndarray:
    start = spec.get("start", -math.inf)
    end = spec.get("end", math.inf)
    return (t >= start - 1e-12) & (t <= end + 1e-12)


def _column(data: Arrays, name: str, metric: str) -> np.ndarray:
    if name not in data:
        raise MetricError(f"metric '{metric}': column '{name}' was not recorded")
    return data[name]


def _signals(
    spec: dict[str, Any], data: Arrays
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    name = spec["name"]
    scale = float(spec.get("scale", 1.0))
    mask = _window(spec, data["time"])
    t = data["time"][mask]
    y = _column(data, spec["signal"], name)[mask] * scale
    ref = None
    if "reference" in spec:
        ref = _column(data, spec["reference"], name)[mask] * scale
    elif "target" in spec:
        ref = np.full_like(y, float(spec["target"]) * scale)
    if t.size == 0:
        raise MetricError(f"metric '{name}': no samples in its time window")
    return t, y, ref


def _need_ref(spec: dict[str, Any], ref: np.ndarray | None) -> np.ndarray:
    if ref is None:
        raise MetricError(f"metric '{spec['name']}' needs a reference or a target")
    return ref


def settling_time(spec: dict[str, Any], data: Arrays) -> float:
    """Time after ``start`` from which |signal - reference| stays within ``band``; inf if never."""
    t, y, ref = _signals(spec, data)
    err = np.abs(y - _need_ref(spec, ref))
    outside = np.nonzero(err > float(spec["band"]))[0]
    t0 = float(spec.get("start", t[0]))
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if last == t.size - 1:
        return math.inf
    return float(t[last + 1] - t0)


def overshoot(spec: dict[str, Any], data: Arrays) -> float:
    """Largest excursion past the final reference, in the direction of the move (>= 0)."""
    t, y, ref = _signals(spec, data)
    ref = _need_ref(spec, ref)
    direction = np.sign(ref[-1] - y[0]) or 1.0
    return float(max(0.0, np.max(direction * (y - ref[-1]))))


def rms_error(spec: dict[str, Any], data: Arrays) -> float:
    _, y, ref = _signals(spec, data)
    return float(np.sqrt(np.mean((y - _need_ref(spec, ref)) ** 2)))


def max_abs_error(spec: dict[str, Any], data: Arrays) -> float:
    _, y, ref = _signals(spec, data)
    return float(np.max(np.abs(y - _need_ref(spec, ref))))


def final_error(spec: dict[str, Any], data: Arrays) -> float:
    _, y, ref = _signals(spec, data)
    return float(abs(y[-1] - _need_ref(spec, ref)[-1]))


def maximum(spec: dict[str, Any], data: Arrays) -> float:
    return float(np.max(_signals(spec, data)[1]))


def minimum(spec: dict[str, Any], data: Arrays) -> float:
    return float(np.min(_signals(spec, data)[1]))


def max_abs(spec: dict[str, Any], data: Arrays) -> float:
    return float(np.max(np.abs(_signals(spec, data)[1])))


def mean(spec: dict[str, Any], data: Arrays) -> float:
    return float(np.mean(_signals(spec, data)[1]))


def final_value(spec: dict[str, Any], data: Arrays) -> float:
    return float(_signals(spec, data)[1][-1])


def violations(spec: dict[str, Any], data: Arrays) -> float:
    """Number of samples outside [lower, upper] (scaled units)."""
    _, y, _ = _signals(spec, data)
    lo, hi = float(spec.get("lower", -math.inf)), float(spec.get("upper", math.inf))
    return float(np.count_nonzero((y < lo) | (y > hi) | ~np.isfinite(y)))


def correlation(spec: dict[str, Any], data: Arrays) -> float:
    """Pearson correlation of signal and reference over the window."""
    _, y, ref = _signals(spec, data)
    ref = _need_ref(spec, ref)
    if np.std(y) == 0 or np.std(ref) == 0:
        return 0.0
    return float(np.corrcoef(y, ref)[0, 1])


def total_variation(spec: dict[str, Any], data: Arrays) -> float:
    """Sum of |signal[k+1] - signal[k]| over the window: how much an input moves."""
    return float(np.sum(np.abs(np.diff(_signals(spec, data)[1]))))


def saturated_fraction(spec: dict[str, Any], data: Arrays) -> float:
    """Fraction of samples at (within 1e-9 of) ``lower`` or ``upper``."""
    _, y, _ = _signals(spec, data)
    lo, hi = float(spec.get("lower", -math.inf)), float(spec.get("upper", math.inf))
    return float(np.mean((y <= lo + 1e-9) | (y >= hi - 1e-9)))


def value_range(spec: dict[str, Any], data: Arrays) -> float:
    """max - min of the signal over the window: how far it still moves."""
    return float(np.ptp(_signals(spec, data)[1]))


def ripple(spec: dict[str, Any], data: Arrays) -> float:
    """Median, over whole ``period``s (s) of the window, of the peak-to-peak of the signal minus
    its one-period moving average: the ripple at that period with the slow swing removed."""
    t, y, _ = _signals(spec, data)
    period = float(spec["period"])
    n = int(round(period / float(np.median(np.diff(t))))) if t.size > 1 else 0
    if n < 2 or y.size < 3 * n:
        raise MetricError(f"metric '{spec['name']}': window shorter than 3 periods")
    residual = (y - np.convolve(y, np.ones(n) / n, mode="same"))[n:-n]
    periods = residual[: residual.size // n * n].reshape(-1, n)
    return float(np.median(np.ptp(periods, axis=1)))


def time_at_limit(spec: dict[str, Any], data: Arrays) -> float:
    """Time (s) the signal spends at (within 1e-9 of) ``lower`` or ``upper`` over the window."""
    t, y, _ = _signals(spec, data)
    lo, hi = float(spec.get("lower", -math.inf)), float(spec.get("upper", math.inf))
    dt = np.diff(t, append=t[-1])
    return float(np.sum(dt[(y <= lo + 1e-9) | (y >= hi - 1e-9)]))


KINDS: dict[str, Callable[[dict[str, Any], Arrays], float]] = {
    "settling_time": settling_time,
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
    "time_at_limit": time_at_limit,
    "range": value_range,
    "ripple": ripple,
    "total_variation": total_variation,
}


def compute_metrics(specs: list[dict[str, Any]], data: Arrays) -> dict[str, float]:
    """Evaluate the scenario's metrics; ``ratio`` metrics divide two earlier ones."""
    values: dict[str, float] = {}
    for spec in specs:
        name = spec.get("name")
        kind = spec.get("kind")
        if not name or not kind:
            raise MetricError(f"metric {spec!r} needs a name and a kind")
        if kind == "ratio":
            num, den = values.get(spec["numerator"]), values.get(spec["denominator"])
            if num is None or den is None:
                raise MetricError(f"metric '{name}': ratio of metrics not computed before it")
            values[name] = num / den if den else math.inf
            continue
        fn = KINDS.get(kind)
        if fn is None:
            raise MetricError(
                f"metric '{name}': unknown kind '{kind}' (known: ratio, {', '.join(KINDS)})"
            )
        if "signal" not in spec:
            raise MetricError(f"metric '{name}' needs a signal")
        values[name] = fn(spec, data)
    return values


def criteria_for_case(criteria: list[dict[str, Any]], case: str | None) -> list[dict[str, Any]]:
    """The criteria that apply to one case: those without ``cases`` and those naming it."""
    return [c for c in criteria if "cases" not in c or case in c["cases"]]


def evaluate_criteria(
    criteria: list[dict[str, Any]], metrics: dict[str, float]
) -> list[dict[str, Any]]:
    """Each criterion with its measured value and a pass flag."""
    results = []
    for crit in criteria:
        name = crit["metric"]
        value = metrics.get(name)
        ok = value is not None and not math.isnan(value)
        if ok:
            if "max" in crit and not value <= float(crit["max"]):
                ok = False
            if "min" in crit and not value >= float(crit["min"]):
                ok = False
        results.append(
            {
                "metric": name,
                "label": crit.get("label", name),
                "source": crit.get("source", ""),
                "value": value,
                "min": crit.get("min"),
                "max": crit.get("max"),
                "passed": bool(ok),
            }
        )
    return results
