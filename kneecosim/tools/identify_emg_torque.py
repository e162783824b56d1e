"""``kneecosim identify emg-torque``: the EMG torque estimator on UCI lower-limb recordings.

Each recording is analysed in its posture (``--posture``, else the file name's sen / pie
suffix), fitted on each half and scored on the other (``models.uci_analysis``); several
recordings of one subject also get a leave-one-recording-out score. Gait recordings are refused.
With no recording, the excerpt shipped in ``kneecosim.data`` is used. Writes per recording a
figure, the reduced parameter set (TOML) and every score (JSON).
"""

from __future__ import annotations

import argparse
import json
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from kneecosim.tools.identify_io import IdentifyError, fmt, muscle_entries, write_params
from kneecosim.tools.identify_muscles import print_muscles

GAIT_REFUSAL = (
    "gait recording (marcha): inverse dynamics of the shank alone is wrong in stance and the "
    "data set has no ground reaction forces to split stance from swing; use a sitting (sen) "
    "or standing (pie) recording"
)
HALF_OTHER = {"first": "second", "second": "first"}


def _posture_of(path: Path, given: str | None) -> str:
    from kneecosim.models.uci_emg import exercise_from_name

    exercise = exercise_from_name(path)
    if exercise == "gait":
        raise IdentifyError(f"{path}: {GAIT_REFUSAL}")
    if given is not None:
        return given
    if exercise is None:
        raise IdentifyError(
            f"{path}: cannot tell the posture from the file name (no sen / pie suffix): "
            "give --posture sitting or --posture standing"
        )
    return exercise


def _knee(args: argparse.Namespace):
    from kneecosim.models.anthropometry import shank_foot_inertia
    from kneecosim.models.parameters import FES_HEALTHY, KneeParams

    if not (args.mass > 0 and args.height > 0):
        raise IdentifyError(f"--mass and --height must be positive, got {args.mass}, {args.height}")
    seg = shank_foot_inertia(args.mass, args.height, args.sex)
    return KneeParams(J=seg.J, tau_g=seg.tau_g, B=FES_HEALTHY.B, K=FES_HEALTHY.K)


def _score_json(score) -> dict[str, float | None]:
    return {k: (None if not math.isfinite(v) else v) for k, v in vars(score).items()}


def _factor_cells(red) -> str:
    cells = []
    for name, value, se in zip(red.names, red.values, red.relative_std, strict=True):
        if name in red.fixed:
            why = "silent group" if name.startswith("gain") else "not identified, literature"
            cells.append(f"{name} {value:.3g} (fixed: {why})")
            continue
        tag = "" if name in red.identified else ", not identified"
        tag += ", at a bound" if name in red.at_bounds else ""
        cells.append(f"{name} {value:.3g} (+- {min(se, 99.99):.0%}{tag})")
    return "; ".join(cells)


def _factors_json(red) -> dict[str, Any]:
    return {
        n: {"value": v, "relative_se": se if math.isfinite(se) else None, "fixed": n in red.fixed}
        for n, v, se in zip(red.names, red.values, red.relative_std, strict=True)
    }


def _print_half(prep, half) -> None:
    from kneecosim.models.uci_analysis import ESTIMATORS, HEADROOM

    ref = prep.tau_id[half.test]
    print(
        f"  fit on the {half.fit_half} half, scored on the {HALF_OTHER[half.fit_half]} half "
        f"(reference {ref.mean():.2f} +- {ref.std():.2f} N m):"
    )
    print(f"    {'estimator':44s} scored: R^2      r  rms N m | fit half: R^2      r")
    for key, label in ESTIMATORS.items():
        fit, sc = half.scores[key]
        print(
            f"    {label:44s} {sc.r2:11.3f} {sc.r:6.3f} {sc.rms:8.3g} | {fit.r2:13.3f} {fit.r:6.3f}"
        )
    g, g_se = half.literature_gain
    print(
        f"    literature set: one gain g = {g:.3g} (+- {g_se:.0%}) on every F_max, fitted on the "
        f"fit half (EMG normalised to the recording's maximum, not an MVC); unscaled, the "
        f"literature set is off by {half.literature_unscaled_rms:.3g} N m rms: not a result"
    )
    print(f"    reduced set: {_factor_cells(half.reduced)}")
    full = half.full
    ses = [v for seq in full.relative_std.values() for v in seq if math.isfinite(v)]
    weak = sum(1 for v in ses if v > 1.0)
    print(
        f"    full step II set (32 parameters): {weak} with s.e. > 100 %, "
        f"{len(full.at_bounds)} at a bound: fitted curves, not muscle properties"
    )
    print_muscles(full, indent="      ")
    print(
        f"    extensions beyond [AAN]: real-time lead T = {half.lead * 1e3:.0f} ms, "
        f"offline electromechanical delay d = {half.emd * 1e3:.0f} ms (both chosen on the fit half)"
    )
    print(
        f"    extension beyond [AAN], causal fit + headroom: the reduced set fitted on the "
        f"real-time estimator's own activation, EMG normalised to {HEADROOM:g} x the fit half's "
        f"maximum: {_factor_cells(half.causal_headroom)}"
    )


def _summary(prep, halves, figure: Path) -> dict[str, Any]:
    from kneecosim.models.uci_analysis import HEADROOM

    out: dict[str, Any] = {
        "recording": str(prep.rec.path),
        "posture": prep.posture.name,
        "angle_offset_deg": math.degrees(prep.angle_offset),
        "rest_angle_deg": math.degrees(prep.rest_angle),
        "used_fraction": float(prep.valid.mean()),
        "figure": str(figure),
        "halves": {},
    }
    for half in halves:
        red = half.reduced
        out["halves"][half.fit_half] = {
            "scored_half": HALF_OTHER[half.fit_half],
            "scores": {
                k: {"fit": _score_json(a), "scored": _score_json(b)}
                for k, (a, b) in half.scores.items()
            },
            "reduced": _factors_json(red),
            "reduced_identified": list(red.identified),
            "reduced_fixed": list(red.fixed),
            "reduced_at_bounds": list(red.at_bounds),
            "literature_gain": half.literature_gain[0],
            "literature_unscaled_rms": half.literature_unscaled_rms,
            "full_at_bounds": list(half.full.at_bounds),
            "full": {
                name: [
                    {"value": v, "relative_se": se if math.isfinite(se) else None}
                    for v, se in zip(
                        getattr(half.full.params, name), half.full.relative_std[name], strict=True
                    )
                ]
                for name in half.full.relative_std
            },
            "lead_s": half.lead,
            "emd_s": half.emd,
            "causal_headroom": _factors_json(half.causal_headroom),
            "headroom": HEADROOM,
        }
    return out


def _analyse_one(args, path: Path, posture_name: str, knee, out_dir: Path):
    from kneecosim.models.posture import POSTURES
    from kneecosim.models.uci_analysis import analyse_half, prepare
    from kneecosim.models.uci_emg import UCI_CREDIT, UciFormatError, read_uci
    from kneecosim.tools.emg_torque_plot import plot_emg_torque

    try:
        rec = read_uci(path)
    except UciFormatError as exc:
        raise IdentifyError(str(exc)) from None
    posture = POSTURES[posture_name]
    offset = None if args.angle_offset_deg is None else math.radians(args.angle_offset_deg)
    try:
        prep = prepare(rec, knee, posture, angle_offset=offset)
        halves = [analyse_half(prep, "first"), analyse_half(prep, "second")]
    except ValueError as exc:
        raise IdentifyError(f"{path}: {exc}") from None
    source = "--posture" if args.posture else f"file name '{rec.path.name}'"
    print(f"EMG torque estimate vs inverse dynamics on {rec.path} ({rec.duration:.2f} s)")
    print(f"  data: {UCI_CREDIT}")
    print(f"  posture {posture.name} (from the {source}): {posture.description}")
    hanging = "hanging shank" if args.angle_offset_deg is None else "given"
    print(
        f"  goniometer: rest read at {math.degrees(prep.rest_angle):.1f} deg; offset "
        f"{math.degrees(prep.angle_offset):+.1f} deg ({hanging}; --angle-offset-deg to set it); "
        f"{prep.valid.mean():.0%} of samples used ({prep.supported.mean():.0%} foot supported)"
    )
    for half in halves:
        _print_half(prep, half)
    out_dir.mkdir(parents=True, exist_ok=True)
    figure = plot_emg_torque(prep, halves, out_dir / "emg_torque.png")
    chosen = halves[0] if args.fit_half == "first" else halves[1]
    params = out_dir / "muscles.toml"
    write_params(
        params,
        muscle_entries(chosen.reduced.params, "estimator"),
        [
            f"kneecosim identify emg-torque {rec.path.name} ({posture.name}): reduced step II "
            f"set fitted on the {args.fit_half} half",
            "factors on [AAN] Table II literature: "
            + ", ".join(
                f"{n} {fmt(v, 4)}" for n, v in zip(chosen.reduced.names, chosen.reduced.values)
            ),
            "identified (s.e. <= 50 %, off bounds): "
            + (", ".join(chosen.reduced.identified) or "none"),
            f"data: {UCI_CREDIT}",
            "Read with kneecosim.tools.identify.muscles_from_params (Python).",
        ],
    )
    summary = _summary(prep, halves, figure)
    (out_dir / "emg_torque.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"wrote {figure}, {params} and {out_dir / 'emg_torque.json'}")
    return prep, summary


def cmd_emg_torque(args: argparse.Namespace) -> int:
    from kneecosim.models.parameters import UCI_SUBJECT_HEIGHT, UCI_SUBJECT_MASS
    from kneecosim.models.uci_analysis import leave_one_recording_out
    from kneecosim.models.uci_emg import shipped_recordings

    defaults_used = args.mass is None or args.height is None
    args.mass = UCI_SUBJECT_MASS if args.mass is None else args.mass
    args.height = UCI_SUBJECT_HEIGHT if args.height is None else args.height
    paths = [Path(p) for p in args.recordings]
    if not paths:
        shipped = shipped_recordings()
        paths = [shipped["5Nsen"], shipped["5Npie"]]
        print("no recording given: the excerpt shipped with kneecosim (5Nsen, 5Npie)")
    postures = [_posture_of(p, args.posture) for p in paths]
    knee = _knee(args)
    chosen = " (chosen defaults: the data set gives none)" if defaults_used else ""
    print(
        f"shank + foot (De Leva 1996), {args.sex} {args.mass:g} kg {args.height:g} m{chosen}: "
        f"J = {knee.J:.4g} kg m^2, tau_g = {knee.tau_g:.4g} N m; B = {knee.B:g}, "
        f"K = {knee.K:g} ([FES] Table 4 healthy)"
    )
    base = Path(args.out_dir) if args.out_dir else None
    preps = []
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        for path, posture in zip(paths, postures, strict=True):
            if base is None:
                out_dir = Path("runs") / f"emg-torque-{path.name.split('.')[0]}"
            else:
                out_dir = base if len(paths) == 1 else base / path.name.split(".")[0]
            try:
                prep, _ = _analyse_one(args, path, posture, knee, out_dir)
            except OSError as exc:
                raise IdentifyError(
                    f"--out-dir {out_dir}: cannot write: {exc.strerror or exc}"
                ) from None
            preps.append(prep)
        by_subject: dict[str, list] = {}
        for prep in preps:
            by_subject.setdefault(prep.rec.subject, []).append(prep)
        for subject, group in by_subject.items():
            if len(group) < 2:
                continue
            print(
                f"leave-one-recording-out, subject {subject}: the reduced set fitted on the "
                "other recordings, scored on the whole of this one"
            )
            loro = leave_one_recording_out(group)
            for name, scores in loro.items():
                rt, off = scores["rt_reduced"], scores["offline_reduced"]
                print(
                    f"  {name}: real-time R^2 {rt.r2:.3f}, r {rt.r:.3f}, rms {rt.rms:.3g} N m; "
                    f"offline R^2 {off.r2:.3f}, r {off.r:.3f}, rms {off.rms:.3g} N m"
                )
            if len({p.posture.name for p in group}) > 1:
                print(
                    "  (each posture exercises one muscle group: a recording in the other "
                    "posture cannot identify that group's gain)"
                )
            folder = base if base is not None else Path("runs") / f"emg-torque-{subject}"
            folder.mkdir(parents=True, exist_ok=True)
            table = {n: {k: _score_json(v) for k, v in sc.items()} for n, sc in loro.items()}
            (folder / f"leave_one_out_{subject}.json").write_text(json.dumps(table, indent=2))
    return 0
