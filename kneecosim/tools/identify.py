"""``kneecosim identify ...``: the identification procedures of docs/physics.md 6 on files.

- ``identify pendulum``: ``time`` (s) and ``phi`` (knee flexion, rad) or ``phi_deg`` (deg).
  A free swing after releasing the shank ([FES] 2.6.1); samples before the release may be there.
- ``identify orthosis``: ``time``, ``phi``/``phi_deg`` and ``tau_e`` (orthosis motor torque,
  N m, extension-positive): static holds (still >= 1 s) and a chirp ([AAN] III.A step I).
- ``identify muscles``: ``time``, ``phi``/``phi_deg``, the wearer's torque ``tau_h`` (N m,
  extension-positive) or ``tau_e`` with ``--knee-params FILE`` (then tau_h is inverse dynamics
  minus tau_e), and EMG: raw ``emg_1``..``emg_N`` (mV) or normalised ``c_1``..``c_N`` (0..1).
- ``identify emg-torque``: the EMG torque estimator on UCI lower-limb recordings
  (docs/identification.md).

CSV formats and parameter files: ``identify_io``. Each command lives in its own module
(``identify_knee``, ``identify_muscles``, ``identify_emg_torque``); this one registers them.
"""

from __future__ import annotations

import argparse
import warnings
from typing import Any

import numpy as np

from kneecosim.tools.identify_emg_torque import cmd_emg_torque
from kneecosim.tools.identify_io import (
    IdentifyError,
    fraction,
    knee_from_params,
    muscles_from_params,
    positive_hz,
    read_csv,
    read_params,
)
from kneecosim.tools.identify_knee import cmd_orthosis, cmd_pendulum
from kneecosim.tools.identify_muscles import cmd_muscles

__all__ = [
    "IdentifyError",
    "knee_from_params",
    "muscles_from_params",
    "read_csv",
    "read_params",
    "register",
]


def _wrap(func):
    """Run a command: IdentifyError -> the CLI's usage error (exit 2, one line). numpy's
    RuntimeWarnings are kept off stderr: inputs are validated (finite, moving, full rank) and
    results checked, so a warning would only be noise around the one-line error."""

    def run(args: argparse.Namespace) -> int:
        from kneecosim.errors import UsageError

        try:
            with warnings.catch_warnings(), np.errstate(all="ignore"):
                warnings.simplefilter("ignore", RuntimeWarning)
                return func(args)
        except IdentifyError as exc:
            raise UsageError(str(exc)) from None

    return run


def instance_name(text: str) -> str:
    """``--instance NAME``: a scenario component name (it becomes ``NAME.variable`` keys)."""
    import re

    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_-]*", text):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a component name (letters, digits, '_' or '-'; no '.' or '/')"
        )
    return text


class _Instances(argparse.Action):
    """Repeatable ``--instance``: each name once (a file with a key twice is refused by run)."""

    def __call__(self, parser: Any, namespace: Any, value: Any, option: Any = None) -> None:
        names = list(getattr(namespace, self.dest) or [])
        if value in names:
            parser.error(f"--instance {value}: given twice")
        setattr(namespace, self.dest, [*names, value])


def _add_common(p: argparse.ArgumentParser, instance: str) -> None:
    p.add_argument("--out", help="parameter file to write (default: ./<DATA>.<kind>.toml)")
    p.add_argument(
        "--instance",
        action=_Instances,
        type=instance_name,
        default=None,
        metavar="NAME",
        help=f"scenario component the parameters are for (default: {instance}; repeatable)",
    )


def register(sub: argparse._SubParsersAction) -> None:
    from kneecosim.models.parameters import (
        UCI_SUBJECT_HEIGHT,
        UCI_SUBJECT_MASS,
        UCI_SUBJECT_SEX,
    )

    top = sub.add_parser(
        "identify",
        help="identify knee, orthosis or muscle parameters from measurements (docs/physics.md §6)",
    )
    cmds = top.add_subparsers(dest="identify_command", required=True)

    p = cmds.add_parser(
        "pendulum", help="[FES] pendulum test: B, K of the knee (CSV: time,phi or time,phi_deg)"
    )
    p.add_argument("data", help="CSV with columns time (s), phi (rad) or phi_deg (deg)")
    p.add_argument("--mass", type=float, required=True, help="body mass, kg")
    p.add_argument("--height", type=float, required=True, help="body height, m")
    p.add_argument("--sex", choices=("male", "female"), default="male")
    p.add_argument("--shank-only", action="store_true", help="De Leva shank without the foot")
    p.add_argument("--phi-r-deg", type=float, default=90.0, help="rest angle of K, deg")
    p.add_argument("--cutoff", type=positive_hz, default=3.0, help="zero-lag filter cut-off, Hz")
    p.add_argument("--start", type=float, default=None, help="fit window start, s")
    p.add_argument("--end", type=float, default=None, help="fit window end, s")
    _add_common(p, "knee")
    p.set_defaults(func=_wrap(cmd_pendulum), kind="pendulum")

    p = cmds.add_parser(
        "orthosis",
        help="[AAN] step I: K, tau_g from static holds, J, B from a chirp (CSV: time,phi,tau_e)",
    )
    p.add_argument("data", help="CSV with columns time (s), phi (rad) or phi_deg, tau_e (N m)")
    p.add_argument(
        "--tau-g",
        type=float,
        default=None,
        help="gravity torque m g l_c, N m (default: identified from the holds)",
    )
    p.add_argument("--phi-r-deg", type=float, default=90.0, help="rest angle of K, deg")
    p.add_argument("--cutoff", type=positive_hz, default=3.0, help="zero-lag filter cut-off, Hz")
    _add_common(p, "knee")
    p.set_defaults(func=_wrap(cmd_orthosis), kind="orthosis")

    p = cmds.add_parser(
        "muscles",
        help="[AAN] step II: Hill muscle parameters from EMG and "
        "torque (CSV: time,phi,tau_h,emg_1..)",
    )
    p.add_argument(
        "data",
        help="CSV: time, phi|phi_deg, tau_h (or tau_e + --knee-params), "
        "emg_1..emg_N (mV) or c_1..c_N",
    )
    p.add_argument(
        "--channel-map",
        default="aan",
        help="EMG channel per muscle RF..BS: aan, uci or 8 indices (default aan)",
    )
    p.add_argument("--mvc", help="envelope level(s) at MVC per channel (default: maxima)")
    p.add_argument("--rest", help="envelope level(s) at rest per channel (default: 0)")
    p.add_argument("--knee-params", help="parameter file with knee.J, B, K, tau_g (for tau_e)")
    p.add_argument(
        "--start",
        choices=("literature", "identified"),
        default="literature",
        help="[AAN] Table II start set (default: literature, as [AAN])",
    )
    p.add_argument("--groups", default="extensors,flexors", help="muscle groups to fit")
    p.add_argument(
        "--method",
        choices=("trf", "lm", "dogbox"),
        default="trf",
        help="least_squares method (trf: bounded; lm: unbounded Levenberg-Marquardt)",
    )
    p.add_argument("--f-max-bounds", help="F_max bounds as factors of the start, 'lo,hi'")
    p.add_argument(
        "--test-fraction",
        type=fraction,
        default=0.25,
        help="fraction at the end held out for R^2 (default 0.25; 0: none)",
    )
    p.add_argument("--out", help="parameter file to write (default: ./<DATA>.muscles.toml)")
    p.add_argument(
        "--instance", default="estimator", type=instance_name, help="component name in the file"
    )
    p.set_defaults(func=_wrap(cmd_muscles), kind="muscles")

    p = cmds.add_parser(
        "emg-torque",
        help="EMG torque estimator vs inverse dynamics on UCI lower-limb recordings, "
        "each half fitted and the other scored",
    )
    p.add_argument(
        "recordings",
        nargs="*",
        metavar="RECORDING",
        help="UCI lower-limb EMG files (e.g. 5Nsen.txt 5Npie.txt; default: the shipped excerpt)",
    )
    p.add_argument(
        "--posture",
        choices=("sitting", "standing"),
        default=None,
        help="thigh horizontal (sitting) or vertical (standing); default from the file "
        "name's sen / pie suffix",
    )
    p.add_argument(
        "--mass",
        type=float,
        default=None,
        help=f"body mass, kg (default {UCI_SUBJECT_MASS:g}, chosen)",
    )
    p.add_argument(
        "--height",
        type=float,
        default=None,
        help=f"body height, m (default {UCI_SUBJECT_HEIGHT:g}, chosen)",
    )
    p.add_argument("--sex", choices=("male", "female"), default=UCI_SUBJECT_SEX)
    p.add_argument(
        "--fit-half",
        choices=("first", "second"),
        default="first",
        help="whose reduced set is written to muscles.toml (both halves are always scored)",
    )
    p.add_argument(
        "--angle-offset-deg",
        type=float,
        default=None,
        help="added to the goniometer angle, deg (default: the rest posture is the hanging shank)",
    )
    p.add_argument(
        "--out-dir",
        help="folder for the figure, parameters and scores (default: runs/emg-torque-<name>)",
    )
    p.set_defaults(func=_wrap(cmd_emg_torque), kind="emg-torque")
