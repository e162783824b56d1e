"""Where sweep runs execute: in this process, on a local Dask cluster, or on a running one."""

from __future__ import annotations

import os
import sys
import uuid
from pathlib import Path
from typing import Any

from kneecosim.orchestration.sweep_runs import CaseTask, _failed_row, run_case


def run_here(tasks: list[CaseTask], progress: bool, records: dict[str, dict[str, Any]]) -> bool:
    """``workers = 0``: the runs one after another in this process, no Dask (debugging, and the
    baseline of bench/sweep_speedup.py)."""
    from tqdm import tqdm

    try:
        for task in tqdm(tasks, unit="run", desc="sweep", disable=not progress):
            records[task.run_id] = run_case(task)
    except KeyboardInterrupt:
        return False
    return True


def _sees(folder: str) -> bool:
    """On a worker: kneecosim imports (this runs) and the sweep's folder is visible."""
    return os.path.isdir(folder)


def _connect(client_class: Any, scheduler: str, runs_dir: Path) -> Any:
    """A client of an existing cluster whose workers share the output folder's filesystem."""
    from kneecosim.orchestration.cli import UsageError

    try:
        client = client_class(scheduler, timeout=20)
    except (OSError, ValueError, TypeError) as exc:
        raise UsageError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
    try:
        seen = client.run(_sees, str(runs_dir.resolve()))
    except Exception as exc:  # noqa: BLE001 - typically kneecosim missing on the workers
        client.close()
        raise UsageError(
            f"--scheduler {scheduler}: the workers cannot run kneecosim ({exc})"
        ) from None
    blind = sorted(w for w, ok in seen.items() if not ok)
    if not seen or blind:
        client.close()
        raise UsageError(
            f"--scheduler {scheduler}: "
            + (f"worker(s) {', '.join(blind)} do not see {runs_dir}" if blind else "no workers")
            + " (--out must be on a filesystem the workers share)"
        )
    return client


def dispatch(
    tasks: list[CaseTask],
    scheduler: str | None,
    workers: int | None,
    progress: bool,
    records: dict[str, dict[str, Any]],
) -> bool:
    """Run the tasks on Dask, filling ``records``; False if interrupted."""
    import logging

    from dask.distributed import Client, LocalCluster, as_completed
    from tqdm import tqdm

    cluster = None
    if scheduler:
        client = _connect(Client, scheduler, Path(tasks[0].run_dir).parent)
    else:
        n = max(1, min(workers or os.cpu_count() or 1, len(tasks)))
        import dask

        # forked workers start with this process's imports (numpy, scipy, fmpy, kneecosim)
        # instead of importing them again: seconds saved per worker. Safe here: the client has
        # loaded no FMU, so no embedded interpreter state is copied into the workers.
        method = "fork" if sys.platform.startswith("linux") else "spawn"
        with dask.config.set({"distributed.worker.multiprocessing-method": method}):
            cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",  # a free port: never clash with another cluster
                silence_logs=logging.ERROR,
            )
        client = Client(cluster)
    futures = []
    try:
        token = uuid.uuid4().hex[:8]
        futures = [
            client.submit(run_case, t, key=f"kneecosim-sweep-{token}-{t.run_id}", pure=False)
            for t in tasks
        ]
        by_key = {f.key: t for f, t in zip(futures, tasks)}
        bar = tqdm(total=len(futures), unit="run", desc="sweep", disable=not progress)
        with bar:
            for future in as_completed(futures):
                task = by_key[future.key]
                try:
                    records[task.run_id] = future.result()
                except Exception as exc:  # noqa: BLE001 - lost worker etc.: retried on resume
                    reason = f"lost on the cluster: {type(exc).__name__}: {exc}"
                    records[task.run_id] = {
                        "run_id": task.run_id,
                        "row": _failed_row(task, reason),
                        "persisted": False,
                    }
                bar.update(1)
        return True
    except KeyboardInterrupt:
        client.cancel(futures)
        return False
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
