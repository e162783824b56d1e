"""kneecosim's Python FMUs stepped by the compiled stepping kernel give what the Python loop gives.

The kernel calls each FMU's own FMI functions (the loader binary in the FMU); the loader takes
the GIL itself and turns every Python failure into a status and a logged message, so the
kernel runs plans of Python FMUs too, for speed. Checked, against ``stepping="python"``
(the reference): the shipped fes_step and aan_assist (shortened) byte-identical, and faults
raised inside Python code (a refused step, a model's ValueError on an overflowing torque) with
the same status, message, instance, time, FMU log and rows. A scenario with a step timeout
still runs the Python loop.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from loop_checks import assert_same, run_both

from kneecosim.fmus.build import PACKAGE_ROOT
from kneecosim.orchestration.runner import run_single
from kneecosim.orchestration.scenario.schema import apply_overrides, load_scenario


def _shortened(name: str, stop: float, overrides: dict | None = None):
    scenario = load_scenario(PACKAGE_ROOT / "scenarios" / f"{name}.toml")
    sim = scenario.simulation.model_copy(update={"stop_time": stop})
    # the metrics' time windows are those of the whole run
    scenario = scenario.model_copy(update={"simulation": sim, "metrics": [], "criteria": []})
    return apply_overrides(scenario, overrides) if overrides else scenario


def _both(scenario, out: Path, resolve) -> dict[str, dict]:
    summaries = run_both(scenario, out, resolve)
    assert_same(summaries, out)
    return summaries


@pytest.mark.parametrize("name, stop", [("fes_step", 3.0), ("aan_assist", 2.0)])
def test_python_fmus_in_kernel_equal_python_loop(name, stop, resolve, tmp_path):
    summaries = _both(_shortened(name, stop), tmp_path, resolve)
    assert summaries["compiled"]["status"] == "ok"


def test_auto_stepping_picks_the_kernel_for_python_fmus(resolve):
    summary, _ = run_single(_shortened("fes_step", 0.05), None, resolve)
    assert summary["stepping"] == {"loop": "compiled", "reason": None}


@pytest.mark.parametrize(
    "overrides, instance",
    [
        ({"knee.tau_disturbance": 1e308}, "knee"),  # the knee model raises (math domain error)
        ({"controller.Ts": 0.02}, "controller"),  # FesController refuses a step other than Ts
    ],
)
def test_python_fmu_faults_same_in_kernel(overrides, instance, resolve, tmp_path):
    summaries = _both(_shortened("fes_step", 0.5, overrides), tmp_path, resolve)
    compiled = summaries["compiled"]
    assert compiled["status"] == "failed", compiled["message"]
    assert compiled["failed_instance"] == instance
    assert compiled["fmu_log"], "the FMU's own message is kept"


def test_step_timeout_keeps_the_python_loop(resolve):
    scenario = _shortened("fes_step", 0.05)
    sim = scenario.simulation.model_copy(update={"step_timeout": 5.0})
    summary, _ = run_single(scenario.model_copy(update={"simulation": sim}), None, resolve)
    assert summary["stepping"]["loop"] == "python"
    assert "step_timeout" in summary["stepping"]["reason"]
