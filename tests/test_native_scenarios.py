"""Whole scenarios with every block swapped for its native C twin: the knee angle
of the native run stays within 1e-6 rad of the Python run over the whole run, with the twins
as FMI 2.0 FMUs and as FMI 3.0 FMUs."""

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
from kneecosim.orchestration.scenario.schema import load_scenario

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")

SCENARIOS = ("fes_step", "fes_disturbance", "aan_assist", "aan_resist")


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fmus")


@pytest.fixture(scope="module")
def python_runs(build_dir):
    """The Python FMUs' run of each scenario (FMI 2.0), once per module."""
    cache: dict[str, tuple[dict, dict]] = {}

    def get(name: str):
        if name not in cache:
            scenario = load_scenario(PACKAGE_ROOT / "scenarios" / f"{name}.toml")
            cache[name] = run_single(scenario, None, lambda fmu: build_fmu(fmu, build_dir))
        return cache[name]

    return get


@pytest.mark.parametrize("fmi_version", ["2", "3"])
@pytest.mark.parametrize("name", SCENARIOS)
def test_native_run_matches_the_python_run(build_dir, python_runs, name, fmi_version):
    scenario = load_scenario(PACKAGE_ROOT / "scenarios" / f"{name}.toml")
    native, swapped = native_scenario(scenario)
    assert set(swapped) == set(scenario.components)  # every block runs as its twin
    twins = set(native_swaps())
    for instance, comp in scenario.components.items():  # every block that has a twin is swapped
        assert (instance in swapped) == (comp.fmu in twins)

    def resolve(fmu: str) -> Path:
        return build_fmu(fmu, build_dir, fmi_version=fmi_version)

    summary_py, py = python_runs(name)
    summary_c, c = run_single(native, None, resolve)
    assert summary_py["status"] == summary_c["status"] == "ok"
    error = float(np.max(np.abs(py["knee.phi"] - c["knee.phi"])))
    assert error <= 1e-6, f"{name}: max |delta knee.phi| = {error:.3g} rad"
    assert np.ptp(c["knee.phi"]) > math.radians(5.0)  # the knee moves
