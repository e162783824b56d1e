"""Every check of a scenario is made before the first step: a scenario that cannot give what it
declares is exit 2 with one line, and nothing is written (from the command line, real files)."""

from __future__ import annotations

import pytest
from test_crash_guard import _scenario, build_crash_fmu
from test_faults import run_cli


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    return build_crash_fmu(tmp_path_factory.mktemp("checks_fmu"))


def test_a_metric_window_after_the_stop_time_is_exit_2_before_any_case_runs(tmp_path):
    out = tmp_path / "out"
    outcome = run_cli(["run", "fes_step", "--stop-time", "1"], out)
    assert outcome.code == 2, outcome.stderr
    assert "settling_time" in outcome.stderr and "would hold no sample" in outcome.stderr
    assert not out.exists()


EVENT = '[[events]]\ntime = {t}\nset = {{ "good.fail_at" = 9.0 }}\n'


@pytest.mark.parametrize(
    "extra, message",
    [
        ('[[criteria]]\nmetric = "end"\nmax = 1.0\ncases = ["alpah"]\n', "no case 'alpah'"),
        (EVENT.format(t=0.055), "not on its instance's step grid"),
        (EVENT.format(t=0.05) + EVENT.format(t=0.05), "two events at t=0.05 s set good.fail_at"),
        (EVENT.format(t=0.1), "an event at the stop time would never act"),
        ('[[metrics]]\nname = "late"\nkind = "max"\nsignal = "good.y"\nstart = 5.0\n', "late"),
    ],
)
def test_scenarios_that_cannot_run_as_declared_are_exit_2(tmp_path, fmu, extra, message):
    path = _scenario(tmp_path, fmu, 0)
    metric = '[[metrics]]\nname = "end"\nkind = "final_value"\nsignal = "good.y"\n'
    cases = '[[cases]]\nname = "alpha"\n'
    path.write_text(path.read_text() + metric + cases + extra)
    out = tmp_path / "out"
    outcome = run_cli(["run", str(path)], out)
    assert outcome.code == 2, outcome.stderr
    assert message in outcome.stderr and outcome.stderr.count("\n") == 1
    assert not out.exists()


def test_time_stamps_that_lose_resolution_are_exit_2(tmp_path, fmu):
    path = _scenario(tmp_path, fmu, 0, start_time=1e15, stop_time=1e15 + 1.0)
    outcome = run_cli(["run", str(path)], tmp_path / "out")
    assert outcome.code == 2 and "too coarse for the step" in outcome.stderr, outcome.stderr
