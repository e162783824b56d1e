"""[FES] experiments: the paper beside what our runs measured (speed shown, never marked)."""

from __future__ import annotations

import math
import statistics

import numpy as np

from kneecosim.tools.report.checks import Check, Row, fill_note, fmt
from kneecosim.tools.report.run import Results

DEG = 180.0 / math.pi


def _metrics(r: Results, run: str, case: str | None = None):
    """A run's (or case's) scenario metric by name; None when not measured."""
    return lambda name: r.metric(run, name, case)


#: speed is shown, never marked: it depends on the machine's load (bench/ measures it in CPU time)
SPEED_NOTE = (
    "informational, no PASS/FAIL: wall time depends on the machine's load; speed is measured in "
    "bench/ (CPU time, ratios side by side in one run)"
)

RIPPLE_WINDOW = (1.0, 4.0)  # s, where the full model's pulse ripple is estimated


def pulse_ripple(
    t: np.ndarray, force: np.ndarray, frequency: float, window: tuple[float, float]
) -> float | None:
    """Median peak-to-peak, per pulse period, of the force minus its one-period moving average
    (the slow swing removed, the pulse-rate ripple left), over ``window`` (s)."""
    mask = (t >= window[0]) & (t <= window[1])
    t, force = t[mask], force[mask]
    if t.size < 3:
        return None
    n = max(2, round(1.0 / (frequency * (t[1] - t[0]))))
    residual = (force - np.convolve(force, np.ones(n) / n, mode="same"))[n:-n]
    periods = residual[: residual.size // n * n].reshape(-1, n)
    if periods.size == 0:
        return None
    return float(np.median(periods.max(axis=1) - periods.min(axis=1)))


def _fes_models(r: Results) -> tuple[list[Row], list[Check]]:
    from kneecosim.models.parameters import DEFAULT_STIMULATION

    m = _metrics(r, "fes_models")
    data = r.data("fes_models")
    ripple = {}
    if data is not None:
        for model in ("full", "simplified"):
            ripple[model] = pulse_ripple(
                data["time"],
                data[f"muscle_{model}.force"],
                DEFAULT_STIMULATION.frequency,
                RIPPLE_WINDOW,
            )
    rows = [
        Row(
            "force of the two models",
            "Fig. 4(a): the simplified model fits the original well (no number)",
            None,
            "docs/physics.md §2: pulse-averaged force within about 5 %",
            "fes_models.*force*",
        ),
        Row(
            "knee angle of the two models",
            "Fig. 4(b): fits well (no number)",
            None,
            f"docs/physics.md §2: a few degrees; largest difference over the whole 4 s run "
            f"{fmt(m('max_angle_difference_deg'), 'deg')}",
            "fes_models.*angle*",
        ),
        Row(
            "force ripple of the original model",
            "oscillations reflecting the "
            "contraction-relaxation cycle at the 25 Hz pulse rate (no number)",
            f"pulse ripple (median peak to peak per pulse period, 1-4 s): original "
            f"{fmt(ripple.get('full'), 'N')}, simplified {fmt(ripple.get('simplified'), 'N')}",
            "the force minus its moving average over one pulse period; its size follows from "
            "the relaxation rate U_r = 1.33/s between pulses (docs/physics.md §2; parameters.py "
            "DEMAR_STRONG_RIPPLE is a faster-relaxing preset)",
            "fes_models.force_ripple*",
        ),
    ]
    return rows, []


def _fes_initial_offset(r: Results) -> tuple[list[Row], list[Check]]:
    rows = []
    result = r.runs.get("fes_initial_offset")
    for c in result.cases if result else []:
        m = _metrics(r, "fes_initial_offset", c.name)
        rows.append(
            Row(
                f"knee at 80 deg, set point at rest (90 deg): {c.label} [{c.law}]",
                "Fig. 12: the controller tracks the desired position with a shift of 10 deg "
                "from the rest position (no number; 2 s time axis)",
                f"initial offset {fmt(m('initial_offset_deg'), 'deg')}, removed to within 2 deg "
                f"after {fmt(m('offset_removal_time'), 's')}; after the 2 s set-point move: "
                f"settling {fmt(m('settling_time'), 's')}, final error "
                f"{fmt(m('final_error_deg'), 'deg')}",
                "",
                f"fes_initial_offset/{c.name}.*",
            )
        )
    return rows, []


def _fes_step(r: Results) -> tuple[list[Row], list[Check]]:
    mpc, pp = _metrics(r, "fes_step_mpc"), _metrics(r, "fes_step_pp")
    fast = _metrics(r, "fes_step_variants", "mpc_fast")
    axis = _metrics(r, "fes_step_variants", "parallel_axis")
    sat_mpc, sat_pp = mpc("alpha_saturated_time"), pp("alpha_saturated_time")
    checks: list[Check] = []  # the cross-run checks are fes_step.toml's [[report.comparisons]]
    data = r.data("fes_step_mpc")
    solve = None
    if data is not None and "controller.solve_time" in data:
        from kneecosim.tools.measure import mpc_solve_times

        samples = mpc_solve_times(data) * 1e3
        if samples.size:
            solve = (statistics.median(samples), float(np.percentile(samples, 99)), samples.size)
    run = r.case("fes_step_mpc")
    wall = run.loop_wall if run is not None and run.status == "ok" else None
    rows = [
        Row(
            "convergence",
            "MPC converges to 45 deg in a relatively minimal time; PP takes longer",
            f"settling time (2 deg band): MPC {fmt(mpc('settling_time'), 's')}, PP "
            f"{fmt(pp('settling_time'), 's')}",
            "the paper's discussion also says PP would beat MPC in overshoot and settling time "
            "without perturbations; its Fig. 14 shows MPC faster",
            "fes_step.*_faster",
        ),
        Row(
            "input saturation",
            "PP presents an input saturation during the transient; MPC's "
            "input shows a tolerable overshoot",
            f"time with alpha at 0 or 1 (2.01-4 s): PP {fmt(sat_pp, 's')}, MPC "
            f"{fmt(sat_mpc, 's')}; peak alpha PP {fmt(pp('peak_alpha'))}, MPC "
            f"{fmt(mpc('peak_alpha'))}",
            "saturation = alpha at 0 or 1 (an overshoot of alpha inside its bounds is not). PP "
            "saturates at alpha = 0: its command goes negative while braking (down to "
            f"{fmt(pp('alpha_command_min'))} before the limit). The contrast depends on MPC's "
            "tuning: with v_scale = 100 rad/s3 MPC settles faster "
            f"({fmt(fast('settling_time'), 's')}) but also sits at alpha = 0 for "
            f"{fmt(fast('alpha_saturated_time'), 's')} (case mpc_fast of fes_step_variants)",
            "fes_step.*saturat*",
        ),
        Row(
            "input bounds",
            "both keep alpha in [0, 1]",
            "alpha is clipped to [0, 1] before output, so this holds by construction; what can "
            "fail is MPC's command before the limit",
            "",
            "fes_step_*.alpha_command_out_of_range",
        ),
        Row(
            "shank inertia J: parallel-axis preset [extension]",
            "Table 3: I = 0.1682 kg m2 (below m l_c^2 = 0.185 kg m2, so about the centre of mass)",
            f"J about the knee (0.353 kg m2) in plant and controller: settling "
            f"{fmt(axis('settling_time'), 's')} (Table 3's J: {fmt(mpc('settling_time'), 's')}), "
            f"overshoot {fmt(axis('overshoot_deg'), 'deg')} ({fmt(mpc('overshoot_deg'), 'deg')}), "
            f"peak alpha {fmt(axis('peak_alpha'))} ({fmt(mpc('peak_alpha'))}), time with alpha at "
            f"0 or 1 {fmt(axis('alpha_saturated_time'), 's')} "
            f"({fmt(mpc('alpha_saturated_time'), 's')})",
            "what changes with the physically consistent inertia (docs/physics.md section 1; "
            "De Leva: 0.36 kg m2): the same law and tuning move twice the inertia",
            "fes_step_variants/parallel_axis.*",
        ),
        Row(
            "knee angle overshoot",
            "no number",
            f"MPC {fmt(mpc('overshoot_deg'), 'deg')}, PP {fmt(pp('overshoot_deg'), 'deg')}",
            "bound chosen for MPC: 3 deg",
            "fes_step_mpc/*.overshoot*",
        ),
        Row(
            "MPC optimisation time",
            "around 20 ms per sample (MATLAB MPC toolbox)",
            f"median {fmt(solve[0], 'ms')}, p99 {fmt(solve[1], 'ms')} over {solve[2]} solves "
            "(DAQP, condensed QP)"
            if solve
            else "not measured",
            SPEED_NOTE,
        ),
        Row(
            "real time",
            "not reported (Simulink, ode45)",
            f"master loop {fmt(wall, 's')} for 10 s simulated (real-time factor "
            f"{fmt(run.real_time_factor if run else None)})",
            SPEED_NOTE,
        ),
    ]
    return rows, checks


def _fes_observer(r: Results) -> tuple[list[Row], list[Check]]:
    obs, true = _metrics(r, "fes_step_observer"), _metrics(r, "fes_step_mpc")
    rows = [
        Row(
            "angle-only feedback",
            "section 5: in practice only the knee angle is measured; "
            "Kc, Fc and phi' must be estimated (no experiment in the paper)",
            f"settling time {fmt(obs('settling_time'), 's')} (true states "
            f"{fmt(true('settling_time'), 's')}), overshoot {fmt(obs('overshoot_deg'), 'deg')} "
            f"({fmt(true('overshoot_deg'), 'deg')}), final error "
            f"{fmt(obs('final_error_deg'), 'deg')} ({fmt(true('final_error_deg'), 'deg')})",
            "compared: the step response with estimated states against true states",
            "fes_observer.settling",
        ),
    ]
    return rows, []


def _fes_disturbance(r: Results) -> tuple[list[Row], list[Check]]:
    mpc, pp = _metrics(r, "fes_disturbance_mpc"), _metrics(r, "fes_disturbance_pp")
    tv_mpc, tv_pp = mpc("alpha_total_variation"), pp("alpha_total_variation")
    rows = [
        Row(
            "size of the disturbance",
            "a 10 deg knee flexion",
            f"peak deviation from 45 deg: MPC {fmt(mpc('peak_deviation_deg'), 'deg')}, PP "
            f"{fmt(pp('peak_deviation_deg'), 'deg')}",
            "made by a 0.2 s flexion torque pulse at 5 s (the scenario's [[events]])",
        ),
        Row(
            "regulation",
            "both controllers converge back to 45 deg",
            f"back within 1 deg: MPC {fmt(mpc('recovery_time'), 's')}, PP "
            f"{fmt(pp('recovery_time'), 's')} after the pulse",
            "bound chosen for MPC: 2 s",
            "fes_disturbance*recover*",
        ),
        Row(
            "input",
            "PP's input is very sensitive to the disturbance, MPC's much less",
            f"alpha over 5-7 s: total variation PP {fmt(tv_pp)}, MPC {fmt(tv_mpc)}; range PP "
            f"{fmt(pp('alpha_min'))}..{fmt(pp('alpha_max'))}, MPC {fmt(mpc('alpha_min'))}.."
            f"{fmt(mpc('alpha_max'))}",
            "",
            "fes_disturbance.pp_input_reacts_more",
        ),
    ]
    return rows, []


def _fes_mismatch(r: Results) -> tuple[list[Row], list[Check]]:
    result = r.runs.get("fes_mismatch")
    notes = {c.name: c.note for c in result.scenario.cases} if result else {}
    rows = []
    for c in result.cases if result else []:
        rows.append(
            Row(
                f"{c.label} [{c.law or 'law not stated'}]",
                "Fig. 16: with mass, centre of gravity, inertia or viscosity off, MPC + IOFL "
                "still stabilises the knee at 45 deg (amount of mismatch not given)",
                f"final error {fmt(c.metrics.get('final_error_deg'), 'deg')}, still moving "
                f"{fmt(c.metrics.get('final_drift_deg'), 'deg')} over 7-10 s"
                if c.status == "ok"
                else "not measured",
                fill_note(notes.get(c.name), c.metrics)
                or "each parameter 20 % off (Table 4's spread is 2-13 %). The mark is whether it "
                "settles (drift) with its command in bounds, not where: the paper's law has no "
                "integral action, so a gravity mismatch (mass, centre of gravity) settles off "
                "45 deg by the final error shown; the paper's 'still settles at 45 deg' is then "
                "not reproduced by its own law",
                f"fes_mismatch/{c.name}.*",
            )
        )
    return rows, []


def _fes_tracking(r: Results) -> tuple[list[Row], list[Check]]:
    m = _metrics(r, "fes_tracking")
    rows = [
        Row(
            "output constraint",
            "Fig. 17: 0 <= phi <= 90 deg guaranteed while tracking (its "
            "zoom shows the angle staying below about 91 deg at the start)",
            f"phi range {fmt(m('phi_min_deg'), 'deg')} .. {fmt(m('phi_max_deg'), 'deg')}",
            "",
            "fes_tracking.phi_*",
        ),
        Row(
            "tracking",
            "no number",
            f"RMS error {fmt(m('rms_error_deg'), 'deg')}, max error "
            f"{fmt(m('max_error_deg'), 'deg')} (from 1 s)",
            "",
            "fes_tracking.rms*",
        ),
    ]
    return rows, []
