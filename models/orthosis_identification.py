"""[AAN] III.A step I (docs/physics.md §6): K, tau_g from static holds (eq. 20), J, B from a chirp
(eq. 21); the protocol that produces such a record; inverse dynamics of the knee plant.

Angles are knee flexion phi (rad, docs/physics.md §0); torques are extension-positive.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from kneecosim.models.filtering import filtered_kinematics, sample_rate, zero_lag_lowpass
from kneecosim.models.fit_statistics import LinearFit, hac_lags, linear_least_squares
from kneecosim.models.parameters import DEFAULT_IDENTIFICATION, IdentificationSettings


@dataclass(frozen=True)
class StaticHold:
    """One static hold: mean angle and torque over its settled part."""

    t_start: float
    t_end: float
    phi: float
    tau_e: float


@dataclass(frozen=True)
class OrthosisResult:
    """[AAN] step I: K (and tau_g) from static holds (eq. 20), J and B from the motion (eq. 21)."""

    J: float
    B: float
    K: float
    tau_g: float
    phi_r: float
    tau_g_identified: bool
    holds: tuple[StaticHold, ...]
    static_fit: LinearFit
    dynamic_fit: LinearFit


@dataclass(frozen=True)
class StepIProtocol:
    """[AAN] III.A step I desired movement: static holds every 15 deg (phi 80 -> 5 deg, i.e.
    [AAN]'s theta -80..-5 deg), then a linear chirp 0.01 -> 0.3 Hz ([AAN]: "frequencies between
    0.01 Hz and 0.3 Hz"). Hold and move durations, chirp centre and amplitude are chosen.

    Calling it gives (phi_d, phi_d', phi_d'') at t; the chirp phi_d = mid - amp cos(psi(t)),
    psi = 2 pi (f0 t + (f1 - f0) t^2 / (2 T)), starts at the last hold with zero velocity.
    """

    hold_angles_deg: tuple[float, ...] = (80.0, 65.0, 50.0, 35.0, 20.0, 5.0)
    hold_duration: float = 3.0  # s
    move_duration: float = 1.5  # s (reference.smooth_reference between holds)
    chirp_f0: float = 0.01  # Hz
    chirp_f1: float = 0.3  # Hz
    chirp_duration: float = 60.0  # s
    chirp_mid_deg: float = 40.0
    chirp_amplitude_deg: float = 35.0

    @property
    def chirp_start(self) -> float:
        n = len(self.hold_angles_deg)
        return n * self.hold_duration + (n - 1) * self.move_duration

    @property
    def duration(self) -> float:
        return self.chirp_start + self.chirp_duration

    def __call__(self, t: float) -> tuple[float, float, float]:
        from kneecosim.models.reference import smooth_reference

        angles = [math.radians(a) for a in self.hold_angles_deg]
        if t < self.chirp_start:
            period = self.hold_duration + self.move_duration
            k = min(int(t // period), len(angles) - 1)
            t_move = k * period + self.hold_duration
            if k == len(angles) - 1 or t < t_move:
                return angles[k], 0.0, 0.0
            y, dy, ddy, _ = smooth_reference(
                t, angles[k], angles[k + 1], t_move, self.move_duration
            )
            return y, dy, ddy
        tc = min(t - self.chirp_start, self.chirp_duration)
        rate = (self.chirp_f1 - self.chirp_f0) / self.chirp_duration
        psi = 2.0 * math.pi * (self.chirp_f0 * tc + 0.5 * rate * tc * tc)
        dpsi = 2.0 * math.pi * (self.chirp_f0 + rate * tc)
        ddpsi = 2.0 * math.pi * rate
        mid, amp = math.radians(self.chirp_mid_deg), math.radians(self.chirp_amplitude_deg)
        c, s_ = math.cos(psi), math.sin(psi)
        return mid - amp * c, amp * s_ * dpsi, amp * (c * dpsi * dpsi + s_ * ddpsi)


def find_static_holds(
    time: np.ndarray, dphi_f: np.ndarray, still_speed: float, min_duration: float, trim: float
) -> list[tuple[int, int]]:
    """Index ranges [i0, i1) where |phi'| < still_speed for at least min_duration s, each
    shortened by ``trim`` s at both ends (filter transients)."""
    still = np.abs(dphi_f) < still_speed
    edges = np.diff(np.r_[0, still.astype(int), 0])
    starts, stops = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    fs = 1.0 / float(np.median(np.diff(time)))
    k = int(round(trim * fs))
    holds = []
    for i0, i1 in zip(starts, stops):
        if time[i1 - 1] - time[i0] >= min_duration and i1 - i0 > 2 * k + 2:
            holds.append((int(i0 + k), int(i1 - k)))
    return holds


def identify_static(
    holds: Sequence[StaticHold], phi_r: float, tau_g: float | None = None
) -> LinearFit:
    """[AAN] eq. (20) in phi (docs/physics.md §0): tau_e = tau_g cos(phi) - K (phi - phi_r) at rest.

    With ``tau_g`` None both tau_g and K are fitted (needs >= 3 holds at different angles);
    otherwise K alone (>= 2 holds).
    """
    phi = np.array([h.phi for h in holds])
    tau = np.array([h.tau_e for h in holds])
    if tau_g is None:
        return linear_least_squares(
            np.column_stack((np.cos(phi), -(phi - phi_r))), tau, ("tau_g", "K")
        )
    return linear_least_squares((-(phi - phi_r))[:, None], tau - tau_g * np.cos(phi), ("K",))


def identify_orthosis(
    time: np.ndarray,
    phi: np.ndarray,
    tau_e: np.ndarray,
    phi_r: float = math.pi / 2,
    tau_g: float | None = None,
    settings: IdentificationSettings = DEFAULT_IDENTIFICATION,
) -> OrthosisResult:
    """[AAN] III.A step I, docs/physics.md §6, on one record of angle and orthosis motor torque.

    Static holds (still for >= ``settings.hold_min_duration``) give K and, unless ``tau_g`` is
    given (e.g. from De Leva + the orthosis' own mass), tau_g too (eq. 20). The moving part
    gives J and B by linear least squares on eq. (21),
    J phi'' + B phi' = tau_g cos(phi) - K (phi - phi_r) - tau_e, every term through the same
    zero-lag 3 Hz filter ([AAN] III.B).
    """
    t = np.asarray(time, dtype=float)
    phi = np.asarray(phi, dtype=float)
    tau_e = np.asarray(tau_e, dtype=float)
    fs = sample_rate(t)
    fc, order = settings.orthosis_cutoff, settings.filter_order
    phi_f, dphi, ddphi = filtered_kinematics(phi, fs, fc, order)
    tau_f = zero_lag_lowpass(tau_e, fs, fc, order)
    ranges = find_static_holds(
        t, dphi, settings.hold_still_speed, settings.hold_min_duration, settings.hold_trim
    )
    holds = tuple(
        StaticHold(
            float(t[i0]), float(t[i1 - 1]), float(np.mean(phi[i0:i1])), float(np.mean(tau_e[i0:i1]))
        )
        for i0, i1 in ranges
    )
    need = 3 if tau_g is None else 2
    angles = {round(math.degrees(h.phi)) for h in holds}
    if len(angles) < need:
        raise ValueError(
            f"found {len(holds)} static hold(s) at {len(angles)} distinct angle(s); eq. (20) "
            f"needs holds at >= {need} angles (still for >= {settings.hold_min_duration} s)"
        )
    static = identify_static(holds, phi_r, tau_g)
    K = static.value("K")
    tau_g_value = static.value("tau_g") if tau_g is None else float(tau_g)
    edge = int(round(settings.filter_edge * fs / fc))
    moving = np.ones(len(t), dtype=bool)
    moving[:edge] = moving[-edge:] = False
    for i0, i1 in ranges:
        moving[i0:i1] = False
    if np.count_nonzero(moving) < 20:
        raise ValueError("no moving part (chirp) in the record for eq. (21)")
    cos_f = zero_lag_lowpass(np.cos(phi), fs, fc, order)
    rhs = tau_g_value * cos_f - K * (phi_f - phi_r) - tau_f
    A = np.column_stack((ddphi[moving], dphi[moving]))
    dynamic = linear_least_squares(A, rhs[moving], ("J", "B"), hac_lags(fs, fc, settings))
    return OrthosisResult(
        dynamic.value("J"),
        dynamic.value("B"),
        K,
        tau_g_value,
        phi_r,
        tau_g is None,
        holds,
        static,
        dynamic,
    )


def inverse_dynamics_torque(
    phi_f: np.ndarray,
    dphi: np.ndarray,
    ddphi: np.ndarray,
    J: float,
    B: float,
    K: float,
    tau_g: float,
    phi_r: float,
) -> np.ndarray:
    """Extension torque acting on the shank, docs/physics.md §1 solved for tau_ext:
    tau_ext = tau_g cos(phi) - K (phi - phi_r) - J phi'' - B phi'."""
    return tau_g * np.cos(phi_f) - K * (phi_f - phi_r) - J * ddphi - B * dphi
