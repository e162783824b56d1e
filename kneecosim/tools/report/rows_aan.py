"""[AAN] experiments: what the paper states beside what our runs measured (and eq. (11))."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from kneecosim.tools.report.checks import Check, Row, check, fill_note, fmt
from kneecosim.tools.report.run import Results

DEG = 180.0 / math.pi


def _metrics(r: Results, run: str, case: str | None = None):
    """A run's (or case's) scenario metric by name; None when not measured."""
    return lambda name: r.metric(run, name, case)


def _aan_passive(r: Results) -> tuple[list[Row], list[Check]]:
    rows = []
    result = r.runs.get("aan_passive")
    for c in result.cases if result else []:
        m = _metrics(r, "aan_passive", c.name)
        rows += [
            Row(
                f"tracking, passive wearer: {c.label} [{c.law}]",
                "RMS error 0.7 deg",
                f"{fmt(m('rms_error_deg'), 'deg')} as the encoder measures it (true knee "
                f"{fmt(m('rms_error_true_deg'), 'deg')}), after the first 2 s",
                PASSIVE_NOTE if c.name == "realistic" else "",
                f"aan_passive/{c.name}.rms*",
            ),
            Row(
                f"orthosis torque, passive wearer: {c.label}",
                "up to 32 N m",
                f"up to {fmt(m('max_abs_tau_e'), 'N m')} (the law's command before the limit: "
                f"up to {fmt(m('max_abs_tau_e_command'), 'N m')}; share of samples at the 40 N m "
                f"limit {fmt(m('share_at_limit'))})",
                "same Table I knee; the paper's subject is a person, ours a model (gravity, "
                "passive muscle damping; realistic: the drive's friction and gear losses, the "
                "encoder's counts and noise through the velocity term)",
                f"aan_passive/{c.name}.*limit",
            ),
        ]
    rows.append(
        Row(
            "the wearer's muscles",
            "one subject, modelled by Table II's identified set",
            "the simulated wearer: gait2392's own set (OpenSim); the estimator: Table II "
            "identified, as in the paper",
            "why, and each muscle's normalised fibre length with the implausible ranges flagged: "
            "the table 'Normalised fibre length of each Hill muscle' (Parameter set)",
        )
    )
    return rows, []


PASSIVE_NOTE = (
    "criterion on the realistic case: 0.35-1.4 deg. The loop is stiff: a torque error d moves e "
    "by about d / ((B + Kd) lambda0) = d / 880 rad, so 1 N m gives 0.065 deg and the paper's "
    "0.7 deg needs about 10 N m of torque the law does not model. The realistic set's values are "
    "chosen from the hardware [AAN] names, none fitted to this number (parameters."
    "OrthosisHardwareParams); most of its error is the gear's load-dependent friction (case "
    "actuator_only), and it sits near the band's lower edge. More unmodelled torque would also "
    "raise the peak command above the paper's 32 N m, which its 0.7 deg and eq. (10)'s stated "
    "gains do not reconcile in SI units (docs/physics.md section 5a)"
)


def _aan_assist(r: Results) -> tuple[list[Row], list[Check]]:
    m = _metrics(r, "aan_assist")
    run = r.case("aan_assist")
    rtf = run.real_time_factor if run is not None and run.status == "ok" else None
    rows = [
        Row(
            "passive windows (0-12 s, 25-32 s)",
            "orthosis torque up to 32 N m; RMS error 0.7 deg",
            f"peak |tau_e| {fmt(m('peak_tau_e_passive_1'), 'N m')} (2-12 s), "
            f"{fmt(m('peak_tau_e_passive_2'), 'N m')} (25-32 s); RMS error 2-12 s "
            f"{fmt(m('rms_error_passive_deg'), 'deg')}",
            "",
        ),
        Row(
            "strong effort (12-24 s)",
            "wearer up to 17 N m; orthosis at most 5 N m",
            f"wearer {fmt(m('peak_wearer_torque_strong'), 'N m')}; orthosis "
            f"{fmt(m('peak_tau_e_strong'), 'N m')}",
            "bound (chosen): orthosis peak < 40 % of the passive peaks",
            "aan_assist/realistic.strong_over_passive*",
        ),
        Row(
            "weaker effort (32-49 s)",
            "wearer at most 9.5 N m; orthosis up to 24 N m",
            f"wearer {fmt(m('peak_wearer_weak'), 'N m')}; orthosis "
            f"{fmt(m('peak_tau_e_weak'), 'N m')}",
            "bound (chosen): orthosis peak above the strong window's",
            "aan_assist/realistic.weak_over_strong",
        ),
        Row(
            "EMG torque estimate",
            "no number (no torque sensor on the subject)",
            None,
            "compared: the EMG estimate tau_h against the wearer model's true torque",
            "aan_assist/realistic.*correlation*",
        ),
        Row(
            "real time",
            "ran in real time at 1 kHz on dSPACE",
            f"{fmt(rtf)} x faster than real time (master loop "
            f"{fmt(run.loop_wall if run else None, 's')} for 49 s)",
            "informational, no PASS/FAIL: wall time depends on the machine's load; speed is "
            "measured in bench/ (CPU time)",
        ),
    ]
    return rows, []


#: [AAN] section IV gains, written here from the paper (the check must not reuse the code's law).
AAN_PAPER_GAINS = {"lambda0": 40.0, "K1": 10.0, "K2": 1.0}


def eq11(e: Any, delta: Any, gains: dict[str, float]) -> Any:
    """[AAN] eq. (11): lambda0 (1 + K1 |e|) / (1 + K2 |tau_h - tau_hd|), e rad, torques N m."""
    return gains["lambda0"] * (1 + gains["K1"] * np.abs(e)) / (1 + gains["K2"] * np.abs(delta))


def needed_delta(lam: float, e: float, gains: dict[str, float]) -> float:
    """The |tau_h - tau_hd| (N m) that would make eq. (11) give lam at error e (rad)."""
    return (gains["lambda0"] * (1 + gains["K1"] * abs(e)) / lam - 1) / gains["K2"]


def lambda_eq11_check(data: dict[str, np.ndarray] | None, gains: dict[str, float]) -> Check:
    """PASS when the recorded lambda is eq. (11) of the recorded e, tau_h, tau_hd at every
    sample (to 1e-9 of lambda0); FAIL when it is not, or nothing was recorded."""
    deviation = None
    if data is not None:
        lam = eq11(
            data["orthosis.error"], data["estimator.tau_h"] - data["estimator.tau_hd"], gains
        )
        deviation = float(np.max(np.abs(lam - data["orthosis.lam"])) / gains["lambda0"])
    c = check(
        "aan_resist.lambda_eq11",
        "lambda follows eq. (11) at every sample: largest "
        "|lambda - eq. (11) of the recorded e, tau_h, tau_hd| / lambda0",
        "[AAN] eq. (11); docs/physics.md §5",
        deviation,
        hi=1e-9,
    )
    c.metric = "lambda_eq11_deviation"
    return c


def _aan_resist(r: Results) -> tuple[list[Row], list[Check]]:
    m = _metrics(r, "aan_resist")
    gains = dict(AAN_PAPER_GAINS)
    result = r.runs.get("aan_resist")
    if result is not None:
        params = result.scenario.components["orthosis"].parameters
        gains.update({k: float(params[k]) for k in gains if k in params})
    data = r.data("aan_resist")
    checks = [lambda_eq11_check(data, gains)]
    first = r.case("aan_resist")
    if first is not None:
        checks[0].case, checks[0].law = first.name or "", first.law
    e1, e2, e3 = (m(f"max_error_deg_{i}") for i in (1, 2, 3))
    rows = [
        Row(
            "lambda at rest (before 4.5 s)",
            "50",
            f"eq. (11) with e = 0, no effort: {fmt(gains['lambda0'])}; ours "
            f"{fmt(m('lambda_before'))} at 4.4 s",
            f"50 would need lambda0 = 50, or |e| = "
            f"{fmt(math.degrees((50.0 / gains['lambda0'] - 1) / gains['K1']), 'deg')} "
            "with no effort",
        ),
        Row(
            "lambda, +18 N m against flexion (4.5-7.5 s)",
            "falls from 50 to 13",
            f"eq. (11) at |tau_h - tau_hd| = 18 N m, e = 0: {fmt(eq11(0.0, 18.0, gains))}; "
            f"at our max error {fmt(e1, 'deg')}: "
            f"{fmt(None if e1 is None else eq11(e1 / DEG, 18.0, gains))}; ours min "
            f"{fmt(m('min_lambda_1'))} (wearer peak {fmt(m('peak_wearer_1'), 'N m')})",
            f"13 would need |tau_h - tau_hd| = {fmt(needed_delta(13.0, 0.0, gains), 'N m')} "
            "at e = 0",
            "aan_resist/realistic.*lambda_1",
        ),
        Row(
            "lambda, -10 N m against extension (14-16.5 s)",
            "rises to 160 at a 60 deg error",
            f"eq. (11) at 60 deg, 10 N m: {fmt(eq11(math.radians(60), 10.0, gains))}; ours "
            f"falls to {fmt(m('min_lambda_2_wide'))} (max {fmt(m('max_lambda_2'))}): our error "
            f"stays under {fmt(e2, 'deg')} (wearer peak {fmt(m('peak_wearer_2'), 'N m')})",
            f"160 at 60 deg would need |tau_h - tau_hd| = "
            f"{fmt(needed_delta(160.0, math.radians(60), gains), 'N m')}; with the stated gains "
            f"lambda exceeds lambda0 only once |e| > K2 |tau_h - tau_hd| / K1 = "
            f"{fmt(math.degrees(10.0 * gains['K2'] / gains['K1']), 'deg')} at 10 N m",
        ),
        Row(
            "lambda, -5 N m (20.5-22.5 s)",
            "up to 100 at a 17 deg error",
            f"eq. (11) at 17 deg, 5 N m: {fmt(eq11(math.radians(17), 5.0, gains))}; ours "
            f"falls to {fmt(m('min_lambda_3_wide'))} (max {fmt(m('max_lambda_3'))}): our error "
            f"stays under {fmt(e3, 'deg')} (wearer peak {fmt(m('peak_wearer_3'), 'N m')})",
            f"100 at 17 deg would need |tau_h - tau_hd| = "
            f"{fmt(needed_delta(100.0, math.radians(17), gains), 'N m')}; lambda > lambda0 "
            f"needs |e| > {fmt(math.degrees(5.0 * gains['K2'] / gains['K1']), 'deg')} at 5 N m",
        ),
        Row(
            "trajectory regained",
            "each time the orthosis regains the trajectory",
            None,
            "",
            "aan_resist/realistic.recovery_time_*",
        ),
        Row(
            "lambda after the disturbances",
            "regains its initial value",
            f"{fmt(m('lambda_end'))} at the end (26 s)",
            "",
            "aan_resist/realistic.lambda_after*",
        ),
    ]
    resist = r.runs.get("aan_resist")
    notes = {k.name: k.note for k in resist.scenario.cases} if resist else {}
    for c in resist.cases if resist else []:  # what realism and the lambda hypothesis change
        mm = c.metrics
        rows.append(
            Row(
                f"case {c.label} [{c.law}]",
                "errors up to 60 and 17 deg in the last two resistances; "
                "lambda 50 / 13 / 160 / 100",
                "max error "
                + " / ".join(fmt(mm.get(f"max_error_deg_{i}"), "deg") for i in (1, 2, 3))
                + "; min lambda "
                + " / ".join(fmt(mm.get(f"min_lambda_{i}")) for i in (1, 2, 3))
                + f"; lambda after the first {fmt(mm.get('lambda_after_1'))}",
                fill_note(notes.get(c.name), c.metrics)
                or "realistic: encoder counts and noise, drive friction and gear losses, loop "
                "delay, torque bandwidth, EMG noise and gain drift; ideal: exact states and "
                "command (docs/physics.md section 5a)",
                f"aan_resist/{c.name}.*",
            )
        )
    return rows, checks


def lambda_note(gains: dict[str, float]) -> str:
    """Why lambda differs from [AAN] Fig. 6: eq. (11) evaluated (not typed) at the paper's
    instants, with the paper's stated gains."""
    g = gains
    at60 = math.radians(60.0)
    return (
        "Why the lambda values differ from the paper's: eq. (11) is implemented as written, with "
        f"the paper's gains (lambda0 = {fmt(g['lambda0'])}, K1 = {fmt(g['K1'])}, K2 = "
        f"{fmt(g['K2'])}) in SI units (e in rad, torques in N m). At zero error and no effort it "
        f"gives exactly lambda0 = {fmt(eq11(0.0, 0.0, g))}, so the paper's 50 at rest cannot come "
        f"from these gains; an 18 N m effort divides lambda by {fmt(1 + g['K2'] * 18.0)}, giving "
        f"{fmt(eq11(0.0, 18.0, g))}, far below 13; and at 60 deg against 10 N m, 1 + K1 |e| = "
        f"{fmt(1 + g['K1'] * at60)} is nearly cancelled by 1 + K2 |tau_h - tau_hd| = "
        f"{fmt(1 + g['K2'] * 10.0)}, giving {fmt(eq11(at60, 10.0, g))}, not 160. The paper's "
        "curves need either other gains or units than the ones stated (e.g. a much smaller "
        "effective |tau_h - tau_hd|: the values it would need are in the table), which the paper "
        "does not give (docs/physics.md §5). We report the difference rather than bend the law "
        "to the plot. Our runs also differ in kind: our orthosis holds the error to a few "
        "degrees (the table's max errors), so eq. (11)'s denominator wins and lambda falls "
        "during all three resistances, whereas the paper's error grew to 60 and 17 deg in the "
        "last two and its lambda rose."
    )


LAMBDA_NOTE = lambda_note(AAN_PAPER_GAINS)
