"""Determinism: the same scenario twice gives a byte-identical results.csv.

Two runs in this process (the second one re-imports the FMUs' Python modules into an
interpreter that has already run them) and one in a fresh process, for the closed FES loop
(IOFL + MPC, the full DEMAR muscle, the knee, multi-rate: the controller steps at 10 ms) and
for an open-loop chain recording every output. The one wall-clock output, the controller's
``solve_time`` (how long the MPC solve took), is left out of the record on purpose: it is a
measurement of the machine, not of the model.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from test_faults import CLI, run_cli

FES_LOOP = """\
connections = [
    "reference.phi_ref -> controller.phi_ref",
    "reference.dphi_ref -> controller.dphi_ref",
    "reference.ddphi_ref -> controller.ddphi_ref",
    "reference.dddphi_ref -> controller.dddphi_ref",
    "knee.phi -> controller.phi",
    "knee.dphi -> controller.dphi",
    "muscle.Kc -> controller.Kc",
    "muscle.Fc -> controller.Fc",
    "controller.pulse_width -> muscle.pulse_width",
    "knee.phi -> muscle.phi",
    "knee.dphi -> muscle.dphi",
    "muscle.torque -> knee.tau_muscle",
]
record = [
    "knee.phi", "knee.dphi", "reference.phi_ref", "controller.alpha", "controller.pulse_width",
    "controller.v", "controller.fault", "muscle.Kc", "muscle.Fc", "muscle.force", "muscle.torque",
]

[simulation]
stop_time = 2.5
step = 0.001

[components.reference]
fmu = "Reference"
parameters = { kind = "step", initial = 1.5707963267948966, final = 0.785398, t_start = 1.0 }

[components.controller]
fmu = "FesController"
step = 0.01
parameters = { mode = "mpc", use_observer = false, phi0 = 1.5707963267948966 }

[components.muscle]
fmu = "DemarQuadriceps"
parameters = { model = "full" }

[components.knee]
fmu = "KneeJoint"
parameters = { phi0 = 1.5707963267948966 }
"""

OPEN_LOOP = """\
# record: every output of every component (the default)
connections = [
    "stimulator.pulse_width -> muscle.pulse_width",
    "knee.phi -> muscle.phi",
    "knee.dphi -> muscle.dphi",
    "muscle.torque -> knee.tau_muscle",
]

[simulation]
stop_time = 1.0
step = 0.001
algorithm = "jacobi"

[components.stimulator]
fmu = "Stimulator"
parameters = { alpha_after = 0.4, t_on = 0.2 }

[components.muscle]
fmu = "DemarQuadriceps"

[components.knee]
fmu = "KneeJoint"
"""


@pytest.mark.parametrize("text", [FES_LOOP, OPEN_LOOP], ids=["fes-closed-loop", "open-loop"])
def test_same_scenario_gives_byte_identical_results(text: str, tmp_path: Path) -> None:
    scenario = tmp_path / "scenario.toml"
    scenario.write_text(text)
    outputs = []
    for i in range(2):
        outcome = run_cli(["run", str(scenario)], tmp_path / f"run{i}")
        assert outcome.code == 0, outcome.stderr
        outputs.append((tmp_path / f"run{i}" / "results.csv").read_bytes())
    fresh = tmp_path / "fresh"
    proc = subprocess.run(
        [*CLI, "run", str(scenario), "--out", str(fresh), "--quiet"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    outputs.append((fresh / "results.csv").read_bytes())
    assert outputs[0].count(b"\n") > 1000  # a real run, not an empty file
    assert outputs[0] == outputs[1], "two runs in one process differ"
    assert outputs[0] == outputs[2], "a run in a fresh process differs"
