"""One sweep run on a worker: its task, its folder (written under a temporary name, renamed when
complete), its row of runs.csv, and what makes a finished run reusable on resume."""

from __future__ import annotations

import contextlib
import csv
import datetime as _dt
import hashlib
import io
import json
import os
import pickle
import shutil
import subprocess
import sys
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from kneecosim.orchestration.scenario.base import ScenarioError
from kneecosim.orchestration.scenario.metric_tables import Metric
from kneecosim.orchestration.scenario.schema import Scenario
from kneecosim.orchestration.sweep.schema import SweepSpec
from kneecosim.orchestration.sweep.schema import cell as _cell

FINISHED = ("ok", "failed")


def _csv_text(header: list[str], rows: list[list[str]]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return buf.getvalue()


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


# -- running one case (on a worker) ----------------------------------------------------------
@dataclass
class CaseTask:
    """Everything a worker needs for one run (picklable, no reference to the client)."""

    run_id: str
    scenario: Scenario  # overrides applied, every FMU an absolute path
    run_dir: str
    fingerprint: str
    prefix: list[str]  # the row's first cells: run id, sample, parameter values
    metric_columns: list[str]
    extra_metrics: list[Metric]
    has_criteria: bool
    isolation: str
    keep_results: bool = True  # the run's results file (else summary.json only)
    reuse: bool = True  # reset and reuse the worker's FMU instances between runs


def _no_resolver(name: str) -> Path:
    raise ScenarioError(f"FMU '{name}' was not prepared by the sweep client")


def _failed_row(task: CaseTask, reason: str) -> list[str]:
    empty = [""] * (int(task.has_criteria) + len(task.metric_columns))
    return [*task.prefix, "failed", " ".join(reason.split()), *empty]


def _execute(task: CaseTask, folder: Path) -> dict[str, Any]:
    """Run the case into ``folder`` in this process; return the summary (also written there)."""
    from kneecosim.orchestration.master.instances import reusing_instances
    from kneecosim.orchestration.outputs.metrics import MetricError, compute_metrics
    from kneecosim.orchestration.outputs.recorder import write_summary
    from kneecosim.orchestration.runner import run_single

    wall0 = time.perf_counter()
    folder.mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any]
    metrics: dict[str, Any] = {}
    try:
        where = folder if task.keep_results else None
        with reusing_instances(keep=task.reuse) if task.reuse else contextlib.nullcontext():
            summary, data = run_single(task.scenario, where, _no_resolver)
        if summary["status"] == "ok":
            metrics = dict(summary.get("metrics", {}))
            if task.extra_metrics:
                metrics.update(compute_metrics(task.extra_metrics, data))
    except MetricError as exc:
        summary = {"status": "failed", "message": f"sweep metric: {exc}"}
    except ScenarioError as exc:
        summary = {"status": "failed", "message": str(exc)}
    except Exception as exc:  # noqa: BLE001 - a case must not stop the sweep
        summary = {"status": "failed", "message": f"{type(exc).__name__}: {exc}"}
    if summary.get("status") == "interrupted":  # Ctrl-C with workers = 0: not a result
        raise KeyboardInterrupt
    if summary.get("status") != "ok":
        summary["status"] = "failed"
        metrics = {}
    if summary["status"] == "ok":
        row = [*task.prefix, "ok", ""]
        if task.has_criteria:
            row.append(_cell(summary.get("all_criteria_passed")))
        row += [_cell(metrics.get(name)) for name in task.metric_columns]
    else:
        row = _failed_row(task, str(summary.get("message", "")))
    summary["sweep"] = {
        "run_id": task.run_id,
        "fingerprint": task.fingerprint,
        "row": row,
        "metrics": {k: _cell(v) for k, v in metrics.items()},
        "wall_time": time.perf_counter() - wall0,
        "simulation_wall_time": summary.get("wall_time"),
        "worker": f"{os.uname().nodename}:{os.getpid()}",
        "finished_at": _dt.datetime.now(_dt.UTC).isoformat(timespec="milliseconds"),
    }
    write_summary(folder / "summary.json", summary)  # atomic: the folder is renamed when done
    return summary


def _execute_in_subprocess(task: CaseTask, folder: Path) -> dict[str, Any]:
    """Run the case in a fresh interpreter (``isolation = "process"``): survives any crash."""
    folder.mkdir(parents=True, exist_ok=True)
    task_file = folder / "task.pickle"
    task_file.write_bytes(pickle.dumps(task))
    proc = subprocess.run(
        [sys.executable, "-m", "kneecosim.orchestration.sweep.tasks", str(task_file), str(folder)],
        capture_output=True,
        text=True,
    )
    task_file.unlink(missing_ok=True)
    summary_file = folder / "summary.json"
    if proc.returncode == 0 and summary_file.exists():
        return json.loads(summary_file.read_text(encoding="utf-8"))
    tail = " ".join(proc.stderr.strip().splitlines()[-1:])
    how = f"signal {-proc.returncode}" if proc.returncode < 0 else f"exit status {proc.returncode}"
    summary = {"status": "failed", "message": f"the run's process died ({how}): {tail}"}
    summary["sweep"] = {
        "run_id": task.run_id,
        "fingerprint": task.fingerprint,
        "row": _failed_row(task, summary["message"]),
        "worker": f"{os.uname().nodename}:{os.getpid()}",
    }
    summary_file.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    return summary


def run_case(task: CaseTask) -> dict[str, Any]:
    """Dask task: run one case into a temporary folder, then rename it to ``runs/<id>``."""
    final = Path(task.run_dir)
    tmp = final.with_name(f".{final.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    wall0 = time.perf_counter()
    try:
        if task.isolation == "process":
            summary = _execute_in_subprocess(task, tmp)
        else:
            summary = _execute(task, tmp)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    summary["sweep"]["wall_time"] = time.perf_counter() - wall0
    return summary["sweep"]


def _child_main(argv: list[str]) -> int:
    """One case in a fresh interpreter; its only output is the summary.json it writes."""
    task = pickle.loads(Path(argv[0]).read_bytes())
    _execute(task, Path(argv[1]))
    sys.stdout.flush()
    sys.stderr.flush()
    # The summary is written (atomically): end here, without the interpreter's finalisation,
    # where an embedded FMU runtime freeing its objects can abort a finished run (signal 6).
    os._exit(0)


def fingerprint(base_text: str, scenario: Scenario, spec: SweepSpec, native: bool = False) -> str:
    """What makes a finished run reusable: the base file, its overrides, the sweep settings
    (and the native twins, when they run)."""
    content: dict[str, Any] = {
        "base": hashlib.sha256(base_text.encode()).hexdigest(),
        "parameters": {c.name: c.parameters for c in scenario.components.values()},
        "stop_time": scenario.stop_time,
        "output_interval": scenario.output_interval,
        "metrics": [m.model_dump(exclude_none=True) for m in spec.metrics],
    }
    if native:
        content["native"] = sorted(Path(c.fmu).name for c in scenario.components.values())
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()[:16]


def _finished(run_dir: Path, fingerprint: str) -> dict[str, Any] | None:
    try:
        summary = json.loads((run_dir / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    record = summary.get("sweep") if isinstance(summary, dict) else None
    if (
        isinstance(record, dict)
        and record.get("fingerprint") == fingerprint
        and summary.get("status") in FINISHED
        and isinstance(record.get("row"), list)
    ):
        return record
    return None


if __name__ == "__main__":  # one case in a fresh interpreter (isolation = "process")
    sys.exit(_child_main(sys.argv[1:]))
