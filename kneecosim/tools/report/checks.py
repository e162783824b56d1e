"""What a report row is: a PASS/FAIL check with its measured value, or a paper-beside-ours row."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from kneecosim.orchestration.outputs.metrics import passes


@dataclass
class Check:
    """A pass/fail criterion with its measured value."""

    key: str  # run[/case].metric, or experiment.comparison
    label: str
    source: str
    value: Any  # float, or None: not measured
    bound: str
    passed: bool
    where: str = ""  # run / case label
    shown: str | None = None  # a formatted value, when the value alone is not telling
    experiment: str = ""
    case: str = ""
    law: str = ""
    metric: str = ""
    kind: str = "claim"  # claim: a physics check; invariant: holds by construction
    claims: tuple[str, ...] = ()  # the claims it decides
    ref: str = ""  # how a claim names it: metric@case, metric (a plain run), a comparison


@dataclass
class Row:
    """A paper statement or number beside ours (optionally tied to a check)."""

    quantity: str
    paper: str
    ours: str | None  # None: the linked checks' values
    note: str = ""
    check: str | None = None  # key pattern of the checks that decide it


def fmt(value: Any, unit: str = "", digits: int = 3) -> str:
    """A value for the page: ``digits`` significant digits, inf as 'never', None 'not measured'."""
    if value is None:
        return "not measured"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, float, np.floating)):
        v = float(value)
        if math.isnan(v):
            return "NaN"
        if math.isinf(v):
            return "never (inf)" if v > 0 else "-inf"
        text = f"{v:.0f}" if abs(v) >= 10**digits else f"{v:.{digits}g}"
        return f"{text} {unit}" if unit else text
    return str(value)


#: a metric named in a note: ``{metric}`` (the case's own metric), filled in when rendered
NOTE_METRIC = re.compile(r"\{([A-Za-z_][A-Za-z0-9_]*)\}")


def fill_note(note: str | None, metrics: dict[str, Any]) -> str:
    """A case's note with every ``{metric}`` replaced by the run's value of that metric."""
    return NOTE_METRIC.sub(lambda m: fmt(metrics.get(m.group(1))), note or "")


def bound_text(lo: float | None, hi: float | None, strict: bool = False) -> str:
    """``>= lo and <= hi`` (``>``/``<`` when strict)."""
    lt, gt = ("<", ">") if strict else ("<=", ">=")
    parts = ([f"{gt} {fmt(lo)}"] if lo is not None else []) + (
        [f"{lt} {fmt(hi)}"] if hi is not None else []
    )
    return " and ".join(parts)


def check(
    key: str,
    label: str,
    source: str,
    value: float | None,
    *,
    lo: float | None = None,
    hi: float | None = None,
    strict: bool = False,
    where: str = "",
    shown: str | None = None,
) -> Check:
    """A check of value against [lo, hi] with the evaluator of ``run`` (None or NaN fails)."""
    passed = passes(value, lo, hi, strict)
    return Check(key, label, source, value, bound_text(lo, hi, strict), passed, where, shown)


def diff(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None else a - b


def pct(a: float | None) -> float | None:
    return None if a is None else 100.0 * a
