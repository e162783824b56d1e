"""Shank and foot inertia from De Leva (1996), for the knee pendulum (docs/physics.md §1, §6).

Source: P. de Leva, *Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters*,
J. Biomech. 29(9):1223-1230, 1996, **Table 4** (adjusted parameters, young adult Caucasians):

| segment (endpoints)              | sex    | length mm | mass % | CoM % | r_sag % |
|----------------------------------|--------|-----------|--------|-------|---------|
| shank (knee JC - lat. malleolus) | male   | 434.0     | 4.33   | 44.59 | 25.5    |
| shank                            | female | 432.3     | 4.81   | 44.16 | 27.1    |
| foot (heel - toe tip)            | male   | 258.1     | 1.37   | 44.15 | 25.7    |
| foot                             | female | 228.3     | 1.29   | 40.14 | 29.9    |

(mass: % of body mass; CoM: % of segment length from the proximal end; r_sag: sagittal radius
of gyration about the CoM, % of segment length.)
Table 4's reference subjects: male stature 1741 mm (73.0 kg), female 1735 mm (61.9 kg).

Choices (De Leva gives ratios, not a whole shank-foot pendulum):
- Segment length from height (chosen, standard practice): length = (Table 4 mean length /
  Table 4 mean stature) x height, i.e. shank 0.2493 H (male) / 0.2492 H (female), foot
  0.1482 H / 0.1316 H.
- The radius of gyration for knee flexion is Table 4's "sagittal" column (rotation in the
  sagittal plane; the column naming is ambiguous in the paper, the other transverse radius
  differs by 2-4 %).
- Shank + foot as one rigid pendulum about the knee (chosen): the foot's centre of mass is put on
  the shank axis at the ankle (lateral malleolus, one shank length from the knee), with the
  foot's own inertia about its centre. This neglects the foot CoM's ~5 cm anterior/distal offset
  (a few % of tau_g and J). ``include_foot=False`` gives the shank alone.
- J about the knee by the parallel-axis theorem: J = sum m_i (r_i^2 + d_i^2).

Note: [FES] Table 3 (healthy: I = 0.1682 kg m^2, m = 4.8852 kg, l_c = 0.1946 m) is not one
rigid body (I < m l_c^2 = 0.185 kg m^2). Its l_c and I match De Leva's shank alone for a
~1.75 m, ~77 kg man, its m is closer to shank + foot.
"""

from __future__ import annotations

from dataclasses import dataclass

from kneecosim.models.parameters import G


@dataclass(frozen=True)
class SegmentRatios:
    """One De Leva (1996) Table 4 row: length ratio to stature and the segment's own ratios."""

    length_mm: float  # mean segment length of Table 4's sample
    stature_mm: float  # mean stature of Table 4's sample
    mass_fraction: float  # of body mass
    com_fraction: float  # of segment length, from the proximal endpoint
    gyration_fraction: float  # sagittal radius of gyration about the CoM, of segment length

    @property
    def length_ratio(self) -> float:
        """Segment length / stature."""
        return self.length_mm / self.stature_mm


# De Leva (1996) Table 4.
DE_LEVA_SHANK = {
    "male": SegmentRatios(434.0, 1741.0, 0.0433, 0.4459, 0.255),
    "female": SegmentRatios(432.3, 1735.0, 0.0481, 0.4416, 0.271),
}
DE_LEVA_FOOT = {
    "male": SegmentRatios(258.1, 1741.0, 0.0137, 0.4415, 0.257),
    "female": SegmentRatios(228.3, 1735.0, 0.0129, 0.4014, 0.299),
}
SEXES = ("male", "female")


@dataclass(frozen=True)
class ShankFootInertia:
    """Pendulum parameters of shank (+ foot) about the knee, SI units."""

    mass: float  # kg, m
    com_distance: float  # m, l_c from the knee
    J: float  # kg m^2 about the knee axis
    shank_length: float  # m
    foot_length: float  # m
    sex: str
    body_mass: float  # kg
    height: float  # m
    include_foot: bool

    @property
    def tau_g(self) -> float:
        """Gravity torque amplitude m g l_c, N m (docs/physics.md §1)."""
        return self.mass * G * self.com_distance


def shank_foot_inertia(
    body_mass: float, height: float, sex: str = "male", include_foot: bool = True
) -> ShankFootInertia:
    """m, l_c, J of shank (+ foot) from De Leva (1996) Table 4 for a body mass (kg), height (m).

    See the module docstring for the segment lengths from height and the foot placement.
    """
    if sex not in SEXES:
        raise ValueError(f"sex must be one of {', '.join(SEXES)}, got {sex!r}")
    if not (body_mass > 0.0 and height > 0.0):
        raise ValueError(f"body mass and height must be positive, got {body_mass}, {height}")
    shank, foot = DE_LEVA_SHANK[sex], DE_LEVA_FOOT[sex]
    ls = shank.length_ratio * height
    lf = foot.length_ratio * height
    ms = shank.mass_fraction * body_mass
    ds = shank.com_fraction * ls
    rs = shank.gyration_fraction * ls
    mass, moment, inertia = ms, ms * ds, ms * (rs * rs + ds * ds)
    if include_foot:
        mf = foot.mass_fraction * body_mass
        rf = foot.gyration_fraction * lf
        mass += mf
        moment += mf * ls
        inertia += mf * (rf * rf + ls * ls)
    return ShankFootInertia(
        mass, moment / mass, inertia, ls, lf, sex, body_mass, height, include_foot
    )
