"""Knee muscle-tendon geometry of the 8 [AAN] muscles, docs/physics.md §4a.

Provenance: OpenSim's public gait2392 model (``gait2392_thelen2003muscle.osim``, Delp et al. 1990
lineage, opensim-models collection), fitted with OpenSim 4.6: ``Muscle.getLength`` over knee
flexion 0..120 deg in 2 deg steps, other coordinates 0, hip flexed 90 deg (``SEATED``, as the
seated [AAN] subject) or 0 deg (``HIP_STRAIGHT``). Each ``l_mt(phi)`` is a quartic in the flexion
angle phi (rad), ``l_mt = c0 + c1 phi + c2 phi^2 + c3 phi^3 + c4 phi^4`` (fit RMS < 0.25 mm).
The moment arm is ``r = d l_mt / d phi`` (docs/physics.md §0: quadriceps r > 0, hamstrings r < 0).
The hip-straight set differs only in c0 of the biarticular RF, SM, ST, BL (docs/physics.md §4a).
``F_max``, ``l_opt``, ``l_ts`` are gait2392's own values (not [AAN] Table II, which lives in
``parameters.py``). Regenerate for a subject-specific model with ``geometry_fit.fit_from_osim``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

MUSCLE_NAMES: tuple[str, ...] = ("RF", "VL", "VM", "VI", "SM", "ST", "BL", "BS")
OPENSIM_NAMES: tuple[str, ...] = (
    "rect_fem_r",
    "vas_lat_r",
    "vas_med_r",
    "vas_int_r",
    "semimem_r",
    "semiten_r",
    "bifemlh_r",
    "bifemsh_r",
)
N_MUSCLES = len(MUSCLE_NAMES)
_POWERS = np.arange(5, dtype=float)


@dataclass(frozen=True, eq=False)
class KneeMuscleGeometry:
    """Quartic l_mt(phi) per muscle plus the musculoskeletal model's own muscle constants.

    coeffs[j] = (c0..c4) of muscle j (m, phi in rad); F_max (N), l_opt, l_ts (m) per muscle.
    """

    names: tuple[str, ...]
    coeffs: np.ndarray
    F_max: np.ndarray
    l_opt: np.ndarray
    l_ts: np.ndarray
    description: str = ""
    dcoeffs: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        n = len(self.names)
        coeffs = np.array(self.coeffs, dtype=float).reshape(n, 5)
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "coeffs", coeffs)
        for name in ("F_max", "l_opt", "l_ts"):
            arr = np.array(getattr(self, name), dtype=float).reshape(n)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        # Derivative coefficients: r = c1 + 2 c2 phi + 3 c3 phi^2 + 4 c4 phi^3 (padded to 5).
        dcoeffs = np.zeros_like(coeffs)
        dcoeffs[:, :4] = coeffs[:, 1:] * np.arange(1, 5)
        coeffs.setflags(write=False)
        dcoeffs.setflags(write=False)
        object.__setattr__(self, "dcoeffs", dcoeffs)

    def with_c0(self, c0: dict[str, float], description: str = "") -> KneeMuscleGeometry:
        """Copy with the constant term of some muscles replaced (e.g. another hip angle)."""
        coeffs = self.coeffs.copy()
        for name, value in c0.items():
            coeffs[self.names.index(name), 0] = value
        return KneeMuscleGeometry(
            self.names, coeffs, self.F_max, self.l_opt, self.l_ts, description or self.description
        )


# docs/physics.md §4a table (OpenSim 4.6 fit of gait2392, hip flexed 90 deg).
_SEATED_COEFFS = (
    (0.334656, 0.0457067, 0.0129701, -0.0144925, 0.00306027),  # RF rect_fem_r
    (0.199902, 0.0444171, 0.00631597, -0.00951058, 0.00214136),  # VL vas_lat_r
    (0.17216, 0.045912, 0.00137053, -0.00568625, 0.00132213),  # VM vas_med_r
    (0.182168, 0.0444796, 0.00554352, -0.00802932, 0.00162119),  # VI vas_int_r
    (0.494475, -0.0323332, -0.00740291, 0.00098035, 0.00107745),  # SM semimem_r
    (0.562421, -0.0365308, -0.011639, 0.00263491, 0.00109266),  # ST semiten_r
    (0.510986, -0.0268076, -0.013326, 0.00792749, -0.000569755),  # BL bifemlh_r
    (0.246341, -0.0219616, -0.0143045, 0.00555524, 0.000136028),  # BS bifemsh_r
)
_GAIT2392_F_MAX = (1169.0, 1871.0, 1294.0, 1365.0, 1288.0, 410.0, 896.0, 804.0)
_GAIT2392_L_OPT = (0.1140, 0.0840, 0.0890, 0.0870, 0.0800, 0.2010, 0.1090, 0.1730)
_GAIT2392_L_TS = (0.3100, 0.1570, 0.1260, 0.1360, 0.3590, 0.2555, 0.3260, 0.0890)

SEATED = KneeMuscleGeometry(
    MUSCLE_NAMES,
    np.array(_SEATED_COEFFS),
    _GAIT2392_F_MAX,
    _GAIT2392_L_OPT,
    _GAIT2392_L_TS,
    "gait2392 (OpenSim 4.6), hip flexion 90 deg, docs/physics.md §4a",
)
# docs/physics.md §4a: hip at 0 deg changes only the biarticular muscles' c0.
HIP_STRAIGHT = SEATED.with_c0(
    {"RF": 0.41043, "SM": 0.41462, "ST": 0.46308, "BL": 0.42022},
    "gait2392 (OpenSim 4.6), hip flexion 0 deg, docs/physics.md §4a",
)


def _powers(phi: float | np.ndarray) -> np.ndarray:
    """[1, phi, phi^2, phi^3, phi^4] with a trailing axis of 5."""
    if isinstance(phi, float | int):
        p = float(phi)
        p2 = p * p
        return np.array((1.0, p, p2, p2 * p, p2 * p2))
    return np.asarray(phi, dtype=float)[..., None] ** _POWERS


def muscle_tendon_lengths(
    phi: float | np.ndarray, geometry: KneeMuscleGeometry = SEATED
) -> np.ndarray:
    """l_mt_j(phi) in m (docs/physics.md §4a quartic); shape (8,) for scalar phi, else (..., 8)."""
    return _powers(phi) @ geometry.coeffs.T


def moment_arms(phi: float | np.ndarray, geometry: KneeMuscleGeometry = SEATED) -> np.ndarray:
    """r_j(phi) = d l_mt_j / d phi in m/rad (docs/physics.md §0: quadriceps > 0, hamstrings < 0)."""
    return _powers(phi) @ geometry.dcoeffs.T


def lengths_and_moment_arms(
    phi: float | np.ndarray, geometry: KneeMuscleGeometry = SEATED
) -> tuple[np.ndarray, np.ndarray]:
    """Both l_mt(phi) and r(phi) from one evaluation of the powers of phi."""
    powers = _powers(phi)
    return powers @ geometry.coeffs.T, powers @ geometry.dcoeffs.T
