"""The scenario files are the report's one registry: experiments, runs and comparisons.

These tests need no FMU: they read scenario files and evaluate declared comparisons on given
metric values with the evaluator ``kneecosim run`` uses.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

import pytest

from kneecosim.orchestration.scenario.schema import ScenarioError
from kneecosim.resources import scenarios_dir
from kneecosim.tools.report.registry import load_registry
from kneecosim.tools.report.run import CaseResult, ReportContext, Results, RunResult

SCENARIO = """\
record = ["a.x"]

[components.a]
fmu = "KneeJoint"

[[metrics]]
name = "settle"
kind = "max"
signal = "a.x"

[[report.runs]]
name = "fast"
label = "fast one"

[[report.runs]]
name = "slow"
label = "slow one"
set = {{ "a.J" = 2.0 }}

[[report.comparisons]]
name = "faster"
kind = "{kind}"
metric = "settle"
runs = ["fast", "slow"]
max = {bound}
strict = true
label = "fast settles first"
source = "[FES] Fig. 14"

[[report.experiments]]
key = "demo"
order = 1
title = "demo"
what = "two runs"
runs = ["fast", "slow"]
comparisons = ["faster"]
"""


def _context(folder: Path, values: dict[str, float]) -> ReportContext:
    registry = load_registry(folder)
    results = Results()
    for name, value in values.items():
        case = CaseResult(None, name, "", "ok", "", {"settle": value}, [], None, None, folder)
        results.runs[name] = RunResult(registry.runs[name], None, {}, 0.0, [case])
    return ReportContext(results, registry, lambda n: Path(n), folder, 1)


@pytest.mark.parametrize(
    "kind, bound, passed",
    [
        ("difference", 0.0, True),
        ("difference", -2.0, False),
        ("ratio", 1.0, True),
        ("ratio", 0.1, False),
    ],
)
def test_a_declared_comparison_decides_the_mark(tmp_path, kind, bound, passed):
    from kneecosim.tools.report.run import comparison_checks

    (tmp_path / "demo.toml").write_text(SCENARIO.format(kind=kind, bound=bound))
    ctx = _context(tmp_path, {"fast": 1.0, "slow": 2.0})
    (exp,) = ctx.registry.experiments
    (c,) = comparison_checks(exp, ctx)
    assert c.key == "demo.faster" and c.passed is passed
    assert c.value == pytest.approx(-1.0 if kind == "difference" else 0.5)
    assert "fast one 1" in c.shown and "slow one 2" in c.shown
    assert ctx.registry.runs["slow"].overrides == {"a.J": 2.0}


def test_a_missing_run_is_not_measured_and_fails(tmp_path):
    from kneecosim.tools.report.run import comparison_checks

    (tmp_path / "demo.toml").write_text(SCENARIO.format(kind="difference", bound=0.0))
    ctx = _context(tmp_path, {"fast": 1.0})
    (c,) = comparison_checks(ctx.registry.experiments[0], ctx)
    assert c.value is None and not c.passed


@pytest.mark.parametrize(
    "old, new, expect",
    [
        ('runs = ["fast", "slow"]\nmax', 'runs = ["fast", "sloww"]\nmax', "no report run 'sloww'"),
        ('metric = "settle"\nruns', 'metric = "settel"\nruns', "no metric 'settel'"),
        ('source = "[FES] Fig. 14"', 'source = "see issue #2"', "report.comparisons[0].source"),
        ('comparisons = ["faster"]', 'comparisons = ["fastest"]', "no comparison 'fastest'"),
        ('name = "fast"\nlabel', 'name = "../fast"\nlabel', "report.runs[0].name"),
    ],
)
def test_registry_mistakes_are_refused_when_read(tmp_path, old, new, expect):
    text = SCENARIO.format(kind="difference", bound=0.0)
    assert old in text
    (tmp_path / "demo.toml").write_text(text.replace(old, new, 1))
    with pytest.raises(ScenarioError, match=expect.replace("(", r"\(").replace("[", r"\[")):
        load_registry(tmp_path)


def test_the_shipped_scenarios_declare_every_experiment_in_order():
    registry = load_registry(scenarios_dir())
    assert [e.key for e in registry.experiments] == [
        "fes_models", "fes_initial_offset", "fes_step", "fes_observer", "fes_disturbance",
        "fes_mismatch", "fes_tracking", "aan_passive", "aan_assist", "aan_resist",
        "master_overhead",
    ]  # fmt: skip
    comparisons = {f"{e.key}.{c.name}" for e in registry.experiments for c in e.comparisons}
    assert {"fes_step.mpc_faster", "fes_disturbance.pp_input_reacts_more"} <= comparisons
    assert registry.runs["fes_step_pp"].cases == ("pole_placement",)


def test_the_template_is_package_data():
    template = files("kneecosim.tools.report") / "templates" / "report.html.j2"
    assert template.is_file() and "{% for s in sections %}" in template.read_text()
