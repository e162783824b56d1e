"""Plain-Python monolithic 1 kHz loop of the [AAN] orthosis chain, for tuning and tests.

Per sample k (t = k dt, zero-order hold over [t, t + dt]):
    wearer (true torque, raw EMG) -> estimator (tau_h, tau_hd) -> AanController (tau_e)
    -> knee.integrate(AAN_SUBJECT, tau_ext = tau_e + true wearer torque).
The controller gets the true knee angle and velocity ([AAN] differentiates the encoder
numerically; not modelled here). Before the run the estimator's EMG rest and MVC levels are
calibrated from 3 s recordings of the wearer at excitation 0 and 1 ([AAN] III: division by MVC).

Desired trajectory (chosen, [AAN] section IV uses a sinusoid): phi_d = mid + amp cos(2 pi t/T)
between 10 and 70 deg flexion, T = 5 s, starting at 70 deg with zero velocity (close to the
hanging rest, where the knee starts at rest).
Scenarios of [AAN] Fig. 5 and Fig. 6: ``assist_schedule``, ``resist_schedule``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from kneecosim.models.aan import AanController
from kneecosim.models.emg import calibrate_levels
from kneecosim.models.emg_estimator import AAN_CHANNEL_MAP, EmgTorqueEstimator
from kneecosim.models.geometry import SEATED, KneeMuscleGeometry
from kneecosim.models.knee import integrate
from kneecosim.models.parameters import (
    AAN_IDENTIFIED,
    AAN_LITERATURE,
    AAN_SUBJECT,
    AAN_TAU_MAX,
    DEFAULT_AAN_GAINS,
    AanGains,
    HillMuscleParams,
    KneeParams,
)
from kneecosim.models.wearer import (
    AAN_EMG_CHANNELS,
    IntentionWindow,
    SimulatedWearer,
    contribute,
    passive,
    resist,
)


@dataclass(frozen=True)
class SinusoidTrajectory:
    """phi_d(t) = mid + amp cos(2 pi t / period), mid/amp from [phi_min, phi_max] (rad)."""

    phi_min: float = math.radians(10.0)
    phi_max: float = math.radians(70.0)
    period: float = 5.0

    def __call__(self, t: float) -> tuple[float, float, float]:
        mid = 0.5 * (self.phi_max + self.phi_min)
        amp = 0.5 * (self.phi_max - self.phi_min)
        w = 2.0 * math.pi / self.period
        c, s = math.cos(w * t), math.sin(w * t)
        return mid + amp * c, -amp * w * s, -amp * w * w * c


def assist_schedule(
    strong_share: float = 0.85, weak_share: float = 0.4
) -> tuple[IntentionWindow, ...]:
    """[AAN] Fig. 5: passive 0-12 s, strong effort 12-24 s, passive 25-32 s, weaker 32-49 s.

    Shares chosen so the wearer's peaks (~20 and ~9.5 N m on this trajectory) are of the
    order of the paper's 17 and 9.5 N m.
    """
    return (
        passive(0.0, 12.0),
        contribute(12.0, 24.0, share=strong_share),
        passive(24.0, 32.0),
        contribute(32.0, 49.0, share=weak_share),
    )


def resist_schedule() -> tuple[IntentionWindow, ...]:
    """[AAN] Fig. 6: +18 N m against flexion 4.5-7.5 s, -10 N m against extension 14-16.5 s,
    -5 N m 20.5-22.5 s (torques extension-positive)."""
    return (
        resist(4.5, 7.5, 18.0),
        resist(14.0, 16.5, -10.0),
        resist(20.5, 22.5, -5.0),
    )


@dataclass
class AanLoopResult:
    """Time series of one run (angles rad, torques N m extension-positive)."""

    t: np.ndarray
    phi: np.ndarray
    dphi: np.ndarray
    phi_d: np.ndarray
    tau_e: np.ndarray  # orthosis torque
    tau_wearer: np.ndarray  # true wearer muscle torque (incl. passive damping)
    tau_wearer_damping: np.ndarray
    tau_h: np.ndarray  # estimator's torque
    tau_hd: np.ndarray  # estimator's damping part
    intended: np.ndarray  # wearer's intended active torque
    lam: np.ndarray
    s: np.ndarray
    fault: np.ndarray
    emg: np.ndarray  # (N, channels) raw EMG, mV


def run_aan_closed_loop(
    duration: float,
    schedule: Sequence[IntentionWindow] = (),
    *,
    dt: float = 1e-3,
    knee: KneeParams = AAN_SUBJECT,
    wearer_params: HillMuscleParams = AAN_LITERATURE,
    estimator_params: HillMuscleParams = AAN_IDENTIFIED,
    geometry: KneeMuscleGeometry = SEATED,
    trajectory: SinusoidTrajectory | None = None,
    gains: AanGains = DEFAULT_AAN_GAINS,
    tau_max: float = AAN_TAU_MAX,
    seed: int = 0,
    phi0: float | None = None,
    dphi0: float = 0.0,
) -> AanLoopResult:
    """Run the loop for ``duration`` s; the knee starts at phi0 (default phi_d(0)), at rest."""
    traj = trajectory or SinusoidTrajectory()
    wearer = SimulatedWearer(
        schedule, traj, knee, wearer_params, geometry, AAN_EMG_CHANNELS, fs=1.0 / dt, seed=seed
    )
    rest, mvc = calibrate_levels(wearer.record(0.0, 3.0), wearer.record(1.0, 3.0, seed + 2))
    estimator = EmgTorqueEstimator(estimator_params, geometry, AAN_CHANNEL_MAP, mvc=mvc, rest=rest)
    controller = AanController(knee, gains, tau_max)
    n = int(round(duration / dt))
    phi = traj(0.0)[0] if phi0 is None else phi0
    dphi = dphi0
    cols = {
        k: [0.0] * n
        for k in (
            "phi",
            "dphi",
            "phi_d",
            "tau_e",
            "tau_w",
            "tau_wd",
            "tau_h",
            "tau_hd",
            "intended",
            "lam",
            "s",
        )
    }
    faults = [False] * n
    emg_rows = []
    for k in range(n):
        t = k * dt
        phi_d, dphi_d, ddphi_d = traj(t)
        tau_w, tau_wd, emg = wearer.step(t, dt, phi, dphi)
        tau_h, tau_hd, _ = estimator.update(dt, emg, phi, dphi)
        tau_e, lam, s, fault = controller.update(
            t, dt, phi, dphi, phi_d, dphi_d, ddphi_d, tau_h, tau_hd
        )
        row = (phi, dphi, phi_d, tau_e, tau_w, tau_wd, tau_h, tau_hd, wearer.intended_last, lam, s)
        for key, value in zip(cols, row, strict=True):
            cols[key][k] = value
        faults[k] = fault
        emg_rows.append(emg)
        phi, dphi = integrate(knee, phi, dphi, tau_e + tau_w, dt)
    return AanLoopResult(
        t=np.arange(n) * dt,
        phi=np.array(cols["phi"]),
        dphi=np.array(cols["dphi"]),
        phi_d=np.array(cols["phi_d"]),
        tau_e=np.array(cols["tau_e"]),
        tau_wearer=np.array(cols["tau_w"]),
        tau_wearer_damping=np.array(cols["tau_wd"]),
        tau_h=np.array(cols["tau_h"]),
        tau_hd=np.array(cols["tau_hd"]),
        intended=np.array(cols["intended"]),
        lam=np.array(cols["lam"]),
        s=np.array(cols["s"]),
        fault=np.array(faults),
        emg=np.array(emg_rows),
    )
