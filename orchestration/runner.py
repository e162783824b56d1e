"""Run a scenario (or each of its cases) into a folder: results.csv, summary.json, figure.png."""

from __future__ import annotations

import copy
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from kneecosim.orchestration.master import FmuResolver, RunResult, System
from kneecosim.orchestration.metrics import MetricError, compute_metrics, evaluate_criteria
from kneecosim.orchestration.plotting import plot_runs
from kneecosim.orchestration.recorder import Recorder, write_summary
from kneecosim.orchestration.scenario import Scenario, ScenarioError, apply_overrides


def _progress_bar(scenario: Scenario, enabled: bool) -> tuple[Callable[[float], None] | None, Any]:
    if not enabled:
        return None, None
    from tqdm import tqdm

    total = scenario.stop_time - scenario.start_time
    bar = tqdm(
        total=round(total, 6),
        unit="sim s",
        desc=scenario.name,
        leave=False,
        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} sim s "
        "[{elapsed}<{remaining}]",
        file=sys.stderr,
    )

    def update(t: float) -> None:
        bar.update(round(t - scenario.start_time - bar.n, 6))

    return update, bar


def run_single(
    scenario: Scenario,
    out_dir: Path | None,
    resolve_fmu: FmuResolver,
    progress: bool = False,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Run one scenario; return (summary, recorded arrays). Writes into out_dir if given."""
    system = System(scenario, resolve_fmu)
    recorder = Recorder(out_dir / "results.csv" if out_dir else None, system.recorded_names)
    update, bar = _progress_bar(scenario, progress)
    try:
        result: RunResult = system.run(recorder, update)
    finally:
        recorder.close()
        if bar is not None:
            bar.close()
        system.free()
    data = recorder.arrays()
    summary: dict[str, Any] = {
        "scenario": scenario.name,
        "file": scenario.where,
        "status": result.status,
        "message": result.message,
        "failed_instance": result.failed_instance,
        "failed_time": result.failed_time,
        "start_time": scenario.start_time,
        "stop_time": scenario.stop_time,
        "end_time": result.end_time,
        "step": scenario.step,
        "algorithm": scenario.algorithm,
        "order": [c.name for c in system.order],
        "steps": result.steps,
        "rows": len(recorder.rows),
        "wall_time": result.wall_time,
        "real_time_factor": (result.end_time - scenario.start_time) / result.wall_time
        if result.wall_time > 0
        else None,
        "fmu_step_wall_time": result.step_wall_time,
        "warnings": [
            f"input {n} is not connected and has no start value" for n in system.unconnected_inputs
        ],
    }
    if result.status == "ok":
        try:
            metrics = compute_metrics(scenario.metrics, data)
        except MetricError as exc:
            raise ScenarioError(f"{scenario.where}: {exc}") from None
        summary["metrics"] = metrics
        summary["criteria"] = evaluate_criteria(scenario.criteria, metrics)
        summary["all_criteria_passed"] = all(c["passed"] for c in summary["criteria"])
    if out_dir is not None:
        write_summary(out_dir / "summary.json", summary)
    return summary, data


def run_scenario(
    scenario: Scenario,
    out_dir: Path,
    resolve_fmu: FmuResolver,
    overrides: dict[str, Any] | None = None,
    progress: bool = False,
    figure: bool = True,
) -> dict[str, Any]:
    """Run a scenario, or each of its ``[[cases]]`` into ``out_dir/<case>/``; draw the figure."""
    overrides = overrides or {}
    wall0 = time.perf_counter()
    if not scenario.cases:
        sc = copy.deepcopy(scenario)
        apply_overrides(sc, overrides)
        summary, data = run_single(sc, out_dir, resolve_fmu, progress)
        runs = [(sc.name, data)] if summary["status"] == "ok" or len(data["time"]) > 1 else []
    else:
        runs, cases = [], []
        for case in scenario.cases:
            sc = copy.deepcopy(scenario)
            apply_overrides(sc, case.set, where=f"case '{case.name}'")
            apply_overrides(sc, overrides)
            sc.name = f"{scenario.name}/{case.name}"
            case_summary, data = run_single(sc, out_dir / case.name, resolve_fmu, progress)
            case_summary["case"] = case.name
            case_summary["label"] = case.label
            cases.append(case_summary)
            runs.append((case.label, data))
        failed = [c for c in cases if c["status"] != "ok"]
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
    if figure and scenario.plot.get("panels") and runs:
        summary["figure"] = str(plot_runs(scenario.plot, runs, out_dir / "figure.png"))
        write_summary(out_dir / "summary.json", summary)
    return summary
