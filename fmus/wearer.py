"""Wearer FMU: a simulated person in the orthosis, producing true knee torque and raw EMG.

Sample-and-hold: every output (tau, tau_d, tau_intended, emg_1..4) is computed in the step and held
until the next; fmi2GetReal does not recompute them, so they declare no direct dependency on an
input.
"""

from __future__ import annotations

from kneecosim.fmus.base import (
    BlockAdapter,
    Var,
    attribute_setter,
    dataclass_from_vars,
    knee_parameter_vars,
)
from kneecosim.fmus.emg_torque_estimator import GEOMETRIES, MUSCLE_SETS, N_CHANNELS, _choice
from kneecosim.models import wearer as person
from kneecosim.models.parameters import AAN_SUBJECT as _K
from kneecosim.models.parameters import EMG_MVC_RMS_MV, EMG_SENSOR_NOISE_MV, KneeParams

CHANNEL_SETS = {"aan": person.AAN_EMG_CHANNELS, "uci": person.UCI_EMG_CHANNELS}


def parse_schedule(text: str) -> tuple[person.IntentionWindow, ...]:
    """'passive 0 12; contribute 12 24 0.85; resist 4.5 7.5 18' -> intention windows.

    contribute takes the share of the torque the desired trajectory needs; resist takes a
    torque in N m (extension-positive: +18 resists flexion).
    """
    windows = []
    for chunk in filter(None, (c.strip() for c in text.split(";"))):
        kind, *numbers = chunk.replace(",", " ").split()
        try:
            values = [float(v) for v in numbers]
        except ValueError:
            raise ValueError(
                f"schedule entry '{chunk}': times and amounts must be numbers"
            ) from None
        if kind == "passive" and len(values) == 2:
            windows.append(person.passive(*values))
        elif kind == "contribute" and len(values) == 3:
            windows.append(person.contribute(values[0], values[1], share=values[2]))
        elif kind == "resist" and len(values) == 3:
            windows.append(person.resist(*values))
        else:
            raise ValueError(
                f"schedule entry '{chunk}' must be 'passive T0 T1', 'contribute T0 T1 SHARE' "
                "or 'resist T0 T1 TORQUE'"
            )
    return tuple(windows)


class Wearer(BlockAdapter):
    """The simulated wearer of the orthosis as an FMU: intention, torque and EMG.

    Inputs: the knee state; outputs: the wearer's torque, its desired value and the EMG
    channels. The model is :class:`kneecosim.models.wearer.SimulatedWearer`.
    """

    MODEL_DESCRIPTION = (
        "Simulated wearer of the knee orthosis: an intention schedule (passive, contributing a "
        "share of the torque the desired trajectory needs, resisting) sets the neural "
        "excitation of eight Hill-type muscles (agonists only), which gives the true muscle "
        "torque on the knee and synthetic raw EMG (20-450 Hz noise modulated by excitation, "
        "plus sensor noise) for four electrodes. Its muscles may differ from the estimator's."
    )
    STATE_OWNER = "_person"
    VARIABLES = (
        Var(
            "schedule",
            "parameter",
            "passive 0 1e9",
            description="'passive T0 T1; contribute T0 T1 SHARE; resist T0 T1 TORQUE' (s, N m)",
        ),
        Var(
            "muscle_set",
            "parameter",
            "literature",
            description="The wearer's Hill parameters: 'literature', 'identified' (Table II), "
            "'gait2392'",
        ),
        Var("geometry", "parameter", "seated", description="'seated' or 'hip_straight'"),
        Var(
            "channels",
            "parameter",
            "aan",
            description="Electrodes: 'aan' (RF; VL; SM/ST; BL/BS) or 'uci' (RF; BF; VM; ST)",
        ),
        Var("seed", "parameter", 0, description="Seed of the EMG noise", min=0, max=2**31 - 1),
        Var("emg_rms", "parameter", EMG_MVC_RMS_MV, "mV", "EMG rms at full excitation", 0, 100),
        Var("sensor_noise", "parameter", EMG_SENSOR_NOISE_MV, "mV", "Sensor noise rms", 0, 100),
        Var(
            "gain_drift",
            "parameter",
            0.0,
            "1",
            "Electrode gain drift: relative rise of the EMG amplitude per minute "
            "(realistic: parameters.EMG_GAIN_DRIFT_PER_MIN)",
            -1,
            1,
        ),
        *knee_parameter_vars(_K, "For the needed torque: "),
        Var("phi", "input", 1.2217304763960306, "rad", "Knee flexion angle"),
        Var("dphi", "input", 0.0, "rad/s", "Knee flexion angular velocity"),
        Var("phi_ref", "input", 1.2217304763960306, "rad", "Desired knee angle (intention)"),
        Var("dphi_ref", "input", 0.0, "rad/s", "Desired angular velocity"),
        Var("ddphi_ref", "input", 0.0, "rad/s2", "Desired angular acceleration"),
        Var(
            "tau",
            "output",
            0.0,
            "N.m",
            "True muscle torque on the knee (extension +)",
        ),
        Var("tau_d", "output", 0.0, "N.m", "Passive damping part of tau"),
        Var("tau_intended", "output", 0.0, "N.m", "Active torque the wearer intends"),
        *(
            Var(f"emg_{k}", "output", 0.0, "mV", f"Raw EMG of electrode {k}")
            for k in range(1, N_CHANNELS + 1)
        ),
    )

    def setup(self) -> None:
        """Build the wearer from the parameters."""
        self._emg_names = [f"emg_{k}" for k in range(1, N_CHANNELS + 1)]
        self._set_emg = attribute_setter(self._emg_names)
        self._person = person.SimulatedWearer(
            parse_schedule(self.schedule),
            lambda t: (self.phi_ref, self.dphi_ref, self.ddphi_ref),
            dataclass_from_vars(self, KneeParams),
            _choice(MUSCLE_SETS, self.muscle_set, "muscle_set"),
            _choice(GEOMETRIES, self.geometry, "geometry"),
            _choice(CHANNEL_SETS, self.channels, "channels"),
            emg_rms_mv=self.emg_rms,
            sensor_noise_mv=self.sensor_noise,
            seed=int(self.seed),
            gain_drift_per_min=float(self.gain_drift),
        )

    def advance(self, t: float, h: float) -> None:
        """One step of the wearer: publish its torque and its EMG."""
        self.tau, self.tau_d, emg = self._person.step(t, h, self.phi, self.dphi)
        self.tau_intended = self._person.intended_last
        self._set_emg(self, map(float, emg))
