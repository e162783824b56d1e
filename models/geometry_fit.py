"""Regenerate the docs/physics.md §4a knee muscle geometry from an OpenSim model (optional).

``pip install opensim`` (4.6 has cp311 wheels). gait2392's ``knee_angle_r`` is negative in
flexion (range -120..10 deg), so the OpenSim coordinate is set to ``-phi`` (docs/physics.md §0).
OpenSim's ``computeMomentArm`` about that coordinate is ``-dL/dq = dL/dphi``, i.e. this project's
``r`` (quadriceps positive); ``opensim_moment_arms`` returns it for checks.

Note (measured with OpenSim 4.6 on gait2392): the r column of docs/physics.md §4a is OpenSim's
``computeMomentArm``; the derivative of the lengths-only quartic misses it by up to 4.2 mm (VI at
0 deg), because gait2392's knee paths have kinks (via points, patella coupling) near 70-82 and
112 deg that no quartic follows. ``moment_arm_weight > 0`` fits lengths and moment arms jointly
(best reachable: about 2.7 mm worst case, length RMS still < 0.2 mm).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from kneecosim.models.geometry import MUSCLE_NAMES, OPENSIM_NAMES, KneeMuscleGeometry


def _import_opensim():  # noqa: ANN202 - the opensim module has no stubs
    try:
        import opensim  # type: ignore[import-not-found]
    except ImportError as exc:  # pragma: no cover - depends on the optional extra
        raise ImportError("geometry_fit needs the optional 'opensim' package") from exc
    opensim.Logger.setLevelString("error")
    return opensim


def sample_osim(
    path: str | Path,
    phi_deg: Sequence[float],
    hip_flexion_deg: float = 90.0,
    muscles: Sequence[str] = OPENSIM_NAMES,
    knee_coordinate: str = "knee_angle_r",
    hip_coordinate: str = "hip_flexion_r",
    knee_flexion_sign: float = -1.0,
) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """OpenSim l_mt (m) and r (m/rad, this project's sign) at each flexion angle, plus constants.

    Other coordinates stay at their defaults (0 in gait2392). ``knee_flexion_sign`` is the sign of
    the OpenSim knee coordinate in flexion (-1 for gait2392).
    """
    osim = _import_opensim()
    model = osim.Model(str(path))
    state = model.initSystem()
    coords = model.getCoordinateSet()
    knee = coords.get(knee_coordinate)
    coords.get(hip_coordinate).setValue(state, math.radians(hip_flexion_deg), False)
    set_muscles = model.getMuscles()
    handles = [set_muscles.get(name) for name in muscles]
    lengths = np.zeros((len(phi_deg), len(handles)))
    arms = np.zeros_like(lengths)
    for i, phi in enumerate(phi_deg):
        knee.setValue(state, knee_flexion_sign * math.radians(phi), False)
        model.assemble(state)
        model.realizePosition(state)
        for j, muscle in enumerate(handles):
            lengths[i, j] = muscle.getLength(state)
            # OpenSim: r_q = -dL/dq; with q = sign*phi, dL/dphi = -sign * r_q.
            arms[i, j] = -knee_flexion_sign * muscle.computeMomentArm(state, knee)
    constants = {
        "F_max": np.array([m.getMaxIsometricForce() for m in handles]),
        "l_opt": np.array([m.getOptimalFiberLength() for m in handles]),
        "l_ts": np.array([m.getTendonSlackLength() for m in handles]),
    }
    return lengths, arms, constants


def fit_quartics(
    phi: np.ndarray, lengths: np.ndarray, arms: np.ndarray | None = None, arm_weight: float = 0.0
) -> np.ndarray:
    """Least-squares quartic per muscle, l_mt = sum c_k phi^k (phi in rad) -> coeffs (n, 5).

    With ``arm_weight`` w > 0 the residual also includes w * (dl/dphi - r) (joint fit).
    """
    vander = phi[:, None] ** np.arange(5)
    deriv = np.zeros_like(vander)
    deriv[:, 1:] = np.arange(1, 5) * phi[:, None] ** np.arange(4)
    coeffs = np.zeros((lengths.shape[1], 5))
    for j in range(lengths.shape[1]):
        if arm_weight > 0.0 and arms is not None:
            a = np.vstack([vander, arm_weight * deriv])
            b = np.concatenate([lengths[:, j], arm_weight * arms[:, j]])
        else:
            a, b = vander, lengths[:, j]
        coeffs[j] = np.linalg.lstsq(a, b, rcond=None)[0]
    return coeffs


def fit_from_osim(
    path: str | Path,
    hip_flexion_deg: float = 90.0,
    knee_range_deg: tuple[float, float] = (0.0, 120.0),
    step_deg: float = 2.0,
    muscles: Sequence[str] = OPENSIM_NAMES,
    names: Sequence[str] = MUSCLE_NAMES,
    moment_arm_weight: float = 0.0,
) -> KneeMuscleGeometry:
    """docs/physics.md §4a's procedure: sample ``Muscle.getLength`` over the knee range, fit.

    The default (``moment_arm_weight=0``) reproduces docs/physics.md §4a's coefficients.
    """
    lo, hi = knee_range_deg
    phi_deg = np.arange(lo, hi + 0.5 * step_deg, step_deg)
    lengths, arms, constants = sample_osim(path, phi_deg, hip_flexion_deg, muscles)
    coeffs = fit_quartics(np.radians(phi_deg), lengths, arms, moment_arm_weight)
    return KneeMuscleGeometry(
        tuple(names),
        coeffs,
        constants["F_max"],
        constants["l_opt"],
        constants["l_ts"],
        f"{Path(path).name}, hip flexion {hip_flexion_deg:g} deg, knee {lo:g}..{hi:g} deg "
        f"step {step_deg:g}, moment-arm weight {moment_arm_weight:g}",
    )


def format_table(
    geometry: KneeMuscleGeometry,
    opensim_names: Sequence[str] | None = OPENSIM_NAMES,
    arm_angles_deg: Sequence[float] = (0.0, 30.0, 60.0, 90.0),
    arms: np.ndarray | None = None,
) -> str:
    """Markdown table in docs/physics.md §4a's layout.

    The r column is the quartic's derivative (mm) unless ``arms`` (m/rad, shape (angles, n)) is
    given, e.g. OpenSim's own moment arms from ``sample_osim`` as in docs/physics.md §4a.
    """
    from kneecosim.models.geometry import moment_arms

    head = "| muscle | c0 | c1 | c2 | c3 | c4 | F_max (N) | l_opt (m) | l_ts (m) | r (mm) at "
    head += "/".join(f"{a:g}" for a in arm_angles_deg) + "° |"
    rows = [head, "|" + "---|" * 10]
    if arms is None:
        arms = moment_arms(np.radians(np.asarray(arm_angles_deg, dtype=float)), geometry)
    arms = np.asarray(arms) * 1e3
    for j, name in enumerate(geometry.names):
        label = f"{name} `{opensim_names[j]}`" if opensim_names else name
        cs = " | ".join(f"{c:.6g}" for c in geometry.coeffs[j])
        r = "/".join(f"{v:.1f}" for v in arms[:, j])
        rows.append(
            f"| {label} | {cs} | {geometry.F_max[j]:.0f} | {geometry.l_opt[j]:.4f} | "
            f"{geometry.l_ts[j]:.4f} | {r} |"
        )
    return "\n".join(rows)
