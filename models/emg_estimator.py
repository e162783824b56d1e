"""Real-time EMG-driven knee torque estimate, [AAN] Fig. 1 and section II.A (docs/physics.md §4).

raw EMG channels -> causal ``EmgPipeline`` -> c per channel -> c per muscle through a
configurable channel-to-muscle map -> activation, eq. (5) (exact step) -> Hill muscles, eqs. (4),
(6)-(9) -> (tau_h, tau_hd). Muscle order RF, VL, VM, VI, SM, ST, BL, BS.
Per sample the activation is first advanced by dt with the newest c, then the torque uses it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from kneecosim.models import hill
from kneecosim.models.emg import EmgPipeline
from kneecosim.models.geometry import MUSCLE_NAMES, SEATED, KneeMuscleGeometry
from kneecosim.models.parameters import (
    AAN_IDENTIFIED,
    DEFAULT_EMG_FILTER,
    EmgFilterParams,
    HillMuscleParams,
)

# [AAN] 4 channels (RF; VL; SM/ST; BL/BS); VM, VI read the VL channel (docs/physics.md §4, chosen).
AAN_CHANNEL_MAP: tuple[int, ...] = (0, 1, 1, 1, 2, 2, 3, 3)
# UCI data set channels (RF, BF, VM, ST), docs/physics.md §4b: vasti read VM, SM ST, BL/BS BF.
UCI_CHANNEL_MAP: tuple[int, ...] = (0, 2, 2, 2, 3, 3, 1, 1)


class EmgTorqueEstimator:
    """Stateful estimator; ``update`` once per EMG sample."""

    def __init__(
        self,
        params: HillMuscleParams = AAN_IDENTIFIED,
        geometry: KneeMuscleGeometry = SEATED,
        channel_map: Sequence[int] = AAN_CHANNEL_MAP,
        mvc: float | Sequence[float] | None = None,
        rest: float | Sequence[float] | None = None,
        emg_filter: EmgFilterParams = DEFAULT_EMG_FILTER,
    ) -> None:
        if len(channel_map) != len(MUSCLE_NAMES):
            raise ValueError("channel_map needs one channel index per muscle (8)")
        self.params = params
        self.geometry = geometry
        self.channel_map = np.asarray(channel_map, dtype=int)
        self.n_channels = int(self.channel_map.max()) + 1
        self.pipeline = EmgPipeline(self.n_channels, mvc=mvc, rest=rest, params=emg_filter)
        self._map = [int(ch) for ch in self.channel_map]
        self._hill = hill.ScalarHill(params, geometry)
        self.reset()

    def reset(self) -> None:
        self.pipeline.reset()
        self._a = [0.0] * len(MUSCLE_NAMES)
        self._c = [0.0] * self.n_channels

    @property
    def activation(self) -> np.ndarray:
        """Current activation per muscle (8,)."""
        return np.array(self._a)

    @property
    def c(self) -> np.ndarray:
        """Last normalised EMG c per channel."""
        return np.array(self._c)

    def get_state(self) -> dict[str, Any]:
        return {
            "pipeline": self.pipeline.get_state(),
            "activation": self.activation.copy(),
            "c": self.c.copy(),
        }

    def set_state(self, state: dict[str, Any]) -> None:
        self.pipeline.set_state(state["pipeline"])
        self._a = [float(v) for v in state["activation"]]
        self._c = [float(v) for v in state["c"]]

    def update(
        self, dt: float, emg: Sequence[float], phi: float, dphi: float
    ) -> tuple[float, float, np.ndarray]:
        """One raw EMG sample per channel (mV) and the measured knee state ->
        (tau_h, tau_hd in N m extension-positive, activations (8,))."""
        self._c = c = self.pipeline.process_sample(emg)
        self._a = self._hill.activation_step(self._a, [c[ch] for ch in self._map], dt)
        tau_h, tau_hd = self._hill.torques(self._a, phi, dphi)
        return tau_h, tau_hd, np.array(self._a)
