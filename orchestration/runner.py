"""Run a scenario (or each of its cases) into a folder: results.csv, summary.json, figure.png."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from kneecosim.orchestration.guard import crash_guard
from kneecosim.orchestration.guard.limits import expected_rows, plan_recording
from kneecosim.orchestration.master.loading import FmuResolver
from kneecosim.orchestration.master.outcome import RunResult
from kneecosim.orchestration.master.pacing import Realtime
from kneecosim.orchestration.master.system import System
from kneecosim.orchestration.master.wiring import check_without_instantiating
from kneecosim.orchestration.outputs.formats import describe_columns, write_outputs
from kneecosim.orchestration.outputs.metrics import (
    MetricError,
    compute_metrics,
    criteria_for_case,
    evaluate_criteria,
)
from kneecosim.orchestration.outputs.recorder import Recorder, write_summary
from kneecosim.orchestration.outputs.run_folder import prepare_output_folder, seal_output_folder
from kneecosim.orchestration.scenario.schema import (
    Scenario,
    ScenarioError,
    apply_overrides,
    check_recorded,
)

#: Run statuses that are no failure: the stop time reached, or an FMU asked to end the run.
ENDED_NORMALLY = ("ok", "terminated")


def _progress_bar(scenario: Scenario, enabled: bool) -> tuple[Callable[[float], None] | None, Any]:
    if not enabled:
        return None, None
    from tqdm.auto import tqdm  # a widget in a notebook, text in a terminal

    total = scenario.stop_time - scenario.start_time
    bar = tqdm(
        total=round(total, 6),
        unit="sim s",
        desc=scenario.name,
        leave=True,  # the finished bar stays: how long the run took
        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} sim s "
        "[{elapsed}<{remaining}]",
        file=sys.stderr,
    )

    def update(t: float) -> None:
        done = min(round(t - scenario.start_time, 6), bar.total)  # never past the end
        bar.update(done - bar.n)

    return update, bar


def warn(message: str) -> None:
    """A warning for the user: one line on stderr."""
    print(f"kneecosim: warning: {' '.join(message.split())}", file=sys.stderr, flush=True)


def _summary(scenario: Scenario, system: System, result: RunResult, rows: int) -> dict[str, Any]:
    summary: dict[str, Any] = {
        "scenario": scenario.name,
        "file": scenario.where,
        "status": result.status,
        "message": result.message,
        "failed_instance": result.failed_instance,
        "failed_time": result.failed_time,
        "fault": result.fault,
        "terminated_by": result.terminated_by,
        "start_time": scenario.start_time,
        "stop_time": scenario.stop_time,
        "end_time": result.end_time,
        "step": scenario.step,
        "algorithm": scenario.algorithm,
        "order": [c.name for c in system.order],
        "steps": result.steps,
        "rows": rows,
        "wall_time": result.wall_time,
        "real_time_factor": (result.end_time - scenario.start_time) / result.wall_time
        if result.wall_time > 0
        else None,
        "fmu_step_wall_time": result.step_wall_time,
        "stepping": dict(system.stepping),
        **({"realtime": system.realtime_summary} if system.realtime_summary else {}),
        "warnings": [
            f"input {n} is not connected and has no start value" for n in system.unconnected_inputs
        ],
    }
    if result.status not in ENDED_NORMALLY:
        summary["fmu_log"] = result.fmu_log
        if result.traceback:
            summary["traceback"] = result.traceback
    return summary


def _abandon(
    scenario: Scenario, out_dir: Path | None, recorder: Recorder, system: System, fmt: str
):
    """The watchdog's last resort for a step stuck in native code: keep the results, exit 1."""

    def on_hang(make_result) -> None:
        try:
            result = make_result()
            recorder.close()  # whole rows: the main thread is stuck inside the FMU, not writing
            summary = _summary(scenario, system, result, recorder.count)
            if out_dir is not None:
                _write_outputs(out_dir, recorder, system, fmt)
                write_summary(out_dir / "summary.json", summary)
            line = f"{scenario.name}: failed ({result.message}); results in {out_dir}"
            print(line, file=sys.stderr, flush=True)
            for fmu in system.files:
                fmu.cleanup()
        finally:
            crash_guard.report_exit(1)  # an exit on purpose, not a crash
            os._exit(1)  # the stuck step cannot be freed; the process ends with it

    return on_hang


def _write_outputs(out_dir: Path, recorder: Recorder, system: System, fmt: str) -> None:
    """results.json (units) and, unless CSV (streamed), the results file in ``fmt``."""

    def variable(name: str) -> Any:
        instance, _, var = name.partition(".")
        return system.components[instance].fmu.variables[var.split("[")[0]]  # an array element

    columns = describe_columns(system.recorded_names, variable)
    write_outputs(out_dir, recorder.arrays(), columns, fmt)


def run_single(
    scenario: Scenario,
    out_dir: Path | None,
    resolve_fmu: FmuResolver,
    progress: bool = False,
    abandon_hung_steps: bool = False,
    output_format: str = "csv",
    stepping: str = "auto",
    realtime: Realtime | None = None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Run one scenario; return (summary, recorded arrays). Writes into out_dir if given.

    A failed or interrupted run still returns (status in the summary): the rows recorded up to
    the failing step are in results.csv and the arrays. ``abandon_hung_steps`` lets the step
    watchdog end the process (exit status 1, files written) when a step is stuck in native code
    past ``simulation.step_timeout`` (for the CLI; a library caller would rather wait).
    ``output_format`` is csv (streamed), mat or parquet (written when the run ends); each comes
    with results.json, the units of every column (see ``output_formats``). ``stepping``:
    "auto" steps in the compiled kernel when every FMU is native (``step_kernel``), "python"
    forces the Python loop (the reference), "compiled" the kernel (an error if it cannot).
    """
    # before the FMUs load: a crash while instantiating one names it, and leaves a summary
    crash_guard.announce_run(scenario, out_dir, [], list(scenario.components), False)
    system = System(scenario, resolve_fmu, stepping=stepping, realtime=realtime)
    try:
        missing = system.unconnected_inputs
        if missing:
            warn(
                f"{scenario.where}: input{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
                f"{'are' if len(missing) > 1 else 'is'} not connected and "
                f"{'have' if len(missing) > 1 else 'has'} no start value (the FMU gets NaN)"
            )
        check_recorded(scenario, system.recorded_names)
        keep = plan_recording(scenario, len(system.recorded_names), output_format, out_dir)
        streamed = out_dir / "results.csv" if out_dir and output_format == "csv" else None
        recorder = Recorder(
            streamed, system.recorded_names, keep=keep, expected_rows=expected_rows(scenario)
        )
        crash_guard.announce_run(
            scenario, out_dir, recorder.names, list(system.components), streamed is not None
        )
    except BaseException:
        system.free()
        raise
    update, bar = _progress_bar(scenario, progress)
    on_hang = (
        _abandon(scenario, out_dir, recorder, system, output_format) if abandon_hung_steps else None
    )
    try:
        result: RunResult = system.run(recorder, update, on_hang)
    finally:
        recorder.close()
        if bar is not None:
            bar.close()
        try:
            if out_dir is not None:  # whatever ended the run: the rows recorded and their units
                _write_outputs(out_dir, recorder, system, output_format)
        except OSError as exc:  # a full disk: the rows streamed so far stay; say what is missing
            warn(f"cannot write the outputs in {out_dir}: {exc.strerror or exc}")
        finally:
            system.free()
    data = recorder.arrays()
    summary = _summary(scenario, system, result, recorder.count)
    metric_error = None
    if result.status in ENDED_NORMALLY:
        try:
            metrics = compute_metrics(scenario.metrics, data)
            summary["metrics"] = metrics
            criteria = criteria_for_case(scenario.criteria, None)  # a case's were chosen
            summary["criteria"] = evaluate_criteria(criteria, metrics)
            summary["all_criteria_passed"] = all(c["passed"] for c in summary["criteria"])
        except MetricError as exc:  # a declaration the data cannot meet; anything else is a bug
            metric_error = ScenarioError(f"{scenario.where}: metrics/criteria: {exc}")
            summary["metrics_error"] = str(metric_error)
    if out_dir is not None:
        if system.pacer is not None:
            system.pacer.write_lateness(out_dir / "lateness.csv", scenario.start_time)
        write_summary(out_dir / "summary.json", summary)
        crash_guard.announce_done(out_dir)
    if metric_error is not None:
        raise metric_error
    return summary, data


def run_scenario(
    scenario: Scenario,
    out_dir: Path,
    resolve_fmu: FmuResolver,
    overrides: dict[str, Any] | None = None,
    progress: bool = False,
    figure: bool = True,
    abandon_hung_steps: bool = False,
    output_format: str = "csv",
    figure_formats: tuple[str, ...] = (),
    stepping: str = "auto",
    realtime: Realtime | None = None,
) -> dict[str, Any]:
    """Run a scenario, or each of its ``[[cases]]`` into ``out_dir/<case>/``; draw the figure
    (``figure.png``, plus ``figure.svg`` / ``figure.pdf`` for each of ``figure_formats``);
    ``stepping`` and ``realtime`` as for :func:`run_single`."""
    overrides = overrides or {}
    wall0 = time.perf_counter()
    planned = case_scenarios(scenario, overrides)
    for sc in planned.values():  # every case's input checked before anything is written
        wiring = check_without_instantiating(sc, resolve_fmu)
        check_recorded(sc, [f"{c}.{v}" for c, v in wiring.record])
    prepare_output_folder(out_dir, [c.name for c in scenario.cases])
    try:
        return _run_planned(
            scenario,
            planned,
            out_dir,
            resolve_fmu,
            wall0,
            (progress, abandon_hung_steps, output_format, stepping, realtime),
            figure,
            figure_formats,
        )
    finally:
        seal_output_folder(out_dir)


def case_scenarios(scenario: Scenario, overrides: dict[str, Any]) -> dict[str | None, Scenario]:
    """What each run of ``scenario`` runs: case name -> the case's scenario (its ``set``, then
    ``overrides``; its own criteria); ``{None: ...}`` for a scenario without cases."""
    if not scenario.cases:
        return {None: apply_overrides(scenario, overrides)}
    planned: dict[str | None, Scenario] = {}
    for case in scenario.cases:
        sc = apply_overrides(scenario, case.set, where=f"case '{case.name}'")
        sc = apply_overrides(sc, overrides).renamed(f"{scenario.name}/{case.name}")
        planned[case.name] = sc.model_copy(
            update={"criteria": criteria_for_case(sc.criteria, case.name)}
        )
    return planned


def _run_planned(
    scenario: Scenario,
    planned: dict[str | None, Scenario],
    out_dir: Path,
    resolve_fmu: FmuResolver,
    wall0: float,
    options: tuple[bool, bool, str, str, Realtime | None],
    figure: bool,
    figure_formats: tuple[str, ...],
) -> dict[str, Any]:
    progress, abandon_hung_steps, output_format, stepping, realtime = options
    if not scenario.cases:
        sc = planned[None]
        summary, data = run_single(sc, out_dir, resolve_fmu, *options)
        ok = summary["status"] in ENDED_NORMALLY
        runs = [(sc.name, data)] if ok or len(data["time"]) > 1 else []
    else:
        runs, cases = [], []
        for case in scenario.cases:
            sc = planned[case.name]
            try:
                case_summary, data = run_single(sc, out_dir / case.name, resolve_fmu, *options)
            except OSError as exc:  # --out became unwritable between cases: a failed run
                reason = f"cannot write into {out_dir / case.name}: {exc.strerror or exc}"
                case_summary = {"scenario": sc.name, "status": "failed", "message": reason}
                case_summary["fault"] = "write"
                data = {"time": np.zeros(0)}
            case_summary["case"] = case.name
            case_summary["label"] = case.display
            if case.law is not None:
                case_summary["law"] = case.law
                case_summary["note"] = case.note
            cases.append(case_summary)
            runs.append((case.display, data, case.law or "paper"))
            if case_summary["status"] == "interrupted":
                break  # Ctrl-C ends the whole command, not one case
        failed = [c for c in cases if c["status"] not in ENDED_NORMALLY]
        summary = {
            "scenario": scenario.name,
            "file": scenario.where,
            "status": "ok" if not failed else failed[0]["status"],
            "message": "completed"
            if not failed
            else f"case '{failed[0]['case']}': {failed[0]['message']}",
            "cases": cases,
            "all_criteria_passed": all(c.get("all_criteria_passed", False) for c in cases),
            "wall_time": time.perf_counter() - wall0,
        }
        write_summary(out_dir / "summary.json", summary)
    if figure and scenario.plot.panels and runs:
        from kneecosim.orchestration.outputs.plotting import (
            plot_runs,  # matplotlib: only when drawing
        )

        layout = scenario.plot.layout()
        if summary["status"] in ENDED_NORMALLY:  # the results are written: a failure is a bug
            try:
                png = plot_runs(layout, runs, out_dir / "figure.png", figure_formats)
                summary["figure"] = str(png)
            except OSError as exc:  # a full disk: the run's outputs are not whole
                reason = f"cannot write the figure in {out_dir}: {exc.strerror or exc}"
                warn(reason)
                summary.update(status="failed", message=reason, fault="write")
        else:
            try:
                png = plot_runs(layout, runs, out_dir / "figure.png", figure_formats)
                summary["figure"] = str(png)
            except Exception as exc:  # noqa: BLE001 - fault boundary: a failed run's rows
                warn(f"{scenario.where}: no figure of the failed run ({type(exc).__name__}: {exc})")
        write_summary(out_dir / "summary.json", summary)
    return summary
