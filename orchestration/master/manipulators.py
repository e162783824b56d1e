"""Manipulators (libcosim's ``manipulator``): change variables while the system runs.

- :class:`ScheduledEvents`: a scenario's ``[[events]]``, each applied once at its time (an index
  into the time-sorted list, no list-front removal);
- :class:`Overrides`: values held on variables at every step from a time on.

Each says when it next needs the system (``next_time``), so that the loop asks it only then.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

from kneecosim.orchestration.master.wiring import TimedChange

#: ``setter(instance, variable, value)``: how a manipulator changes a variable.
Setter = Callable[[str, str, Any], None]

EVENT_TOLERANCE = 1e-12  # s: an event at t fires at the grid point t (despite rounding)


class Manipulator:
    """Base manipulator: ``apply(t)`` at the grid point ``t``; returns the next time it needs."""

    def next_time(self) -> float:
        """The next simulated time this manipulator needs the system, s (inf: never)."""
        return math.inf

    def apply(self, t: float) -> float:
        """Act at the grid point ``t``.

        Parameters
        ----------
        t : float
            The communication point, s.

        Returns
        -------
        float
            The next time it needs the system, s (``-inf``: at every step; ``inf``: never again).
        """
        return self.next_time()


class ScheduledEvents(Manipulator):
    """Apply each event once, at the first grid point at or after its time."""

    def __init__(self, events: Sequence[TimedChange], setter: Setter) -> None:
        self.events = sorted(events, key=lambda e: e.time)
        self.setter = setter
        self.index = 0

    def next_time(self) -> float:
        """The next event's time less the tolerance, s (inf after the last event)."""
        if self.index < len(self.events):
            return self.events[self.index].time - EVENT_TOLERANCE
        return math.inf

    def apply(self, t: float) -> float:
        """Apply every event due at the grid point ``t``, in time order; the next event's time."""
        events = self.events
        while self.index < len(events) and events[self.index].time <= t + EVENT_TOLERANCE:
            for instance, variable, value in events[self.index].values:
                self.setter(instance, variable, value)
            self.index += 1
        return self.next_time()


class Overrides(Manipulator):
    """Hold ``values`` ((instance, variable, value) ...) from ``start`` on: set before every
    step, whatever else sets them (libcosim's override manipulator, for unconnected inputs
    and tunable parameters)."""

    def __init__(
        self, values: Sequence[tuple[str, str, Any]], setter: Setter, start: float = -math.inf
    ) -> None:
        self.values, self.setter, self.start = list(values), setter, start

    def next_time(self) -> float:
        """``start`` while there are values to hold, else inf."""
        return self.start if self.values else math.inf

    def apply(self, t: float) -> float:
        """Set every held value; ``-inf``, so that the loop calls again before the next step."""
        for instance, variable, value in self.values:
            self.setter(instance, variable, value)
        return -math.inf  # again at the next step


def first_change(manipulators: Sequence[Manipulator]) -> float:
    """The earliest time any of ``manipulators`` needs to act (inf: never)."""
    return min((m.next_time() for m in manipulators), default=math.inf)


def apply_due(manipulators: Sequence[Manipulator], t: float) -> float:
    """Apply every manipulator due at the grid point ``t``; the time of the next change."""
    return min(m.apply(t) if t >= m.next_time() else m.next_time() for m in manipulators)
