"""Assistance-as-needed passivity-based orthosis control, [AAN] eqs. (10)-(11), docs/physics.md §5.

Written in [AAN]'s own angle theta (extension positive) and converted with docs/physics.md §0:
theta = -phi, theta_r = -phi_r. Torques need no conversion: [AAN]'s tau_e, tau_h act along
+theta, i.e. they are extension-positive like the plant's ``tau_ext``.

    e = theta - theta_d,  s = e' + lambda e
    lambda = lambda0 (1 + K1 |e|) / (1 + K2 |tau_h - tau_hd|)                     (11)
    tau_e = J (theta_d'' - d(lambda e)/dt) + B (theta_d' - lambda e) + dE_p/dtheta
            - Kd s - tau_h                                                         (10)
    dE_p/dtheta = K (theta - theta_r) + tau_g cos(theta)     ([AAN] eq. 3, theta_r = -pi/2)

d(lambda e)/dt = lambda' e + lambda e' with lambda' analytic:
    lambda' = lambda0 (K1 sign(e) e' D - N K2 d|Delta|/dt) / D^2,  N = 1 + K1|e|, D = 1 + K2|Delta|
where d|Delta|/dt (Delta = tau_h - tau_hd) is a first-order filtered backward difference
(time constant ``AanGains.tau_derivative``; 0 on the first sample after start or a fault).
With the exact model and no limit, the plant then obeys J s' = -(B + Kd) s ([AAN] eq. 14).
The output is clipped to +-tau_max. Any non-finite input, or dt <= 0, gives tau_e = 0 and
fault = True (and a non-finite result from absurd but finite inputs does too).
"""

from __future__ import annotations

import math
from typing import Any

from kneecosim.models.parameters import (
    AAN_SUBJECT,
    AAN_TAU_MAX,
    DEFAULT_AAN_GAINS,
    AanGains,
    KneeParams,
)


def aan_lambda(e: float, tau_h: float, tau_hd: float, gains: AanGains = DEFAULT_AAN_GAINS) -> float:
    """[AAN] eq. (11): lambda0 (1 + K1 |e|) / (1 + K2 |tau_h - tau_hd|), e in rad, torques N m."""
    return gains.lambda0 * (1.0 + gains.K1 * abs(e)) / (1.0 + gains.K2 * abs(tau_h - tau_hd))


def potential_gradient_theta(knee: KneeParams, theta: float) -> float:
    """dE_p/dtheta = K (theta - theta_r) + tau_g sin(theta - theta_r), theta_r = -phi_r."""
    theta_r = -knee.phi_r
    return knee.K * (theta - theta_r) + knee.tau_g * math.sin(theta - theta_r)


class AanController:
    """Stateful [AAN] controller; ``update`` is called once per control period (1 kHz)."""

    def __init__(
        self,
        knee: KneeParams = AAN_SUBJECT,
        gains: AanGains = DEFAULT_AAN_GAINS,
        tau_max: float = AAN_TAU_MAX,
    ) -> None:
        if not tau_max > 0.0:
            raise ValueError("tau_max must be positive")
        self.knee = knee
        self.gains = gains
        self.tau_max = float(tau_max)
        self.reset()

    def reset(self) -> None:
        self._prev_abs_delta = 0.0
        self._d_abs_delta = 0.0
        self._primed = False
        self.fault_count = 0
        self.last_command = 0.0

    def get_state(self) -> dict[str, Any]:
        return {
            "prev_abs_delta": self._prev_abs_delta,
            "d_abs_delta": self._d_abs_delta,
            "primed": self._primed,
            "fault_count": self.fault_count,
            "last_command": self.last_command,
        }

    def set_state(self, state: dict[str, Any]) -> None:
        self._prev_abs_delta = float(state["prev_abs_delta"])
        self._d_abs_delta = float(state["d_abs_delta"])
        self._primed = bool(state["primed"])
        self.fault_count = int(state["fault_count"])
        self.last_command = float(state.get("last_command", 0.0))

    def _fault(self) -> tuple[float, float, float, bool]:
        self.last_command = 0.0
        self._primed = False
        self._d_abs_delta = 0.0
        self.fault_count += 1
        return 0.0, self.gains.lambda0, 0.0, True

    def update(
        self,
        t: float,
        dt: float,
        phi: float,
        dphi: float,
        phi_d: float,
        dphi_d: float,
        ddphi_d: float,
        tau_h: float,
        tau_hd: float,
    ) -> tuple[float, float, float, bool]:
        """Inputs in this project's phi convention (rad, rad/s, rad/s^2; torques N m).

        Returns (tau_e extension-positive N m, lambda 1/s, s in [AAN]'s theta convention
        rad/s, fault). ``t`` is informational only (the law is time-invariant given inputs).
        """
        g = self.gains
        k = self.knee
        inputs = (dt, phi, dphi, phi_d, dphi_d, ddphi_d, tau_h, tau_hd)
        if not all(math.isfinite(v) for v in inputs) or dt <= 0.0:
            return self._fault()
        # docs/physics.md §0: theta = -phi.
        theta, dtheta = -phi, -dphi
        theta_d, dtheta_d, ddtheta_d = -phi_d, -dphi_d, -ddphi_d
        e = theta - theta_d
        de = dtheta - dtheta_d
        abs_delta = abs(tau_h - tau_hd)
        if self._primed:
            raw = (abs_delta - self._prev_abs_delta) / dt
            self._d_abs_delta += dt / (g.tau_derivative + dt) * (raw - self._d_abs_delta)
        else:
            self._d_abs_delta = 0.0
            self._primed = True
        self._prev_abs_delta = abs_delta
        num = 1.0 + g.K1 * abs(e)
        den = 1.0 + g.K2 * abs_delta
        lam = g.lambda0 * num / den
        sign_e = 1.0 if e > 0.0 else (-1.0 if e < 0.0 else 0.0)
        dlam = g.lambda0 * (g.K1 * sign_e * de * den - num * g.K2 * self._d_abs_delta) / (den * den)
        s = de + lam * e
        d_lam_e = dlam * e + lam * de
        tau_e = (
            k.J * (ddtheta_d - d_lam_e)
            + k.B * (dtheta_d - lam * e)
            + potential_gradient_theta(k, theta)
            - g.Kd * s
            - tau_h
        )
        if not (math.isfinite(tau_e) and math.isfinite(lam) and math.isfinite(s)):
            return self._fault()
        self.last_command = tau_e  # before the motor limit: what a criterion can check
        tau_e = min(max(tau_e, -self.tau_max), self.tau_max)
        return tau_e, lam, s, False
