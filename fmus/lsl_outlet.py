"""LslOutlet FMU: FMU inputs published as a Lab Streaming Layer stream, one sample per step.

The stream (created at initialisation, so consumers can connect before the run) has channel
``sim_time`` (s: the communication point the inputs were set for, the step's start) followed by
one channel per label of ``labels`` (inputs value_1.. in order, with ``units``); each sample is
stamped with the LSL clock (``pylsl.local_clock``) when it is pushed. With
``wait_for_consumer`` the initialisation waits for a first consumer (so that it gets every
sample). The outlet closes when the instance terminates or is freed.
"""

from __future__ import annotations

import os

from kneecosim.fmus.base import BlockAdapter, Var
from kneecosim.fmus.lsl_link import DEFAULT_COMMAND_STREAM, pylsl, split_list, stream_info

N_VALUES = 8


class LslOutlet(BlockAdapter):
    MODEL_DESCRIPTION = (
        "Live output: inputs value_1..value_8 published as a Lab Streaming Layer stream, one "
        "sample per step (channel sim_time, then one per label), stamped with the LSL clock."
    )
    FMU_STATE = False  # live: a saved state cannot bring the stream back
    VARIABLES = (
        Var("stream_name", "parameter", DEFAULT_COMMAND_STREAM, description="LSL stream name"),
        Var("stream_type", "parameter", "Control", description="LSL stream type"),
        Var(
            "labels",
            "parameter",
            "value_1",
            description="Channel labels for value_1.. in order, comma-separated (their number "
            "is the number of published inputs)",
        ),
        Var("units", "parameter", "", description="Their units, comma-separated"),
        Var(
            "wait_for_consumer",
            "parameter",
            0.0,
            "s",
            "Longest wait at initialisation for a first consumer (e.g. the device driver that "
            "reads the command; 0: none), so that it gets every sample",
            0.0,
            3600.0,
        ),
        *(
            Var(f"value_{k}", "input", 0.0, "", f"Published as channel {k} (after sim_time)")
            for k in range(1, N_VALUES + 1)
        ),
        Var("published", "output", 0.0, "1", "Samples published so far (a count)"),
    )

    def setup(self) -> None:
        labels = split_list(self.labels)
        if not 1 <= len(labels) <= N_VALUES:
            raise ValueError(f"labels: 1 to {N_VALUES} channel labels, got '{self.labels}'")
        units = split_list(self.units)
        if units and len(units) != len(labels):
            raise ValueError(f"units: one per label ({len(labels)}), got '{self.units}'")
        info = stream_info(
            self.stream_name,
            self.stream_type,
            ["sim_time", *labels],
            ["s", *(units or [""] * len(labels))],
            0.0,  # irregular: one sample per step, whatever the step
            f"kneecosim-{os.getpid()}-{self.instance_name}",
        )
        self._outlet = pylsl().StreamOutlet(info)
        if self.wait_for_consumer > 0 and not self._outlet.wait_for_consumers(
            self.wait_for_consumer
        ):
            raise TimeoutError(
                f"no consumer of LSL stream '{self.stream_name}' within "
                f"{self.wait_for_consumer:g} s (wait_for_consumer)"
            )
        self._names = [f"value_{k}" for k in range(1, len(labels) + 1)]
        self._clock = pylsl().local_clock
        self.published = 0.0

    def advance(self, t: float, h: float) -> None:
        sample = [t, *(getattr(self, name) for name in self._names)]
        self._outlet.push_sample(sample, self._clock())
        self.published += 1

    def terminate(self) -> None:
        self._outlet = None  # the stream closes with its last reference
        super().terminate()
