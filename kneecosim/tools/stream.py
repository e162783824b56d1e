"""``kneecosim stream RECORDING``: replay a recording as a Lab Streaming Layer stream, in real time.

RECORDING is a UCI lower-limb recording (a shipped one by its stem, e.g. ``5Nsen``, or a file)
or any CSV file with a header and a time column (``time`` or ``t``, seconds; a header cell
``name [unit]`` gives the channel's unit). Each sample is pushed at its own time after the
start, on absolute deadlines of the monotonic clock (no drift); the stream's description names
every channel and its unit. By default the replay starts when the first consumer connects (an
inlet: ``aan_live``'s, whose default stream name is this command's) and ends 0.2 s after the
last sample, closing the stream (its inlets see it lost).
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kneecosim.errors import EXIT_OK, UsageError
from kneecosim.fmus.lsl_link import DEFAULT_EMG_STREAM, pylsl, stream_info
from kneecosim.orchestration.master.pacing import absolute_sleep

_UNIT = re.compile(r"^(.*?)\s*[\[(]([^\])]*)[\])]\s*$")
TIME_COLUMNS = ("time", "t")
#: How long the stream stays open after its last sample, so that its inlets receive it.
LINGER_NS = 200_000_000


@dataclass
class Recording:
    """Samples (N, channels) at times (N,) s from 0, with channel labels, units and types."""

    source: str
    time: np.ndarray
    values: np.ndarray
    labels: list[str]
    units: list[str]
    kinds: list[str]

    @property
    def rate(self) -> float:
        """Nominal rate, Hz (the median sample interval's inverse; 0 if irregular)."""
        if len(self.time) < 2:
            return 0.0
        dt = float(np.median(np.diff(self.time)))
        return 1.0 / dt if dt > 0 else 0.0


def read_recording(reference: str) -> Recording:
    """A shipped UCI recording by stem, a UCI file, or a CSV file with a time column."""
    from kneecosim.models.uci_emg import UCI_CHANNELS, UciFormatError, read_uci, shipped_recordings

    shipped = shipped_recordings()
    path = shipped.get(reference) or Path(reference)
    if not path.is_file():
        raise UsageError(
            f"{reference}: no such file, nor a shipped recording ({', '.join(shipped)})"
        )
    try:
        rec = read_uci(path)
    except (UciFormatError, ValueError, UnicodeDecodeError):
        return _read_csv(path)
    values = np.column_stack([rec.emg, rec.angle_deg])
    return Recording(
        str(path),
        rec.time,
        values,
        [*UCI_CHANNELS, "FX"],
        ["mV"] * len(UCI_CHANNELS) + ["deg"],
        ["EMG"] * len(UCI_CHANNELS) + ["Angle"],
    )


def _read_csv(path: Path) -> Recording:
    import pandas as pd

    try:
        frame = pd.read_csv(path)
    except (ValueError, UnicodeDecodeError, pd.errors.ParserError) as exc:
        raise UsageError(f"{path}: neither a UCI recording nor a CSV file ({exc})") from None
    names, units = [], []
    for column in map(str, frame.columns):
        m = _UNIT.match(column)
        names.append(m.group(1).strip() if m else column.strip())
        units.append(m.group(2).strip() if m else "")
    times = [i for i, n in enumerate(names) if n.lower() in TIME_COLUMNS]
    if not times:
        raise UsageError(f"{path}: no time column (a header cell 'time' or 't', in seconds)")
    numeric = frame.apply(pd.to_numeric, errors="coerce").to_numpy(dtype=float)
    bad = [names[j] for j in range(numeric.shape[1]) if not np.isfinite(numeric[:, j]).all()]
    if bad:
        raise UsageError(f"{path}: column {bad[0]} has values that are not finite numbers")
    t = numeric[:, times[0]]
    if len(t) and np.any(np.diff(t) < 0):
        raise UsageError(f"{path}: the time column {names[times[0]]} decreases")
    keep = [j for j in range(len(names)) if j != times[0]]
    if not keep:
        raise UsageError(f"{path}: no channel besides the time column")
    return Recording(
        str(path),
        t - (t[0] if len(t) else 0.0),
        numeric[:, keep],
        [names[j] for j in keep],
        [units[j] for j in keep],
        ["" for _ in keep],
    )


def replay(
    rec: Recording,
    name: str,
    stream_type: str,
    duration: float | None,
    wait: bool,
    say=print,
) -> int:
    """Push ``rec``'s samples (those before ``duration``) at their own times; the count sent."""
    lsl = pylsl()
    n = len(rec.time) if duration is None else int(np.searchsorted(rec.time, duration, "left"))
    info = stream_info(name, stream_type, rec.labels, rec.units, rec.rate, name, rec.kinds)
    outlet = lsl.StreamOutlet(info)
    channels = ", ".join(f"{lab} [{u}]" if u else lab for lab, u in zip(rec.labels, rec.units))
    say(
        f"stream '{name}' ({stream_type}): {len(rec.labels)} channels ({channels}) at "
        f"{rec.rate:g} Hz, {n} samples ({rec.time[n - 1] if n else 0:.3f} s) from {rec.source}"
    )
    if wait:
        say("waiting for the first consumer (an inlet of this stream)")
        while not outlet.wait_for_consumers(1.0):
            pass
    sleep_until = absolute_sleep()[0]
    values = rec.values.tolist()
    t0 = time.monotonic_ns()
    offsets = np.round(rec.time[:n] * 1e9).astype(np.int64) + t0
    for k in range(n):
        sleep_until(int(offsets[k]))
        outlet.push_sample(values[k])
    say(f"sent {n} samples in {(time.monotonic_ns() - t0) * 1e-9:.3f} s")
    sleep_until(time.monotonic_ns() + LINGER_NS)  # the last samples reach the inlets
    del outlet  # the stream closes: its inlets see it lost
    return n


def _cmd_stream(args: argparse.Namespace) -> int:
    if args.duration is not None and not args.duration > 0:
        raise UsageError(f"--duration {args.duration}: must be a positive number of seconds")
    rec = read_recording(args.recording)
    if not len(rec.time):
        raise UsageError(f"{args.recording}: no samples")

    def say(line: str) -> None:
        print(f"kneecosim stream: {line}", file=sys.stderr, flush=True)

    replay(rec, args.name, args.type, args.duration, not args.no_wait, say)
    return EXIT_OK


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "stream",
        help="replay a recording (UCI, or a CSV with a time column) as a live LSL stream",
    )
    p.add_argument("recording", help="a shipped UCI recording (5Nsen, 5Npie, 5Nmar) or a file")
    p.add_argument(
        "--name",
        default=DEFAULT_EMG_STREAM,
        help=f"stream name (default {DEFAULT_EMG_STREAM}, the one aan_live reads)",
    )
    p.add_argument("--type", default="EMG", help="stream type (default EMG)")
    p.add_argument("--duration", type=float, default=None, help="replay only the first S s")
    p.add_argument(
        "--no-wait", action="store_true", help="start at once, not when the first consumer connects"
    )
    p.set_defaults(func=_cmd_stream)
