"""Every acceptance criterion of every scenario can fail, none sits on a clipped output, every
controller case says which law it runs, and no source names an internal issue number.

A criterion that cannot fail proves nothing: for each one a synthetic recording is searched
(constants, NaN, steps, oscillations, offsets from the reference) until the scenario's own
metric evaluator (orchestration.metrics) marks it FAIL.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from kneecosim.orchestration.outputs.metrics import compute_metrics, evaluate_criteria
from kneecosim.orchestration.scenario.schema import load_scenario

SCENARIOS = sorted((Path(__file__).resolve().parent.parent / "scenarios").glob("*.toml"))
# Outputs limited before they leave their FMU: a bound criterion on them holds by construction.
CLIPPED_OUTPUTS = {
    ("FesController", "alpha"),  # clipped to [0, 1] (models/fes_controller.py)
    ("FesController", "pulse_width"),  # inverse recruitment of the clipped alpha
    ("OrthosisController", "tau_e"),  # clipped to +-tau_max (models/aan.py)
    ("Stimulator", "alpha"),
}
BOUND_KINDS = {"violations", "max", "min", "max_abs"}


def _criteria():
    for path in SCENARIOS:
        scenario = load_scenario(path)
        for i, crit in enumerate(scenario.criteria):
            yield pytest.param(scenario, crit, id=f"{path.stem}[{i}]{crit.metric}")


def _columns(metrics: list[dict]) -> set[str]:
    cols = set()
    for m in metrics:
        cols.update(m.columns)
    return cols


def _candidates(t: np.ndarray) -> list[np.ndarray]:
    """Signals that push any generic metric to an extreme one way or the other."""
    out = [np.full_like(t, c) for c in (-1e6, -1.0, 0.0, 0.5, 1.0, 1e6)]
    out.append(np.full_like(t, np.nan))
    out += [1e3 * np.sin(2 * np.pi * 25.0 * t), 1e3 * t, -1e3 * t, np.where(t < t[-1] / 2, 1e3, 0)]
    out += [np.sin(t), -np.sin(t)]
    return out


@pytest.mark.parametrize(("scenario", "crit"), list(_criteria()))
def test_every_criterion_can_fail(scenario, crit):
    t = np.arange(0.0, scenario.stop_time + 1e-9, 0.01)
    specs = scenario.metrics
    target = next(m for m in specs if m.name == crit.metric)
    deps = [target]
    if target.kind == "ratio":
        deps = [m for m in specs if m.name in (target.numerator, target.denominator)]
    base = {c: np.sin(t) for c in _columns(specs)}
    varied = sorted(_columns(deps))
    for column in varied:
        for signal in _candidates(t):
            data = {"time": t, **base, column: signal}
            try:
                values = compute_metrics(specs, data)
            except Exception:  # noqa: BLE001 - a candidate the metric rejects is no evidence
                continue
            if not evaluate_criteria([crit], values)[0]["passed"]:
                return
    pytest.fail(f"no recording makes '{crit.label or crit.metric}' fail")


@pytest.mark.parametrize(("scenario", "crit"), list(_criteria()))
def test_no_criterion_on_a_clipped_output(scenario, crit):
    metric = next(m for m in scenario.metrics if m.name == crit.metric)
    if metric.kind not in BOUND_KINDS:
        return
    instance, variable = metric.signal.split(".", 1)
    fmu = scenario.components[instance].fmu
    assert (fmu, variable) not in CLIPPED_OUTPUTS, (
        f"{crit.metric} bounds {fmu}.{variable}, which is clipped before output: use the "
        "command before the limit or the time at the limit"
    )


CONTROLLERS = {"FesController", "OrthosisController"}


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_controller_cases_state_their_law(path):
    scenario = load_scenario(path)
    if not any(c.fmu in CONTROLLERS for c in scenario.components.values()):
        assert not scenario.cases or all(c.law is None for c in scenario.cases)
        return
    assert scenario.cases, "a controller scenario lists its cases with their law"
    assert all(c.law in ("paper", "extension", "hypothesis") for c in scenario.cases)
    assert any(c.law == "paper" for c in scenario.cases), "the paper's law runs by default"
    for c in scenario.cases:
        if c.law != "paper":
            assert len(c.note or "") > 40, f"case {c.name}: an {c.law} needs its reason and source"
        # the paper's law means the controller's defaults: no offset-free term switched on
        assert c.law != "paper" or not c.set.get("controller.offset_free", False), c.name
    names = {c.name for c in scenario.cases}
    for crit in scenario.criteria:
        assert set(crit.cases or names) <= names, crit


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_no_internal_issue_numbers_in_sources(path):
    scenario = load_scenario(path)
    texts = [str(getattr(c, k) or "") for c in scenario.criteria for k in ("source", "label")]
    texts += [c.note or "" for c in scenario.cases] + [c.display for c in scenario.cases]
    for text in texts:
        assert not re.search(r"\bissues? \d", text, re.I), text


def test_parallel_axis_preset_is_the_knee_axis_inertia():
    """[FES] Table 3: I < m l_c^2, so I is about the centre of mass; about the knee
    I + m l_c^2 = 0.353 kg m^2 (docs/physics.md section 1; De Leva: 0.36)."""
    from kneecosim.models.parameters import FES_HEALTHY, FES_HEALTHY_KNEE_AXIS

    assert FES_HEALTHY.J < 4.8852 * 0.1946**2
    assert FES_HEALTHY_KNEE_AXIS.J == pytest.approx(0.353, abs=5e-4)
    assert abs(FES_HEALTHY_KNEE_AXIS.J - 0.36) / 0.36 < 0.03
    step = load_scenario(Path(__file__).resolve().parent.parent / "scenarios" / "fes_step.toml")
    case = next(c for c in step.cases if c.name == "parallel_axis")
    assert case.set["knee.J"] == case.set["controller.J"] == pytest.approx(FES_HEALTHY_KNEE_AXIS.J)
    assert math.isclose(FES_HEALTHY_KNEE_AXIS.tau_g, FES_HEALTHY.tau_g)


def _comparisons():
    for path in SCENARIOS:
        scenario = load_scenario(path)
        for comp in scenario.report.comparisons if scenario.report else []:
            yield pytest.param(scenario, comp, id=f"{path.stem}.{comp.name}")


@pytest.mark.parametrize(("scenario", "comp"), list(_comparisons()))
def test_every_report_comparison_can_fail(scenario, comp):
    """A cross-run comparison of the report ([[report.comparisons]]), evaluated as the report
    does (comparison_value, passes), fails for some recording of one of its runs."""
    from kneecosim.orchestration.outputs.metrics import passes
    from kneecosim.tools.report.run import comparison_value

    t = np.arange(0.0, scenario.stop_time + 1e-9, 0.01)
    specs = scenario.metrics
    target = next(m for m in specs if m.name == comp.metric)
    base = {"time": t, **{c: np.sin(t) for c in _columns(specs)}}
    baseline = compute_metrics([target], base)[comp.metric]
    for slot in range(len(comp.runs)):
        for column in sorted(_columns([target])):
            for signal in _candidates(t):
                try:
                    varied = compute_metrics([target], {**base, column: signal})[comp.metric]
                except Exception:  # noqa: BLE001 - a candidate the metric rejects is no evidence
                    continue
                values = [baseline] * len(comp.runs)
                values[slot] = varied
                if not passes(comparison_value(comp.kind, values), comp.min, comp.max, comp.strict):
                    return
    pytest.fail(f"no recording makes the comparison '{comp.label}' fail")


def test_lambda_eq11_check_can_fail():
    """The report's one check computed outside the scenarios' metrics: eq. (11) at every
    sample. Exact recordings pass; a lambda off by 1e-6 lambda0 at one sample, or no
    recording, fail."""
    from kneecosim.tools.report.rows_aan import AAN_PAPER_GAINS, eq11, lambda_eq11_check

    t = np.arange(0.0, 1.0, 1e-3)
    e, tau_h, tau_hd = 0.1 * np.sin(t), 5.0 * np.cos(t), 0.2 * np.sin(3 * t)
    data = {"orthosis.error": e, "estimator.tau_h": tau_h, "estimator.tau_hd": tau_hd}
    data["orthosis.lam"] = eq11(e, tau_h - tau_hd, AAN_PAPER_GAINS)
    assert lambda_eq11_check(data, AAN_PAPER_GAINS).passed
    off = dict(data, **{"orthosis.lam": data["orthosis.lam"].copy()})
    off["orthosis.lam"][500] += 1e-6 * AAN_PAPER_GAINS["lambda0"]
    assert not lambda_eq11_check(off, AAN_PAPER_GAINS).passed
    assert not lambda_eq11_check(None, AAN_PAPER_GAINS).passed


def test_every_report_check_is_covered_above():
    """Besides the scenarios' [[criteria]] and [[report.comparisons]] (tested above), the report
    makes PASS/FAIL checks in Python; each must be one this file proves can fail."""
    from importlib.resources import files

    covered = {"aan_resist.lambda_eq11"}
    found = set()
    for module in files("kneecosim.tools.report").iterdir():
        if module.name.endswith(".py"):
            found |= set(re.findall(r"\bcheck\(\s*\"([\w.]+)\"", module.read_text("utf-8")))
    assert found == covered, found ^ covered
