"""Plain-Python monolithic simulation of the [FES] closed loop (no FMI).

Same blocks as the co-simulation: reference -> FesControlLaw (every Ts, zero-order hold) ->
DemarMuscle (1 ms) -> knee (models.knee.integrate, 1 ms), in this Gauss-Seidel order within each
1 ms macro step: the knee integrates [t, t+h] with the muscle torque reached at t+h held.
Used for tuning, for the tests and as the benchmark's "same models in one plain loop".
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from kneecosim.models import knee as knee_model
from kneecosim.models.demar import DemarMuscle
from kneecosim.models.fes_controller import FesControlLaw
from kneecosim.models.parameters import (
    DEFAULT_DEMAR,
    DEFAULT_GEOMETRY,
    DEFAULT_MPC,
    DEFAULT_OBSERVER,
    DEFAULT_POLE_PLACEMENT,
    DEFAULT_STIMULATION,
    FES_HEALTHY,
    DemarParams,
    KneeParams,
    MpcParams,
    ObserverParams,
    PolePlacementParams,
    QuadricepsGeometry,
    StimulationParams,
)
from kneecosim.models.reference import Reference


def simulate_fes(
    duration: float = 10.0,
    reference: Reference | None = None,
    mode: str = "mpc",
    use_observer: bool = False,
    muscle_model: str = "full",
    plant_knee: KneeParams = FES_HEALTHY,
    controller_knee: KneeParams | None = None,
    phi0: float = math.pi / 2,
    dphi0: float = 0.0,
    tau_disturbance: Callable[[float], float] | None = None,
    h: float = 1e-3,
    demar: DemarParams = DEFAULT_DEMAR,
    geom: QuadricepsGeometry = DEFAULT_GEOMETRY,
    stim: StimulationParams = DEFAULT_STIMULATION,
    mpc: MpcParams = DEFAULT_MPC,
    pp: PolePlacementParams = DEFAULT_POLE_PLACEMENT,
    observer: ObserverParams = DEFAULT_OBSERVER,
    angle_noise_std: float = 0.0,
    seed: int = 0,
    offset_free: bool = False,
) -> dict[str, np.ndarray]:
    """Simulate ``duration`` s of the closed loop; returns arrays sampled every h (at t_k,
    before the step): t, phi, dphi, alpha, pulse_width, Kc, Fc, phi_ref, v, solve_time, fault,
    tau_disturbance.

    ``controller_knee`` is the controller's model (default: the plant's). ``tau_disturbance(t)``
    is an extension-positive torque on the knee (a flexion disturbance is negative).
    ``angle_noise_std`` (rad) adds white noise to the angle the controller reads.
    """
    reference = reference if reference is not None else Reference()
    ctrl = FesControlLaw(
        mode=mode,
        use_observer=use_observer,
        knee=controller_knee if controller_knee is not None else plant_knee,
        demar=demar,
        geom=geom,
        stim=stim,
        mpc=mpc,
        pp=pp,
        observer=observer,
        offset_free=offset_free,
    )
    ctrl.reset(phi0, dphi0)
    muscle = DemarMuscle(muscle_model, demar, geom, stim)
    n = int(round(duration / h))
    every = max(1, int(round(mpc.Ts / h)))
    rng = np.random.default_rng(seed) if angle_noise_std > 0.0 else None
    cols = (
        "t",
        "phi",
        "dphi",
        "alpha",
        "pulse_width",
        "Kc",
        "Fc",
        "phi_ref",
        "v",
        "solve_time",
        "fault",
        "tau_disturbance",
        "alpha_command",
    )
    rec: dict[str, list[float]] = {k: [0.0] * n for k in cols}
    phi, dphi = phi0, dphi0
    alpha = pw = v = st = command = 0.0
    fault = 0.0
    for k in range(n):
        t = k * h
        yd, dyd, ddyd, dddyd = reference.evaluate(t)
        if k % every == 0:
            phi_meas = phi + float(rng.normal(0.0, angle_noise_std)) if rng is not None else phi
            cmd = ctrl.update(t, phi_meas, dphi, muscle.Kc, muscle.Fc, yd, dyd, ddyd, dddyd)
            alpha, pw, v, st, fault = (
                cmd.alpha,
                cmd.pulse_width,
                cmd.v,
                cmd.solve_time,
                float(cmd.fault),
            )
            command = cmd.alpha_command
        tau_d = tau_disturbance(t) if tau_disturbance is not None else 0.0
        rec["t"][k] = t
        rec["phi"][k] = phi
        rec["dphi"][k] = dphi
        rec["alpha"][k] = alpha
        rec["pulse_width"][k] = pw
        rec["Kc"][k] = muscle.Kc
        rec["Fc"][k] = muscle.Fc
        rec["phi_ref"][k] = yd
        rec["v"][k] = v
        rec["solve_time"][k] = st if k % every == 0 else 0.0
        rec["fault"][k] = fault
        rec["tau_disturbance"][k] = tau_d
        rec["alpha_command"][k] = command
        muscle.step(t, h, pw, phi, dphi)
        phi, dphi = knee_model.integrate(plant_knee, phi, dphi, muscle.torque + tau_d, h)
    return {k: np.asarray(v_) for k, v_ in rec.items()}


def timing_statistics(**kwargs: object) -> dict[str, float]:
    """Run ``simulate_fes(**kwargs)`` (default: the MPC step scenario) and report the MPC solve
    time (median, p99, max, s; the whole ChainMpc.solve call) and the loop's wall time per
    simulated second. A measurement tool, not a test (speed is never asserted)."""
    import time

    kwargs.setdefault("mode", "mpc")
    t0 = time.perf_counter()
    r = simulate_fes(**kwargs)  # type: ignore[arg-type]
    wall = time.perf_counter() - t0
    st = r["solve_time"][r["solve_time"] > 0.0]
    out = {"wall_per_simulated_s": wall / float(r["t"][-1] + (r["t"][1] - r["t"][0]))}
    if len(st):
        out.update(
            solve_median=float(np.median(st)),
            solve_p99=float(np.percentile(st, 99)),
            solve_max=float(st.max()),
            n_solves=float(len(st)),
        )
    return out


if __name__ == "__main__":  # python -m kneecosim.models.fes_closed_loop
    for label, kw in [
        ("MPC, true states", {}),
        ("MPC, observer", {"use_observer": True}),
        ("PP, true states", {"mode": "pole_placement"}),
    ]:
        stats = timing_statistics(**kw)
        print(
            label,
            {
                k: (f"{v * 1e6:.1f} us" if k.startswith("solve") else f"{v:.4g}")
                for k, v in stats.items()
            },
        )
