"""Instance reuse (orchestration/master/instances.py): a run on instances reset and reused
after another run is byte-identical to a run on fresh instances, for the native twins (FMI 2.0
and 3.0) and the Python FMUs; an instance that failed is freed, never reused."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from kneecosim.app.native import native_scenario
from kneecosim.app.resolve import fmu_resolver
from kneecosim.fmus.native_fmu import find_compiler
from kneecosim.orchestration.master import instances, loading
from kneecosim.orchestration.master.instances import reusing_instances
from kneecosim.orchestration.runner import run_single
from kneecosim.orchestration.scenario.schema import apply_overrides, load_scenario

REPO = Path(__file__).resolve().parent.parent
#: what differs between two runs of the same case: when and how long they took
VARYING = ("wall_time", "realtime_factor", "real_time_factor", "started_at", "finished_at")

KNEE = """
record = ["knee.phi", "knee.dphi"]

[simulation]
name = "knee_swing"
stop_time = 2.0
step = 0.001

[components.knee]
fmu = "KneeJoint"
parameters = { phi0 = 0.5 }

[[metrics]]
name = "final_phi"
kind = "final_value"
signal = "knee.phi"
"""


def _summary(folder: Path) -> dict:
    summary = json.loads((folder / "summary.json").read_text())
    return {k: v for k, v in summary.items() if k not in VARYING and "time" not in k}


def _fresh_then_reused(scenario, other, resolve, tmp_path, monkeypatch) -> tuple[Path, Path, int]:
    """(fresh run folder, reused run folder, slaves reused): ``other`` runs first on the
    instances the second ``scenario`` run then reuses."""
    fresh, reused = tmp_path / "fresh", tmp_path / "reused"
    run_single(scenario, fresh, resolve)
    assert not instances._IDLE  # nothing kept outside a reusing block
    taken = []
    real_acquire = instances.acquire

    def spy(fmu, name):
        idle = bool(instances._IDLE.get((fmu._key, name)))
        taken.append(idle)
        return real_acquire(fmu, name)

    monkeypatch.setattr(loading, "acquire", spy)
    with reusing_instances():
        run_single(other, None, resolve)
        run_single(scenario, reused, resolve)
    assert not instances._IDLE  # freed on leaving the block
    return fresh, reused, sum(taken)


def _assert_identical(fresh: Path, reused: Path) -> None:
    assert (fresh / "results.csv").read_bytes() == (reused / "results.csv").read_bytes()
    assert _summary(fresh) == _summary(reused)


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler for the native twins")
@pytest.mark.parametrize("fmi_version", ["2.0", "3.0"])
def test_reused_native_twins_give_the_fresh_run_byte_for_byte(
    tmp_path, monkeypatch, fmu_dir, fmi_version
):
    """fes_step (MPC) with every block native, after a pole-placement run on another patient
    on the same instances."""
    resolve = fmu_resolver(fmu_dir, fmi_version=fmi_version)
    base = load_scenario(REPO / "scenarios" / "fes_step.toml")
    base = base.model_copy(update={"cases": [], "report": None})
    scenario, swapped = native_scenario(base)
    assert len(swapped) == 4
    scenario = apply_overrides(scenario, {"controller.mode": "mpc"})
    other = apply_overrides(scenario, {"controller.mode": "pole_placement", "knee.B": 0.12})
    fresh, reused, taken = _fresh_then_reused(scenario, other, resolve, tmp_path, monkeypatch)
    assert taken == 4  # every instance of the second run was a reused one
    _assert_identical(fresh, reused)


def test_reused_python_fmu_gives_the_fresh_run_byte_for_byte(tmp_path, monkeypatch, resolve):
    path = tmp_path / "knee.toml"
    path.write_text(KNEE)
    scenario = load_scenario(path)
    other = apply_overrides(scenario, {"knee.phi0": 1.2, "knee.B": 2.0})
    fresh, reused, taken = _fresh_then_reused(scenario, other, resolve, tmp_path, monkeypatch)
    assert taken == 1
    _assert_identical(fresh, reused)


def test_a_changed_run_differs(tmp_path, resolve):
    """The comparison can fail: a run with other parameters is not byte-identical."""
    path = tmp_path / "knee.toml"
    path.write_text(KNEE)
    scenario = load_scenario(path)
    run_single(scenario, tmp_path / "a", resolve)
    run_single(apply_overrides(scenario, {"knee.B": 0.09}), tmp_path / "b", resolve)
    assert (tmp_path / "a" / "results.csv").read_bytes() != (
        tmp_path / "b" / "results.csv"
    ).read_bytes()


FAULT = """
record = ["f.y"]

[simulation]
name = "fault"
stop_time = 1.0
step = 0.01

[components.f]
fmu = "{fmu}"
parameters = {{ fault = {fault}, fail_status = 3, fail_at = 0.5 }}
"""


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler for the test FMU")
def test_a_failed_instance_is_freed_not_reused(tmp_path, resolve):
    """A run whose FMU returns fmi2Error frees that instance; the next run instantiates
    afresh, and its own instance is kept."""
    from kernel_fault_fmu import build_kfault

    fmu = build_kfault(tmp_path)
    scenarios = {}
    for fault in (2, 0):
        path = tmp_path / f"fault{fault}.toml"
        path.write_text(FAULT.format(fmu=fmu, fault=fault))
        scenarios[fault] = load_scenario(path)
    with reusing_instances():
        summary, _ = run_single(scenarios[2], None, resolve)
        assert summary["status"] != "ok"
        assert not any(instances._IDLE.values())
        summary, _ = run_single(scenarios[0], None, resolve)
        assert summary["status"] == "ok"
        assert sum(len(v) for v in instances._IDLE.values()) == 1
