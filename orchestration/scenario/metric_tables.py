"""``[[metrics]]`` and ``[[criteria]]`` tables: what a run measures and what decides PASS/FAIL.

The evaluator is :mod:`kneecosim.orchestration.outputs.metrics`; ``run``, ``sweep`` and
``report`` all
use it on these validated declarations.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from kneecosim.orchestration.scenario.base import FileModel, Positive, Real, VariableRef, fail

#: kinds computed from one recorded signal over the metric's window, and the keys each needs
#: ("ref": a reference signal or a constant target) or takes besides the common ones
KIND_KEYS: dict[str, tuple[set[str], set[str]]] = {
    # kind: (required, also allowed)
    "settling_time": ({"ref", "band"}, set()),
    "settling_time_final": ({"band"}, set()),
    "overshoot": ({"ref"}, set()),
    "rms_error": ({"ref"}, set()),
    "max_abs_error": ({"ref"}, set()),
    "final_error": ({"ref"}, set()),
    "correlation": ({"ref"}, set()),
    "max": (set(), set()),
    "min": (set(), set()),
    "max_abs": (set(), set()),
    "mean": (set(), set()),
    "final_value": (set(), set()),
    "total_variation": (set(), set()),
    "violations": ({"bound"}, {"lower", "upper"}),
    "saturated_fraction": ({"bound"}, {"lower", "upper"}),
    "time_at_limit": ({"bound"}, {"lower", "upper"}),
    "range": (set(), set()),
    "ripple": ({"period"}, set()),
}
MetricKind = Literal[
    "settling_time",
    "settling_time_final",
    "overshoot",
    "rms_error",
    "max_abs_error",
    "final_error",
    "correlation",
    "max",
    "min",
    "max_abs",
    "mean",
    "final_value",
    "total_variation",
    "violations",
    "saturated_fraction",
    "time_at_limit",
    "range",
    "ripple",
    "ratio",
]
_OPTIONAL = (
    "reference",
    "target",
    "band",
    "lower",
    "upper",
    "numerator",
    "denominator",
    "period",
)


class Metric(FileModel):
    """One number computed from the recorded signals after the run."""

    name: str = Field(min_length=1, description="the metric's name (criteria refer to it)")
    kind: MetricKind = Field(description="what is computed (see the table of kinds)")
    signal: VariableRef | None = Field(None, description="the recorded column measured")
    reference: VariableRef | None = Field(None, description="a recorded column to compare with")
    target: Real | None = Field(None, description="a constant to compare with (not reference)")
    scale: Real = Field(1.0, description="factor on signal, reference and target (rad -> deg)")
    band: Positive | None = Field(None, description="settling band, scaled units")
    start: Real | None = Field(None, description="window start, s (default: run start)")
    end: Real | None = Field(None, description="window end, s (default: run end)")
    lower: Real | None = Field(None, description="lower bound, scaled units")
    upper: Real | None = Field(None, description="upper bound, scaled units")
    numerator: str | None = Field(None, description="ratio: an earlier metric's name")
    denominator: str | None = Field(None, description="ratio: an earlier metric's name")
    period: Positive | None = Field(None, description="ripple: the period (s) it is measured at")

    @model_validator(mode="after")
    def _keys_of_kind(self) -> Metric:
        given = {k for k in _OPTIONAL if getattr(self, k) is not None}
        if self.kind == "ratio":
            extra = given - {"numerator", "denominator"}
            if self.signal is not None or extra:
                raise fail(f"'{self.name}': a ratio takes only numerator and denominator")
            if not {"numerator", "denominator"} <= given:
                raise fail(f"'{self.name}': a ratio needs numerator and denominator")
            return self
        required, allowed = KIND_KEYS[self.kind]
        if self.signal is None:
            raise fail(f"'{self.name}': kind {self.kind} needs a signal")
        if self.reference is not None and self.target is not None:
            raise fail(f"'{self.name}': give reference or target, not both")
        has_ref = self.reference is not None or self.target is not None
        if "ref" in required and not has_ref:
            raise fail(f"'{self.name}': kind {self.kind} needs a reference or a target")
        if "band" in required and self.band is None:
            raise fail(f"'{self.name}': kind {self.kind} needs band")
        if "period" in required and self.period is None:
            raise fail(f"'{self.name}': kind {self.kind} needs period")
        if "bound" in required and self.lower is None and self.upper is None:
            raise fail(f"'{self.name}': kind {self.kind} needs lower or upper")
        used = (
            allowed
            | ({"reference", "target"} if "ref" in required else set())
            | ({"band"} if "band" in required else set())
            | ({"period"} if "period" in required else set())
        )
        unused = sorted(given - used)
        if unused:
            raise fail(f"'{self.name}': kind {self.kind} does not use {', '.join(unused)}")
        if self.start is not None and self.end is not None and self.end < self.start:
            raise fail(f"'{self.name}': end {self.end} is before start {self.start}")
        return self

    @property
    def columns(self) -> list[str]:
        """The recorded columns this metric reads."""
        return [c for c in (self.signal, self.reference) if c is not None]


class Criterion(FileModel):
    """A bound on a metric: PASS when ``min <= value <= max`` (a NaN or missing value fails)."""

    metric: str = Field(description="name of a metric of this file")
    min: Real | None = Field(None, description="lowest value that passes")
    max: Real | None = Field(None, description="highest value that passes")
    label: str | None = Field(None, description="what it checks, for a reader")
    source: str | None = Field(
        None, description="where the bound comes from: a paper section or docs/physics.md §N"
    )
    cases: list[str] | None = Field(
        None, description="the [[cases]] it applies to (default: every case and a plain run)"
    )

    @model_validator(mode="after")
    def _bounded(self) -> Criterion:
        if self.min is None and self.max is None:
            raise fail(f"criterion on '{self.metric}' needs min or max (or both)")
        if self.min is not None and self.max is not None and self.max < self.min:
            raise fail(f"criterion on '{self.metric}': max {self.max} is below min {self.min}")
        return self

    @property
    def bound_text(self) -> str:
        """The criterion's bounds as text, e.g. ``">= 0.5 and <= 2"``."""
        parts = ([f">= {self.min:g}"] if self.min is not None else []) + (
            [f"<= {self.max:g}"] if self.max is not None else []
        )
        return " and ".join(parts)


def check_metric_names(metrics: tuple[Metric, ...], criteria: tuple[Criterion, ...]) -> None:
    """Unique metric names, ratios of earlier metrics, criteria on declared metrics."""
    seen: list[str] = []
    for i, m in enumerate(metrics):
        if m.name in seen:
            raise fail(f"metrics[{i}]: metric name '{m.name}' is declared twice")
        for key in ("numerator", "denominator"):
            other = getattr(m, key)
            if other is not None and other not in seen:
                raise fail(
                    f"metrics[{i}].{key}: '{other}' is not a metric declared before '{m.name}'"
                )
        seen.append(m.name)
    for i, c in enumerate(criteria):
        if c.metric not in seen:
            known = ", ".join(seen) or "none declared"
            raise fail(f"criteria[{i}].metric: no metric '{c.metric}' (metrics: {known})")
