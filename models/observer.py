"""State observer for the [FES] controllers: only the knee angle is measured (docs/physics.md §3).

Discrete extended Kalman filter at the controller rate on the simplified model, eq. (8):
x = [Kc, Fc, phi, phi'], input alpha (the one actually applied, held over the interval),
measurement phi. Prediction: RK4 of eq. (8); covariance through the Jacobian's 3rd-order
exponential series. Optionally (``ObserverParams.estimate_disturbance``) the state is augmented
with a constant-in-the-mean flexion acceleration bias d (rad/s^2, x4' = ... + d), the usual
offset-free device that absorbs knee-model mismatch (chosen, see parameters.ObserverParams).
"""

from __future__ import annotations

import math

import numpy as np

from kneecosim.models.iofl import SimplifiedCoefficients
from kneecosim.models.parameters import DEFAULT_OBSERVER, ObserverParams


class KneeMuscleEkf:
    """EKF of [Kc, Fc, phi, phi'] (+ optional bias d) from phi and the applied alpha."""

    def __init__(
        self, coeffs: SimplifiedCoefficients, params: ObserverParams = DEFAULT_OBSERVER
    ) -> None:
        self.c = coeffs
        self.params = params
        self.n = 5 if params.estimate_disturbance else 4
        q = list(params.process_noise)
        if self.n == 5:
            q.append(params.disturbance_noise)
        self._Qc = np.diag(q)
        self._R = params.measurement_noise
        self.reset(math.pi / 2)

    # --- state --------------------------------------------------------------------------
    def reset(self, phi0: float, dphi0: float = 0.0, Kc0: float = 0.0, Fc0: float = 0.0) -> None:
        """Start at the given state with the initial covariance of ObserverParams."""
        x = [float(Kc0), float(Fc0), float(phi0), float(dphi0)]
        p0 = list(self.params.initial_std)
        if self.n == 5:
            x.append(0.0)
            p0.append(self.params.disturbance_initial_std)
        self.x = np.array(x)
        self.P = np.diag(np.square(p0))

    def get_state(self) -> dict[str, object]:
        return {"x": [float(v) for v in self.x], "P": [float(v) for v in self.P.ravel()]}

    def set_state(self, state: dict[str, object]) -> None:
        self.x = np.array(state["x"], dtype=float)
        self.P = np.array(state["P"], dtype=float).reshape(self.n, self.n)

    @property
    def state(self) -> tuple[float, float, float, float]:
        """(Kc, Fc, phi, phi') estimate."""
        return float(self.x[0]), float(self.x[1]), float(self.x[2]), float(self.x[3])

    @property
    def disturbance(self) -> float:
        """Estimated acceleration bias d (rad/s^2), 0 when not estimated."""
        return float(self.x[4]) if self.n == 5 else 0.0

    # --- model --------------------------------------------------------------------------
    def _rhs(self, x: list[float], u: float) -> list[float]:
        c = self.c
        x1, x2, x3, x4 = x[0], x[1], x[2], x[3]
        Fu = c.force_length(x3) * u
        d = x[4] if self.n == 5 else 0.0
        out = [
            c.a1 * x1 + c.a2 * x1 * x4 + c.a3 * Fu,
            c.a4 * x1 * x4 + c.a1 * x2 + c.a2 * x2 * x4 + c.a5 * Fu,
            x4,
            c.a6 * x2 + c.a7 * math.cos(x3) + c.a9 * (x3 - c.phi_r) + c.a8 * x4 + d,
        ]
        if self.n == 5:
            out.append(0.0)
        return out

    def jacobian(self, x: np.ndarray, u: float) -> np.ndarray:
        """d(f + g u)/dx of eq. (8) (plus the bias row/column when augmented)."""
        c = self.c
        x1, x2, x3, x4 = float(x[0]), float(x[1]), float(x[2]), float(x[3])
        dF = c.force_length_slope(x3) * u
        A = np.zeros((self.n, self.n))
        A[0, 0] = c.a1 + c.a2 * x4
        A[0, 2] = c.a3 * dF
        A[0, 3] = c.a2 * x1
        A[1, 0] = c.a4 * x4
        A[1, 1] = c.a1 + c.a2 * x4
        A[1, 2] = c.a5 * dF
        A[1, 3] = c.a4 * x1 + c.a2 * x2
        A[2, 3] = 1.0
        A[3, 1] = c.a6
        A[3, 2] = c.a9 - c.a7 * math.sin(x3)
        A[3, 3] = c.a8
        if self.n == 5:
            A[3, 4] = 1.0
        return A

    # --- filter -------------------------------------------------------------------------
    def predict(self, dt: float, alpha: float) -> None:
        """Propagate over dt (s) with alpha held (RK4 substeps <= ObserverParams.max_substep)."""
        if not dt > 0.0:
            return
        A = self.jacobian(self.x, alpha) * dt
        Phi = np.eye(self.n) + A @ (np.eye(self.n) + A @ (np.eye(self.n) / 2.0 + A / 6.0))
        steps = max(1, math.ceil(dt / self.params.max_substep - 1e-9))
        h = dt / steps
        x = [float(v) for v in self.x]
        n = self.n
        for _ in range(steps):
            k1 = self._rhs(x, alpha)
            k2 = self._rhs([x[i] + 0.5 * h * k1[i] for i in range(n)], alpha)
            k3 = self._rhs([x[i] + 0.5 * h * k2[i] for i in range(n)], alpha)
            k4 = self._rhs([x[i] + h * k3[i] for i in range(n)], alpha)
            x = [x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) for i in range(n)]
        self.x = np.array(x)
        self.P = Phi @ self.P @ Phi.T + self._Qc * dt

    def correct(self, phi_measured: float) -> None:
        """Kalman update with the measured knee angle (H = [0, 0, 1, 0, ...])."""
        P = self.P
        s = P[2, 2] + self._R
        K = P[:, 2] / s
        self.x = self.x + K * (phi_measured - self.x[2])
        P = P - np.outer(K, P[2, :])
        self.P = 0.5 * (P + P.T)


class AccelerationBiasEstimator:
    """Offset-free device for the true-state mode: estimates the constant flexion acceleration
    bias d = phi''_measured - phi''_model (rad/s^2) from the measured phi' (chosen; the role of
    the MATLAB MPC toolbox's default integrating disturbance model used by [FES]).

    Each call at time t predicts phi'(t) = phi'(t_prev) + dt ((a(t_prev) + a(t))/2 + d) with the
    model acceleration a (trapezoid) and moves d by gain/dt times the prediction error, gain =
    dt/time_constant: a first-order filter of that time constant. Gaps longer than
    ``max_gap`` (or time going backwards) restart the difference without an update.
    """

    def __init__(self, time_constant: float, max_gap: float = 0.1) -> None:
        if not time_constant > 0.0:
            raise ValueError("time_constant must be > 0")
        self.time_constant = float(time_constant)
        self.max_gap = float(max_gap)
        self.reset()

    def reset(self) -> None:
        self.d = 0.0
        self._prev: tuple[float, float, float] | None = None  # (t, phi', model acceleration)

    def get_state(self) -> dict[str, object]:
        return {"d": self.d, "prev": None if self._prev is None else list(self._prev)}

    def set_state(self, state: dict[str, object]) -> None:
        self.d = float(state["d"])  # type: ignore[arg-type]
        prev = state["prev"]
        self._prev = None if prev is None else tuple(float(v) for v in prev)  # type: ignore[assignment,union-attr]

    def update(self, t: float, dphi: float, acc_model: float) -> float:
        """Feed the measured phi' and the model's phi'' (bias excluded) at time t."""
        if self._prev is not None:
            t_prev, dphi_prev, acc_prev = self._prev
            dt = t - t_prev
            if 0.0 < dt <= self.max_gap:
                predicted = dphi_prev + dt * (0.5 * (acc_prev + acc_model) + self.d)
                gain = min(1.0, dt / self.time_constant)
                self.d += gain / dt * (dphi - predicted)
        self._prev = (t, dphi, acc_model)
        return self.d
