"""Warm-started condensed MPC on y''' = v, [FES] eqs. (19)-(20), docs/physics.md §3.

Formulation (chosen where [FES] is silent, see MpcParams):
- prediction model: z = [y, y', y''] in degrees, y''' = v, zero-order hold at Ts;
- decision x = [w_0 .. w_{Nu-1}, s]: w_i = v_i / v_scale (v normalised by a fixed scale in
  rad/s^3, MpcParams.v_scale, 8 rad/s^3 tuned for Fig. 14, see MpcParams), held after Nu moves
  (w_j = w_{Nu-1} for j >= Nu), and one slack s >= 0 (deg) softening the output constraint;
- cost: sum_{i=1..Np} Q (y_{k+i} - r_{k+i})^2 + sum_{i<Nu} R (w_i - w_{i-1})^2 + rho s^2 + rho1 s,
  w_{-1} the previously applied (normalised) v;
- constraints: v_lo <= v_i <= v_hi (from iofl.v_bounds at the current state, every move),
  phi_min - s <= y_{k+i} <= phi_max + s for i = 1..Np, s >= 0. Always feasible (s is unbounded);
- reference over the horizon: third-order Taylor extrapolation of (y_d, y_d', y_d'', y_d''') given
  at the current time, r_{k+i} = y_d + y_d' tau + y_d'' tau^2/2 + y_d''' tau^3/6 (tau = i Ts),
  clipped to [phi_min, phi_max] (the controller does not chase an infeasible set point), then
  blended from the measured output: w_{k+i} = r_{k+i} + exp(-i Ts/tau) (y_k - y_d(t_k)) with
  tau = MpcParams.reference_time_constant (Camacho & Bordons' reference trajectory; tau = 0 is
  the plain set point). Q = 1 acts on (y - w) in degrees, R = 0.5 on dw;
Everything but the linear term and the constraint right-hand sides is precomputed; the QP is solved
by DAQP (daqp.Model, reused workspace), warm-started from the previous active set.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import daqp
import numpy as np

from kneecosim.models.parameters import DEFAULT_MPC, MpcParams

_DEG = 180.0 / math.pi
_INF = 1e30  # DAQP's infinity
# DAQP sense flags (daqp/include/constants.h): ACTIVE=1, LOWER=2.
_ACTIVE, _LOWER = 1, 2


@dataclass(frozen=True)
class MpcSolution:
    """Result of one MPC step. v in rad/s^3; solve_time (s) of the whole ``solve`` call."""

    v: float
    solve_time: float
    qp_time: float  # DAQP's own solve time (s)
    exitflag: int
    slack: float  # output-constraint violation accepted over the horizon (deg)
    moves: tuple[float, ...]  # the planned v_0..v_{Nu-1} (rad/s^3)


def chain_matrices(Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH discretisation of the triple integrator: z+ = A z + B v, z = [y, y', y'']."""
    A = np.array([[1.0, Ts, 0.5 * Ts**2], [0.0, 1.0, Ts], [0.0, 0.0, 1.0]])
    B = np.array([Ts**3 / 6.0, 0.5 * Ts**2, Ts])
    return A, B


class ChainMpc:
    """MPC of eqs. (19)-(20) on y''' = v (see module docstring for the exact QP)."""

    def __init__(self, v_scale: float, params: MpcParams = DEFAULT_MPC) -> None:
        if not (v_scale > 0.0 and math.isfinite(v_scale)):
            raise ValueError(f"v_scale must be positive and finite, got {v_scale}")
        if not (params.Np >= params.Nu >= 1):
            raise ValueError("need Np >= Nu >= 1")
        self.params = params
        self.v_scale = float(v_scale)
        Np, Nu, Ts = params.Np, params.Nu, params.Ts
        A, B = chain_matrices(Ts)
        # Y = Phi z + G w   (Y: y_{k+1..k+Np} in deg; z in deg; w normalised)
        Phi = np.zeros((Np, 3))
        Gamma = np.zeros((Np, Np))  # response of y_{k+i} to v_j (deg/s^3)
        Ai = np.eye(3)
        powers = [np.eye(3)]
        for i in range(Np):
            Ai = A @ Ai
            Phi[i] = Ai[0]
            powers.append(Ai)
        for i in range(Np):
            for j in range(i + 1):
                Gamma[i, j] = (powers[i - j] @ B)[0]
        hold = np.zeros((Np, Nu))
        for j in range(Np):
            hold[j, min(j, Nu - 1)] = 1.0
        G = Gamma @ hold * (self.v_scale * _DEG)
        Dm = np.eye(Nu) - np.eye(Nu, k=-1)  # w_i - w_{i-1}
        Q, R = params.Q, params.R
        n = Nu + 1
        H = np.zeros((n, n))
        H[:Nu, :Nu] = 2.0 * (Q * G.T @ G + R * Dm.T @ Dm)
        H[Nu, Nu] = 2.0 * params.slack_weight
        self._H = H
        # f_w = Fz z + Fr r + Fp w_prev
        self._Fz = 2.0 * Q * G.T @ Phi
        self._Fr = -2.0 * Q * G.T
        self._Fp = -2.0 * R * Dm.T[:, 0]
        self._Phi = Phi
        self._G = G
        taus = Ts * np.arange(1, Np + 1)
        tau = params.reference_time_constant
        self._blend = np.exp(-taus / tau) if tau > 0.0 else None
        self._Tref = np.column_stack([np.ones(Np), taus, taus**2 / 2.0, taus**3 / 6.0])
        # Constraint rows: [G, -1] w,s <= ymax - Phi z ; [G, +1] w,s >= ymin - Phi z
        Acon = np.zeros((2 * Np, n))
        Acon[:Np, :Nu] = G
        Acon[:Np, Nu] = -1.0
        Acon[Np:, :Nu] = G
        Acon[Np:, Nu] = 1.0
        self._A = Acon
        self._n, self._Np, self._Nu = n, Np, Nu
        self._ymin = params.phi_min * _DEG
        self._ymax = params.phi_max * _DEG
        m = n + 2 * Np
        self._bu = np.full(m, _INF)
        self._bl = np.full(m, -_INF)
        self._bl[Nu] = 0.0  # s >= 0
        self._f = np.zeros(n)
        self._f[Nu] = params.slack_linear_weight
        self._model = daqp.Model()
        self._m = m
        self.reset()

    # --- state --------------------------------------------------------------------------
    def reset(self, v_prev: float = 0.0) -> None:
        """Forget the warm start; the previous v (rad/s^3) for the first move penalty."""
        self._w_prev = float(v_prev) / self.v_scale
        self._sense = np.zeros(self._m, dtype=np.intc)
        self._bu[: self._Nu] = 0.0
        self._bl[: self._Nu] = 0.0
        self._model.setup(self._H, self._f, self._A, self._bu, self._bl, self._sense)

    def get_state(self) -> dict[str, object]:
        """Warm start (active set) and the previous move: all that the next solve depends on."""
        return {"w_prev": self._w_prev, "sense": [int(s) for s in self._sense]}

    def set_state(self, state: dict[str, object]) -> None:
        self._w_prev = float(state["w_prev"])  # type: ignore[arg-type]
        self._sense = np.array(state["sense"], dtype=np.intc)

    @property
    def v_prev(self) -> float:
        return self._w_prev * self.v_scale

    # --- solve --------------------------------------------------------------------------
    def reference_horizon(self, yd: float, dyd: float, ddyd: float, dddyd: float) -> np.ndarray:
        """r_{k+1..k+Np} in degrees: Taylor extrapolation, clipped to [phi_min, phi_max]."""
        r = self._Tref @ np.array([yd, dyd, ddyd, dddyd]) * _DEG
        return np.clip(r, self._ymin, self._ymax)

    def predict(self, z: tuple[float, float, float], moves: tuple[float, ...]) -> np.ndarray:
        """Predicted y_{k+1..k+Np} (rad) from z = (y, y', y'') (rad) and moves v_i (rad/s^3)."""
        zd = np.array(z) * _DEG
        w = np.array(moves) / self.v_scale
        return (self._Phi @ zd + self._G @ w) / _DEG

    def solve(
        self,
        z: tuple[float, float, float],
        v_lo: float,
        v_hi: float,
        ref: tuple[float, float, float, float],
    ) -> MpcSolution:
        """One receding-horizon step: the v (rad/s^3) to apply now, inside [v_lo, v_hi].

        z = (y, y', y'') in rad; ref = (y_d, y_d', y_d'', y_d''') at the current time.
        If DAQP ever fails, the previous move clipped into the bounds is returned.
        """
        t0 = time.perf_counter()
        Nu, Np = self._Nu, self._Np
        if v_lo > v_hi:
            v_lo = v_hi = 0.5 * (v_lo + v_hi)
        w_lo, w_hi = v_lo / self.v_scale, v_hi / self.v_scale
        zd = np.array(z) * _DEG
        r = self.reference_horizon(*ref)
        if self._blend is not None:  # reference trajectory from the current output
            e0 = zd[0] - min(self._ymax, max(self._ymin, ref[0] * _DEG))
            r = r + self._blend * e0
        f = self._f
        f[:Nu] = self._Fz @ zd + self._Fr @ r + self._Fp * self._w_prev
        free = self._Phi @ zd
        bu, bl = self._bu, self._bl
        bu[:Nu] = w_hi
        bl[:Nu] = w_lo
        bu[Nu + 1 : Nu + 1 + Np] = self._ymax - free
        bl[Nu + 1 + Np :] = self._ymin - free
        self._model.update(f=f, bupper=bu, blower=bl, sense=self._sense)
        x, _, exitflag, info = self._model.solve()
        if exitflag >= 1 and np.all(np.isfinite(x)):
            lam = info["lam"]
            sense = np.zeros(self._m, dtype=np.intc)
            sense[lam > 0.0] = _ACTIVE
            sense[lam < 0.0] = _ACTIVE | _LOWER
            self._sense = sense
            w = x[:Nu]
            w0 = min(w_hi, max(w_lo, float(w[0])))
            slack = max(0.0, float(x[Nu]))
            moves = tuple(min(v_hi, max(v_lo, float(wi) * self.v_scale)) for wi in w)
        else:  # never expected (the QP is always feasible); stay bounded regardless
            self._sense = np.zeros(self._m, dtype=np.intc)
            w0 = min(w_hi, max(w_lo, self._w_prev))
            slack = float("nan")
            moves = (min(v_hi, max(v_lo, w0 * self.v_scale)),) * Nu
        self._w_prev = w0
        qp_time = float(info.get("solve_time", float("nan"))) if isinstance(info, dict) else 0.0
        return MpcSolution(
            v=moves[0],
            solve_time=time.perf_counter() - t0,
            qp_time=qp_time,
            exitflag=int(exitflag),
            slack=slack,
            moves=moves,
        )
