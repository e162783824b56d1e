"""A two-FMU loop (simplified DEMAR muscle <-> knee) converges to the monolithic solution.

The monolithic reference integrates [FES] eq. (8) (muscle and knee in one state vector) with
scipy's adaptive RK45 at tight tolerance; the co-simulation couples the two FMUs at a
communication step h. The coupling error must shrink as h shrinks (first order for this
zero-order-hold coupling), for Gauss-Seidel and Jacobi alike.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from kneecosim.models.demar import pulse_width_for
from kneecosim.models.iofl import SimplifiedCoefficients, simplified_rhs
from kneecosim.models.parameters import DEFAULT_STIMULATION, FES_HEALTHY
from kneecosim.orchestration.runner import run_single
from kneecosim.orchestration.scenario.schema import scenario_from_dict

ALPHA = 0.3
STOP = 1.6  # a multiple of every communication step below


def _loop(h: float, algorithm: str) -> dict:
    pw = pulse_width_for(ALPHA, DEFAULT_STIMULATION)
    return {
        "simulation": {"stop_time": STOP, "step": h, "algorithm": algorithm},
        "components": {
            "muscle": {
                "fmu": "DemarQuadriceps",
                "parameters": {"model": "simplified", "pulse_width": pw},
            },
            "knee": {"fmu": "KneeJoint", "parameters": {"max_substep": min(h, 1e-3)}},
        },
        "connections": [
            "knee.phi -> muscle.phi",
            "knee.dphi -> muscle.dphi",
            "muscle.torque -> knee.tau_muscle",
        ],
        "record": ["knee.phi"],
    }


def _monolithic_phi(t_eval: np.ndarray) -> np.ndarray:
    c = SimplifiedCoefficients.from_params(FES_HEALTHY)
    sol = solve_ivp(
        lambda t, x: simplified_rhs(x, ALPHA, c),
        (0.0, STOP + 1e-6),
        [0.0, 0.0, math.pi / 2, 0.0],
        t_eval=t_eval,
        rtol=1e-10,
        atol=1e-12,
    )
    return sol.y[2]


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_coupling_error_shrinks_with_the_communication_step(resolve, algorithm):
    errors = []
    for h in (0.008, 0.004, 0.002, 0.001):
        summary, data = run_single(scenario_from_dict(_loop(h, algorithm)), None, resolve)
        assert summary["status"] == "ok", summary["message"]
        ref = _monolithic_phi(data["time"])
        errors.append(float(np.max(np.abs(data["knee.phi"] - ref))))
    # the shank really moved (else the comparison proves nothing)
    assert abs(data["knee.phi"][-1] - math.pi / 2) > math.radians(10)
    assert all(b < a for a, b in zip(errors, errors[1:])), errors
    assert errors[-1] < 0.6 * errors[0] / 4, errors  # about first order: 8x smaller step
    assert errors[-1] < math.radians(0.5), errors
