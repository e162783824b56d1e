"""Paced runs (``kneecosim run --realtime``) from the command line: both executors wait for each
step's absolute release, the summary's ``realtime`` reports lateness, misses and overruns."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from kneecosim.cli import main
from kneecosim.fmus.build import PACKAGE_ROOT
from kneecosim.fmus.native_fmu import find_compiler

FES_STEP = PACKAGE_ROOT / "scenarios" / "fes_step.toml"
needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")
#: A stimulated knee at 1 kHz, its reference at 2 ms (a multi-rate plan, no metrics).
PACED = """
connections = [
    "knee.phi -> muscle.phi", "knee.dphi -> muscle.dphi", "muscle.torque -> knee.tau_muscle",
]
record = ["knee.phi", "muscle.torque", "reference.phi_ref"]
[simulation]
name = "paced"
stop_time = 0.4
step = 0.001
[components.reference]
fmu = "Reference"
step = 0.002
[components.muscle]
fmu = "DemarQuadriceps"
[components.knee]
fmu = "KneeJoint"
"""


def run(tmp_path: Path, *options: str, stop: str = "0.4") -> dict:
    scenario, out = tmp_path / "paced.toml", tmp_path / "out"
    scenario.write_text(PACED)
    code = main(["run", str(scenario), "--stop-time", stop, "--quiet", "--out", str(out), *options])
    assert code == 0
    return json.loads((out / "summary.json").read_text())


@needs_cc
@pytest.mark.parametrize("loop", [[], ["--python-loop"]], ids=["compiled", "python"])
def test_a_paced_run_takes_its_simulated_time_on_the_wall_clock(tmp_path, loop):
    summary = run(tmp_path, "--native", "--realtime", *loop)
    rt = summary["realtime"]
    assert summary["stepping"]["loop"] == ("python" if loop else "compiled")
    assert rt["factor"] == 1.0 and rt["steps"] == summary["steps"] == 400
    # absolute deadlines: the last step cannot start before its release, 0.399 s after the first
    assert rt["wall_time"] >= 0.399
    assert rt["sim_time"] == pytest.approx(0.4)
    late = rt["lateness_us"]
    assert 0 <= late["p50"] <= late["p99"] <= late["max"]
    assert 0 <= rt["deadline_misses"] <= rt["steps"]
    assert rt["sched_fifo"] == rt["memory_lock"] == "not asked"
    series = np.loadtxt(tmp_path / "out" / "lateness.csv", delimiter=",", skiprows=1)
    assert series.shape == (400, 2) and np.all(series[:, 1] >= 0)
    assert np.allclose(series[:, 0], np.arange(400) * 0.001)
    assert series[:, 1].max() == pytest.approx(late["max"], abs=1e-3)


def test_a_factor_the_blocks_cannot_follow_counts_misses_and_names_overruns(tmp_path):
    rt = run(tmp_path, "--realtime-factor", "2000", stop="0.2")["realtime"]
    assert rt["period_us"] == pytest.approx(0.5)
    # a Python FMU's step takes far more than 0.5 us (1 us at 2 ms) of wall time: each overruns
    assert rt["overruns"]["muscle"] == rt["overruns"]["knee"] == 200
    assert rt["overruns"]["reference"] == 100 and rt["deadline_misses"] >= 199


@needs_cc
def test_factor_zero_is_not_paced_and_the_os_says_what_it_granted(tmp_path):
    summary = run(tmp_path, "--native", "--realtime-factor", "0", stop="0.1")
    assert "realtime" not in summary
    assert not (tmp_path / "out" / "lateness.csv").exists()
    rt = run(tmp_path, "--native", "--realtime", "--sched-fifo", "--lock-memory", stop="0.1")
    for asked in (rt["realtime"]["sched_fifo"], rt["realtime"]["memory_lock"]):
        assert asked.startswith(("granted", "refused: "))


def test_bad_pacing_options_are_bad_input(tmp_path, capsys):
    for bad in (["--realtime-factor", "-1"], ["--sched-fifo", "200"], ["--case", "nope"]):
        code = main(["run", str(FES_STEP), "--out", str(tmp_path / "o"), "--realtime", *bad])
        assert code == 2
        err = capsys.readouterr().err
        assert bad[0] in err
