"""EmgTorqueEstimator FMU: raw EMG -> 8 Hill-type muscles -> wearer knee torque ([AAN] II.A).

Sample-and-hold: every output (tau_h, tau_hd, the activations a_*) is computed in the step from the
inputs of that step (EMG filters, activation, muscle forces at phi, dphi) and held until the next;
fmi2GetReal does not recompute them, so they declare no direct dependency on an input.
"""

from __future__ import annotations

import operator

from kneecosim.fmus.base import BlockAdapter, Var, attribute_setter
from kneecosim.models import emg_estimator as estimation
from kneecosim.models.emg import envelope_level
from kneecosim.models.geometry import HIP_STRAIGHT, MUSCLE_NAMES, SEATED
from kneecosim.models.parameters import (
    AAN_IDENTIFIED,
    AAN_LITERATURE,
    EMG_MVC_RMS_MV,
    EMG_SENSOR_NOISE_MV,
    GAIT2392_MUSCLES,
)

N_CHANNELS = 4
MUSCLE_SETS = {
    "identified": AAN_IDENTIFIED,
    "literature": AAN_LITERATURE,
    "gait2392": GAIT2392_MUSCLES,
}
#: Per-muscle Hill parameters an identification file may set ([AAN] Step II, eq. 22).
MUSCLE_PARAMETERS = {
    "l_o_m": ("m", "optimal fibre length"),
    "l_s_t": ("m", "tendon slack length"),
    "F_max": ("N", "maximal isometric force"),
    "S_c": ("1", "geometry scale factor"),
}


def muscle_parameter_vars() -> tuple[Var, ...]:
    """l_o_m_RF ... S_c_BS: 0 (the default) takes the value of ``muscle_set``."""
    return tuple(
        Var(f"{name}_{m}", "parameter", 0.0, unit, f"{m} {what} (0: from muscle_set)", 0.0, 1e5)
        for name, (unit, what) in MUSCLE_PARAMETERS.items()
        for m in MUSCLE_NAMES
    )


def muscle_params_from_vars(adapter, base):
    """``base`` with every non-zero per-muscle override of the adapter applied."""
    from dataclasses import replace

    changes = {}
    for name in MUSCLE_PARAMETERS:
        values = list(getattr(base, name))
        for j, m in enumerate(MUSCLE_NAMES):
            override = getattr(adapter, f"{name}_{m}")
            if override:
                values[j] = float(override)
        changes[name] = tuple(values)
    return replace(base, **changes)


GEOMETRIES = {"seated": SEATED, "hip_straight": HIP_STRAIGHT}


def parse_channel_map(text: str) -> tuple[int, ...]:
    """'0,1,1,1,2,2,3,3' (channel index per muscle RF..BS) -> tuple of 8 ints in 0..3."""
    try:
        values = tuple(int(v) for v in text.replace(";", ",").split(","))
    except ValueError:
        raise ValueError(f"channel_map '{text}' must be 8 comma-separated integers") from None
    if len(values) != len(MUSCLE_NAMES) or not all(0 <= v < N_CHANNELS for v in values):
        raise ValueError(
            f"channel_map '{text}' needs one channel 0..{N_CHANNELS - 1} for each of "
            f"{', '.join(MUSCLE_NAMES)}"
        )
    return values


def _choice(table: dict, key: str, what: str):
    if key not in table:
        raise ValueError(f"{what} '{key}' is not one of {', '.join(table)}")
    return table[key]


class EmgTorqueEstimator(BlockAdapter):
    """The [AAN] real-time EMG-driven knee torque estimator as an FMU.

    Inputs: the EMG channels and the knee state; outputs: the estimated torque, its desired
    value and the muscle activations. The model is :mod:`kneecosim.models.emg_estimator`.
    """

    MODEL_DESCRIPTION = (
        "[AAN] real-time EMG-driven knee torque estimator: causal EMG processing (30 Hz "
        "high-pass, rectification, 2 Hz low-pass, MVC normalisation), activation dynamics "
        "(eq. 5) and eight stiff-tendon Hill muscles on OpenSim gait2392 knee geometry "
        "(eqs. 4, 6-9). Channel-to-muscle map configurable."
    )
    STATE_OWNER = "_est"
    VARIABLES = (
        Var(
            "muscle_set",
            "parameter",
            "identified",
            description="Hill parameters: 'identified' or 'literature' ([AAN] Table II)",
        ),
        Var(
            "geometry",
            "parameter",
            "seated",
            description="Knee muscle geometry: 'seated' (hip 90 deg) or 'hip_straight'",
        ),
        *muscle_parameter_vars(),
        Var(
            "channel_map",
            "parameter",
            ",".join(str(c) for c in estimation.AAN_CHANNEL_MAP),
            description="EMG channel (0-3) read by each muscle RF,VL,VM,VI,SM,ST,BL,BS",
        ),
        *(
            Var(
                f"mvc_{k}",
                "parameter",
                envelope_level(EMG_MVC_RMS_MV),
                "mV",
                f"Envelope level of channel {k} at maximal contraction",
                1e-9,
                1e3,
            )
            for k in range(1, N_CHANNELS + 1)
        ),
        *(
            Var(
                f"rest_{k}",
                "parameter",
                envelope_level(EMG_SENSOR_NOISE_MV),
                "mV",
                f"Envelope level of channel {k} at rest",
                0,
                1e3,
            )
            for k in range(1, N_CHANNELS + 1)
        ),
        *(
            Var(f"emg_{k}", "input", 0.0, "mV", f"Raw EMG of channel {k}")
            for k in range(1, N_CHANNELS + 1)
        ),
        Var("phi", "input", 1.2217304763960306, "rad", "Knee flexion angle"),
        Var("dphi", "input", 0.0, "rad/s", "Knee flexion angular velocity"),
        Var(
            "tau_h",
            "output",
            0.0,
            "N.m",
            "Estimated muscle torque (extension +)",
        ),
        Var(
            "tau_hd",
            "output",
            0.0,
            "N.m",
            "Passive damping part of tau_h",
        ),
        *(Var(f"a_{m}", "output", 0.0, "1", f"Activation of {m}", 0, 1) for m in MUSCLE_NAMES),
    )

    def setup(self) -> None:
        """Build the estimator from the parameters."""
        self._emg_names = [f"emg_{k}" for k in range(1, N_CHANNELS + 1)]
        self._act_names = [f"a_{m}" for m in MUSCLE_NAMES]
        self._set_activations = attribute_setter(self._act_names)
        channel_map = parse_channel_map(self.channel_map)
        used = max(channel_map) + 1
        self._est = estimation.EmgTorqueEstimator(
            muscle_params_from_vars(self, _choice(MUSCLE_SETS, self.muscle_set, "muscle_set")),
            _choice(GEOMETRIES, self.geometry, "geometry"),
            channel_map,
            mvc=[getattr(self, f"mvc_{k}") for k in range(1, used + 1)],
            rest=[getattr(self, f"rest_{k}") for k in range(1, used + 1)],
        )
        self._used = used
        getter = operator.attrgetter(*self._emg_names[:used])  # a tuple when used > 1
        self._read_emg = getter if used > 1 else (lambda adapter: (getter(adapter),))

    def advance(self, t: float, h: float) -> None:
        """Process one EMG sample and publish the torque estimate and the activations."""
        emg = list(self._read_emg(self))
        self.tau_h, self.tau_hd, activations = self._est.update(h, emg, self.phi, self.dphi)
        self._set_activations(self, activations.tolist())  # Python floats, as float() gives
