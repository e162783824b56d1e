"""``kneecosim run``'s pacing options (``--realtime`` ...) and ``--case`` (run only some cases)."""

from __future__ import annotations

import argparse
import math
from typing import TYPE_CHECKING, Any

from kneecosim.errors import UsageError

if TYPE_CHECKING:  # the schema and the master load only for a run (quick commands stay quick)
    from kneecosim.orchestration.master.pacing import Realtime
    from kneecosim.orchestration.scenario.schema import Scenario


def add_realtime_arguments(parser: argparse.ArgumentParser) -> None:
    """``--realtime``, ``--realtime-factor``, ``--sched-fifo``, ``--lock-memory``, ``--case``."""
    parser.add_argument(
        "--realtime",
        action="store_true",
        help="pace the run to the wall clock (absolute deadlines per base step; summary.json's "
        "'realtime' gives each step's lateness, deadline misses and overruns per instance)",
    )
    parser.add_argument(
        "--realtime-factor",
        type=float,
        default=None,
        metavar="F",
        help="simulated seconds per wall second when paced (default 1; implies --realtime; "
        "0 = not paced)",
    )
    parser.add_argument(
        "--sched-fifo",
        type=int,
        nargs="?",
        const=50,
        default=None,
        metavar="PRIORITY",
        help="paced: ask for SCHED_FIFO at this priority (default 50) for the stepping thread; "
        "the summary says whether the OS granted it",
    )
    parser.add_argument(
        "--lock-memory",
        action="store_true",
        help="paced: ask for mlockall (no page faults while paced); the summary says whether "
        "the OS granted it",
    )
    parser.add_argument(
        "--case",
        action="append",
        metavar="NAME",
        help="run only this case of the scenario's [[cases]] (repeatable)",
    )


def realtime_from_arguments(args: Any) -> Realtime | None:
    """The pacing the arguments ask for, or None (not paced)."""
    factor = args.realtime_factor
    if factor is None:
        factor = 1.0 if args.realtime else 0.0
    if not math.isfinite(factor) or factor < 0:
        raise UsageError(f"--realtime-factor {factor}: must be a finite number >= 0 (0 = off)")
    if args.sched_fifo is not None and not 1 <= args.sched_fifo <= 99:
        raise UsageError(f"--sched-fifo {args.sched_fifo}: a priority from 1 to 99")
    if factor == 0:
        return None
    from kneecosim.orchestration.master.pacing import Realtime

    return Realtime(factor, args.sched_fifo, bool(args.lock_memory))


def select_cases(scenario: Scenario, names: list[str] | None) -> Scenario:
    """``scenario`` with only the named cases (all of them when ``names`` is empty)."""
    if not names:
        return scenario
    known = {case.name: case for case in scenario.cases}
    unknown = [n for n in names if n not in known]
    if unknown:
        have = ", ".join(known) or "none"
        raise UsageError(f"--case {unknown[0]}: no such case in {scenario.where} (cases: {have})")
    return scenario.model_copy(update={"cases": [known[n] for n in dict.fromkeys(names)]})


def realtime_line(summary: dict[str, Any]) -> str:
    """One line per paced run: factor, wall time, lateness p99 / max, misses, overruns."""
    parts = []
    for case in summary.get("cases", [summary]):
        rt = case.get("realtime")
        if not rt:
            continue
        late = rt["lateness_us"]
        over = ", ".join(f"{k} {v}" for k, v in rt["overruns"].items()) or "none"
        prefix = f"[{case['case']}] " if "case" in case else ""
        parts.append(
            f"{prefix}factor {rt['factor']:g}: {rt['wall_time']:.3f} s wall for "
            f"{rt['sim_time']:.3f} s simulated, lateness p99 {late['p99']} us, max "
            f"{late['max']} us, {rt['deadline_misses']} of {rt['steps']} deadlines missed, "
            f"overruns: {over}"
        )
    return "realtime: " + "; ".join(parts or ["no step was paced"])
