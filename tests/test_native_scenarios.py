"""Whole scenarios with every block swapped for its native C twin (issue 16): the knee angle
of the native run stays within 1e-6 rad of the Python run over the whole run."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from kneecosim.app.native import native_scenario
from kneecosim.fmus.build import PACKAGE_ROOT, build_fmu
from kneecosim.fmus.native_fmu import find_compiler
from kneecosim.fmus.native_twins import native_swaps
from kneecosim.orchestration.runner import run_single
from kneecosim.orchestration.scenario import load_scenario

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")

SCENARIOS = ("fes_step", "fes_disturbance", "aan_assist", "aan_resist")


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fmus")


@pytest.mark.parametrize("name", SCENARIOS)
def test_native_run_matches_the_python_run(build_dir, name):
    scenario = load_scenario(PACKAGE_ROOT / "scenarios" / f"{name}.toml")
    native, swapped = native_scenario(scenario)
    assert "knee" in swapped  # the plant at least; every block with a twin
    twins = set(native_swaps())
    for instance, comp in scenario.components.items():  # every block that has a twin is swapped
        assert (instance in swapped) == (comp.fmu in twins)

    def resolve(fmu: str) -> Path:
        return build_fmu(fmu, build_dir)

    summary_py, py = run_single(scenario, None, resolve)
    summary_c, c = run_single(native, None, resolve)
    assert summary_py["status"] == summary_c["status"] == "ok"
    error = float(np.max(np.abs(py["knee.phi"] - c["knee.phi"])))
    assert error <= 1e-6, f"{name}: max |delta knee.phi| = {error:.3g} rad"
    assert np.ptp(c["knee.phi"]) > math.radians(5.0)  # the knee moves
