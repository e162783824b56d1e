"""Observers (libcosim's ``observer``): see the run go by, never change it.

The :class:`System` calls ``started`` after initialisation, ``stepped`` after every ``every``-th
base step and ``ended`` once. :class:`Sampler` feeds rows to a recorder (and whatever else
takes rows: the in-memory collection the metrics are computed from), :class:`Progress` reports
the simulated time.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


class Observer:
    """Base observer: does nothing; ``every`` is how many base steps apart it is called."""

    every: int = 1

    def started(self, t: float) -> None:
        """The system is initialised at ``t``."""

    def stepped(self, k: int, t: float) -> None:
        """Base step ``k`` is done; the system is at ``t``."""

    def ended(self, t: float) -> None:
        """The run ended at ``t`` (reached the stop time, terminated, failed or interrupted)."""


class Sampler(Observer):
    """Rows (time, then each recorded value) to ``sinks`` at start and every ``every`` steps.

    ``row(t)`` builds one row from the components' output buffers.
    """

    def __init__(
        self, row: Callable[[float], list[Any]], sinks: list[Callable], every: int
    ) -> None:
        self.row, self.sinks, self.every = row, sinks, max(1, every)
        self.last_time: float | None = None

    def sample(self, t: float) -> None:
        row = self.row(t)
        for sink in self.sinks:
            sink(row)
        self.last_time = t

    def started(self, t: float) -> None:
        self.sample(t)

    def stepped(self, k: int, t: float) -> None:
        row = self.row(t)
        for sink in self.sinks:
            sink(row)
        self.last_time = t

    def add_rows(self, block: Any) -> None:
        """Rows recorded elsewhere (the compiled stepping kernel's: a 2-D float array, a row
        per line), passed on as if sampled one by one: a sink with ``add_rows`` takes them
        all at once, any other sink row by row."""
        rows = None
        for sink in self.sinks:
            add = getattr(sink, "add_rows", None)
            if add is not None:
                add(block)
                continue
            if rows is None:
                rows = block.tolist()
            for row in rows:
                sink(row)
        self.last_time = float(block[-1, 0])

    def final(self, t: float) -> None:
        """One more row at ``t`` (an FMU ended the run between output points), unless ``t``
        was just sampled."""
        if self.last_time is None or t > self.last_time:
            self.sample(t)


class Progress(Observer):
    """``callback(t)`` about 200 times per run."""

    def __init__(self, callback: Callable[[float], None], n_steps: int) -> None:
        self.callback, self.every = callback, max(1, n_steps // 200)

    def stepped(self, k: int, t: float) -> None:
        self.callback(t)
