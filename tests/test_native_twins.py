"""Native C twins against their Python FMUs, block by block.

For each twin: the same interface as the Python FMU (every variable's name, value reference,
type, causality, variability, unit, bounds, start, description; the same output dependencies),
the same outputs at every step for random input sequences and every mode (bit for bit where the
C does the same operations; the issue's bound is 1e-12 relative),
the same result after a state save / restore, and the same refusals of bad parameters with the
same logged reason.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from twin_checks import assert_twins_agree, drive, random_sequence, refusal

from kneecosim.fmus.build import build_fmu
from kneecosim.fmus.host_check import run_in_c_host
from kneecosim.fmus.native_fmu import find_compiler
from kneecosim.fmus.native_twins import TWINS
from kneecosim.orchestration.master.fmi import FmuFile, Slave

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("twins")


@pytest.fixture(scope="module")
def pair(build_dir):
    """(Python FMU, C twin) of a twin name, built once per module."""
    cache: dict[str, tuple[Path, Path]] = {}

    def get(name: str) -> tuple[Path, Path]:
        if name not in cache:
            twin = TWINS[name]
            cache[name] = (build_fmu(twin.python_fmu, build_dir), build_fmu(name, build_dir))
        return cache[name]

    return get


@pytest.mark.parametrize("name", sorted(TWINS))
def test_same_interface_as_the_python_fmu(pair, name):
    py_path, c_path = pair(name)
    py = fmpy.read_model_description(str(py_path))
    c = fmpy.read_model_description(str(c_path))
    assert c.coSimulation.modelIdentifier == name and c.guid != py.guid
    assert not (c.generationTool or "").startswith("PythonFMU")
    fields = ("name", "valueReference", "type", "causality", "variability", "initial", "unit")
    fields += ("start", "min", "max", "description")
    for a, b in zip(py.modelVariables, c.modelVariables, strict=True):
        assert [getattr(a, f) for f in fields] == [getattr(b, f) for f in fields]
    deps = [[d.name for d in u.dependencies] for u in c.outputs]
    assert deps == [[d.name for d in u.dependencies] for u in py.outputs]
    assert c.defaultExperiment.stepSize == py.defaultExperiment.stepSize


def steps_mixed(n: int) -> list[float]:
    """1 ms steps with every 7th 2.5 ms and every 11th 0.3 ms (variable communication steps)."""
    return [2.5e-3 if k % 7 == 3 else 3e-4 if k % 11 == 5 else 1e-3 for k in range(n)]


def assert_rollback_is_exact(py, c, params, inputs, steps, **kwargs):
    """Save at step 40, run 25 steps, restore: each FMU then gives its uninterrupted run."""
    for path in (py, c):
        plain = drive(path, params, inputs, steps, **kwargs)
        rolled = drive(path, params, inputs, steps, rollback=(40, 25), **kwargs)
        assert rolled.failure is None, rolled.failure
        assert np.array_equal(rolled.rows, plain.rows, equal_nan=True)


# -- StimulatorC ---------------------------------------------------------------------------------
STIMULATOR_CASES = {
    "default": {},
    "schedule": {"alpha_before": 0.1, "alpha_after": 0.6, "t_on": 0.05, "t_off": 0.2},
    "saturated": {"alpha_after": 1.0, "t_on": 0.01, "pw_slope": 5e-5, "pw_half": 2e-4},
    "threshold": {"alpha_after": 1e-9, "pw_threshold": 1e-4},
}


@pytest.mark.parametrize("case", sorted(STIMULATOR_CASES))
def test_stimulator_twin(pair, case):
    py, c = pair("StimulatorC")
    params = STIMULATOR_CASES[case]
    steps = steps_mixed(300)
    a, _ = assert_twins_agree(py, c, params, lambda k, t: {}, steps, tolerance=0.0)
    alpha = a.rows[:, a.names.index("alpha")]
    assert alpha.min() >= 0.0 and alpha.max() <= 1.0
    assert_rollback_is_exact(py, c, params, lambda k, t: {}, steps)


STIMULATOR_BAD = {
    "zero slope": {"pw_slope": 0.0},
    "exp overflow": {"alpha_after": 0.5, "pw_slope": 1e-9, "pw_half": 9e-4, "pw_max": 1e-4},
}


@pytest.mark.parametrize("case", sorted(STIMULATOR_BAD))
def test_stimulator_twin_refuses_what_the_python_fmu_refuses(pair, case):
    py, c = pair("StimulatorC")
    reason = refusal(py, STIMULATOR_BAD[case])
    assert reason and refusal(c, STIMULATOR_BAD[case]) == reason


# -- ReferenceC ----------------------------------------------------------------------------------
REFERENCE_CASES = {
    "step": {"kind": "step", "initial": 1.5, "final": 0.7, "t_start": 0.1},
    "smooth": {"kind": "smooth", "initial": 1.5, "final": 0.7, "t_start": 0.05, "duration": 0.2},
    "sinusoid": {
        "kind": "sinusoid",
        "offset": 1.0,
        "amplitude": 0.3,
        "frequency": 3.1,
        "phase": 0.4,
        "t_start": 0.02,
    },
    "segments": {
        "kind": "segments",
        "initial": 1.4,
        "moves": "0.02 0.1 1.0; 0.15, 0 0.8 ;0.2 0.05 1.2;",
    },
}


@pytest.mark.parametrize("case", sorted(REFERENCE_CASES))
@pytest.mark.parametrize("start", [0.0, 0.013])
def test_reference_twin(pair, case, start):
    py, c = pair("ReferenceC")
    params = REFERENCE_CASES[case]
    steps = steps_mixed(300)
    a, _ = assert_twins_agree(py, c, params, lambda k, t: {}, steps, 0.0, start=start)
    assert np.ptp(a.rows[:, a.names.index("phi_ref")]) > 0.1  # the reference moves
    assert_rollback_is_exact(py, c, params, lambda k, t: {}, steps)


REFERENCE_BAD = {
    "kind": {"kind": "ramp"},
    "moves entry": {"kind": "segments", "moves": "0.1 0.2; 0.3 0.1 1.0"},
    "moves number": {"kind": "segments", "moves": "0.1 0.2 abc"},
    "moves hex": {"kind": "segments", "moves": "0x1 0.2 1.0"},
    "moves order": {"kind": "segments", "moves": "0.5 0.1 1.0; 0.2 0.1 0.5"},
    "not finite": {"kind": "sinusoid", "amplitude": math.inf},
    "not finite later": {"kind": "smooth", "initial": -1e308, "final": 1e308, "t_start": 0.0015},
    "nan time": {"kind": "sinusoid", "frequency": math.inf, "t_start": -1.0},
}


@pytest.mark.parametrize("case", sorted(REFERENCE_BAD))
def test_reference_twin_refuses_what_the_python_fmu_refuses(pair, case):
    py, c = pair("ReferenceC")
    reason = refusal(py, REFERENCE_BAD[case])
    assert reason and refusal(c, REFERENCE_BAD[case]) == reason


# -- DemarQuadricepsC ----------------------------------------------------------------------------
def muscle_inputs(seed: int, n: int, nan_every: int = 0):
    """Random pulse widths (0..600 us, threshold and saturation crossed), a random walk of the
    knee angle and random velocities; every ``nan_every``-th step the inputs are NaN."""
    pw = random_sequence(seed, n, -1e-4, 6e-4)
    phi = 1.2 + np.cumsum(random_sequence(seed + 1, n, -0.02, 0.02))
    dphi = random_sequence(seed + 2, n, -3.0, 3.0)

    def inputs(k: int, t: float) -> dict[str, float]:
        if nan_every and k % nan_every == nan_every - 1:
            return {"pulse_width": math.nan, "phi": math.nan, "dphi": math.inf}
        return {"pulse_width": pw[k], "phi": phi[k], "dphi": dphi[k]}

    return inputs


DEMAR_CASES = {
    "full": ({"model": "full"}, 0.0),
    "full, 33 Hz, long contraction": ({"model": "full", "frequency": 33.0, "T_c": 0.05}, 0.0),
    "full, negative start": ({"model": "full", "Kc0": 2e3, "Fc0": 150.0}, -0.0137),
    "simplified": ({"model": "simplified"}, 0.0),
    "simplified, other muscle": ({"model": "simplified", "u_ch": 3.0, "Fm": 1200.0}, 0.0),
}


@pytest.mark.parametrize("case", sorted(DEMAR_CASES))
def test_demar_quadriceps_twin(pair, case):
    py, c = pair("DemarQuadricepsC")
    params, start = DEMAR_CASES[case]
    steps = steps_mixed(600)
    steps[100:103] = [0.1, 0.0371, 1e-5]  # long steps across many pulses, and a tiny one
    inputs = muscle_inputs(7, len(steps), nan_every=97)
    a, _ = assert_twins_agree(py, c, params, inputs, steps, 0.0, start=start)
    assert a.rows[:, a.names.index("force")].max() > 50.0  # the muscle contracts
    assert_rollback_is_exact(py, c, params, inputs, steps, start=start)


DEMAR_BAD = {
    "model": {"model": "fast"},
    "frequency": {"frequency": 0.0},
    "geometry": {"L0": 0.01},
    "force-length width": {"b_l": 0.0},
    "recruitment": {"pw_slope": 0.0, "pulse_width": 3e-4},
}


@pytest.mark.parametrize("case", sorted(DEMAR_BAD))
def test_demar_quadriceps_twin_refuses_what_the_python_fmu_refuses(pair, case):
    py, c = pair("DemarQuadricepsC")
    reason = refusal(py, DEMAR_BAD[case])
    assert reason and refusal(c, DEMAR_BAD[case]) == reason


# -- OrthosisControllerC -------------------------------------------------------------------------
def orthosis_inputs(seed: int, n: int, nan_every: int = 0):
    """Random knee states and references around 70 deg, random wearer torques."""
    r = [
        random_sequence(seed + i, n, lo, hi)
        for i, (lo, hi) in enumerate(
            [(0.6, 1.6), (-4, 4), (0.6, 1.6), (-2, 2), (-20, 20), (-15, 15), (-3, 3)]
        )
    ]
    names = ("phi", "dphi", "phi_ref", "dphi_ref", "ddphi_ref", "tau_h", "tau_hd")

    def inputs(k: int, t: float) -> dict[str, float]:
        values = {name: float(x[k]) for name, x in zip(names, r)}
        if nan_every and k % nan_every == nan_every - 1:
            values["tau_h"] = math.nan
        return values

    return inputs


ORTHOSIS_CASES = {
    "default": {},
    "raw derivative, strong gains": {"tau_derivative": 0.0, "K1": 40.0, "K2": 3.0, "Kd": 5.0},
    "tight limit": {"tau_max": 2.0},
}


@pytest.mark.parametrize("case", sorted(ORTHOSIS_CASES))
def test_orthosis_controller_twin(pair, case):
    py, c = pair("OrthosisControllerC")
    params = ORTHOSIS_CASES[case]
    steps = steps_mixed(500)
    inputs = orthosis_inputs(3, len(steps), nan_every=61)
    a, _ = assert_twins_agree(py, c, params, inputs, steps, 0.0)
    fault = a.rows[:, a.names.index("fault")]
    assert 0 < fault.sum() < len(fault) / 10  # the NaN inputs, and only those, are faults
    assert_rollback_is_exact(py, c, params, inputs, steps)


ORTHOSIS_BAD = {
    "tau_max": {"tau_max": 0.0},
    "negative effort gain": {"K2": -1.0, "tau_h": 1.0},
}


@pytest.mark.parametrize("case", sorted(ORTHOSIS_BAD))
def test_orthosis_controller_twin_refuses_what_the_python_fmu_refuses(pair, case):
    py, c = pair("OrthosisControllerC")
    reason = refusal(py, ORTHOSIS_BAD[case])
    assert reason and refusal(c, ORTHOSIS_BAD[case]) == reason


# -- EmgTorqueEstimatorC -------------------------------------------------------------------------
def emg_inputs(seed: int, n: int, nan_every: int = 0):
    """Bursts of random raw EMG on four channels (0.02 .. 1.5 mV rms), a knee angle sweeping
    0..120 deg and beyond, random velocities; NaN samples every ``nan_every`` steps."""
    rng = np.random.default_rng(seed)
    level = 0.02 + 1.5 * (np.sin(np.arange(n)[:, None] * 0.01 + np.arange(4)) > 0.3)
    emg = rng.standard_normal((n, 4)) * level
    phi = 1.1 + 1.2 * np.sin(np.arange(n) * 0.013)
    dphi = rng.uniform(-20.0, 20.0, n)

    def inputs(k: int, t: float) -> dict[str, float]:
        values = {f"emg_{i + 1}": float(emg[k, i]) for i in range(4)}
        values.update(phi=float(phi[k]), dphi=float(dphi[k]))
        if nan_every and k % nan_every == nan_every - 1:
            values.update(emg_2=math.nan, phi=math.nan)
        return values

    return inputs


ESTIMATOR_CASES = {
    "identified, seated": {},
    "literature, hip straight": {"muscle_set": "literature", "geometry": "hip_straight"},
    "three channels, overrides": {
        "channel_map": " 0; 2,2 ,2,1,1,1,+1",
        "l_o_m_RF": 0.09,
        "F_max_ST": 500.0,
        "S_c_BS": 1.2,
        "mvc_1": 0.4,
        "rest_3": 0.05,
    },
}


@pytest.mark.parametrize("case", sorted(ESTIMATOR_CASES))
def test_emg_torque_estimator_twin(pair, case):
    py, c = pair("EmgTorqueEstimatorC")
    params = ESTIMATOR_CASES[case]
    steps = steps_mixed(800)
    inputs = emg_inputs(11, len(steps), nan_every=101)
    a, _ = assert_twins_agree(py, c, params, inputs, steps, 0.0)
    assert np.abs(a.rows[:, a.names.index("tau_h")]).max() > 1.0  # the muscles pull
    assert_rollback_is_exact(py, c, params, inputs, steps)


ESTIMATOR_BAD = {
    "muscle_set": {"muscle_set": "athlete"},
    "geometry": {"geometry": "standing"},
    "channel_map count": {"channel_map": "0,1,2"},
    "channel_map number": {"channel_map": "0,1,x,1,2,2,3,3"},
    "channel_map range": {"channel_map": "0,1,1,1,2,2,3,4"},
    "levels": {"mvc_2": 0.1, "rest_2": 0.1},
}


@pytest.mark.parametrize("case", sorted(ESTIMATOR_BAD))
def test_emg_torque_estimator_twin_refuses_what_the_python_fmu_refuses(pair, case):
    py, c = pair("EmgTorqueEstimatorC")
    reason = refusal(py, ESTIMATOR_BAD[case])
    assert reason and refusal(c, ESTIMATOR_BAD[case]) == reason


# -- WearerC -------------------------------------------------------------------------------------
def wearer_inputs(seed: int, n: int, nan_every: int = 0):
    """The knee following a sinusoidal reference with random errors; NaN knee states at times."""
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    phi_ref = 1.2 + 0.5 * np.sin(k * 0.004)
    dphi_ref = 2.0 * np.cos(k * 0.004)
    ddphi_ref = -8.0 * np.sin(k * 0.004)
    phi = phi_ref + rng.normal(0.0, 0.05, n)
    dphi = dphi_ref + rng.normal(0.0, 0.5, n)

    def inputs(i: int, t: float) -> dict[str, float]:
        values = dict(
            phi=phi[i],
            dphi=dphi[i],
            phi_ref=phi_ref[i],
            dphi_ref=dphi_ref[i],
            ddphi_ref=ddphi_ref[i],
        )
        if nan_every and i % nan_every == nan_every - 1:
            values.update(phi=math.nan)
        return {name: float(v) for name, v in values.items()}

    return inputs


WEARER_CASES = {
    "contribute, resist": {
        "schedule": "passive 0 0.1; contribute 0.1 0.9 0.85;resist 0.6, 1.2, -18 ; "
        "contribute 1.0 1.3 -0.4",
        "seed": 7,
    },
    "uci electrodes, identified muscles": {
        "schedule": "resist 0 2 12",
        "channels": "uci",
        "muscle_set": "identified",
        "geometry": "hip_straight",
        "seed": 2**31 - 1,
        "emg_rms": 0.6,
        "sensor_noise": 0.01,
        "gain_drift": 0.1,
    },
    "gait2392 muscles": {"schedule": "contribute 0 2 0.5", "muscle_set": "gait2392"},
}


@pytest.mark.parametrize("case", sorted(WEARER_CASES))
def test_wearer_twin(pair, case):
    py, c = pair("WearerC")
    params = WEARER_CASES[case]
    steps = [1e-3] * 1400  # crosses the 1024-sample noise block
    steps[300:302] = [2.5e-3, 3e-4]
    inputs = wearer_inputs(5, len(steps), nan_every=113)
    a, _ = assert_twins_agree(py, c, params, inputs, steps, 0.0)
    assert np.abs(a.rows[:, a.names.index("tau")]).max() > 1.0  # the wearer pulls
    emg = a.rows[:, [a.names.index(f"emg_{k}") for k in range(1, 5)]]
    assert np.std(emg, axis=0).max() > 0.005  # and the EMG shows it
    for rollback in ((40, 25), (1010, 30)):  # within a noise block and across two
        plain = drive(c, params, inputs, steps)
        for path in (py, c):
            rolled = drive(path, params, inputs, steps, rollback=rollback)
            assert np.array_equal(rolled.rows, plain.rows, equal_nan=True)


WEARER_BAD = {
    "schedule kind": {"schedule": "sleep 0 1"},
    "schedule count": {"schedule": "resist 0 1"},
    "schedule number": {"schedule": "contribute 0 1 half"},
    "schedule empty entry": {"schedule": "passive 0 1; , ;"},
    "muscle_set": {"muscle_set": "athlete"},
    "geometry": {"geometry": "standing"},
    "channels": {"channels": "emg8"},
    "seed": {"seed": -3},
    "reference": {"schedule": "contribute 0 1 0.5", "phi_ref": math.inf},
}


@pytest.mark.parametrize("case", sorted(WEARER_BAD))
def test_wearer_twin_refuses_what_the_python_fmu_refuses(pair, case):
    py, c = pair("WearerC")
    reason = refusal(py, WEARER_BAD[case])
    assert reason and refusal(c, WEARER_BAD[case]) == reason


# -- FesControllerC ------------------------------------------------------------------------------
def fes_inputs(seed: int, n: int, observer: bool, nan_every: int = 0):
    """A knee moving towards a 45 deg set point with random perturbations, muscle states from
    a plausible range; NaN angles (faults) every ``nan_every`` steps."""
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    phi = 0.8 + 0.75 * np.exp(-k / 60.0) + rng.normal(0.0, 0.01, n)
    dphi = np.gradient(phi, 0.01) + rng.normal(0.0, 0.05, n)
    Kc = 2000.0 + 800.0 * np.sin(k * 0.05) + rng.normal(0.0, 50.0, n)
    Fc = 150.0 + 60.0 * np.sin(k * 0.05 + 0.3) + rng.normal(0.0, 5.0, n)
    phi_ref = np.where(k < 20, math.pi / 2, math.pi / 4)

    def inputs(i: int, t: float) -> dict[str, float]:
        values = dict(phi=phi[i], phi_ref=phi_ref[i])
        if not observer:
            values.update(dphi=dphi[i], Kc=Kc[i], Fc=Fc[i])
        if nan_every and i % nan_every == nan_every - 1:
            values.update(phi=math.nan)
        return {name: float(v) for name, v in values.items()}

    return inputs


FES_CASES = {
    "mpc": ({"mode": "mpc"}, 1e-6),
    "mpc, observer": ({"mode": "mpc", "use_observer": True}, 1e-6),
    "mpc, offset-free": ({"mode": "mpc", "offset_free": True}, 1e-6),
    "mpc, observer, offset-free": (
        {"mode": "mpc", "use_observer": True, "offset_free": True},
        1e-6,
    ),
    "mpc, short horizon, set point": (
        {"mode": "mpc", "Np": 12, "Nu": 3, "reference_time_constant": 0.0, "R": 2.0},
        1e-6,
    ),
    "pole placement": ({"mode": "pole_placement"}, 1e-9),
    "pole placement, observer": ({"mode": "pole_placement", "use_observer": True}, 1e-9),
    "pole placement, offset-free": (
        {"mode": "pole_placement", "offset_free": True, "bias_time_constant": 0.05},
        1e-9,
    ),
}


@pytest.mark.parametrize("case", sorted(FES_CASES))
def test_fes_controller_twin(pair, case):
    py, c = pair("FesControllerC")
    params, tolerance = FES_CASES[case]
    steps = [0.01] * 200
    inputs = fes_inputs(9, len(steps), bool(params.get("use_observer")), nan_every=67)
    a, b = drive(py, params, inputs, steps), drive(c, params, inputs, steps)
    assert a.failure is None and b.failure is None, (a.failure, b.failure)
    assert a.names == b.names
    alphas = np.minimum(a.rows[:, a.names.index("alpha")], b.rows[:, b.names.index("alpha")])
    for name in ("alpha", "alpha_command", "pulse_width", "v", "fault"):
        x, y = a.rows[:, a.names.index(name)], b.rows[:, b.names.index(name)]
        if name == "pulse_width":  # it jumps from 0 to pw_threshold as alpha leaves 0
            x, y = x[alphas > 1e-9], y[alphas > 1e-9]
            scale = a.rows[:, a.names.index(name)].max()
        else:
            scale = max(1.0, float(np.abs(x).max()))
        error = float(np.max(np.abs(x - y))) / scale
        assert error <= tolerance, f"{name}: max difference {error:.3g} (of {scale:.3g})"
    alpha = a.rows[:, a.names.index("alpha")]
    assert 0.0 < alpha.max() <= 1.0 and alpha.min() >= 0.0 and np.ptp(alpha) > 0.05
    assert_rollback_is_exact(py, c, params, inputs, steps)


FES_BAD = {
    "mode": {"mode": "pid"},
    "horizons": {"Np": 5, "Nu": 8},
    "v_scale": {"v_scale": -1.0},
    "poles": {"pole2": 0.0},
    "bias": {"offset_free": True, "bias_time_constant": -0.5},
    "inertia": {"J": 0.0},
    "step": {"Ts": 0.02},
}


@pytest.mark.parametrize("case", sorted(FES_BAD))
def test_fes_controller_twin_refuses_what_the_python_fmu_refuses(pair, case):
    py, c = pair("FesControllerC")
    steps = (0.01,) * 3
    reason = refusal(py, FES_BAD[case], steps)
    assert reason and refusal(c, FES_BAD[case], steps) == reason


# -- no Python in the host -----------------------------------------------------------------------
#: Real start values for the C host run (it sets Reals only): inputs that make each block work.
HOST_SETS = {
    "StimulatorC": {"alpha_after": 0.4, "t_on": 0.05},
    "ReferenceC": {"initial": 1.4, "final": 0.9, "t_start": 0.02},
    "DemarQuadricepsC": {"pulse_width": 3e-4, "dphi": 0.5},
    "OrthosisControllerC": {"phi": 1.0, "tau_h": 2.0, "tau_hd": 0.5},
    "EmgTorqueEstimatorC": {"emg_1": 0.3, "emg_3": -0.2, "dphi": 0.4},
    "WearerC": {"dphi": 0.4, "phi": 1.0},
    "FesControllerC": {"phi": 1.2, "phi_ref": 0.8, "Kc": 1000.0, "Fc": 100.0},
    "OrthosisEncoderC": {"phi": 1.0, "dphi": 0.4},
    "OrthosisMotorC": {"tau_command": 5.0, "dphi": 0.4},
}


def fmpy_rows(path: Path, sets: dict[str, float], outputs: list[str], stop: float, h: float):
    """The C host's loop (times k*h) through fmpy, for comparison."""
    fmu = FmuFile(path)
    slave = Slave(fmu, "host")
    v = fmu.variables
    try:
        for name, value in sets.items():
            slave.set_value(v[name], value)
        slave.setup(0.0, stop)
        slave.exit_initialization()
        rows = [[0.0, *(slave.get_value(v[n]) for n in outputs)]]
        for k in range(1, round(stop / h) + 1):
            slave.do_step((k - 1) * h, h)
            rows.append([k * h, *(slave.get_value(v[n]) for n in outputs)])
        return np.array(rows)
    finally:
        slave.free()
        fmu.cleanup()


def assert_runs_without_python(
    fmu: Path, expected, sets: dict, outputs: list[str], step: float, build_dir, tmp_path: Path
) -> None:
    """Three whole cycles (load, step 0.3 s, free, exit; each a new process) of ``fmu`` in the C
    host with an empty environment give the rows ``expected``, and ``ldd`` of its binary shows
    no libpython."""
    for _ in range(3):
        result = run_in_c_host(fmu, 0.3, step, sets, outputs, {}, build_dir)
        assert result.returncode == 0, result.stderr
        rows = np.array([[float(x) for x in line.split(",")] for line in result.stdout.split()])
        assert np.array_equal(rows[:, 1:], expected[:, 1:])
    assert np.ptp(expected[:, 1:], axis=0).max() > 0  # the block did something
    with zipfile.ZipFile(fmu) as zf:
        binary = next(n for n in zf.namelist() if n.startswith("binaries/"))
        zf.extract(binary, tmp_path)
    if shutil.which("ldd"):
        linked = subprocess.run(["ldd", str(tmp_path / binary)], capture_output=True, text=True)
        assert linked.returncode == 0 and "libc" in linked.stdout
        assert "python" not in linked.stdout.lower()


@pytest.mark.parametrize("name", sorted(TWINS))
def test_twin_runs_in_a_c_host_with_an_empty_environment(pair, name, build_dir, tmp_path):
    _, c = pair(name)
    md = fmpy.read_model_description(str(c))
    outputs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    sets = HOST_SETS[name]
    step = float(md.defaultExperiment.stepSize)  # the controller runs at its period Ts
    expected = fmpy_rows(c, sets, outputs, 0.3, step)
    assert_runs_without_python(c, expected, sets, outputs, step, build_dir, tmp_path)
