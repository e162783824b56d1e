"""OrthosisEncoder and OrthosisMotor FMUs: the orthosis' sensor and actuator (realism layer).

Thin adapters of models/orthosis_hardware.py. The encoder sits between the knee and the
controller (angle and velocity as the controller sees them); the motor between the controller
and the knee (the torque the knee receives). Defaults: parameters.DEFAULT_ORTHOSIS_HARDWARE;
all-zero parameters (IDEAL_ORTHOSIS_HARDWARE) pass the exact values through. Sample-and-hold:
the outputs are computed in the step from that step's inputs (no direct feedthrough).
"""

from __future__ import annotations

import math

from kneecosim.fmus.base import BlockAdapter, Var, dataclass_from_vars
from kneecosim.models.orthosis_hardware import Encoder, Motor
from kneecosim.models.parameters import DEFAULT_ORTHOSIS_HARDWARE as _H
from kneecosim.models.parameters import OrthosisHardwareParams

_PHI0 = 1.2217304763960306  # rad, the [AAN] scenarios' start (70 deg)


def _params(block: BlockAdapter) -> OrthosisHardwareParams:
    """The block's declared parameters over the defaults (each FMU declares its own subset)."""
    return dataclass_from_vars(block, OrthosisHardwareParams)


class OrthosisEncoder(BlockAdapter):
    """The orthosis encoder ([AAN] IV) as an FMU: the knee angle with noise, quantised."""

    MODEL_DESCRIPTION = (
        "Orthosis encoder ([AAN] IV: incremental encoder, velocity derived numerically): the "
        "knee angle plus seeded white noise, quantised to counts_per_rev counts per revolution; "
        "velocity = backward difference through a first-order low-pass. counts_per_rev = 0, "
        "angle_noise = 0 and velocity_cutoff = 0 pass the exact angle and velocity."
    )
    STATE_OWNER = "_encoder"
    VARIABLES = (
        Var(
            "counts_per_rev",
            "parameter",
            _H.counts_per_rev,
            description="Encoder counts per revolution (0: no quantisation)",
            min=0,
            max=2**30,
        ),
        Var("angle_noise", "parameter", _H.angle_noise, "rad", "Angle noise rms", 0, 1),
        Var(
            "velocity_cutoff",
            "parameter",
            _H.velocity_cutoff,
            "Hz",
            "Low-pass of the differentiated angle (0: raw difference, or exact when ideal)",
            0,
            1e4,
        ),
        Var("seed", "parameter", 0, description="Seed of the angle noise", min=0, max=2**31 - 1),
        Var("phi0", "parameter", _PHI0, "rad", "Angle read before the first step", -0.5, 2.5),
        Var("phi", "input", _PHI0, "rad", "True knee flexion angle"),
        Var("dphi", "input", 0.0, "rad/s", "True knee velocity (used only when ideal)"),
        Var(
            "phi_measured",
            "output",
            _PHI0,
            "rad",
            "Encoder angle",
        ),
        Var(
            "dphi_measured",
            "output",
            0.0,
            "rad/s",
            "Velocity by filtered differentiation",
        ),
    )

    def setup(self) -> None:
        """Build the encoder from the parameters and its seed."""
        self._encoder = Encoder(_params(self), int(self.seed))
        self._encoder.reset(self.phi0)

    def initial_outputs(self) -> None:
        """Publish the quantised initial angle and zero velocity."""
        self.phi_measured = self._encoder.quantise(float(self.phi0))
        self.dphi_measured = 0.0

    def advance(self, t: float, h: float) -> None:
        """Measure the knee state over one step."""
        if not (math.isfinite(self.phi) and math.isfinite(self.dphi)):
            raise ValueError(f"non-finite knee state phi={self.phi}, dphi={self.dphi}")
        self._encoder.step(h, self.phi, self.dphi)
        self.phi_measured = self._encoder.phi_measured
        self.dphi_measured = self._encoder.dphi_measured


class OrthosisMotor(BlockAdapter):
    """The orthosis motor ([AAN] IV) as an FMU: delay, torque bandwidth and friction."""

    MODEL_DESCRIPTION = (
        "Orthosis motor ([AAN] IV: Maxon BLDC with EPOS current regulator): the command "
        "delayed delay_samples steps, through a first-order torque bandwidth, plus Coulomb "
        "(smoothed sign), gear (1 - gear_efficiency share of the motor torque) and viscous "
        "friction opposing the knee's velocity. Torques are extension-positive. All-zero "
        "parameters and gear_efficiency = 1 pass the command through exactly."
    )
    STATE_OWNER = "_motor"
    VARIABLES = (
        Var(
            "delay_samples",
            "parameter",
            _H.delay_samples,
            description="Loop delay in steps of this FMU (1 ms at 1 kHz)",
            min=0,
            max=1000,
        ),
        Var(
            "torque_bandwidth",
            "parameter",
            _H.torque_bandwidth,
            "Hz",
            "First-order torque bandwidth (0: instantaneous)",
            0,
            1e5,
        ),
        Var(
            "coulomb_friction", "parameter", _H.coulomb_friction, "N.m", "Coulomb friction", 0, 100
        ),
        Var(
            "viscous_friction",
            "parameter",
            _H.viscous_friction,
            "N.m.s/rad",
            "Viscous friction",
            0,
            100,
        ),
        Var(
            "friction_velocity",
            "parameter",
            _H.friction_velocity,
            "rad/s",
            "Velocity scale of the smoothed Coulomb sign",
            1e-6,
            10,
        ),
        Var(
            "gear_efficiency",
            "parameter",
            _H.gear_efficiency,
            description="Gear train efficiency: friction (1 - eta) |motor torque| (1: none)",
            min=0.01,
            max=1,
        ),
        Var("tau_command", "input", 0.0, "N.m", "Commanded motor torque (extension +)"),
        Var("dphi", "input", 0.0, "rad/s", "True knee velocity (friction)"),
        Var(
            "tau_applied",
            "output",
            0.0,
            "N.m",
            "Torque on the knee: motor torque plus friction (extension +)",
        ),
        Var("tau_motor", "output", 0.0, "N.m", "Motor torque after delay and bandwidth"),
    )

    def setup(self) -> None:
        """Build the motor from the parameters."""
        self._motor = Motor(_params(self))

    def advance(self, t: float, h: float) -> None:
        """Apply the commanded torque over one step and publish the torque delivered."""
        self._motor.step(h, self.tau_command, self.dphi)
        self.tau_applied = self._motor.tau_applied
        self.tau_motor = self._motor.tau_motor
