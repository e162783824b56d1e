"""The crash guard of ``kneecosim run``: a native FMU that crashes cannot take the master with it.

``kneecosim run`` forks (:func:`supervise`): the child does the whole command, the parent only
waits and relays. The child announces each run (:func:`announce_run`: results and summary
paths, columns, instances) on a pipe, and the step closures write the simulated time and the
instance being stepped into :data:`STEP_CELL`, two doubles in memory the parent shares. When the
child ends without saying it is done (a segfault, an abort, ``exit()`` inside an FMU, SIGKILL),
the parent

- cuts results.csv back to its last whole row (writing the header when the crash came before
  any row), so the file holds every row recorded before the crash;
- writes summary.json: status "failed", fault "crash", the signal or exit status, the instance
  and the time;
- prints the failure line, removes the child's temporary folder (all of the child's temporary
  files live in one private folder: ``tempfile.tempdir``) and exits 1.

SIGTERM and SIGHUP to the parent are passed on to the child, which stops as for Ctrl-C (see
:class:`~kneecosim.orchestration.guard.watchdog.RunGuard`); a run that does not stop within
:data:`STOP_GRACE` seconds (a step stuck in native code) is killed and reported the same way.
``KNEECOSIM_CRASH_GUARD=0`` runs the command in-process (no fork), as do platforms without
``os.fork``.
"""

from __future__ import annotations

import ctypes
import io
import json
import math
import mmap
import os
import selectors
import shutil
import signal
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

#: Codes in STEP_CELL[1] besides an instance's index.
IN_MASTER, IN_INITIALISATION, IN_EVENT, IN_LOADING = -1.0, -2.0, -3.0, -4.0
_PHASES = {
    IN_MASTER: "in the master, between steps",
    IN_INITIALISATION: "during initialisation",
    IN_EVENT: "while an event set a variable",
    IN_LOADING: "while loading the FMUs",
}
#: STEP_CELL[1] = -(PHASE_CALL * k + i) while instance i is in FMI call k (below).
PHASE_CALL = 1_000_000.0
FMI_CALLS = {
    1: "fmi2Instantiate (or loading its library)",
    2: "fmi2Terminate",
    3: "fmi2FreeInstance",
}
INSTANTIATING, TERMINATING, FREEING = 1, 2, 3


def in_fmi_call(call: int, index: int) -> None:
    """Say instance ``index`` (of the announced run's instances) is in FMI call ``call``."""
    STEP_CELL[1] = -(PHASE_CALL * call + index)


def _decode(where: float) -> tuple[int | None, str | None]:
    """(instance index, FMI call) of a STEP_CELL phase code; (None, None) for another phase."""
    if where > -PHASE_CALL:
        return None, None
    call, index = divmod(int(-where), int(PHASE_CALL))
    return index, FMI_CALLS.get(call)


#: Seconds a run gets to stop and write its summary after SIGINT / SIGTERM / SIGHUP before its
#: process is killed (a step stuck in native code cannot see the request).
STOP_GRACE = 30.0
_SIGNAL_WHAT = {
    "SIGSEGV": "segmentation fault",
    "SIGABRT": "abort",
    "SIGBUS": "bus error",
    "SIGFPE": "floating-point exception",
    "SIGILL": "illegal instruction",
    "SIGKILL": "killed; out of memory?",
}

#: [simulated time, index of the instance being stepped or a phase code]; the step closures
#: write it. In-process it is private memory; in a supervised child, memory the parent reads.
STEP_CELL = (ctypes.c_double * 2)(math.nan, IN_LOADING)
_channel: int | None = None  # the child's end of the message pipe


def enabled() -> bool:
    """Whether ``run`` forks a supervised child (POSIX, and not KNEECOSIM_CRASH_GUARD=0)."""
    flag = os.environ.get("KNEECOSIM_CRASH_GUARD", "1").strip().lower()
    return hasattr(os, "fork") and flag not in ("0", "off", "no", "false")


def _send(**message: Any) -> None:
    if _channel is None:
        return
    data = (json.dumps(message, default=str) + "\n").encode()
    try:
        os.write(_channel, data)
    except OSError:  # the parent is gone: nothing to tell
        pass


def announce_run(
    scenario: Any,
    out_dir: Path | None,
    columns: list[str],
    instances: list[str],
    streamed: bool = True,
) -> None:
    """Tell the parent a run starts writing into ``out_dir`` (no-op unless supervised);
    ``streamed``: its rows go to results.csv as they come (not with --format mat/parquet,
    whose rows a crash loses)."""
    if out_dir is None:
        return
    STEP_CELL[0], STEP_CELL[1] = scenario.start_time, IN_INITIALISATION
    _send(
        run=str(out_dir),
        scenario=scenario.name,
        file=str(scenario.where),
        columns=columns,
        instances=instances,
        start_time=scenario.start_time,
        stop_time=scenario.stop_time,
        step=scenario.step,
        streamed=streamed,
    )


def announce_done(out_dir: Path | None) -> None:
    """The run into ``out_dir`` wrote its summary."""
    if out_dir is not None:
        _send(done=str(out_dir))


def report_exit(code: int) -> None:
    """The child ends on purpose with ``code`` (also from the hung-step watchdog)."""
    _send(exit=int(code))


# -- the parent ---------------------------------------------------------------------------------
def supervise(command: Callable[[], int], report: bool = True) -> int:
    """Run ``command`` (which returns an exit status and reports its own errors) in a forked
    child; return its status, or 1 after writing what a crash left (see the module docstring)."""
    if not enabled():
        return command()
    tmp_root = tempfile.mkdtemp(prefix="kneecosim_run_")
    shared = mmap.mmap(-1, ctypes.sizeof(STEP_CELL))
    cell = (ctypes.c_double * 2).from_buffer(shared)
    cell[0], cell[1] = math.nan, IN_LOADING
    messages_r, messages_w = os.pipe()
    relays = {}
    for name in ("stdout", "stderr"):  # a captured stream (tests, an embedding app) is relayed
        stream = getattr(sys, name)
        if stream is not getattr(sys, f"__{name}__"):
            relays[name] = os.pipe()
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    parent = os.getpid()
    pid = os.fork()
    if pid == 0:  # the child: do the command, say how it ended
        _child(command, tmp_root, shared, messages_r, messages_w, relays, parent)
    os.close(messages_w)
    for _, w in relays.values():
        os.close(w)
    try:
        return _parent(pid, cell, messages_r, relays, report)
    finally:
        del cell
        shared.close()
        shutil.rmtree(tmp_root, ignore_errors=True)


def _die_with(parent: int) -> None:
    """Have the kernel kill this child when its parent dies (Linux ``PR_SET_PDEATHSIG``);
    elsewhere the closed message pipe ends it at its next message."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the parent died before the request took effect
        os._exit(1)


class ChildEnded(Exception):
    """The supervised child ended without an outcome (a crash, ``exit()`` inside an FMU)."""


def call_supervised(call: Callable[[], Any]) -> Any:
    """``call()`` in a supervised child (see :func:`supervise`); its value, or the exception it
    raised, comes back pickled. :class:`ChildEnded` when the child died first (a crash is
    reported in the announced run's folder as for ``kneecosim run``). In-process when the
    guard is off (``KNEECOSIM_CRASH_GUARD=0``, or no ``os.fork``)."""
    import pickle

    if not enabled():
        return call()
    box = Path(tempfile.mkdtemp(prefix="kneecosim_call_"))
    outcome_file = box / "outcome.pickle"

    def command() -> int:
        try:
            outcome: tuple[str, Any] = ("value", call())
        except BaseException as exc:  # noqa: BLE001 - handed to the caller as it was raised
            outcome = ("raised", exc)
        try:
            data = pickle.dumps(outcome)
        except Exception as exc:  # noqa: BLE001 - an outcome that cannot travel
            data = pickle.dumps(("raised", RuntimeError(f"{type(exc).__name__}: {exc}")))
        outcome_file.write_bytes(data)
        return 0

    try:
        status = supervise(command, report=False)  # the caller reports (a failed Result)
        try:
            kind, value = pickle.loads(outcome_file.read_bytes())
        except (OSError, EOFError, pickle.UnpicklingError):
            raise ChildEnded(
                f"the run's process ended (status {status}) before it finished"
            ) from None
        if kind == "raised":
            raise value
        return value
    finally:
        shutil.rmtree(box, ignore_errors=True)


def _child(command, tmp_root, shared, messages_r, messages_w, relays, parent) -> None:
    global _channel, STEP_CELL
    code = 3
    try:
        _die_with(parent)
        os.close(messages_r)
        _channel = messages_w
        STEP_CELL = (ctypes.c_double * 2).from_buffer(shared)
        tempfile.tempdir = tmp_root
        os.environ["TMPDIR"] = tmp_root
        for name, (r, w) in relays.items():
            os.close(r)
            setattr(sys, name, io.TextIOWrapper(os.fdopen(w, "wb"), "utf-8", write_through=True))
        code = command()
    except BaseException:  # noqa: B036, BLE001 - the command reports its own errors; a last resort
        code = 3
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except Exception:  # noqa: BLE001 - ending anyway
            pass
        report_exit(code)
        os._exit(code)


def _parent(pid: int, cell: Any, messages_r: int, relays: dict, report: bool = True) -> int:
    state: dict[str, Any] = {"run": None, "done": [], "exit": None, "stop_sent": None}
    previous = {}

    def forward(signum: int, frame: Any) -> None:
        if state["stop_sent"] is None:
            state["stop_sent"] = (time.monotonic(), signal.Signals(signum).name)
        try:
            os.kill(pid, signum)
        except ProcessLookupError:
            pass

    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        try:
            previous[sig] = signal.signal(sig, forward)
        except ValueError:  # not the main thread: signals stay as they are
            break
    selector = selectors.DefaultSelector()
    buffers = {messages_r: b""}
    selector.register(messages_r, selectors.EVENT_READ, None)
    for name, (r, _) in relays.items():
        selector.register(r, selectors.EVENT_READ, name)
    killed = False
    try:
        while selector.get_map():
            for key, _ in selector.select(timeout=0.5):
                data = os.read(key.fd, 65536)
                if not data:
                    selector.unregister(key.fd)
                    os.close(key.fd)
                    continue
                if key.data is None:
                    buffers[messages_r] = _messages(buffers[messages_r] + data, state)
                else:
                    stream = getattr(sys, key.data)
                    stream.write(data.decode("utf-8", "replace"))
                    stream.flush()
            sent = state["stop_sent"]
            running = state["run"] is not None  # its summary not written yet
            if sent and running and not killed and time.monotonic() - sent[0] > STOP_GRACE:
                os.kill(pid, signal.SIGKILL)  # stuck in native code: it cannot stop itself
                killed = True
        _, status = os.waitpid(pid, 0)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        selector.close()
    if state["exit"] is not None:
        return int(state["exit"])
    return _after_crash(status, cell, state, killed, report)


def _messages(buffer: bytes, state: dict[str, Any]) -> bytes:
    *lines, rest = buffer.split(b"\n")
    for line in lines:
        message = json.loads(line)
        if "run" in message:
            state["run"] = message
        elif "done" in message:
            state["done"].append(message["done"])
            state["run"] = None
        elif "exit" in message:
            state["exit"] = message["exit"]
    return rest


def _how_it_ended(status: int, killed: bool, stop: tuple[float, str] | None) -> tuple[str, str]:
    """(cause, detail) of a child that ended without saying so."""
    if os.WIFSIGNALED(status):
        name = signal.Signals(os.WTERMSIG(status)).name
        if killed and stop is not None:
            return name, (
                f"interrupted by {stop[1]}; the run did not stop within {STOP_GRACE:g} s "
                "(a step stuck in native code?) and was killed"
            )
        what = _SIGNAL_WHAT.get(name, "signal")
        return name, f"the process crashed ({name}, {what})"
    code = os.WEXITSTATUS(status)
    return f"exit {code}", f"the process ended with exit status {code} (exit() inside an FMU?)"


def _after_crash(
    status: int, cell: Any, state: dict[str, Any], killed: bool, report: bool = True
) -> int:
    cause, detail = _how_it_ended(status, killed, state["stop_sent"])
    run = state["run"]
    if run is None:  # before any run started, or between runs
        if report:
            print(f"kneecosim: error: {detail}, before results were written", file=sys.stderr)
        return 1
    t, where = float(cell[0]), float(cell[1])
    instances = run["instances"]
    index, call = _decode(where)
    if index is not None:
        where = float(index)
    instance = instances[int(where)] if 0 <= where < len(instances) else None
    place = f"instance '{instance}'" if instance else _PHASES.get(where, "in the master")
    when = run["start_time"] if math.isnan(t) else t
    if instance:
        during = f"in {call}" if call else "during its step"
        message = f"instance '{instance}' at t={when:.6g} s: {detail} {during}"
    else:
        message = f"{detail} at t={when:.6g} s, {place}"
    out = Path(run["run"])
    streamed = run.get("streamed", True) and run["columns"]
    rows = _whole_rows(out / "results.csv", run["columns"]) if streamed else 0
    summary = {
        "scenario": run["scenario"],
        "file": run["file"],
        "status": "failed",
        "message": message,
        "failed_instance": instance,
        "failed_time": when,
        "fault": "interrupted" if killed else "crash",
        "crash": cause,
        "start_time": run["start_time"],
        "stop_time": run["stop_time"],
        "step": run["step"],
        "rows": rows,
        "fmu_log": [],
    }
    _write_json(out / "summary.json", summary)
    top = out.parent if "/" in run["scenario"] else None  # a case: its scenario's folder
    if top is not None:
        cases = []
        for folder in state["done"]:
            try:
                cases.append(json.loads((Path(folder) / "summary.json").read_text()))
            except (OSError, ValueError):
                pass
        case = run["scenario"].split("/", 1)[1]
        cases.append({**summary, "case": case})
        _write_json(
            top / "summary.json",
            {
                "scenario": run["scenario"].split("/", 1)[0],
                "file": run["file"],
                "status": "failed",
                "message": f"case '{case}': {message}",
                "cases": cases,
                "all_criteria_passed": False,
            },
        )
    if report:
        print(f"{run['scenario']}: failed ({message}); results in {out}", file=sys.stderr)
    return 1


def _whole_rows(path: Path, columns: list[str]) -> int:
    """Cut ``path`` back to its last whole row (the header when it has none); the row count."""
    header = (",".join(columns) + "\n").encode()
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        data = b""
    if not data.startswith(header):
        path.write_bytes(header)
        return 0
    end = data.rfind(b"\n") + 1
    if end != len(data):
        with open(path, "r+b") as f:
            f.truncate(end)
    return data[:end].count(b"\n") - 1


def _write_json(path: Path, data: dict[str, Any]) -> None:
    from kneecosim.orchestration.outputs.run_folder import write_new_file

    try:
        write_new_file(path, json.dumps(data, indent=2, default=str) + "\n")
    except OSError as exc:
        print(f"kneecosim: warning: cannot write {path}: {exc.strerror}", file=sys.stderr)
