"""LslInlet FMU: the channels of a live Lab Streaming Layer stream as FMU outputs.

At initialisation the block finds the stream by name (waiting at most ``connect_timeout``),
measures the source's clock offset once (LSL time correction: 0 on one machine) and opens the
stream. At the first step, of what came while the system initialised only the newest sample is
used (the others count in ``skipped``). Then each step takes what has arrived and outputs one
sample by its ``policy``:

- ``queue`` (default): samples are used one per step, in order, none skipped: a burst waits in
  the queue (used step after step), which holds at most ``max_backlog`` seconds of stream time;
  beyond that the oldest are dropped and counted in ``skipped``;
- ``latest``: each step uses the newest sample; the older ones of a burst count in ``skipped``.

A step with no new sample (a late sample, or none yet) holds the last value and counts one in
``holds``. A stream that stops fails the step once the queue is empty: its outlet closed (LSL
reports it lost), or no sample came for ``stall_timeout`` seconds of wall time (before the
first: ``connect_timeout``); the message says after which sample, at what LSL time, and how
long ago. ``sample_time`` is the sample's LSL time stamp on this machine's clock.

Outputs are sample-and-hold (set in the step, held until the next): no direct dependency.
"""

from __future__ import annotations

import time
from collections import deque

from kneecosim.fmus.base import BlockAdapter, Var
from kneecosim.fmus.lsl_link import (
    DEFAULT_EMG_STREAM,
    channel_labels,
    find_stream,
    pylsl,
    split_list,
)

N_VALUES = 8
POLICIES = ("queue", "latest")


class StreamStopped(RuntimeError):
    """The stream stopped delivering samples during the run."""


class LslInlet(BlockAdapter):
    MODEL_DESCRIPTION = (
        "Live input: the channels of a Lab Streaming Layer stream (e.g. an EMG amplifier's) as "
        "outputs value_1..value_8, one sample per step ('queue': in order, bursts queued up to "
        "max_backlog; 'latest': the newest), holding the last value when none is new."
    )
    FMU_STATE = False  # live: a saved state cannot bring the stream back
    VARIABLES = (
        Var("stream_name", "parameter", DEFAULT_EMG_STREAM, description="LSL stream name"),
        Var("stream_type", "parameter", "", description="LSL stream type ('' = any)"),
        Var(
            "channels",
            "parameter",
            "",
            description="Stream channel labels for value_1.. in order, comma-separated "
            "('' = the stream's first channels)",
        ),
        Var("policy", "parameter", "queue", description="'queue' or 'latest' (see the docs)"),
        Var(
            "max_backlog",
            "parameter",
            0.1,
            "s",
            "queue: most stream time kept waiting; older samples are dropped (skipped)",
            0.0,
            3600.0,
        ),
        Var(
            "connect_timeout",
            "parameter",
            10.0,
            "s",
            "Longest wait for the stream at initialisation, and for its first sample",
            0.0,
            3600.0,
        ),
        Var(
            "stall_timeout",
            "parameter",
            1.0,
            "s",
            "Wall time without a new sample after which the stream counts as stopped (0: never)",
            0.0,
            3600.0,
        ),
        *(
            Var(f"value_{k}", "output", 0.0, "", f"Channel {k} of the stream (its own unit)")
            for k in range(1, N_VALUES + 1)
        ),
        Var("sample_time", "output", 0.0, "s", "LSL time stamp of the sample in use"),
        Var("sample_age", "output", 0.0, "s", "LSL clock now minus sample_time"),
        Var("samples", "output", 0.0, "1", "Samples used so far (a count)"),
        Var("holds", "output", 0.0, "1", "Steps that held the last value (a count)"),
        Var("skipped", "output", 0.0, "1", "Samples dropped by the policy (a count)"),
    )

    def setup(self) -> None:
        if self.policy not in POLICIES:
            raise ValueError(f"policy '{self.policy}': one of {', '.join(POLICIES)}")
        lsl = pylsl()
        found = find_stream(self.stream_name, self.connect_timeout, self.stream_type)
        self._inlet = lsl.StreamInlet(found, max_buflen=360, recover=False)
        wait = max(1.0, self.connect_timeout)
        labels, _ = channel_labels(self._inlet.info(wait))
        wanted = split_list(self.channels)
        if len(wanted) > N_VALUES:
            raise ValueError(f"channels: at most {N_VALUES} labels, got {len(wanted)}")
        missing = [w for w in wanted if w not in labels]
        if missing:
            raise ValueError(
                f"channels: stream '{self.stream_name}' has no channel {', '.join(missing)} "
                f"(its channels: {', '.join(labels)})"
            )
        self._index = [labels.index(w) for w in wanted] or list(range(min(N_VALUES, len(labels))))
        self._names = [f"value_{k + 1}" for k in range(len(self._index))]
        # the source's clock to this machine's, measured once (0 on one machine)
        self._correction = self._inlet.time_correction(wait)
        self._inlet.open_stream(wait)
        self._opened = time.monotonic()
        self._first_step, self._lost = True, False
        self._lost_error, self._clock = lsl.util.LostError, lsl.local_clock
        self._queue: deque = deque()
        self._last_new = 0.0
        self._last_stamp = 0.0
        self.samples = self.holds = self.skipped = 0.0

    def _stopped(self, why: str) -> StreamStopped:
        if not self.samples:
            return StreamStopped(f"LSL stream '{self.stream_name}' {why} before its first sample")
        return StreamStopped(
            f"LSL stream '{self.stream_name}' {why} after sample {int(self.samples)} "
            f"(LSL time {self._last_stamp:.6f} s, {time.monotonic() - self._last_new:.3f} s ago)"
        )

    def _pull(self) -> None:
        """Move what has arrived into the queue (pull_sample: cheaper than a chunk's buffers);
        a lost stream is remembered, its samples still queued are used first."""
        inlet, queue, correction = self._inlet, self._queue, self._correction
        try:
            for _ in range(inlet.samples_available()):
                values, stamp = inlet.pull_sample(0.0)
                if stamp is None:
                    break
                queue.append((stamp + correction, values))
        except self._lost_error:
            self._lost = True

    def advance(self, t: float, h: float) -> None:
        if not self._lost:
            self._pull()
        queue, sample = self._queue, None
        if self._first_step:  # what came while the system initialised: only the newest is used
            self._first_step = False
            while len(queue) > 1:
                queue.popleft()
                self.skipped += 1
        if queue:
            if self.policy == "latest":
                self.skipped += len(queue) - 1
                sample = queue[-1]
                queue.clear()
            else:
                while queue[-1][0] - queue[0][0] > self.max_backlog:
                    queue.popleft()
                    self.skipped += 1
                sample = queue.popleft()
        now = time.monotonic()
        if sample is None:
            if self._lost:
                raise self._stopped("was lost (its outlet closed)")
            self.holds += 1
            waited = now - (self._last_new if self.samples else self._opened)
            limit = self.stall_timeout if self.samples else self.connect_timeout
            if limit and waited > limit:
                raise self._stopped(f"sent no sample for {limit:g} s")
        else:
            stamp, values = sample
            for name, j in zip(self._names, self._index):
                setattr(self, name, float(values[j]))
            self.sample_time, self._last_stamp, self._last_new = stamp, stamp, now
            self.samples += 1
        self.sample_age = self._clock() - self.sample_time if self.samples else 0.0

    def terminate(self) -> None:
        inlet, self._inlet = getattr(self, "_inlet", None), None
        if inlet is not None:
            inlet.close_stream()
        super().terminate()
