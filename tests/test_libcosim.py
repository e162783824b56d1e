"""Our FMUs in another master: libcosim (Open Simulation Platform) runs our SSP export.

libcosim reads the SystemStructure.ssd itself and steps the FMUs with its fixed-step (Jacobi)
algorithm; the kneecosim master runs the same package with Jacobi coupling and the same steps.
The knee angles agree within 1e-13 rad (the figure the README and docs/other_tools.md give): a
knee driven by the DEMAR muscle (multi-rate, with a scheduled disturbance), the same with the
native C plant, and the fes_step closed loop. libcosimpy is a dev dependency on x86_64, so there
a missing libcosimpy fails these tests instead of skipping them.
"""

from __future__ import annotations

import math
import platform
from pathlib import Path

import numpy as np
import pytest

from kneecosim.fmus.build import PACKAGE_ROOT, build_fmu
from kneecosim.fmus.native_fmu import find_compiler
from kneecosim.orchestration.runner import run_single
from kneecosim.orchestration.scenario.schema import load_scenario, scenario_from_dict
from kneecosim.orchestration.ssp.libcosim import libcosim_available, run_ssp_in_libcosim
from kneecosim.orchestration.ssp.read import export_ssp, load_ssp

pytestmark = pytest.mark.skipif(
    platform.machine() != "x86_64" and not libcosim_available(),
    reason="libcosimpy is not installed (its wheels are for x86_64 only)",
)

TOLERANCE = 1e-13  # rad: what the README and docs/other_tools.md promise


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fmus")


def knee_and_muscle(knee_fmu: str) -> dict:
    return {
        "simulation": {
            "name": "knee_muscle",
            "stop_time": 1.5,
            "step": 1e-3,
            "algorithm": "jacobi",
        },
        "components": {
            "muscle": {
                "fmu": "DemarQuadriceps",
                "step": 2e-3,  # multi-rate: libcosim's decimation (osp:StepSizeHint)
                "parameters": {"model": "simplified", "pulse_width": 3e-4},
            },
            "knee": {"fmu": knee_fmu, "parameters": {"phi0": 1.4}},
        },
        "connections": [
            "knee.phi -> muscle.phi",
            "knee.dphi -> muscle.dphi",
            "muscle.torque -> knee.tau_muscle",
        ],
        "events": [{"time": 0.75, "set": {"knee.tau_disturbance": -2.0}}],
        "record": ["knee.phi", "knee.dphi", "muscle.torque"],
    }


def both(ssp: Path, build_dir: Path) -> tuple[dict, dict]:
    ours_summary, ours = run_single(load_ssp(ssp), None, lambda n: build_fmu(n, build_dir))
    assert ours_summary["status"] == "ok", ours_summary["message"]
    return ours, run_ssp_in_libcosim(ssp)


@pytest.mark.parametrize("knee_fmu", ["KneeJoint", "KneeJointC"])
def test_knee_and_muscle_match_in_libcosim(knee_fmu, tmp_path, build_dir):
    if knee_fmu == "KneeJointC" and find_compiler() is None:
        pytest.skip("no C compiler on this machine: the native FMU cannot be built")
    scenario = scenario_from_dict(knee_and_muscle(knee_fmu))
    ssp = export_ssp(scenario, tmp_path / "km.ssp", lambda n: build_fmu(n, build_dir))
    ours, theirs = both(ssp, build_dir)
    assert np.array_equal(ours["time"], theirs["time"])
    error = np.max(np.abs(ours["knee.phi"] - theirs["knee.phi"]))
    assert error <= TOLERANCE
    # not a trivial run: the muscle moves the knee by more than 5 deg, and the disturbance acts
    assert np.ptp(theirs["knee.phi"]) > math.radians(5.0)
    assert np.max(np.abs(ours["muscle.torque"] - theirs["muscle.torque"])) <= 1e-6


def test_fes_step_matches_in_libcosim(tmp_path, build_dir):
    scenario = load_scenario(PACKAGE_ROOT / "scenarios" / "fes_step.toml")
    scenario = scenario.replaced(
        simulation=scenario.simulation.model_copy(update={"algorithm": "jacobi"})
    )  # libcosim's coupling; same steps (controller 10 ms)
    ssp = export_ssp(scenario, tmp_path / "fes_step.ssp", lambda n: build_fmu(n, build_dir))
    ours, theirs = both(ssp, build_dir)
    assert np.array_equal(ours["time"], theirs["time"])
    error = np.max(np.abs(ours["knee.phi"] - theirs["knee.phi"]))
    assert error <= TOLERANCE
    # the libcosim run is the closed loop of [FES] Fig. 14: it settles at the 45 deg set point
    assert abs(math.degrees(theirs["knee.phi"][-1]) - 45.0) < 2.0


_CREATE_SLAVE = """
import sys
from libcosimpy._internal import get_last_error_message
from libcosimpy.CosimSlave import CosimLocalSlave
slave = CosimLocalSlave(fmu_path=sys.argv[1], instance_name="one")
print("NULL" if not slave.ptr() else "slave", get_last_error_message())
"""


def test_libcosim_does_not_import_fmi3_fmus(tmp_path, build_dir):
    """docs/other_tools.md says libcosim (libcosimpy 0.0.6, libcosim 0.11.2) cannot load FMI 3.0
    FMUs, ours or anyone's: cosim_local_slave_create returns NULL with this error (libcosimpy then
    passes the NULL on, and add_local_slave crashes). The day it can, this fails: update the doc."""
    import subprocess
    import sys

    from fmi_types_fmus import build_types_fmus

    if find_compiler() is None:
        pytest.skip("no C compiler on this machine: the test FMUs cannot be built")
    foreign = build_types_fmus(tmp_path)["Types3"]  # a small C FMU, no kneecosim loader in it
    ours = build_fmu("KneeJoint", build_dir, fmi_version="3")
    for fmu in (foreign, ours):
        args = [sys.executable, "-c", _CREATE_SLAVE, str(fmu)]
        result = subprocess.run(args, capture_output=True, text=True, timeout=120)
        assert result.returncode == 0, result.stderr
        assert result.stdout.strip().splitlines()[-1] == (
            f"NULL Unsupported feature: Unsupported FMI version for FMU '{fmu}'"
        ), result.stdout
