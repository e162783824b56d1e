"""Where sweep runs execute: in this process, on a local Dask cluster, or on a running one."""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
import uuid
from dataclasses import replace
from pathlib import Path
from typing import Any

from kneecosim.errors import UsageError
from kneecosim.orchestration.sweep.tasks import CaseTask, _failed_row, _finished, run_case


def run_here(tasks: list[CaseTask], progress: bool, records: dict[str, dict[str, Any]]) -> bool:
    """``workers = 0``: the runs one after another, no Dask (debugging, and the baseline of
    bench/sweep_speedup.py), in one supervised child reusing its instances: an FMU that crashes
    ends the child, not the caller; the runs finished before it are kept, the others are failed
    rows retried next time."""
    from tqdm import tqdm

    from kneecosim.orchestration.guard import crash_guard
    from kneecosim.orchestration.master.instances import reusing_instances

    def every_run() -> dict[str, dict[str, Any]]:
        done: dict[str, dict[str, Any]] = {}
        with reusing_instances():  # the instances the runs reuse are freed at the end
            for task in tqdm(tasks, unit="run", desc="sweep", disable=not progress):
                done[task.run_id] = run_case(task)
        return done

    try:
        records.update(crash_guard.call_supervised(every_run))
    except KeyboardInterrupt:
        _from_disk(tasks, records, None)
        return False
    except crash_guard.ChildEnded as ended:
        _from_disk(tasks, records, f"the sweep's process died with a run: {ended}")
    return True


def _from_disk(tasks: list[CaseTask], records: dict[str, dict[str, Any]], reason: str | None):
    """The records of the runs finished on disk; the others failed with ``reason`` (not kept:
    retried next time), or left out (pending) when ``reason`` is None."""
    for task in tasks:
        record = _finished(Path(task.run_dir), task.fingerprint)
        if record is not None:
            records[task.run_id] = record
        elif reason is not None:
            records[task.run_id] = {
                "run_id": task.run_id,
                "row": _failed_row(task, reason),
                "persisted": False,
            }


def _sees(folder: str) -> bool:
    """On a worker: kneecosim imports (this runs) and the sweep's folder is visible."""
    return os.path.isdir(folder)


#: Seconds the first answer of a ``--scheduler`` may take (KNEECOSIM_SCHEDULER_TIMEOUT).
HANDSHAKE_TIMEOUT = 10.0
#: Largest first message a Dask scheduler sends (its handshake is a few hundred bytes).
_MAX_HANDSHAKE_BYTES = 1 << 20


def handshake_timeout() -> float:
    """How long a ``--scheduler`` may take to answer with a Dask handshake, s.

    Returns
    -------
    float
        ``KNEECOSIM_SCHEDULER_TIMEOUT`` when it is a number in (0, 30], else the default.
    """
    try:
        value = float(os.environ.get("KNEECOSIM_SCHEDULER_TIMEOUT", HANDSHAKE_TIMEOUT))
    except ValueError:
        value = HANDSHAKE_TIMEOUT
    return value if 0 < value <= 30 else HANDSHAKE_TIMEOUT


def scheduler_address(scheduler: str) -> tuple[str, int] | None:
    """(host, port) of a tcp:// scheduler address (None for another scheme, left to Dask);
    a one-line UsageError when it is not one (checked before a sweep writes anything)."""
    scheme, _, rest = scheduler.rpartition("://")
    if scheme not in ("", "tcp"):
        return None
    host, _, port_text = rest.rpartition(":")
    try:
        port = int(port_text)
    except ValueError:
        raise UsageError(f"--scheduler {scheduler}: expected tcp://HOST:PORT") from None
    if not 0 < port < 65536:
        raise UsageError(f"--scheduler {scheduler}: port {port} is not a TCP port (1-65535)")
    return host.strip("[]") or "127.0.0.1", port


def probe_scheduler(scheduler: str, timeout: float) -> None:
    """Check that ``scheduler`` talks Dask's TCP protocol before Dask reads from it.

    A Dask peer sends its handshake at once: an 8-byte little-endian length, then that many
    bytes. A dashboard (HTTP, silent until asked), a closed port or a garbage peer fails here
    within ``timeout`` seconds with a one-line UsageError, instead of hanging or making Dask
    allocate whatever length the garbage spells. Addresses other than tcp:// are left to Dask.
    """
    import socket
    import struct

    address = scheduler_address(scheduler)
    if address is None:
        return
    host, port = address
    try:
        with socket.create_connection((host, port), timeout=timeout) as conn:
            conn.settimeout(timeout)
            head = b""
            while len(head) < 8:
                chunk = conn.recv(8 - len(head))
                if not chunk:
                    break
                head += chunk
    except TimeoutError:
        raise UsageError(
            f"--scheduler {scheduler}: not a Dask scheduler (no Dask handshake within "
            f"{timeout:g} s; a dashboard or another service?)"
        ) from None
    except OSError as exc:
        raise UsageError(
            f"--scheduler {scheduler}: cannot connect ({exc.strerror or exc})"
        ) from None
    length = struct.unpack("<Q", head)[0] if len(head) == 8 else 0
    if not 0 < length <= _MAX_HANDSHAKE_BYTES:
        raise UsageError(
            f"--scheduler {scheduler}: not a Dask scheduler (it answered "
            f"{head[:8]!r}, not a Dask handshake)"
        )


def _connect(client_class: Any, scheduler: str, runs_dir: Path) -> Any:
    """A client of an existing cluster whose workers share the output folder's filesystem."""
    timeout = handshake_timeout()
    probe_scheduler(scheduler, timeout)
    try:
        client = client_class(scheduler, timeout=timeout)
    except (OSError, ValueError, TypeError, MemoryError) as exc:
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

    from kneecosim.orchestration.master.fmu_file import remove_extracted

    runs_dir = Path(tasks[0].run_dir).parent
    cluster = None
    scratch = ""
    quiet = _DaskLogToFile(runs_dir.parent / "dask.log")
    if scheduler:
        client = _connect(Client, scheduler, runs_dir)
    else:
        n = worker_count(workers, len(tasks))
        import dask

        # forked workers start with this process's imports (numpy, scipy, fmpy, kneecosim)
        # instead of importing them again: seconds saved per worker. Safe here: the client has
        # loaded no FMU, so no embedded interpreter state is copied into the workers.
        # allowed-failures 0: a run that kills its worker is not tried again on the next
        # worker (killing it too); it and every run that shared the worker are retried below,
        # each in its own process.
        method = "fork" if sys.platform.startswith("linux") else "spawn"
        settings: dict[str, Any] = {
            "distributed.worker.multiprocessing-method": method,
            "distributed.scheduler.allowed-failures": 0,
        }
        quiet.start()
        scratch = tempfile.mkdtemp(prefix="kneecosim_dask_")  # Dask's scratch space, removed
        settings["temporary-directory"] = scratch
        with dask.config.set(settings):
            cluster = LocalCluster(
                local_directory=scratch,
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",  # a free port: never clash with another cluster
                silence_logs=logging.CRITICAL,  # a dying worker's noise goes to dask.log
            )
        client = Client(cluster)
    quiet.start()
    futures = []
    try:
        token = uuid.uuid4().hex[:8]
        futures = [
            client.submit(run_case, t, key=f"kneecosim-sweep-{token}-{t.run_id}", pure=False)
            for t in tasks
        ]
        by_key = {f.key: t for f, t in zip(futures, tasks)}
        retried: set[str] = set()
        bar = tqdm(total=len(futures), unit="run", desc="sweep", disable=not progress)
        with bar:
            pending = as_completed(futures)
            for future in pending:
                task = by_key[future.key]
                try:
                    records[task.run_id] = future.result()
                except Exception as exc:  # noqa: BLE001 - a lost worker: retry the run alone
                    if task.run_id not in retried and task.isolation == "worker":
                        # the run, or another one on its worker, crashed the worker: run it
                        # again in a process of its own, where only a culprit can fail
                        retried.add(task.run_id)
                        again = replace(task, isolation="process")
                        retry = client.submit(
                            run_case, again, key=f"{future.key}-retry", pure=False
                        )
                        by_key[retry.key] = again
                        futures.append(retry)
                        pending.add(retry)
                        continue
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
        if cluster is not None:  # our workers: their extracted FMUs go with them
            try:
                client.run(remove_extracted)
            except Exception:  # noqa: BLE001 - a worker already gone took its folders along
                pass
        client.close()
        if cluster is not None:
            cluster.close()
            shutil.rmtree(scratch, ignore_errors=True)
            for stale in runs_dir.glob(".*.tmp-*"):  # runs cut short when the workers ended
                shutil.rmtree(stale, ignore_errors=True)
        quiet.stop()


def worker_count(requested: int | None, runs: int) -> int:
    """Local worker processes: ``requested`` (default: every core), never more than the cores
    nor the runs; asking for more than the cores prints a warning."""
    cores = os.cpu_count() or 1
    if requested is not None and requested > cores:
        print(
            f"kneecosim: warning: --workers {requested} is more than the {cores} cores of this "
            f"machine; using {cores}",
            file=sys.stderr,
            flush=True,
        )
    return max(1, min(requested or cores, cores, runs))


class _DaskLogToFile:
    """While a sweep runs, Dask's log records (a lost worker's warnings, its errors) go to
    ``<out>/dask.log`` instead of stderr."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._saved: list[tuple[Any, list, bool]] | None = None
        self._handler: Any = None

    def start(self) -> None:
        import logging

        if self._saved is not None:
            for logger, _, _ in self._saved:  # loggers Dask configured since: quiet them too
                logger.handlers = [self._handler]
            return
        self._handler = logging.FileHandler(self.path, encoding="utf-8", delay=True)
        self._handler.setFormatter(
            logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s")
        )
        self._saved = []
        for name in ("distributed", "dask", "tornado", "asyncio"):
            logger = logging.getLogger(name)
            self._saved.append((logger, list(logger.handlers), logger.propagate))
            logger.handlers = [self._handler]
            logger.propagate = False

    def stop(self) -> None:
        if self._saved is None:
            return
        for logger, handlers, propagate in self._saved:
            logger.handlers = handlers
            logger.propagate = propagate
        self._handler.close()
        self._saved = None
