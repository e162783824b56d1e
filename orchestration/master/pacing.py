"""Pacing a run to the wall clock: absolute deadlines, each base step's lateness, overruns.

A paced run releases base step ``k`` at the absolute wall time ``t0 + k * P`` on the monotonic
clock, ``P = step / factor`` (``factor`` simulated seconds per wall second; 0 leaves the run
unpaced). The deadline of step ``k`` is the release of step ``k + 1``. Both stepping executors
take the same hook once per base step, before the step:

- the Python loop calls :meth:`Pacer.wait` (``clock_nanosleep(CLOCK_MONOTONIC,
  TIMER_ABSTIME)`` through ctypes where the C library has it, else :func:`time.sleep` of what
  is left to the same absolute deadline: never a fixed relative sleep, so no drift accumulates);
- the compiled kernel does the same in C (``pace`` in ``native/step_kernel.c``) and hands the
  Python side each segment's figures (:meth:`Pacer.add_segment`).

What is measured, per base step:

- **lateness**: how long after its release the step began (wake-up latency, plus whatever the
  step before ran over);
- a **deadline miss**: the step (every due FMU's exchange and doStep, and the master's work
  after it: rows, progress) ended after its deadline; the next step then starts at once, late,
  and the run catches up if it can (steps are never skipped);
- an **overrun** of an instance: its own doStep took longer (wall time) than its communication
  step divided by the factor, counted per instance.

While paced, Python's cyclic garbage collector is paused (no collection pause inside a step;
reference counting still frees memory). Opt-in, where the OS allows: ``SCHED_FIFO`` for the
stepping thread and ``mlockall`` of the process's memory; the summary says whether each was
granted or why it was refused. All is given back when the run ends.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import time
from array import array
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

CLOCK_MONOTONIC, TIMER_ABSTIME = 1, 1  # Linux's values
MCL_CURRENT, MCL_FUTURE = 1, 2


@dataclass(frozen=True)
class Realtime:
    """How a run is paced.

    Attributes
    ----------
    factor : float
        Simulated seconds per wall-clock second (1 = real time); 0 = not paced.
    sched_fifo : int, optional
        Ask for ``SCHED_FIFO`` at this priority (1-99) for the stepping thread.
    lock_memory : bool
        Ask for ``mlockall(MCL_CURRENT | MCL_FUTURE)`` (no page faults while paced).
    """

    factor: float = 1.0
    sched_fifo: int | None = None
    lock_memory: bool = False

    @property
    def paced(self) -> bool:
        """The factor asks for pacing (it is not 0)."""
        return self.factor > 0


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


def _libc() -> Any:
    name = ctypes.util.find_library("c")
    try:
        return ctypes.CDLL(name, use_errno=True) if name else None
    except OSError:
        return None


_LIBC = _libc()


def absolute_sleep() -> Any:
    """(``sleep_until(deadline_ns)`` on the monotonic clock (``time.monotonic_ns``'s), what it
    uses)."""
    nanosleep = getattr(_LIBC, "clock_nanosleep", None) if os.name == "posix" else None
    if nanosleep is not None and hasattr(time, "CLOCK_MONOTONIC"):
        nanosleep.argtypes = [
            ctypes.c_int,
            ctypes.c_int,
            ctypes.POINTER(_Timespec),
            ctypes.c_void_p,
        ]
        spec = _Timespec()
        ref = ctypes.byref(spec)

        def sleep_until(deadline: int) -> None:
            spec.tv_sec, spec.tv_nsec = divmod(deadline, 1_000_000_000)
            while nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, ref, None) == 4:  # EINTR: again
                pass

        return sleep_until, "clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)"

    def sleep_until(deadline: int) -> None:
        left = deadline - time.monotonic_ns()
        if left > 0:
            time.sleep(left * 1e-9)

    return sleep_until, "time.sleep to an absolute time.monotonic_ns deadline"


def _granted(call: Any) -> str:
    try:
        call()
    except OSError as exc:
        return f"refused: {exc.strerror or exc}"
    return "granted"


class Pacer:
    """The pacing of one run: deadlines, the lateness of each base step, misses, overruns.

    Parameters
    ----------
    options : Realtime
        The factor and what to ask of the OS.
    base : float
        The base communication step, s.
    multiples : dict
        Instance -> its multiple of the base step (an overrun is a doStep longer than
        ``multiple * base / factor``).
    """

    def __init__(self, options: Realtime, base: float, multiples: dict[str, int]) -> None:
        self.options, self.base = options, base
        self.period_ns = max(1, round(base / options.factor * 1e9))
        self.budget = {name: m * base / options.factor for name, m in multiples.items()}
        self.overruns = dict.fromkeys(multiples, 0)
        self.misses = 0
        self._late_us: list[Any] = [array("d")]
        self.sleep_until, self.clock = absolute_sleep()
        self.t0 = self.k0 = self.k_end = 0
        self.wall_ns = 0
        self._last_spent: dict[str, float] = {}
        self._restore: list[Any] = []
        self.sched_fifo = "not asked"
        self.memory_lock = "not asked"

    # -- the run's start and end ----------------------------------------------------------------
    def begin(self, k0: int, spent: dict[str, float]) -> None:
        """Ask the OS for what the options name, then release grid point ``k0`` now."""
        opts = self.options
        if opts.sched_fifo is not None:
            self.sched_fifo = self._ask_fifo(opts.sched_fifo)
        if opts.lock_memory:
            self.memory_lock = self._ask_lock()
        self._last_spent = dict(spent)
        if gc.isenabled():  # no collection pause inside a step (reference counting still frees)
            gc.disable()
            self._restore.append(gc.enable)
        self.k0 = k0
        self.t0 = time.monotonic_ns()

    def _ask_fifo(self, priority: int) -> str:
        if not hasattr(os, "sched_setscheduler"):
            return "refused: not offered by this OS"
        policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
        fifo = os.SCHED_FIFO  # type: ignore[attr-defined]
        state = _granted(lambda: os.sched_setscheduler(0, fifo, os.sched_param(priority)))
        if state == "granted":
            self._restore.append(lambda: os.sched_setscheduler(0, policy, param))
            state = f"granted (priority {priority})"
        return state

    def _ask_lock(self) -> str:
        lock = getattr(_LIBC, "mlockall", None)
        if lock is None:
            return "refused: no mlockall in this C library"
        if lock(MCL_CURRENT | MCL_FUTURE) != 0:
            return f"refused: {os.strerror(ctypes.get_errno())}"
        self._restore.append(_LIBC.munlockall)
        return "granted"

    def end(self, k: int, spent: dict[str, float]) -> None:
        """The run stopped before grid point ``k``: check the last step's deadline (and, after
        the Python loop, its overruns), give back what the OS granted."""
        now = time.monotonic_ns()
        if k > self.k0 and now > self.t0 + (k - self.k0) * self.period_ns:
            self.misses += 1
        if len(self._late_us[0]):  # the Python loop's: the last step's doSteps
            for name, total in spent.items():
                if total - self._last_spent[name] > self.budget[name]:
                    self.overruns[name] += 1
        self.k_end, self.wall_ns = k, now - self.t0
        for restore in reversed(self._restore):
            try:
                restore()
            except OSError:  # a policy or lock the OS will not give back: nothing to undo
                pass
        self._restore.clear()

    # -- the Python loop's hook -----------------------------------------------------------------
    def wait(self, k: int, spent: dict[str, float]) -> None:
        """Before base step ``k``: count the previous step's miss and overruns, sleep until
        step ``k``'s release, record how late it began."""
        release = self.t0 + (k - self.k0) * self.period_ns
        if k > self.k0:
            if time.monotonic_ns() > release:
                self.misses += 1
            last, budget = self._last_spent, self.budget
            for name, total in spent.items():
                if total - last[name] > budget[name]:
                    self.overruns[name] += 1
                last[name] = total
        self.sleep_until(release)
        self._late_us[0].append((time.monotonic_ns() - release) * 1e-3)

    # -- the compiled kernel's figures ----------------------------------------------------------
    def add_segment(self, late_us: np.ndarray, misses: int, overruns: dict[str, int]) -> None:
        """One kernel call's figures: the lateness of each step it took (us), its misses and
        the overruns of each instance."""
        self._late_us.append(np.array(late_us, dtype=float))
        self.misses += int(misses)
        for name, n in overruns.items():
            self.overruns[name] += int(n)

    # -- what the summary says ------------------------------------------------------------------
    def lateness_us(self) -> np.ndarray:
        """Each paced step's lateness, us, in step order."""
        return np.concatenate([np.asarray(a, dtype=float) for a in self._late_us])

    def write_lateness(self, path: Path, start_time: float) -> None:
        """Each paced base step's simulated start time and lateness (us), as CSV."""
        late = self.lateness_us()
        t = start_time + (self.k0 + np.arange(late.size)) * self.base
        np.savetxt(
            path,
            np.column_stack([t, late]),
            fmt=("%.9g", "%.3f"),
            delimiter=",",
            header="time,lateness_us",
            comments="",
        )

    def summary(self) -> dict[str, Any]:
        """``summary.json``'s ``realtime`` (after :meth:`end`)."""
        wall_time = self.wall_ns * 1e-9
        sim_time = (self.k_end - self.k0) * self.base
        late = self.lateness_us()
        steps = int(late.size)

        def q(p: float) -> float | None:
            return round(float(np.percentile(late, p)), 3) if steps else None

        return {
            "factor": self.options.factor,
            "period_us": self.period_ns * 1e-3,
            "clock": self.clock,
            "steps": steps,
            "deadline_misses": self.misses,
            "deadline_miss_fraction": self.misses / steps if steps else 0.0,
            "lateness_us": {"p50": q(50), "p99": q(99), "max": q(100)},
            "overruns": {name: n for name, n in self.overruns.items() if n},
            "overrun_budget_s": self.budget,
            "wall_time": wall_time,
            "sim_time": sim_time,
            "achieved_factor": sim_time / wall_time if wall_time > 0 else None,
            "sched_fifo": self.sched_fifo,
            "memory_lock": self.memory_lock,
        }
