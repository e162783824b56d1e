"""Native C twins of the orthosis hardware (realism) blocks against their Python FMUs.

OrthosisEncoderC and OrthosisMotorC: the same interface, the same outputs at every step for
random input sequences in every mode (quantised and noisy, raw or filtered differentiation,
ideal pass-through; delay line, bandwidth, friction, ideal), the same result after a state save /
restore (the encoder's noise generator included), and the same refusals of bad parameters and
bad inputs with the same logged reason. Parameters are the adapters' Var declarations, so the
cases below run against whatever defaults models.parameters holds.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from twin_checks import assert_twins_agree, drive, random_sequence, refusal

from kneecosim.fmus.build import build_fmu
from kneecosim.fmus.native_fmu import find_compiler
from kneecosim.fmus.native_twins import TWINS
from kneecosim.fmus.orthosis_hardware import OrthosisMotor

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    """(Python FMU, C twin) of a twin name, built once per module."""
    build_dir = tmp_path_factory.mktemp("hardware_twins")
    cache: dict[str, tuple[Path, Path]] = {}

    def get(name: str) -> tuple[Path, Path]:
        if name not in cache:
            twin = TWINS[name]
            cache[name] = (build_fmu(twin.python_fmu, build_dir), build_fmu(name, build_dir))
        return cache[name]

    return get


def steps_mixed(n: int) -> list[float]:
    """1 ms steps with every 7th 2.5 ms, every 11th 0.3 ms and one empty step."""
    steps = [2.5e-3 if k % 7 == 3 else 3e-4 if k % 11 == 5 else 1e-3 for k in range(n)]
    steps[50] = 0.0
    return steps


def assert_rollback_is_exact(py, c, params, inputs, steps):
    """Save at step 40, run 25 steps, restore: each FMU then gives its uninterrupted run."""
    for path in (py, c):
        plain = drive(path, params, inputs, steps)
        rolled = drive(path, params, inputs, steps, rollback=(40, 25))
        assert rolled.failure is None, rolled.failure
        assert np.array_equal(rolled.rows, plain.rows, equal_nan=True)


# -- OrthosisEncoderC ----------------------------------------------------------------------------
def encoder_inputs(seed: int, n: int):
    """A random walk of the knee angle (0.3 .. 2.1 rad and beyond), random velocities."""
    phi = 1.2 + np.cumsum(random_sequence(seed, n, -0.03, 0.03))
    dphi = random_sequence(seed + 1, n, -4.0, 4.0)
    return lambda k, t: {"phi": float(phi[k]), "dphi": float(dphi[k])}


ENCODER_CASES = {
    "defaults": {},
    "coarse, noisy, slow filter": {
        "counts_per_rev": 512,
        "angle_noise": 0.004,
        "velocity_cutoff": 3.0,
        "seed": 2**31 - 1,
        "phi0": 0.4,
    },
    "raw difference": {"velocity_cutoff": 0.0, "seed": 11},
    "noise, no quantisation": {"counts_per_rev": 0, "angle_noise": 0.001, "seed": 3},
    "ideal": {"counts_per_rev": 0, "angle_noise": 0.0, "velocity_cutoff": 0.0},
}


@pytest.mark.parametrize("case", sorted(ENCODER_CASES))
def test_orthosis_encoder_twin(pair, case):
    py, c = pair("OrthosisEncoderC")
    params = ENCODER_CASES[case]
    steps = steps_mixed(700)
    inputs = encoder_inputs(21, len(steps))
    a, _ = assert_twins_agree(py, c, params, inputs, steps, tolerance=0.0)
    dphi = a.rows[:, a.names.index("dphi_measured")]
    assert np.ptp(dphi) > 0.5  # the velocity estimate moves
    assert_rollback_is_exact(py, c, params, inputs, steps)


ENCODER_BAD = {
    "counts": {"counts_per_rev": -1},
    "seed": {"seed": -3},
    "start angle inf": {"phi0": math.inf},
    "start angle nan": {"phi0": math.nan},
    "angle input": {"phi": math.nan},
    "velocity input": {"dphi": -math.inf},
}


@pytest.mark.parametrize("case", sorted(ENCODER_BAD))
def test_orthosis_encoder_twin_refuses_what_the_python_fmu_refuses(pair, case):
    py, c = pair("OrthosisEncoderC")
    reason = refusal(py, ENCODER_BAD[case])
    assert reason and refusal(c, ENCODER_BAD[case]) == reason


# -- OrthosisMotorC ------------------------------------------------------------------------------
def motor_inputs(seed: int, n: int):
    """Random commands (+-25 N m) and knee velocities; a NaN or infinite command (which the
    motor replaces by 0) every 53rd step, a NaN velocity every 89th."""
    tau = random_sequence(seed, n, -25.0, 25.0)
    dphi = random_sequence(seed + 1, n, -3.0, 3.0)

    def inputs(k: int, t: float) -> dict[str, float]:
        command = (math.nan, math.inf)[k % 2] if k % 53 == 52 else float(tau[k])
        return {"tau_command": command, "dphi": math.nan if k % 89 == 88 else float(dphi[k])}

    return inputs


MOTOR_CASES = {
    "defaults": {},
    "long delay, slow drive": {"delay_samples": 37, "torque_bandwidth": 4.0},
    "longest delay": {"delay_samples": 1000, "coulomb_friction": 3.0},  # the declared maximum
    "no delay, instantaneous": {"delay_samples": 0, "torque_bandwidth": 0.0},
    "ideal": {
        "delay_samples": 0,
        "torque_bandwidth": 0.0,
        "coulomb_friction": 0.0,
        "viscous_friction": 0.0,
    },
}


@pytest.mark.parametrize("case", sorted(MOTOR_CASES))
def test_orthosis_motor_twin(pair, case):
    py, c = pair("OrthosisMotorC")
    params = MOTOR_CASES[case]
    steps = steps_mixed(1300)  # longer than the longest delay line
    inputs = motor_inputs(31, len(steps))
    a, _ = assert_twins_agree(py, c, params, inputs, steps, tolerance=0.0)
    motor = a.rows[:, a.names.index("tau_motor")]
    assert np.nanmax(np.abs(motor)) > 1.0  # the motor pulls
    assert_rollback_is_exact(py, c, params, inputs, steps)


MOTOR_BAD = {
    "delay": {"delay_samples": -1},
    "friction velocity 0": {"friction_velocity": 0.0},
    "friction velocity nan": {"friction_velocity": math.nan},
    "friction velocity negative": {"friction_velocity": -0.5, "delay_samples": 3},
}


@pytest.mark.parametrize("case", sorted(MOTOR_BAD))
def test_orthosis_motor_twin_refuses_what_the_python_fmu_refuses(pair, case):
    py, c = pair("OrthosisMotorC")
    reason = refusal(py, MOTOR_BAD[case])
    assert reason and refusal(c, MOTOR_BAD[case]) == reason


def test_orthosis_motor_twin_refuses_a_delay_above_its_declared_maximum(pair):
    """The one difference: the C delay line is part of the FMU state, as long as the declared
    maximum of delay_samples; the Python FMU takes longer ones, but a scenario or --set above
    the maximum is refused by the master (exit 2) either way."""
    py, c = pair("OrthosisMotorC")
    longest = int(next(v.max for v in OrthosisMotor.VARIABLES if v.name == "delay_samples"))
    assert refusal(py, {"delay_samples": longest + 1}) == ""
    assert refusal(c, {"delay_samples": longest + 1}) == (
        f"block: exitInitializationMode failed: ValueError: delay_samples must be <= {longest} "
        "(its declared maximum)"
    )
    assert refusal(c, {"delay_samples": longest}) == ""


def test_every_python_block_has_a_native_twin():
    """A new block without a twin fails here (``--native`` would leave it in Python)."""
    from kneecosim.fmus.build import ADAPTERS, NATIVE_SOURCES, NO_NATIVE_TWIN
    from kneecosim.fmus.native_twins import native_swaps

    python = {n for n in ADAPTERS if n not in NATIVE_SOURCES and n not in NO_NATIVE_TWIN}
    assert set(native_swaps()) == python
