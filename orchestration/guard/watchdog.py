"""Ctrl-C and the step watchdog around one run (:class:`RunGuard`)."""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable
from typing import Any

#: Signals that stop a run cleanly at the next step (a second one, later, interrupts at once).
STOP_SIGNALS = tuple(
    getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name)
)
#: Seconds within which a second stop signal is the same request (a Ctrl-C reaches both the
#: crash guard's parent, which passes it on, and the child).
SAME_REQUEST = 1.0


class StepTimeout(Exception):
    """Raised in the main thread by the watchdog when a step overruns simulation.step_timeout.

    An Exception, so a kneecosim FMU running Python code catches it and reports the step as
    failed (fmi2Discard) instead of letting pythonfmu turn it into fmi2Fatal.
    """


class RunGuard:
    """Ctrl-C and step-timeout handling around one run (main thread only; else inactive).

    Ctrl-C (or SIGTERM, SIGHUP) only sets ``stop[0]``; the loop checks it once per step and ends
    the run cleanly (a second one, more than :data:`SAME_REQUEST` later, raises
    KeyboardInterrupt at once, e.g. to break a step stuck in Python code).
    With a timeout, the loop writes the wall-clock start of each doStep and its instance into
    ``watch``; a watchdog thread polls it and, once a step overruns, sends SIGALRM to the main
    thread, whose handler raises :class:`StepTimeout` in whatever Python code runs there (the
    FMU's, or the master's). A step stuck in native code does not see that: after a grace
    period the watchdog calls ``on_hang``.
    """

    def __init__(self, timeout: float | None) -> None:
        self.timeout = timeout
        self.stop = [False]
        self.stop_signal = "SIGINT"  # what set stop[0]: SIGINT (Ctrl-C), SIGTERM or SIGHUP
        self._stopped_at = 0.0
        self.watch: list[Any] = [0.0, None]  # [perf_counter at doStep start or 0.0, instance]
        self.timed_out: tuple[str, float] | None = None  # (instance, overrun) once fired
        self._fired_for = 0.0
        self._previous: dict[int, Any] = {}
        self._done = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self, hang_result: Callable[[], Any], on_hang: Any) -> None:
        """Install the stop-signal handlers and, with a timeout, start the step watchdog thread.

        Only from the main thread (signals can be handled there only); from any other thread this
        does nothing.

        Parameters
        ----------
        hang_result : callable
            What the run reports when a step hangs in native code; passed to ``on_hang``.
        on_hang : callable or None
            Called as ``on_hang(hang_result)`` from the watchdog thread once a step overruns
            the timeout by the grace period (stuck where SIGALRM cannot reach it).
        """
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in STOP_SIGNALS:
            self._previous[sig] = signal.signal(sig, self._on_stop_signal)
        if self.timeout is None or not hasattr(signal, "pthread_kill"):
            return
        self._previous[signal.SIGALRM] = signal.signal(signal.SIGALRM, self._on_alarm)
        self._thread = threading.Thread(
            target=self._watch,
            args=(threading.main_thread().ident, hang_result, on_hang),
            name="kneecosim-step-watchdog",
            daemon=True,
        )
        self._thread.start()

    def close(self) -> None:
        """Stop the watchdog thread and restore the signal handlers :meth:`start` replaced."""
        self._done.set()
        if self._thread is not None:
            self._thread.join()
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    def _on_stop_signal(self, signum: int, frame: Any) -> None:
        now = time.monotonic()
        if self.stop[0]:
            if now - self._stopped_at < SAME_REQUEST:  # the terminal's and the supervisor's
                return
            raise KeyboardInterrupt
        self.stop[0] = True
        self._stopped_at = now
        self.stop_signal = signal.Signals(signum).name

    def _on_alarm(self, signum: int, frame: Any) -> None:
        started = self.watch[0]
        if started and started == self._fired_for:  # still the step that overran
            raise StepTimeout(f"doStep overran simulation.step_timeout = {self.timeout} s")

    def _watch(self, main_ident: int, hang_result: Callable[[], Any], on_hang: Any) -> None:
        timeout = float(self.timeout or 0.0)
        grace = max(1.0, timeout)
        poll = min(max(timeout / 4, 0.01), 0.25)
        while not self._done.wait(poll):
            started, instance = self.watch[0], self.watch[1]
            if not started:
                continue
            late = time.perf_counter() - started
            if late > timeout and self._fired_for != started:
                self._fired_for = started
                self.timed_out = (str(instance), late)
                signal.pthread_kill(main_ident, signal.SIGALRM)
            elif late > timeout + grace and self._fired_for == started and on_hang is not None:
                on_hang(hang_result)
                return
