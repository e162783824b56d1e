"""How a run ended: :class:`RunResult`, and the result of a run a fault or the user stopped."""

from __future__ import annotations

import errno
import traceback
from dataclasses import dataclass, field
from typing import Any

from kneecosim.orchestration.master.fmi import STATUS_NAMES, FmiError

MAX_LOGGED = 20  # FMU messages kept in a failed run's summary


class RunFailure(RuntimeError):
    """The run stopped at a step; carries where and when."""

    def __init__(self, instance: str, sim_time: float, reason: str, kind: str = "error") -> None:
        self.instance, self.sim_time, self.reason, self.kind = instance, sim_time, reason, kind
        super().__init__(f"instance '{instance}' at t={sim_time:.6g} s: {reason}")


@dataclass
class RunResult:
    """The outcome of one run.

    ``status`` is "ok" (reached the stop time), "terminated" (an FMU asked to end the run, a
    normal end), "failed" or "interrupted".
    """

    status: str
    message: str
    end_time: float
    wall_time: float
    steps: int
    failed_instance: str | None = None
    failed_time: float | None = None
    step_wall_time: dict[str, float] = field(default_factory=dict)
    #: what stopped it: discard | error | fatal | non-finite | timeout | exception | interrupted
    fault: str | None = None
    fmu_log: list[str] = field(default_factory=list)  # the failed instance's last messages
    traceback: str | None = None  # only for an unexpected exception (a bug)
    terminated_by: str | None = None  # the instance that asked to end the run


def failure_result(
    exc: BaseException,
    guard: Any,
    current: str,
    t: float,
    wall: float,
    k: int,
    step_wall: dict[str, float],
    logs: dict[str, list[str]],
) -> RunResult:
    """The RunResult of a run stopped by ``exc`` at grid time ``t`` in ``current``.

    ``logs`` maps each instance to its FMU messages; ``guard`` is the run's
    :class:`~kneecosim.orchestration.guard.watchdog.RunGuard`.
    """
    instance, when = current, t
    if isinstance(exc, RunFailure):
        instance, when = exc.instance, exc.sim_time
    elif isinstance(exc, FmiError):
        instance = exc.instance
    log = logs.get(instance, [])[-MAX_LOGGED:]
    tb = None
    if guard.timed_out is not None and not isinstance(exc, RunFailure):
        # the watchdog interrupted the step (directly, or through the FMU as a failed call)
        instance, overrun = guard.timed_out
        log = logs.get(instance, [])[-MAX_LOGGED:]
        kind = "timeout"
        reason = (
            f"doStep did not return within simulation.step_timeout = {guard.timeout:.3g} s "
            f"(interrupted after {overrun:.3g} s)"
        )
    elif guard.stop[0] or isinstance(exc, KeyboardInterrupt):
        inside = current if current in logs else None  # a step was cut short
        by = getattr(guard, "stop_signal", "SIGINT")
        cause = "the user (Ctrl-C)" if by == "SIGINT" else by
        return RunResult(
            "interrupted",
            f"interrupted by {cause} at t={t:.6g} s"
            + (f", in a step of instance '{inside}'" if inside else ""),
            t,
            wall,
            k,
            inside,
            t,
            step_wall,
            fault="interrupted",
            fmu_log=log if inside else [],
        )
    elif isinstance(exc, RunFailure):
        kind, reason = exc.kind, exc.reason
    elif isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT):
        kind, reason = "disk-full", exc.strerror or str(exc)  # results.csv: whole rows kept
        instance = None
    elif isinstance(exc, FmiError):
        kind = STATUS_NAMES.get(exc.status, str(exc.status)).lower()
        reason = f"{exc.call} returned {STATUS_NAMES.get(exc.status, exc.status)}"
        reason += f": {exc.detail}" if exc.detail else " (the FMU logged no message)"
    else:
        kind = "exception"
        reason = f"{type(exc).__name__}: {exc}"
        tb = "".join(traceback.format_exception(exc))
    place = f"instance '{instance}' at t={when:.6g} s" if instance else f"at t={when:.6g} s"
    message = " ".join(f"{place}: {reason}".split())
    return RunResult(
        "failed",
        message,
        when,
        wall,
        k,
        instance,
        when,
        step_wall,
        fault=kind,
        fmu_log=log,
        traceback=tb,
    )
