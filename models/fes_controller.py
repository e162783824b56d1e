"""[FES] stimulation controller: IOFL + MPC or pole placement, with an optional observer.

docs/physics.md §3: the linearising law (iofl) turns the simplified knee-muscle model into y''' = v;
MPC (eqs. 19-20, mpc.ChainMpc) or pole placement (eqs. 16-18) chooses v; alpha = the linearising
input clipped to [0, 1]; the pulse width inverts the recruitment curve. Fail-safe: any invalid
input gives alpha = 0, pulse width 0 and fault = True.

By default this is [FES]'s law exactly. ``offset_free=True`` adds a labelled extension (an
estimated acceleration bias, parameters.FES_OFFSET_FREE). ``FesCommand.alpha_command`` is the
linearising input before the [0, 1] limit, so a criterion can see what the limit hides.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from kneecosim.models.demar import pulse_width_for
from kneecosim.models.iofl import SimplifiedCoefficients, lie_derivatives
from kneecosim.models.mpc import ChainMpc
from kneecosim.models.observer import AccelerationBiasEstimator, KneeMuscleEkf
from kneecosim.models.parameters import (
    DEFAULT_DEMAR,
    DEFAULT_FES_SAFETY,
    DEFAULT_GEOMETRY,
    DEFAULT_MPC,
    DEFAULT_OBSERVER,
    DEFAULT_POLE_PLACEMENT,
    DEFAULT_STIMULATION,
    FES_BIAS_TIME_CONSTANT,
    FES_HEALTHY,
    FES_OFFSET_FREE,
    DemarParams,
    FesSafetyLimits,
    KneeParams,
    MpcParams,
    ObserverParams,
    PolePlacementParams,
    QuadricepsGeometry,
    StimulationParams,
)
from kneecosim.models.pole_placement import pole_placement_gains, pole_placement_v

CONTROL_MODES = ("mpc", "pole_placement")
# Longest interval the observer integrates in one call (s): a stalled caller must not make
# it extrapolate for ages (chosen: 10 controller periods).
MAX_OBSERVER_DT = 0.1


@dataclass(frozen=True)
class FesCommand:
    """Controller output: recruitment alpha in [0, 1], pulse width (s) in [0, pw_max], the
    linearised input v (rad/s^3), the MPC solve time (s, 0 for pole placement), fault flag,
    and alpha_command: the linearising input (v - L_f^3 h)/(L_g L_f^2 h) before the limit."""

    alpha: float
    pulse_width: float
    v: float
    solve_time: float
    fault: bool
    alpha_command: float = 0.0


_SAFE = FesCommand(alpha=0.0, pulse_width=0.0, v=0.0, solve_time=0.0, fault=True)


class FesControlLaw:
    """IOFL + (MPC | pole placement) on the controller's MODEL of knee and muscle."""

    def __init__(
        self,
        mode: str = "mpc",
        use_observer: bool = False,
        knee: KneeParams = FES_HEALTHY,
        demar: DemarParams = DEFAULT_DEMAR,
        geom: QuadricepsGeometry = DEFAULT_GEOMETRY,
        stim: StimulationParams = DEFAULT_STIMULATION,
        mpc: MpcParams = DEFAULT_MPC,
        pp: PolePlacementParams = DEFAULT_POLE_PLACEMENT,
        observer: ObserverParams = DEFAULT_OBSERVER,
        limits: FesSafetyLimits = DEFAULT_FES_SAFETY,
        offset_free: bool = FES_OFFSET_FREE,
        bias_time_constant: float = FES_BIAS_TIME_CONSTANT,
    ) -> None:
        if mode not in CONTROL_MODES:
            raise ValueError(
                f"unknown FES control mode {mode!r}; valid: {', '.join(CONTROL_MODES)}"
            )
        self.mode = mode
        self.use_observer = bool(use_observer)
        self.stim = stim
        self.limits = limits
        self.coeffs = SimplifiedCoefficients.from_params(knee, demar, geom)
        c = self.coeffs
        v_scale = mpc.v_scale if mpc.v_scale is not None else abs(c.a6 * c.a5)
        self.mpc = ChainMpc(v_scale, mpc) if mode == "mpc" else None
        self.gains = pole_placement_gains(pp.poles)
        #: the labelled extension (parameters.FES_OFFSET_FREE): False is [FES]'s law exactly
        self.offset_free = bool(offset_free)
        if self.offset_free:
            observer = replace(observer, estimate_disturbance=True)
        self.observer = KneeMuscleEkf(c, observer) if self.use_observer else None
        # Offset-free term in the true-state mode (the observer mode estimates it as a state).
        self.bias_estimator = (
            AccelerationBiasEstimator(bias_time_constant)
            if self.offset_free and not self.use_observer
            else None
        )
        self.reset(math.pi / 2)

    # --- state --------------------------------------------------------------------------
    def reset(self, phi0: float, dphi0: float = 0.0, Kc0: float = 0.0, Fc0: float = 0.0) -> None:
        """Start from the given (estimated) state; no stimulation applied yet."""
        self._alpha = 0.0
        self._t_prev: float | None = None
        if self.mpc is not None:
            self.mpc.reset()
        if self.observer is not None:
            self.observer.reset(phi0, dphi0, Kc0, Fc0)
        if self.bias_estimator is not None:
            self.bias_estimator.reset()

    def get_state(self) -> dict[str, object]:
        """Everything the next update depends on (MPC warm start, observer, last alpha)."""
        return {
            "alpha": self._alpha,
            "t_prev": self._t_prev,
            "mpc": self.mpc.get_state() if self.mpc is not None else None,
            "observer": self.observer.get_state() if self.observer is not None else None,
            "bias": (self.bias_estimator.get_state() if self.bias_estimator is not None else None),
        }

    def set_state(self, state: dict[str, object]) -> None:
        self._alpha = float(state["alpha"])  # type: ignore[arg-type]
        t_prev = state["t_prev"]
        self._t_prev = None if t_prev is None else float(t_prev)  # type: ignore[arg-type]
        if self.mpc is not None and state["mpc"] is not None:
            self.mpc.set_state(state["mpc"])  # type: ignore[arg-type]
        if self.observer is not None and state["observer"] is not None:
            self.observer.set_state(state["observer"])  # type: ignore[arg-type]
        if self.bias_estimator is not None and state["bias"] is not None:
            self.bias_estimator.set_state(state["bias"])  # type: ignore[arg-type]

    @property
    def estimate(self) -> tuple[float, float, float, float] | None:
        """Observer estimate (Kc, Fc, phi, phi'), or None without observer."""
        return self.observer.state if self.observer is not None else None

    # --- control ------------------------------------------------------------------------
    def _valid(
        self, phi: float, dphi: float, Kc: float, Fc: float, ref: tuple[float, float, float, float]
    ) -> bool:
        lim = self.limits
        if not (lim.phi_range[0] <= phi <= lim.phi_range[1]):  # False for NaN
            return False
        if not all(abs(r) <= lim.reference_max for r in ref):
            return False
        if self.use_observer:
            return True
        return (
            abs(dphi) <= lim.dphi_max
            and lim.Kc_range[0] <= Kc <= lim.Kc_range[1]
            and lim.Fc_range[0] <= Fc <= lim.Fc_range[1]
        )

    def update(
        self,
        t: float,
        phi: float,
        dphi: float,
        Kc: float,
        Fc: float,
        yd: float,
        dyd: float,
        ddyd: float,
        dddyd: float,
    ) -> FesCommand:
        """One control period at time t. With the observer only phi is read.

        Returns alpha in [0, 1] and pulse width in [0, pw_max] whatever the inputs; invalid
        inputs (NaN, inf, outside FesSafetyLimits) give the zero command with fault = True.
        """
        ref = (yd, dyd, ddyd, dddyd)
        try:
            ok = math.isfinite(t) and self._valid(phi, dphi, Kc, Fc, ref)
        except TypeError:
            ok = False
        dt = 0.0
        first = self._t_prev is None
        if math.isfinite(t):
            if self._t_prev is not None:
                dt = min(MAX_OBSERVER_DT, max(0.0, t - self._t_prev))
            self._t_prev = t
        obs = self.observer
        if obs is not None:
            if first and ok:  # a real controller's model starts from its first measurement
                obs.reset(phi)
            obs.predict(dt, self._alpha)  # over the last interval, with what was applied
            if ok:
                obs.correct(phi)
            x = obs.state
            if not all(math.isfinite(v) for v in x):  # diverged: restart from the measurement
                obs.reset(phi if ok else math.pi / 2)
                x = obs.state
            bias = obs.disturbance
        else:
            x = (Kc, Fc, phi, dphi)
            bias = 0.0
        if not ok:
            self._alpha = 0.0
            return _SAFE
        if self.bias_estimator is not None:
            bias = self.bias_estimator.update(t, dphi, lie_derivatives(x, self.coeffs)[1])
        cmd = self._control(x, bias, ref)
        self._alpha = cmd.alpha
        return cmd

    def _control(
        self,
        x: tuple[float, float, float, float],
        bias: float,
        ref: tuple[float, float, float, float],
    ) -> FesCommand:
        c = self.coeffs
        # Model with the bias: f4 -> f4 + d, so L_f^2 h -> L_f^2 h + d, L_f^3 h -> + a8 d.
        _, lf2, lf3, lglf2 = lie_derivatives(x, c)
        y2 = lf2 + bias
        lf3 += c.a8 * bias
        v_lo, v_hi = lf3 + lglf2, lf3  # iofl.v_bounds with the bias (L_g L_f^2 h < 0)
        solve_time = 0.0
        if self.mpc is not None:
            sol = self.mpc.solve((x[2], x[3], y2), v_lo, v_hi, ref)
            v, solve_time = sol.v, sol.solve_time
        else:
            yd, dyd, ddyd, dddyd = ref
            v = pole_placement_v(x[2] - yd, x[3] - dyd, y2 - ddyd, dddyd, self.gains)
        command = (v - lf3) / lglf2 if math.isfinite(v) else 0.0
        if not math.isfinite(command):
            return _SAFE
        alpha = min(1.0, max(0.0, command))
        return FesCommand(
            alpha=alpha,
            pulse_width=pulse_width_for(alpha, self.stim),
            v=v,
            solve_time=solve_time,
            fault=False,
            alpha_command=command,
        )
