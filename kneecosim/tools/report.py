"""``kneecosim report --out DIR``: every paper experiment run, compared with the papers, one page.

The report is a view: each experiment is a scenario of ``scenarios/`` run through
:func:`kneecosim.orchestration.runner.run_scenario`, its figure drawn from the scenario's
``[plot]`` layout (MPC and pole placement overlaid with :func:`plot_runs`), its pass/fail marks
the scenario's ``[[criteria]]`` plus the cross-run checks defined here (MPC settles faster than
PP, ...), the benchmark targets measured on the same runs. ``DIR/index.html`` is self-contained
(figures as base64 PNG data URIs); the runs' files stay in ``DIR/runs/`` and ``DIR/figures/``.
"""

from __future__ import annotations

import argparse
import base64
import fnmatch
import html
import importlib.metadata
import inspect
import math
import os
import platform
import re
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from kneecosim.tools.measure import MEASURE_SOLVE_TIME

REPO = Path(__file__).resolve().parents[2]
DEG = 180.0 / math.pi
VERSIONED = ("numpy", "scipy", "fmpy", "pythonfmu", "daqp", "control", "matplotlib", "kneecosim")


# --------------------------------------------------------------------------------------
# What the report shows
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RunSpec:
    """One ``run_scenario`` call: a scenario file with overrides."""

    name: str  # folder under DIR/runs and key of its checks
    scenario: str  # file name under the scenarios folder
    label: str  # legend label in overlays
    overrides: dict[str, Any] = field(default_factory=dict)
    #: the scenario criteria (metric names) agreed for this run; None: all of them
    agreed: tuple[str, ...] | None = None
    #: extra metrics the report's comparisons need, generic kinds of orchestration.metrics
    metrics: tuple[dict[str, Any], ...] = ()


@dataclass
class Check:
    """A pass/fail criterion with its measured value."""

    key: str
    label: str
    source: str
    value: Any  # float, or a short text; None: not measured
    bound: str
    passed: bool
    where: str = ""  # run / case label
    shown: str | None = None  # a formatted value, when the value alone is not telling


@dataclass
class Row:
    """A paper statement or number beside ours (optionally tied to a check)."""

    quantity: str
    paper: str
    ours: str | None  # None: the linked checks' values
    note: str = ""
    check: str | None = None  # key of the check that decides it


@dataclass
class CaseResult:
    name: str | None
    label: str
    status: str
    message: str
    metrics: dict[str, float]
    criteria: list[dict[str, Any]]
    loop_wall: float | None
    real_time_factor: float | None
    folder: Path
    _data: dict[str, np.ndarray] | None = None

    def data(self) -> dict[str, np.ndarray]:
        if self._data is None:
            from kneecosim.orchestration.recorder import read_results

            self._data = read_results(self.folder / "results.csv")
        return self._data


@dataclass
class RunResult:
    spec: RunSpec
    scenario: Any
    summary: dict[str, Any]
    wall: float  # s, the whole run_scenario call (loading, stepping, writing, figure)
    cases: list[CaseResult]
    error: str | None = None

    @property
    def ok(self) -> bool:
        return self.error is None and all(c.status == "ok" for c in self.cases)


@dataclass
class Experiment:
    key: str
    title: str
    what: str  # what is run, one paragraph
    runs: tuple[str, ...]
    figure: tuple[str, ...]  # runs drawn in the figure (one run: its own figure.png)
    analyse: Callable[[Results], tuple[list[Row], list[Check]]] | None = None
    measure: Callable[[ReportContext], dict[str, Any]] | None = None  # a timing measurement
    labels: dict[str, str] = field(default_factory=dict)  # legend labels, when not the runs'


def _m(name: str, kind: str, signal: str, **spec: Any) -> Any:
    """A metric the report's comparisons need (a generic kind of orchestration.metrics)."""
    from kneecosim.orchestration.metric_schema import Metric

    return Metric(name=f"report_{name}", kind=kind, signal=signal, **spec)


_PHI_ERR = {"reference": "reference.phi_ref", "scale": DEG}
RIPPLE_WINDOW = (1.0, 4.0)  # s, where the full model's pulse ripple is estimated
_FES_STEP_METRICS = (
    _m("settling_time", "settling_time", "knee.phi", band=2.0, start=2.0, **_PHI_ERR),
    _m("overshoot_deg", "overshoot", "knee.phi", start=2.0, **_PHI_ERR),
    _m("final_error_deg", "final_error", "knee.phi", **_PHI_ERR),
    _m(
        "alpha_saturated", "saturated_fraction", "controller.alpha", lower=0.0, upper=1.0, start=2.0
    ),
    _m("peak_alpha", "max", "controller.alpha"),
)
_FES_DISTURBANCE_METRICS = (
    _m("peak_deviation_deg", "max_abs_error", "knee.phi", start=5.0, **_PHI_ERR),
    _m("recovery_time", "settling_time", "knee.phi", band=1.0, start=5.2, **_PHI_ERR),
    _m("alpha_max", "max", "controller.alpha", start=5.0, end=7.0),
    _m("alpha_min", "min", "controller.alpha", start=5.0, end=7.0),
    _m("alpha_variation", "total_variation", "controller.alpha", start=5.0, end=7.0),
)
RUNS: dict[str, RunSpec] = {
    spec.name: spec
    for spec in (
        RunSpec(
            "fes_models",
            "fes_models.toml",
            "full vs simplified",
            metrics=(
                _m(
                    "max_angle_difference_deg",
                    "max_abs_error",
                    "knee_full.phi",
                    reference="knee_simplified.phi",
                    scale=DEG,
                ),
            ),
        ),
        RunSpec(
            "fes_initial_offset", "fes_initial_offset.toml", "MPC", metrics=_FES_STEP_METRICS[:3]
        ),
        RunSpec(
            "fes_step_mpc", "fes_step.toml", "MPC", MEASURE_SOLVE_TIME, metrics=_FES_STEP_METRICS
        ),
        RunSpec(
            "fes_step_pp",
            "fes_step.toml",
            "pole placement",
            {"controller.mode": "pole_placement"},
            agreed=("alpha_out_of_range", "phi_out_of_range"),
            metrics=_FES_STEP_METRICS,
        ),
        RunSpec(
            "fes_step_observer",
            "fes_step.toml",
            "MPC, observer (angle only)",
            {"controller.use_observer": True},
            agreed=("alpha_out_of_range", "phi_out_of_range"),
            metrics=_FES_STEP_METRICS,
        ),
        RunSpec(
            "fes_disturbance_mpc", "fes_disturbance.toml", "MPC", metrics=_FES_DISTURBANCE_METRICS
        ),
        RunSpec(
            "fes_disturbance_pp",
            "fes_disturbance.toml",
            "pole placement",
            {"controller.mode": "pole_placement"},
            agreed=("alpha_out_of_range",),
            metrics=_FES_DISTURBANCE_METRICS,
        ),
        RunSpec(
            "fes_mismatch",
            "fes_mismatch.toml",
            "MPC",
            metrics=(_m("final_error_deg", "final_error", "knee.phi", **_PHI_ERR),),
        ),
        RunSpec(
            "fes_tracking",
            "fes_tracking.toml",
            "MPC",
            metrics=(
                _m("phi_max_deg", "max", "knee.phi", scale=DEG),
                _m("phi_min_deg", "min", "knee.phi", scale=DEG),
                _m("rms_error_deg", "rms_error", "knee.phi", start=1.0, **_PHI_ERR),
                _m("max_error_deg", "max_abs_error", "knee.phi", start=1.0, **_PHI_ERR),
            ),
        ),
        RunSpec(
            "aan_passive",
            "aan_passive.toml",
            "aan_passive",
            metrics=(
                _m("rms_error_deg", "rms_error", "knee.phi", start=2.0, **_PHI_ERR),
                _m("peak_tau_e", "max_abs", "orthosis.tau_e", start=2.0),
            ),
        ),
        RunSpec(
            "aan_assist",
            "aan_assist.toml",
            "aan_assist",
            metrics=(
                _m("peak_tau_e_passive_1", "max_abs", "orthosis.tau_e", start=2.0, end=12.0),
                _m("peak_tau_e_passive_2", "max_abs", "orthosis.tau_e", start=25.0, end=32.0),
                _m("peak_tau_e_strong", "max_abs", "orthosis.tau_e", start=12.5, end=23.5),
                _m("peak_tau_e_weak", "max_abs", "orthosis.tau_e", start=32.5, end=48.5),
                _m("peak_wearer_strong", "max_abs", "wearer.tau", start=12.5, end=23.5),
                _m("peak_wearer_weak", "max_abs", "wearer.tau", start=32.5, end=48.5),
                _m(
                    "rms_error_passive_deg",
                    "rms_error",
                    "knee.phi",
                    start=2.0,
                    end=12.0,
                    **_PHI_ERR,
                ),
            ),
        ),
        RunSpec(
            "aan_resist",
            "aan_resist.toml",
            "aan_resist",
            metrics=(
                _m("lambda_before", "final_value", "orthosis.lam", end=4.4),
                _m("min_lambda_1", "min", "orthosis.lam", start=4.5, end=7.5),
                _m("max_lambda_2", "max", "orthosis.lam", start=14.0, end=17.0),
                _m("max_lambda_3", "max", "orthosis.lam", start=20.5, end=23.0),
                _m("min_lambda_2", "min", "orthosis.lam", start=14.0, end=17.0),
                _m("min_lambda_3", "min", "orthosis.lam", start=20.5, end=23.0),
                _m("max_error_deg_1", "max_abs_error", "knee.phi", start=4.5, end=8.0, **_PHI_ERR),
                _m(
                    "max_error_deg_2", "max_abs_error", "knee.phi", start=14.0, end=17.0, **_PHI_ERR
                ),
                _m(
                    "max_error_deg_3", "max_abs_error", "knee.phi", start=20.5, end=23.0, **_PHI_ERR
                ),
                _m("peak_wearer_1", "max_abs", "wearer.tau", start=4.5, end=7.5),
                _m("peak_wearer_2", "max_abs", "wearer.tau", start=14.0, end=16.5),
                _m("peak_wearer_3", "max_abs", "wearer.tau", start=20.5, end=22.5),
                _m("lambda_end", "final_value", "orthosis.lam"),
            ),
        ),
    )
}


# --------------------------------------------------------------------------------------
# Results: access to the runs' metrics and data
# --------------------------------------------------------------------------------------
class Results:
    """The runs done so far, by run name."""

    def __init__(self) -> None:
        self.runs: dict[str, RunResult] = {}

    def case(self, run: str, case: str | None = None) -> CaseResult | None:
        result = self.runs.get(run)
        if result is None:
            return None
        for c in result.cases:
            if c.name == case or case is None:
                return c
        return None

    def metric(self, run: str, name: str, case: str | None = None) -> float | None:
        c = self.case(run, case)
        if c is None or c.status != "ok":
            return None
        value = c.metrics.get(name)
        return None if value is None else float(value)

    def data(self, run: str) -> dict[str, np.ndarray] | None:
        c = self.case(run)
        if c is None or c.status != "ok":
            return None
        return c.data()


@dataclass
class ReportContext:
    results: Results
    resolve: Callable[[str], Path]
    scenarios: Path
    bench_repeat: int


def fmt(value: Any, unit: str = "", digits: int = 3) -> str:
    """A value for the page: ``digits`` significant digits, inf as 'never', None 'not measured'."""
    if value is None:
        return "not measured"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, float, np.floating)):
        v = float(value)
        if math.isnan(v):
            return "NaN"
        if math.isinf(v):
            return "never (inf)" if v > 0 else "-inf"
        text = f"{v:.0f}" if abs(v) >= 10**digits else f"{v:.{digits}g}"
        return f"{text} {unit}" if unit else text
    return str(value)


def check(
    key: str,
    label: str,
    source: str,
    value: float | None,
    *,
    lo: float | None = None,
    hi: float | None = None,
    strict: bool = False,
    where: str = "",
    shown: str | None = None,
) -> Check:
    """A check of value against [lo, hi] (strict: open bounds); None or NaN fails."""
    ok = value is not None and not math.isnan(value)
    if ok and lo is not None:
        ok = value > lo if strict else value >= lo
    if ok and hi is not None:
        ok = value < hi if strict else value <= hi
    lt, le = ("<", ">") if strict else ("<=", ">=")
    parts = ([f"{le} {fmt(lo)}"] if lo is not None else []) + (
        [f"{lt} {fmt(hi)}"] if hi is not None else []
    )
    return Check(key, label, source, value, " and ".join(parts), bool(ok), where, shown)


# --------------------------------------------------------------------------------------
# Per-experiment comparisons with the papers and cross-run checks
# --------------------------------------------------------------------------------------
def _ours(r: Results, run: str, case: str | None = None) -> Callable[[str], float | None]:
    """The report's own metric ``report_<name>`` of a run (or case)."""
    return lambda name: r.metric(run, f"report_{name}", case)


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

    m = _ours(r, "fes_models")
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
            "the force minus its moving average over one pulse period; docs/physics.md §2 expected "
            "40-70 N, parameters.py (DEMAR_STRONG_RIPPLE) explains the ~6 N of U_r = 1.33/s; "
            "no agreed bound",
        ),
    ]
    return rows, []


def _fes_initial_offset(r: Results) -> tuple[list[Row], list[Check]]:
    rows = []
    for case, label in (("step", "step set point"), ("continuous", "continuous set point")):
        m = _ours(r, "fes_initial_offset", case)
        rows.append(
            Row(
                f"start at 80 deg, {label}",
                "Fig. 12: the controller is robust to a 10 deg initial offset (no number)",
                f"settling time (2 deg band, from 2 s) {fmt(m('settling_time'), 's')}, overshoot "
                f"{fmt(m('overshoot_deg'), 'deg')}, final error {fmt(m('final_error_deg'), 'deg')}",
                "compared: it reaches and holds 45 deg (a settling time of 0: never outside the "
                "band)",
                f"fes_initial_offset/{case}.*",
            )
        )
    return rows, []


def _fes_step(r: Results) -> tuple[list[Row], list[Check]]:
    mpc, pp = _ours(r, "fes_step_mpc"), _ours(r, "fes_step_pp")
    sat_mpc, sat_pp = mpc("alpha_saturated"), pp("alpha_saturated")
    checks = [
        check(
            "fes_step.pp_converges",
            "pole placement converges: settles within 2 deg of "
            "45 deg before the run ends (s after the step)",
            "issue 2",
            pp("settling_time"),
            hi=8.0,
            where="pole placement",
        ),
        check(
            "fes_step.mpc_faster",
            "MPC settles faster than pole placement: settling time MPC - PP (s)",
            "issue 2 / [FES] Fig. 14",
            _diff(mpc("settling_time"), pp("settling_time")),
            hi=0.0,
            strict=True,
            shown=f"MPC {fmt(mpc('settling_time'), 's')}, PP {fmt(pp('settling_time'), 's')}",
        ),
        check(
            "fes_step.pp_saturates",
            "pole placement saturates alpha in the transient "
            "(fraction of samples at 0 or 1 after the step)",
            "[FES] Fig. 14 / docs/physics.md §3",
            sat_pp,
            lo=0.0,
            strict=True,
            where="pole placement",
        ),
    ]
    data = r.data("fes_step_mpc")
    solve = None
    if data is not None and "controller.solve_time" in data:
        from kneecosim.tools.measure import mpc_solve_times

        samples = mpc_solve_times(data) * 1e3
        if samples.size:
            solve = (statistics.median(samples), float(np.percentile(samples, 99)), samples.size)
    run = r.case("fes_step_mpc")
    wall = run.loop_wall if run is not None and run.status == "ok" else None
    checks += [
        check(
            "fes_step.solve_median",
            "MPC solve time, median over the run (ms)",
            "issue 2 benchmark",
            solve[0] if solve else None,
            hi=0.2,
            strict=True,
            where="MPC",
        ),
        check(
            "fes_step.wall_time",
            "fes_step (10 s simulated) wall time of the master's run (s)",
            "issue 2 benchmark",
            wall,
            hi=2.0,
            strict=True,
            where="MPC",
        ),
    ]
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
            f"alpha at 0 or 1 after the step: PP {fmt(_pct(sat_pp), '%')}, MPC "
            f"{fmt(_pct(sat_mpc), '%')}; peak alpha PP {fmt(pp('peak_alpha'))}, MPC "
            f"{fmt(mpc('peak_alpha'))}",
            "saturation = alpha at 0 or 1 (an overshoot of alpha "
            "inside its bounds is not). Not marked for MPC: it reaches alpha = 0 while braking "
            "as a planned, active constraint of its QP, where PP's law is clipped",
            "fes_step.*saturates*",
        ),
        Row("input bounds", "both keep alpha in [0, 1]", None, "", "fes_step_*.alpha_out_of_range"),
        Row(
            "knee angle overshoot",
            "no number",
            f"MPC {fmt(mpc('overshoot_deg'), 'deg')}, PP {fmt(pp('overshoot_deg'), 'deg')}",
            "issue 2 bound for MPC: 3 deg",
            "fes_step_mpc.overshoot*",
        ),
        Row(
            "MPC optimisation time",
            "around 20 ms per sample (MATLAB MPC toolbox)",
            f"median {fmt(solve[0], 'ms')}, p99 {fmt(solve[1], 'ms')} over {solve[2]} solves "
            "(DAQP, condensed QP)"
            if solve
            else "not measured",
            "issue 2 target: < 0.2 ms",
            "fes_step.solve_median",
        ),
        Row(
            "real time",
            "not reported (Simulink, ode45)",
            f"master loop {fmt(wall, 's')} for 10 s simulated (real-time factor "
            f"{fmt(run.real_time_factor if run else None)})",
            "issue 2 target: < 2 s",
            "fes_step.wall_time",
        ),
    ]
    return rows, checks


def _fes_observer(r: Results) -> tuple[list[Row], list[Check]]:
    obs, true = _ours(r, "fes_step_observer"), _ours(r, "fes_step_mpc")
    checks = [
        check(
            "fes_observer.settling",
            "MPC with the observer (angle only) settles within "
            "2 deg of 45 deg at most 2.0 s after the step (s)",
            "issue 2",
            obs("settling_time"),
            hi=2.0,
            where="observer",
        )
    ]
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
    return rows, checks


def _fes_disturbance(r: Results) -> tuple[list[Row], list[Check]]:
    mpc, pp = _ours(r, "fes_disturbance_mpc"), _ours(r, "fes_disturbance_pp")
    tv_mpc, tv_pp = mpc("alpha_variation"), pp("alpha_variation")
    ratio = None if tv_mpc is None or tv_pp is None or tv_mpc == 0 else tv_pp / tv_mpc
    checks = [
        check(
            "fes_disturbance.pp_recovers",
            "pole placement also returns within 1 deg of 45 deg "
            "before the run ends (s after the disturbance)",
            "[FES] Fig. 15",
            pp("recovery_time"),
            hi=4.8,
            where="pole placement",
        ),
        check(
            "fes_disturbance.pp_input_reacts_more",
            "PP's input reacts more: total variation of alpha over 5-7 s, PP / MPC",
            "[FES] Fig. 15",
            ratio,
            lo=1.0,
            strict=True,
            shown=f"{fmt(ratio)} (PP {fmt(tv_pp)}, MPC {fmt(tv_mpc)})",
        ),
    ]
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
            "issue 2 bound for MPC: 2 s",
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
    return rows, checks


def _fes_mismatch(r: Results) -> tuple[list[Row], list[Check]]:
    result = r.runs.get("fes_mismatch")
    worst, worst_case = None, ""
    for c in result.cases if result else []:
        v = c.metrics.get("report_final_error_deg") if c.status == "ok" else None
        if v is not None and (worst is None or v > worst):
            worst, worst_case = v, c.label
    rows = [
        Row(
            "parameter uncertainty",
            "Fig. 16: with mass, centre of gravity, inertia or "
            "viscosity off, MPC + IOFL still stabilises the knee at 45 deg (amount of "
            "mismatch not given)",
            f"largest final error over the {len(result.cases) if result else 0} cases "
            f"{fmt(worst, 'deg')} ({worst_case})",
            "compared: each parameter 20 % off (Table 4's spread is 2-13 %)",
            "fes_mismatch/*.final_error*",
        )
    ]
    return rows, []


def _fes_tracking(r: Results) -> tuple[list[Row], list[Check]]:
    m = _ours(r, "fes_tracking")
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


def _aan_passive(r: Results) -> tuple[list[Row], list[Check]]:
    m = _ours(r, "aan_passive")
    rows = [
        Row(
            "tracking, passive wearer",
            "RMS error 0.7 deg",
            f"{fmt(m('rms_error_deg'), 'deg')} (after the first 2 s)",
            "issue 8 bound: 1.0 deg",
            "aan_passive.rms*",
        ),
        Row(
            "orthosis torque, passive wearer",
            "up to 32 N m",
            f"up to {fmt(m('peak_tau_e'), 'N m')} (after the first 2 s)",
            "same Table I knee; the paper's subject is a person, ours a model (gravity, "
            "passive muscles), so no agreed bound",
        ),
    ]
    return rows, []


def _aan_assist(r: Results) -> tuple[list[Row], list[Check]]:
    m = _ours(r, "aan_assist")
    run = r.case("aan_assist")
    rtf = run.real_time_factor if run is not None and run.status == "ok" else None
    checks = [
        check(
            "aan_assist.real_time_factor",
            "aan_assist (49 s at 1 kHz) real-time factor (simulated s per wall s)",
            "issue 8 benchmark",
            rtf,
            lo=3.0,
        )
    ]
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
            f"wearer {fmt(m('peak_wearer_strong'), 'N m')}; orthosis "
            f"{fmt(m('peak_tau_e_strong'), 'N m')}",
            "issue 8 bound: orthosis peak < 40 % of the passive peaks",
            "aan_assist.strong_over_passive*",
        ),
        Row(
            "weaker effort (32-49 s)",
            "wearer at most 9.5 N m; orthosis up to 24 N m",
            f"wearer {fmt(m('peak_wearer_weak'), 'N m')}; orthosis "
            f"{fmt(m('peak_tau_e_weak'), 'N m')}",
            "issue 8 bound: orthosis peak above the strong window's",
            "aan_assist.weak_over_strong",
        ),
        Row(
            "EMG torque estimate",
            "no number (no torque sensor on the subject)",
            None,
            "compared: the EMG estimate tau_h against the wearer model's true torque",
            "aan_assist.*correlation*",
        ),
        Row(
            "real time",
            "ran in real time at 1 kHz on dSPACE",
            f"{fmt(rtf)} x faster than real time (master loop "
            f"{fmt(run.loop_wall if run else None, 's')} for 49 s)",
            "issue 8 target: >= 3 x",
            "aan_assist.real_time_factor",
        ),
    ]
    return rows, checks


#: [AAN] section IV gains, written here from the paper (the check must not reuse the code's law).
AAN_PAPER_GAINS = {"lambda0": 40.0, "K1": 10.0, "K2": 1.0}


def eq11(e: Any, delta: Any, gains: dict[str, float]) -> Any:
    """[AAN] eq. (11): lambda0 (1 + K1 |e|) / (1 + K2 |tau_h - tau_hd|), e rad, torques N m."""
    return gains["lambda0"] * (1 + gains["K1"] * np.abs(e)) / (1 + gains["K2"] * np.abs(delta))


def needed_delta(lam: float, e: float, gains: dict[str, float]) -> float:
    """The |tau_h - tau_hd| (N m) that would make eq. (11) give lam at error e (rad)."""
    return (gains["lambda0"] * (1 + gains["K1"] * abs(e)) / lam - 1) / gains["K2"]


def _aan_resist(r: Results) -> tuple[list[Row], list[Check]]:
    m = _ours(r, "aan_resist")
    gains = dict(AAN_PAPER_GAINS)
    result = r.runs.get("aan_resist")
    if result is not None:
        params = result.scenario.components["orthosis"].parameters
        gains.update({k: float(params[k]) for k in gains if k in params})
    deviation = None
    data = r.data("aan_resist")
    if data is not None:
        lam = eq11(
            data["orthosis.error"], data["estimator.tau_h"] - data["estimator.tau_hd"], gains
        )
        deviation = float(np.max(np.abs(lam - data["orthosis.lam"])) / gains["lambda0"])
    checks = [
        check(
            "aan_resist.lambda_eq11",
            "lambda follows eq. (11) at every sample: largest "
            "|lambda - eq. (11) of the recorded e, tau_h, tau_hd| / lambda0",
            "issue 8",
            deviation,
            hi=1e-9,
        )
    ]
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
            "aan_resist.*lambda_1",
        ),
        Row(
            "lambda, -10 N m against extension (14-16.5 s)",
            "rises to 160 at a 60 deg error",
            f"eq. (11) at 60 deg, 10 N m: {fmt(eq11(math.radians(60), 10.0, gains))}; ours "
            f"falls to {fmt(m('min_lambda_2'))} (max {fmt(m('max_lambda_2'))}): our error stays "
            f"under {fmt(e2, 'deg')} (wearer peak {fmt(m('peak_wearer_2'), 'N m')})",
            f"160 at 60 deg would need |tau_h - tau_hd| = "
            f"{fmt(needed_delta(160.0, math.radians(60), gains), 'N m')}; with the stated gains "
            f"lambda exceeds lambda0 only once |e| > K2 |tau_h - tau_hd| / K1 = "
            f"{fmt(math.degrees(10.0 * gains['K2'] / gains['K1']), 'deg')} at 10 N m",
        ),
        Row(
            "lambda, -5 N m (20.5-22.5 s)",
            "up to 100 at a 17 deg error",
            f"eq. (11) at 17 deg, 5 N m: {fmt(eq11(math.radians(17), 5.0, gains))}; ours "
            f"falls to {fmt(m('min_lambda_3'))} (max {fmt(m('max_lambda_3'))}): our error stays "
            f"under {fmt(e3, 'deg')} (wearer peak {fmt(m('peak_wearer_3'), 'N m')})",
            f"100 at 17 deg would need |tau_h - tau_hd| = "
            f"{fmt(needed_delta(100.0, math.radians(17), gains), 'N m')}; lambda > lambda0 "
            f"needs |e| > {fmt(math.degrees(5.0 * gains['K2'] / gains['K1']), 'deg')} at 5 N m",
        ),
        Row(
            "trajectory regained",
            "each time the orthosis regains the trajectory",
            None,
            "",
            "aan_resist.recovery_time_*",
        ),
        Row(
            "lambda after the disturbances",
            "regains its initial value",
            f"{fmt(m('lambda_end'))} at the end (26 s)",
            "",
            "aan_resist.lambda_after*",
        ),
    ]
    return rows, checks


LAMBDA_NOTE = (
    "Why the lambda values differ from the paper's: eq. (11) is implemented as written, with the "
    "paper's gains (lambda0 = 40, K1 = 10, K2 = 1) in SI units (e in rad, torques in N m). At "
    "zero error and no effort it gives exactly lambda0 = 40, so the paper's 50 at rest cannot "
    "come from these gains; with K2 = 1 per N m an 18 N m effort divides lambda by about 19, "
    "far below 13; and at 60 deg against 10 N m, 1 + K1 |e| = 11.5 is nearly cancelled by "
    "1 + K2 |tau_h - tau_hd| = 11, giving about 42, not 160. The paper's curves need either "
    "other gains or units than the ones stated (e.g. a much smaller effective "
    "|tau_h - tau_hd|: the values it would need are in the table), which the paper does not "
    "give (docs/physics.md §5). We report the difference rather than bend the law to the plot. Our "
    "runs also differ in kind: our orthosis holds the error to a few degrees, so eq. (11)'s "
    "denominator wins and lambda falls during all three resistances, whereas the paper's "
    "error grew to 60 and 17 deg in the last two and its lambda rose."
)


def _master_overhead(ctx: ReportContext) -> dict[str, Any]:
    from kneecosim.tools.measure import master_overhead

    measured = master_overhead(
        ctx.scenarios / "fes_step.toml", ctx.resolve, ctx.bench_repeat, MEASURE_SOLVE_TIME
    )  # as bench/bench_fes.py
    measured.pop("data", None)
    return measured


def _overhead_analysis(measured: dict[str, Any] | None) -> tuple[list[Row], list[Check]]:
    ratio = measured.get("ratio") if measured else None
    checks = [
        check(
            "master_overhead.ratio",
            "master stepping loop / bare fmi2SetReal, "
            "fmi2DoStep, fmi2GetReal calls on the same FMUs (fes_step)",
            "issue 2 benchmark",
            ratio,
            hi=1.3,
            strict=True,
        )
    ]
    rows = [
        Row(
            "master overhead",
            "not in the papers",
            f"loop {fmt(measured.get('loop') if measured else None, 's')}, bare calls "
            f"{fmt(measured.get('bare') if measured else None, 's')}, ratio {fmt(ratio)} "
            f"(best of {measured.get('repeat') if measured else 0})",
            "issue 2 target: < 1.3 x; kneecosim.tools.measure, as bench/bench_fes.py",
            "master_overhead.ratio",
        )
    ]
    return rows, checks


EXPERIMENTS: tuple[Experiment, ...] = (
    Experiment(
        "fes_models",
        "[FES] Fig. 4: original vs simplified muscle model",
        "Open-loop alpha = 0.25 from rest: the full (pulse-driven) DEMAR model and the "
        "simplified eq. (8), each moving its own healthy knee.",
        ("fes_models",),
        ("fes_models",),
        _fes_models,
    ),
    Experiment(
        "fes_initial_offset",
        "[FES] Fig. 12: initial position 10 deg from rest",
        "MPC from 80 deg to 45 deg, with a step and a continuous set point.",
        ("fes_initial_offset",),
        ("fes_initial_offset",),
        _fes_initial_offset,
    ),
    Experiment(
        "fes_step",
        "[FES] Fig. 14: set-point step 90 -> 45 deg, MPC vs pole placement",
        "From rest (90 deg) the set point steps to 45 deg at t = 2 s; IOFL + MPC and IOFL "
        "+ pole placement, both on the simplified model, driving the full muscle model.",
        ("fes_step_mpc", "fes_step_pp"),
        ("fes_step_mpc", "fes_step_pp"),
        _fes_step,
    ),
    Experiment(
        "fes_observer",
        "[FES] section 5: the Fig. 14 step with an observer (angle only)",
        "The fes_step run with controller.use_observer = true (EKF on the simplified "
        "model), against the true-state run.",
        ("fes_step_mpc", "fes_step_observer"),
        ("fes_step_mpc", "fes_step_observer"),
        _fes_observer,
        labels={"fes_step_mpc": "MPC, true states"},
    ),
    Experiment(
        "fes_disturbance",
        "[FES] Fig. 15: 10 deg flexion disturbance, MPC vs pole placement",
        "Holding 45 deg, a flexion torque pulse at 5 s for 0.2 s.",
        ("fes_disturbance_mpc", "fes_disturbance_pp"),
        ("fes_disturbance_mpc", "fes_disturbance_pp"),
        _fes_disturbance,
    ),
    Experiment(
        "fes_mismatch",
        "[FES] Fig. 16: parameter mismatch",
        "MPC with the healthy subject's model; the plant's mass, centre of gravity, "
        "inertia or viscosity 20 % off, one run per case.",
        ("fes_mismatch",),
        ("fes_mismatch",),
        _fes_mismatch,
    ),
    Experiment(
        "fes_tracking",
        "[FES] Fig. 17: tracking a smooth trajectory",
        "MPC tracks jerk-continuous moves 90 -> 30 -> 70 -> 20 -> 60 deg.",
        ("fes_tracking",),
        ("fes_tracking",),
        _fes_tracking,
    ),
    Experiment(
        "aan_passive",
        "[AAN] Fig. 5 (passive wearer)",
        "The orthosis moves a passive wearer along a 0.2 Hz sinusoid, 10-70 deg, 30 s.",
        ("aan_passive",),
        ("aan_passive",),
        _aan_passive,
    ),
    Experiment(
        "aan_assist",
        "[AAN] Fig. 5: assistance as needed",
        "Passive 0-12 s, strong effort 12-24 s, passive 24-32 s, weaker effort 32-49 s.",
        ("aan_assist",),
        ("aan_assist",),
        _aan_assist,
    ),
    Experiment(
        "aan_resist",
        "[AAN] Fig. 6: the wearer resists",
        "The wearer resists at 4.5-7.5 s (+18 N m), 14-16.5 s (-10 N m), 20.5-22.5 s (-5 N m).",
        ("aan_resist",),
        ("aan_resist",),
        _aan_resist,
    ),
    Experiment(
        "master_overhead",
        "Benchmark: the master's overhead",
        "fes_step run through the master and through a bare loop making the same FMU "
        "calls (kneecosim.tools.measure, shared with bench/bench_fes.py).",
        (),
        (),
        None,
        _master_overhead,
    ),
)

#: Issues 2 and 8 acceptance items -> the checks (key patterns) that measure them.
ACCEPTANCE: tuple[tuple[str, str, tuple[str, ...], str], ...] = (
    (
        "issue 2",
        "The README commands work as written; a bad path or --set gives a one-line "
        "error and a non-zero exit",
        (),
        "not a measured value: tests/test_bad_input.py; this "
        "report runs the same scenarios through the same runner",
    ),
    (
        "issue 2",
        "fes_step, MPC: within 2 deg of 45 deg from at most 1.0 s after the step",
        ("fes_step_mpc.settling_time",),
        "",
    ),
    ("issue 2", "fes_step, MPC: overshoot below 3 deg", ("fes_step_mpc.overshoot_deg",), ""),
    (
        "issue 2",
        "fes_step, MPC: alpha within [0, 1] and phi within [0, 90.5] deg at every sample",
        ("fes_step_mpc.alpha_out_of_range", "fes_step_mpc.phi_out_of_range"),
        "",
    ),
    (
        "issue 2",
        "Pole placement also converges, and MPC settles faster",
        ("fes_step.pp_converges", "fes_step.mpc_faster"),
        "",
    ),
    (
        "issue 2",
        "With the observer (angle only), MPC still settles within 2.0 s",
        ("fes_observer.settling",),
        "",
    ),
    (
        "issue 2",
        "fes_disturbance: back within 1 deg of 45 deg at most 2 s after the disturbance",
        ("fes_disturbance_mpc.recovery_time",),
        "",
    ),
    (
        "issue 2",
        "fes_mismatch: every case ends within 2 deg of 45 deg",
        ("fes_mismatch/*.final_error_deg",),
        "",
    ),
    (
        "issue 2",
        "Benchmark: MPC solve median under 0.2 ms (the paper: 20 ms)",
        ("fes_step.solve_median",),
        "",
    ),
    (
        "issue 2",
        "Benchmark: fes_step (10 s simulated) in under 2 s of wall time",
        ("fes_step.wall_time",),
        "",
    ),
    (
        "issue 2",
        "Benchmark: master overhead under 1.3 x the bare FMU calls",
        ("master_overhead.ratio",),
        "",
    ),
    (
        "issue 8",
        "aan_passive: RMS tracking error under 1.0 deg after the first 2 s ([AAN]: 0.7)",
        ("aan_passive.rms_error_deg",),
        "",
    ),
    (
        "issue 8",
        "aan_assist: peak |tau_e| while strongly helped < 40 % of the passive peaks",
        ("aan_assist.strong_over_passive_1", "aan_assist.strong_over_passive_2"),
        "",
    ),
    (
        "issue 8",
        "aan_assist: higher again in the weak-effort window than in the strong one",
        ("aan_assist.weak_over_strong",),
        "",
    ),
    (
        "issue 8",
        "aan_assist: tau_h follows the true torque with correlation above 0.9",
        ("aan_assist.tau_h_correlation",),
        "",
    ),
    (
        "issue 8",
        "aan_resist: lambda follows eq. (11) at every sample",
        ("aan_resist.lambda_eq11",),
        "",
    ),
    (
        "issue 8",
        "aan_resist: lambda falls well below lambda0 while resisting a large torque and "
        "returns to about lambda0",
        ("aan_resist.min_lambda_1", "aan_resist.lambda_after_1"),
        "",
    ),
    (
        "issue 8",
        "aan_resist: error under 2 deg within 2 s of each disturbance's end",
        ("aan_resist.recovery_time_*",),
        "",
    ),
    (
        "issue 8",
        "aan_resist: the lambda eq. (11) gives, beside the paper's, and why they differ",
        (),
        "reported in the [AAN] Fig. 6 section (table and note)",
    ),
    (
        "issue 8",
        "|tau_e| never exceeds the configured motor limit",
        (
            "aan_passive.torque_over_limit",
            "aan_assist.torque_over_limit",
            "aan_resist.torque_over_limit",
        ),
        "",
    ),
    (
        "issue 8",
        "Benchmark: aan_assist (49 s at 1 kHz) at least 3 x faster than real time",
        ("aan_assist.real_time_factor",),
        "",
    ),
)


def _diff(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None else a - b


def _pct(a: float | None) -> float | None:
    return None if a is None else 100.0 * a


# --------------------------------------------------------------------------------------
# Running
# --------------------------------------------------------------------------------------
def _run(spec: RunSpec, ctx: ReportContext, out: Path, figure: bool) -> RunResult:
    """One ``run_scenario`` call; a failure is recorded, never raised."""
    from kneecosim.orchestration.metrics import compute_metrics
    from kneecosim.orchestration.runner import run_scenario
    from kneecosim.orchestration.scenario import apply_overrides, load_scenario

    folder = out / "runs" / spec.name
    t0 = time.perf_counter()
    scenario = load_scenario(ctx.scenarios / spec.scenario)
    error = None
    try:
        summary = run_scenario(scenario, folder, ctx.resolve, dict(spec.overrides), figure=figure)
    except Exception as exc:  # noqa: BLE001 - shown as FAIL in the report
        error = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
        summary = {"status": "failed", "message": error}
    wall = time.perf_counter() - t0
    cases = []
    case_specs = scenario.cases or [None]
    entries = summary.get("cases") or [summary] * len(case_specs)
    for entry, case in zip(entries, case_specs):
        cases.append(
            CaseResult(
                name=case.name if case else None,
                label=case.label if case else spec.label,
                status=entry.get("status", "failed"),
                message=str(entry.get("message", "")),
                metrics=dict(entry.get("metrics", {})),
                criteria=list(entry.get("criteria", [])),
                loop_wall=entry.get("wall_time"),
                real_time_factor=entry.get("real_time_factor"),
                folder=folder / case.name if case else folder,
            )
        )
    shown = apply_overrides(scenario, dict(spec.overrides))  # as run, for the page
    result = RunResult(spec, shown, summary, wall, cases, error)
    if spec.metrics:
        for c in cases:
            if c.status == "ok":
                c.metrics.update(compute_metrics(list(spec.metrics), c.data()))
    return result


def scenario_checks(result: RunResult) -> list[Check]:
    """The scenario's [[criteria]] of one run (agreed ones), a failed run's as not measured."""
    out = []
    sc_criteria = result.scenario.criteria
    for c in result.cases:
        prefix = result.spec.name + (f"/{c.name}" if c.name else "")
        where = c.label
        by_metric = {crit["metric"]: crit for crit in c.criteria}
        for spec in sc_criteria:
            metric = spec.metric
            if result.spec.agreed is not None and metric not in result.spec.agreed:
                continue
            got = by_metric.get(metric)
            lo, hi = spec.min, spec.max
            bound = " and ".join(
                ([f">= {fmt(lo)}"] if lo is not None else [])
                + ([f"<= {fmt(hi)}"] if hi is not None else [])
            )
            label = spec.label or metric
            source = spec.source or ""
            if got is None:
                why = result.error or f"{c.status}: {c.message}"
                out.append(
                    Check(
                        f"{prefix}.{metric}",
                        label,
                        source,
                        None,
                        bound,
                        False,
                        where,
                        f"not measured ({why})",
                    )
                )
            else:
                out.append(
                    Check(
                        f"{prefix}.{metric}",
                        label,
                        source,
                        got["value"],
                        bound,
                        bool(got["passed"]),
                        where,
                    )
                )
    return out


def run_report(
    out: Path,
    only: list[str] | None = None,
    build_dir: Path | None = None,
    scenarios: Path | None = None,
    bench_repeat: int = 3,
    log: Callable[[str], None] = lambda s: None,
) -> dict[str, Any]:
    """Run the selected experiments (all by default), write ``out/index.html``; return a summary."""
    from kneecosim.orchestration.cli import fmu_resolver
    from kneecosim.orchestration.plotting import plot_runs
    from kneecosim.orchestration.scenario import load_scenario
    from kneecosim.resources import scenarios_dir

    t_start = time.perf_counter()
    started = datetime.now(timezone.utc)
    load_at_start = os.getloadavg()
    experiments = select(only)
    ctx = ReportContext(
        Results(), fmu_resolver(build_dir), Path(scenarios or scenarios_dir()), bench_repeat
    )
    out.mkdir(parents=True, exist_ok=True)
    (out / "figures").mkdir(exist_ok=True)

    # Build (or check) every FMU the selected scenarios use, timed apart from the runs.
    t0 = time.perf_counter()
    needed = {s.scenario for e in experiments for s in (RUNS[n] for n in e.runs)}
    if any(e.measure for e in experiments):
        needed.add("fes_step.toml")
    fmus = sorted(
        {
            c.fmu
            for f in needed
            for c in load_scenario(ctx.scenarios / f).components.values()
            if not c.fmu.endswith(".fmu")
        }
    )
    for name in fmus:
        ctx.resolve(name)
    build_time = time.perf_counter() - t0
    log(f"FMUs ready ({', '.join(fmus)}) in {build_time:.1f} s")

    own_figure = {e.figure[0] for e in experiments if len(e.figure) == 1}
    sections = []
    for exp in experiments:
        t0 = time.perf_counter()
        new_runs = []
        for name in exp.runs:
            if name not in ctx.results.runs:
                log(f"{exp.key}: running {name}")
                ctx.results.runs[name] = _run(RUNS[name], ctx, out, name in own_figure)
                new_runs.append(name)
        measured = None
        if exp.measure is not None:
            log(f"{exp.key}: measuring")
            try:
                measured = exp.measure(ctx)
            except Exception as exc:  # noqa: BLE001 - shown as FAIL in the report
                measured = {"error": f"{type(exc).__name__}: {exc}"}
        figure, figure_note = None, ""
        if exp.figure:
            figure, figure_note = _figure(exp, ctx.results, out, plot_runs)
        rows, checks = exp.analyse(ctx.results) if exp.analyse else _overhead_analysis(measured)
        earlier = _earlier_runs(exp, experiments)
        scen_checks = [
            c for n in exp.runs if n not in earlier for c in scenario_checks(ctx.results.runs[n])
        ]
        sections.append(
            {
                "exp": exp,
                "rows": rows,
                "checks": scen_checks + checks,
                "figure": figure,
                "figure_note": figure_note,
                "measured": measured,
                "new_runs": new_runs,
                "time": time.perf_counter() - t0,
            }
        )
    total = time.perf_counter() - t_start
    page = render(sections, ctx, started, total, build_time, fmus, load_at_start)
    (out / "index.html").write_text(page, encoding="utf-8")
    all_checks = [c for s in sections for c in s["checks"]]
    return {
        "index": out / "index.html",
        "checks": all_checks,
        "passed": sum(c.passed for c in all_checks),
        "failed": [c for c in all_checks if not c.passed],
        "runs_failed": [n for n, r in ctx.results.runs.items() if not r.ok],
        "time": total,
    }


def _earlier_runs(exp: Experiment, experiments: list[Experiment]) -> set[str]:
    """Runs already shown by an experiment before ``exp`` (their criteria are listed there)."""
    seen: set[str] = set()
    for e in experiments:
        if e is exp:
            break
        seen.update(e.runs)
    return seen


def select(only: list[str] | None) -> list[Experiment]:
    if not only:
        return list(EXPERIMENTS)
    known = {e.key for e in EXPERIMENTS}
    unknown = [k for k in only if k not in known]
    if unknown:
        raise ValueError(
            f"unknown experiment(s) {', '.join(unknown)} (known: "
            f"{', '.join(e.key for e in EXPERIMENTS)})"
        )
    return [e for e in EXPERIMENTS if e.key in only]


def _figure(exp: Experiment, results: Results, out: Path, plot_runs) -> tuple[Path | None, str]:
    """The experiment's figure: a run's own figure.png, or the runs overlaid in one layout."""
    if len(exp.figure) == 1:
        run = results.runs[exp.figure[0]]
        path = run.summary.get("figure")
        if path and Path(path).exists():
            target = out / "figures" / f"{exp.key}.png"
            target.write_bytes(Path(path).read_bytes())
            return target, ""
        return None, f"no figure: {run.error or run.summary.get('message', 'run failed')}"
    runs = []
    for name in exp.figure:
        data = results.data(name)
        if data is not None and len(data["time"]) > 1:
            runs.append((exp.labels.get(name, RUNS[name].label), data))
    if not runs:
        return None, "no figure: the runs failed"
    layout = results.runs[exp.figure[0]].scenario.plot.layout()
    layout["title"] = exp.title
    target = plot_runs(layout, runs, out / "figures" / f"{exp.key}.png")
    note = "" if len(runs) == len(exp.figure) else "some runs failed and are not drawn"
    return target, note


# --------------------------------------------------------------------------------------
# Parameters and versions
# --------------------------------------------------------------------------------------
def _field_sources(cls: type) -> dict[str, str]:
    """The trailing ``# comment`` of each dataclass field in models/parameters.py (its source)."""
    try:
        lines = inspect.getsource(cls).splitlines()
    except (OSError, TypeError):
        return {}
    found = {}
    comment: list[str] = []
    for line in lines:
        stripped = line.strip()
        if stripped.startswith("#"):
            comment.append(stripped.lstrip("# "))
            continue
        match = re.match(r"\s+(\w+):[^=#]*=([^#]*)(#\s*(.+))?$", line)
        if match:
            found[match.group(1)] = (match.group(4) or " ".join(comment)).strip()
        comment = []
    return found


def _constant_source(module: Any, name: str) -> str:
    """The comment beside or just above a module-level constant of models/parameters.py."""
    try:
        lines = inspect.getsource(module).splitlines()
    except (OSError, TypeError):
        return ""
    for i, line in enumerate(lines):
        if re.match(rf"{name}\s*(:[^=]*)?=", line):
            if "#" in line:
                return line.split("#", 1)[1].strip()
            above = []
            j = i - 1
            while j >= 0 and lines[j].startswith("#"):
                above.insert(0, lines[j].lstrip("# ").strip())
                j -= 1
            return " ".join(above)
    return ""


def _value_text(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, tuple):
        return "(" + ", ".join(_value_text(v) for v in value) + ")"
    return str(value)


def parameter_tables() -> list[tuple[str, list[str], list[list[str]]]]:
    """(title, header, rows) of the parameter set in models/parameters.py."""
    from kneecosim.models import parameters as P

    tables = []
    knee_fields = [f.name for f in fields(P.KneeParams)]
    knee_src = _field_sources(P.KneeParams)
    tables.append(
        (
            "Knee presets (KneeParams; [FES] Tables 3-4, [AAN] Table I)",
            ["preset", *knee_fields],
            [
                [name, *(_value_text(getattr(k, f)) for f in knee_fields)]
                for name, k in P.KNEE_PRESETS.items()
            ]
            + [["source", *(knee_src.get(f, "") for f in knee_fields)]],
        )
    )
    for title, obj in (
        ("Quadriceps geometry ([FES] eq. 1, Table 1)", P.DEFAULT_GEOMETRY),
        ("DEMAR muscle ([FES] eqs. 4, 8, Table 5)", P.DEFAULT_DEMAR),
        ("Stimulation and recruitment", P.DEFAULT_STIMULATION),
        ("MPC ([FES] eqs. 19-20)", P.DEFAULT_MPC),
        ("Pole placement ([FES] eqs. 16-18)", P.DEFAULT_POLE_PLACEMENT),
        ("Observer (EKF, docs/physics.md §3)", P.DEFAULT_OBSERVER),
        ("EMG processing ([AAN] section III)", P.DEFAULT_EMG_FILTER),
        ("AAN gains ([AAN] eqs. 10-11, section IV)", P.DEFAULT_AAN_GAINS),
    ):
        src = _field_sources(type(obj))
        tables.append(
            (
                title,
                ["parameter", "value", "source / note"],
                [
                    [f.name, _value_text(getattr(obj, f.name)), src.get(f.name, "")]
                    for f in fields(obj)
                ],
            )
        )
    hill = [f.name for f in fields(P.HillMuscleParams)]
    per_muscle = [n for n in hill if isinstance(getattr(P.AAN_IDENTIFIED, n), tuple)]
    muscles = ["RF", "VL", "VM", "VI", "SM", "ST", "BL", "BS"]
    rows = []
    for preset in (P.AAN_IDENTIFIED, P.AAN_LITERATURE):
        for n in per_muscle:
            rows.append([preset.label, n, *(_value_text(v) for v in getattr(preset, n))])
    scalars = ", ".join(
        f"{n} = {_value_text(getattr(P.AAN_IDENTIFIED, n))}"
        for n in hill
        if n not in per_muscle and n != "label"
    )
    tables.append(
        (
            f"Hill muscles ([AAN] Table II; SI units; {scalars})",
            ["set", "parameter", *muscles],
            rows,
        )
    )
    consts = []
    for name in (
        "AAN_TAU_MAX",
        "FES_BIAS_TIME_CONSTANT",
        "EMG_MVC_RMS_MV",
        "EMG_BAND_HZ",
        "EMG_SENSOR_NOISE_MV",
        "FES_PARAMETER_SPREAD",
        "G",
    ):
        if hasattr(P, name):
            consts.append([name, _value_text(getattr(P, name)), _constant_source(P, name)])
    tables.append(("Other constants", ["name", "value", "source / note"], consts))
    return tables


def software_versions() -> list[tuple[str, str]]:
    rows = [("python", sys.version.split()[0] + f" ({platform.python_implementation()})")]
    for name in VERSIONED:
        try:
            rows.append((name, importlib.metadata.version(name)))
        except importlib.metadata.PackageNotFoundError:
            rows.append((name, "not installed"))
    try:
        from kneecosim.fmus.build import source_hash

        rows.append(("FMU sources (sha256)", source_hash()[:16]))
    except Exception:  # noqa: BLE001 - provenance only
        pass
    rows.append(("git commit", _git_commit()))
    rows.append(("platform", f"{platform.platform()}, {os.cpu_count()} CPUs"))
    return rows


def _git_commit() -> str:
    """HEAD and whether the working tree differs (read-only git calls)."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=REPO,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=REPO,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    if not head:
        return "unknown (not a git checkout)"
    return head + (" with uncommitted changes" if dirty.strip() else "")


# --------------------------------------------------------------------------------------
# HTML
# --------------------------------------------------------------------------------------
CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1100px;
margin:2em auto;padding:0 1em;color:#222;line-height:1.4}
h1{font-size:1.6em}
h2{font-size:1.3em;border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}
h3{font-size:1.05em;margin-bottom:.3em}
table{border-collapse:collapse;margin:.5em 0 1em;font-size:.9em;width:100%}
th,td{border:1px solid #ddd;padding:.3em .5em;text-align:left;vertical-align:top}
th{background:#f3f3f3}td.value,td.num{white-space:nowrap}
.mark{font-weight:bold;text-align:center;white-space:nowrap}
.PASS{color:#fff;background:#2e7d32}.FAIL{color:#fff;background:#c62828}.NA{color:#555;background:#eee}
img{max-width:100%;border:1px solid #eee}.note{color:#555;font-size:.9em}
.summary{font-size:1.1em;padding:.6em;border:1px solid #ccc;background:#fafafa}
code{background:#f3f3f3;padding:0 .2em}details{margin:.5em 0}
"""


def _e(text: Any) -> str:
    return html.escape(str(text), quote=True)


def _mark(passed: bool | None) -> str:
    if passed is None:
        return '<td class="mark NA">n/a</td>'
    word = "PASS" if passed else "FAIL"
    return f'<td class="mark {word}">{word}</td>'


def _table(header: list[str], rows: list[list[str]], raw: bool = False) -> str:
    head = "".join(f"<th>{_e(h)}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{c if raw else _e(c)}</td>" for c in row) + "</tr>" for row in rows
    )
    return f"<table><tr>{head}</tr>{body}</table>"


def _check_value(c: Check) -> str:
    if c.shown is not None:
        return c.shown
    return fmt(c.value, digits=4)


def _checks_table(checks: list[Check]) -> str:
    if not checks:
        return '<p class="note">No agreed criterion for this experiment.</p>'
    rows = []
    for c in checks:
        rows.append(
            f'<tr class="criterion" data-key="{_e(c.key)}"><td>{_e(c.label)}</td>'
            f"<td>{_e(c.where)}</td><td>{_e(c.source)}</td><td>{_e(c.bound)}</td>"
            f'<td class="value">{_e(_check_value(c))}</td>{_mark(c.passed)}</tr>'
        )
    head = (
        "<tr><th>criterion</th><th>run</th><th>source</th><th>bound</th><th>measured</th>"
        "<th>mark</th></tr>"
    )
    return f"<table>{head}{''.join(rows)}</table>"


def _listed(checks: list[Check]) -> str:
    """Several checks' values in one cell: 'label [run]: value; ...'."""
    if len(checks) == 1:
        return _check_value(checks[0])
    same_label = len({c.label for c in checks}) == 1
    return "; ".join(
        f"{c.where if same_label else c.label + (f' [{c.where}]' if c.where else '')}: "
        f"{_check_value(c)}"
        for c in checks
    )


def _rows_table(rows: list[Row], checks: list[Check]) -> str:
    by_key: dict[str, list[Check]] = {}
    for c in checks:
        by_key.setdefault(c.key, []).append(c)
    out = []
    for r in rows:
        linked = _matching(r.check, by_key) if r.check else []
        mark = _mark(all(c.passed for c in linked)) if linked else _mark(None)
        ours = r.ours if r.ours is not None else (_listed(linked) if linked else "not measured")
        out.append(
            f"<tr><td>{_e(r.quantity)}</td><td>{_e(r.paper)}</td><td>{_e(ours)}</td>"
            f'<td class="note">{_e(r.note)}</td>{mark}</tr>'
        )
    head = (
        "<tr><th>quantity</th><th>paper</th><th>ours</th><th>note</th><th>agreed "
        "criterion</th></tr>"
    )
    return f"<table>{head}{''.join(out)}</table>"


def _matching(pattern: str, by_key: dict[str, list[Check]]) -> list[Check]:
    return [c for key, cs in by_key.items() if fnmatch.fnmatchcase(key, pattern) for c in cs]


def _img(path: Path, alt: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img class="figure" alt="{_e(alt)}" src="data:image/png;base64,{data}">'


def _runs_table(exp: Experiment, results: Results, new_runs: list[str]) -> str:
    rows = []
    for name in exp.runs:
        run = results.runs[name]
        overrides = ", ".join(f"{k} = {v}" for k, v in run.spec.overrides.items()) or "none"
        for i, c in enumerate(run.cases):
            whole = fmt(run.wall, "s") + (
                f" (all {len(run.cases)} cases)" if len(run.cases) > 1 else ""
            )
            rows.append(
                [
                    name + (f"/{c.name}" if c.name else ""),
                    run.spec.scenario,
                    overrides,
                    c.status + ("" if c.status == "ok" else f": {c.message}"),
                    fmt(c.loop_wall, "s"),
                    fmt(c.real_time_factor),
                    ""
                    if i
                    else whole + ("" if name in new_runs else " (run for an earlier experiment)"),
                ]
            )
        if run.error:
            rows.append([name, run.spec.scenario, overrides, f"error: {run.error}", "", "", ""])
    header = [
        "run",
        "scenario",
        "overrides",
        "status",
        "master loop",
        "real-time factor",
        "whole run (load, run, write)",
    ]
    return _table(header, rows)


_FMU_PARAMETERS: dict[Path, list[tuple[str, str, str]]] = {}


def fmu_parameters(path: Path) -> list[tuple[str, str, str]]:
    """(name, start value, unit) of every parameter in an FMU's modelDescription.xml."""
    if path not in _FMU_PARAMETERS:
        from fmpy import read_model_description

        md = read_model_description(str(path))
        _FMU_PARAMETERS[path] = [
            (v.name, str(v.start), getattr(v, "unit", None) or "")
            for v in md.modelVariables
            if v.causality == "parameter"
        ]
    return _FMU_PARAMETERS[path]


def _scenario_parameters(exp: Experiment, ctx: ReportContext) -> str:
    """Every FMU parameter each run used: the FMU's default, or (bold) what the scenario set."""
    parts = []
    for name in exp.runs:
        run = ctx.results.runs[name]
        rows = []
        for comp in run.scenario.components.values():
            try:
                path = run.scenario.resolve_fmu(comp.fmu) or ctx.resolve(comp.fmu)
                defaults = fmu_parameters(Path(path))
            except Exception:  # noqa: BLE001 - provenance only: fall back to the scenario's
                defaults = [(k, "", "") for k in comp.parameters]
            cells = []
            for var, start, unit in defaults:
                if var in comp.parameters:
                    text = f"<b>{_e(var)} = {_e(_value_text(comp.parameters[var]))}</b>"
                else:
                    text = f"{_e(var)} = {_e(start)}"
                cells.append(text + (f" {_e(unit)}" if unit else ""))
            rows.append([_e(comp.name), _e(comp.fmu), ", ".join(cells)])
        for case in run.scenario.cases:
            if case.set:
                rows.append(
                    [
                        _e(f"case {case.name}"),
                        "",
                        _e(", ".join(f"{k} = {_value_text(v)}" for k, v in case.set.items())),
                    ]
                )
        parts.append(
            f"<h3>{_e(name)} ({_e(run.spec.scenario)})</h3>"
            + _table(
                [
                    "component",
                    "FMU",
                    "parameters (bold: set by the scenario or "
                    "the report's overrides; others: the FMU's defaults)",
                ],
                rows,
                raw=True,
            )
        )
    return (
        "<details><summary>Parameters of every FMU in these runs</summary>"
        + "".join(parts)
        + "</details>"
    )


def _acceptance(by_key: dict[str, list[Check]], selected: set[str]) -> str:
    rows = []
    for issue, text, keys, note in ACCEPTANCE:
        linked = [c for k in keys for c in _matching(k, by_key)]
        if not keys:
            rows.append(
                f"<tr><td>{_e(issue)}</td><td>{_e(text)}</td><td>{_e(note)}</td>{_mark(None)}</tr>"
            )
            continue
        exp_keys = {k.split(".")[0].split("/")[0] for k in keys}
        if not linked:
            ran = any(_experiment_of(k) in selected for k in exp_keys)
            why = (
                f"not measured: the scenario no longer declares this criterion ({', '.join(keys)})"
                if ran
                else "not run in this report (--only)"
            )
            rows.append(
                f"<tr><td>{_e(issue)}</td><td>{_e(text)}</td><td>{_e(why)}</td>"
                f"{_mark(False) if ran else _mark(None)}</tr>"
            )
            continue
        rows.append(
            f"<tr><td>{_e(issue)}</td><td>{_e(text)}</td><td>{_e(_listed(linked))}</td>"
            f"{_mark(all(c.passed for c in linked))}</tr>"
        )
    head = "<tr><th>issue</th><th>acceptance item</th><th>measured</th><th>mark</th></tr>"
    return f"<table>{head}{''.join(rows)}</table>"


def _experiment_of(prefix: str) -> str:
    """Experiment key owning a check-key prefix (a run name or an experiment key)."""
    for exp in EXPERIMENTS:
        if prefix == exp.key or prefix in exp.runs:
            return exp.key
    return prefix


def render(
    sections: list[dict[str, Any]],
    ctx: ReportContext,
    started: datetime,
    total: float,
    build_time: float,
    fmus: list[str],
    load_at_start: tuple[float, ...],
) -> str:
    checks = [c for s in sections for c in s["checks"]]
    by_key: dict[str, list[Check]] = {}
    for c in checks:
        by_key.setdefault(c.key, []).append(c)
    failed = [c for c in checks if not c.passed]
    n_fig = sum(1 for s in sections if s["figure"] is not None)
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        f"<meta name='kneecosim-figures' content='{n_fig}'>",
        "<title>kneecosim reproduction report</title>",
        f"<style>{CSS}</style></head><body>",
        "<h1>kneecosim: reproduction of [FES] and [AAN]</h1>",
        "<p>[FES]: Mohammed, Poignet, Fraisse, Guiraud, <i>Toward lower limbs movement "
        "restoration with input-output feedback linearization and model predictive control "
        "through functional electrical stimulation</i>, Control Engineering Practice 20 (2012) "
        "182-195. [AAN]: <i>Real-Time EMG driven Lower Limb Actuated Orthosis for Assistance As "
        "Needed Movement Strategy</i>. Every experiment below is a scenario of "
        "<code>scenarios/</code> run by <code>kneecosim run</code>'s runner; the marks are the "
        "scenarios' criteria and the cross-run checks of this report.</p>",
        f"<p class='summary'>Generated {_e(started.strftime('%Y-%m-%d %H:%M UTC'))} in "
        f"{total:.1f} s. <b>{len(checks) - len(failed)} of {len(checks)} criteria pass"
        f"</b>, {len(failed)} fail. Timings are wall-clock on this machine "
        f"({os.cpu_count()} CPUs, load average {load_at_start[0]:.2f} at the start, "
        f"{os.getloadavg()[0]:.2f} at the end, over 1 min): other work slows them.</p>",
    ]
    if failed:
        parts.append(
            "<p>Failing:</p><ul>"
            + "".join(
                f"<li><a href='#{_e(_experiment_of(c.key.split('.')[0].split('/')[0]))}'>"
                f"{_e(c.key)}</a>: {_e(c.label)} = {_e(_check_value(c))} (bound {_e(c.bound)})</li>"
                for c in failed
            )
            + "</ul>"
        )
    parts.append(
        "<h2 id='contents'>Contents</h2><ul>"
        + "".join(
            f"<li><a href='#{_e(s['exp'].key)}'>{_e(s['exp'].title)}</a></li>" for s in sections
        )
        + "<li><a href='#acceptance'>Acceptance lists of issues 2 and 8</a></li>"
        "<li><a href='#parameters'>Parameter set</a></li>"
        "<li><a href='#software'>Software and timing</a></li></ul>"
    )
    for s in sections:
        exp: Experiment = s["exp"]
        parts.append(
            f"<section class='experiment' id='{_e(exp.key)}'>"
            f"<h2>{_e(exp.title)}</h2><p>{_e(exp.what)}</p>"
        )
        parts.append("<h3>The paper beside ours</h3>" + _rows_table(s["rows"], s["checks"]))
        if exp.key == "aan_resist":
            parts.append(f"<p class='note'>{_e(LAMBDA_NOTE)}</p>")
        parts.append("<h3>Criteria</h3>" + _checks_table(s["checks"]))
        if s["figure"] is not None:
            parts.append("<h3>Figure</h3>" + _img(s["figure"], exp.title))
        elif exp.figure:
            parts.append(f"<p class='FAIL'>{_e(s['figure_note'])}</p>")
        if s["figure_note"] and s["figure"] is not None:
            parts.append(f"<p class='note'>{_e(s['figure_note'])}</p>")
        if exp.runs:
            parts.append("<h3>Runs</h3>" + _runs_table(exp, ctx.results, s["new_runs"]))
            parts.append(_scenario_parameters(exp, ctx))
        if s["measured"] and "error" in s["measured"]:
            parts.append(f"<p class='FAIL'>measurement failed: {_e(s['measured']['error'])}</p>")
        parts.append(f"<p class='note'>This experiment took {s['time']:.1f} s.</p></section>")
    selected = {s["exp"].key for s in sections}
    parts.append(
        "<h2 id='acceptance'>Acceptance lists of issues 2 and 8</h2>"
        + _acceptance(by_key, selected)
    )
    parts.append(
        "<h2 id='parameters'>Parameter set</h2><p>The defaults of "
        "<code>models/parameters.py</code> (the FMUs' parameter defaults); each "
        "experiment lists what its scenario sets. SI units, angles in rad.</p>"
    )
    for title, header, rows in parameter_tables():
        parts.append(f"<h3>{_e(title)}</h3>" + _table(header, rows))
    parts.append(
        "<h2 id='software'>Software and timing</h2>"
        + _table(["software", "version"], [list(r) for r in software_versions()])
    )
    timing = [["FMU build / up-to-date check", ", ".join(fmus), f"{build_time:.1f} s"]]
    timing += [
        [s["exp"].key, ", ".join(s["new_runs"]) or "-", f"{s['time']:.1f} s"] for s in sections
    ]
    timing.append(["total", "", f"{total:.1f} s"])
    parts.append(_table(["experiment", "runs done", "wall time"], timing))
    parts.append("</body></html>")
    return "\n".join(parts)


# --------------------------------------------------------------------------------------
# Command
# --------------------------------------------------------------------------------------
def _cmd_report(args: argparse.Namespace) -> int:
    from kneecosim.orchestration.cli import UsageError, make_output_folder

    only = [k.strip() for k in args.only.split(",") if k.strip()] if args.only else None
    try:
        select(only)
    except ValueError as exc:
        raise UsageError(f"--only: {exc}") from None
    out = Path(args.out)
    make_output_folder(out)

    def log(text: str) -> None:
        if not args.quiet:
            print(f"report: {text}", file=sys.stderr, flush=True)

    summary = run_report(out, only, args.build_dir, args.scenarios, args.bench_repeat, log)
    n = len(summary["checks"])
    print(
        f"report: {summary['passed']} of {n} criteria pass, {len(summary['failed'])} fail, "
        f"in {summary['time']:.1f} s; {summary['index']}"
    )
    for c in summary["failed"]:
        print(f"  FAIL {c.key}: {_check_value(c)} (bound {c.bound})")
    if summary["runs_failed"]:
        print(f"report: run(s) failed: {', '.join(summary['runs_failed'])}", file=sys.stderr)
        return 1
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="run every paper experiment and write DIR/index.html")
    p.add_argument("--out", required=True, help="output folder (index.html, runs/, figures/)")
    p.add_argument(
        "--only",
        help="comma-separated experiments (default all: "
        + ", ".join(e.key for e in EXPERIMENTS)
        + ")",
    )
    p.add_argument("--build-dir", type=Path, default=None, help="where the FMUs are built")
    p.add_argument(
        "--scenarios",
        type=Path,
        default=None,
        help="folder of the scenario files (default: the scenarios shipped with kneecosim)",
    )
    p.add_argument(
        "--bench-repeat",
        type=int,
        default=3,
        help="best of N for the master-overhead measurement (default 3)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=_cmd_report)
