"""UCI lower-limb EMG recordings (docs/identification.md): the reader, the postures and
``kneecosim identify emg-torque`` on the excerpt shipped as package data (never skipped).

Data: UCI "EMG dataset in Lower Limb", O. Sanchez and J. Sotelo, CC BY 4.0 (kneecosim.data).
Format tests use small files written here.
"""

from __future__ import annotations

import gzip
import json
import math
from pathlib import Path

import numpy as np
import pytest

from kneecosim.cli import main
from kneecosim.models.parameters import FES_HEALTHY
from kneecosim.models.posture import POSTURES, inverse_dynamics
from kneecosim.models.uci_emg import (
    UciFormatError,
    angle_is_held,
    canonical_channel,
    exercise_from_name,
    knee_angle,
    read_uci,
    shipped_recordings,
)

SHORT = ["RF", "BF", "VM", "ST", "FX"]
LONG = ["Recto Femoral", "Biceps Femoral", "Vasto Medial", "EMG Semitendinoso", "Flexo-Extension"]


def _header(names=SHORT, numbers=(1, 2, 3, 4, 5)) -> str:
    lines = ["File Name: test.log"]
    for k, name in zip(numbers, names, strict=True):
        unit = "deg" if canonical_channel(name) == "FX" else "mV"
        lines.append(f"Channel {k}: '{name}', 3000 values, engineering units: {unit}, no filters.")
    lines[-1] = lines[-1][:-1] + ", extrapolated from 50 to 1000 samples per second."
    return "\n".join(lines) + "\n\n"


def _rows(n: int = 3000) -> np.ndarray:
    """Columns RF, BF, VM, ST (noise), angle (held 50 Hz sine)."""
    rng = np.random.default_rng(1)
    k = np.arange(n)
    angle = 60.0 - 10.0 * np.sin(2 * math.pi * 0.5 * (k // 20) * 20 / 1000.0)
    return np.column_stack([rng.normal(0.0, 0.01, (n, 4)), np.round(angle, 1)])


def _write(path: Path, names=SHORT, numbers=(1, 2, 3, 4, 5), order=(0, 1, 2, 3, 4), **kw) -> Path:
    data = _rows(kw.pop("n", 3000))[:, list(order)]
    lines = ["\t".join(f"{v:.4f}" for v in row) for row in data]
    if "row" in kw:
        lines[10] = kw["row"]
    lines += kw.get("tail", [])
    path.write_text(_header(names, numbers) + "\n".join(lines) + "\n")
    return path


def test_reader_parses_header_columns_and_the_held_angle(tmp_path):
    rec = read_uci(_write(tmp_path / "x.txt"))
    assert rec.channels == ("RF", "BF", "VM", "ST")
    assert rec.emg.shape == (3000, 4) and rec.fs == 1000.0 and rec.angle_rate == 50.0
    assert angle_is_held(rec)
    phi = knee_angle(rec)
    # the held 50 Hz samples are kept at the start of each block, interpolated in between
    np.testing.assert_allclose(phi[::20], np.radians(rec.angle_deg[::20]))
    assert np.all(np.abs(np.diff(phi)) < np.abs(np.diff(np.radians(rec.angle_deg))).max())


def test_long_spanish_names_numbered_4_to_8_in_any_order_map_by_name(tmp_path):
    plain = read_uci(_write(tmp_path / "a.txt"))
    # columns stored as FX, ST, RF, VM, BF with the long names, channels numbered 4-8
    order = (4, 3, 0, 2, 1)
    names = [LONG[j] for j in order]
    shuffled = read_uci(_write(tmp_path / "b.txt", names, (4, 5, 6, 7, 8), order))
    np.testing.assert_array_equal(shuffled.emg, plain.emg)
    np.testing.assert_array_equal(shuffled.angle_deg, plain.angle_deg)
    assert canonical_channel("  emg  SEMITENDINOSO ") == "ST"
    assert canonical_channel("Bíceps Femoral") == "BF"


def test_unknown_channel_name_is_refused_naming_the_line(tmp_path):
    bad = _write(tmp_path / "c.txt", ["RF", "BF", "Gastrocnemio", "ST", "FX"])
    with pytest.raises(UciFormatError, match=r"c\.txt:4: unknown channel 'Gastrocnemio'"):
        read_uci(bad)
    twice = _write(tmp_path / "d.txt", ["RF", "BF", "RF", "ST", "FX"])
    with pytest.raises(UciFormatError, match=r":4: channel RF named twice"):
        read_uci(twice)


def test_trailing_angle_only_rows_are_dropped_but_not_inside_the_data(tmp_path):
    tail = ["\t\t\t\t38.6"] * 17 + ["\t\t\t\t"]
    rec = read_uci(_write(tmp_path / "e.txt", tail=tail))
    assert rec.emg.shape == (3000, 4) and rec.dropped_rows == 17
    with pytest.raises(UciFormatError, match="EMG values missing"):
        read_uci(_write(tmp_path / "f.txt", row="\t\t\t\t38.6"))


@pytest.mark.parametrize(
    ("row", "message"),
    [
        ("0.1\t0.2\t0.3\t60", "expected 5 tab-separated columns"),
        ("0.1\t0.2\tx\t0.3\t60", "non-numeric value"),
        ("0.1\t0.2\tnan\t0.3\t60", "non-finite value"),
    ],
)
def test_reader_rejects_malformed_rows_with_the_line_number(tmp_path, row, message):
    with pytest.raises(UciFormatError, match=message) as info:
        read_uci(_write(tmp_path / "bad.txt", row=row))
    assert ":18:" in str(info.value)  # 6 header lines, a blank line, the 11th data row


def test_reader_rejects_files_without_the_blank_line_or_too_short(tmp_path):
    p = tmp_path / "nohead.txt"
    p.write_text("0.1\t0.2\t0.3\t0.4\t60\n" * 10)
    with pytest.raises(UciFormatError, match="no blank line"):
        read_uci(p)
    with pytest.raises(UciFormatError, match="only 100 samples"):
        read_uci(_write(tmp_path / "short.txt", n=100))
    with pytest.raises(UciFormatError, match="no such file"):
        read_uci(tmp_path / "missing.txt")
    header_only = tmp_path / "header.txt"
    header_only.write_text(_header())
    with pytest.raises(UciFormatError, match="only 0 samples"):
        read_uci(header_only)


def test_gzip_files_and_exercise_names(tmp_path):
    text = _write(tmp_path / "g.txt").read_text()
    gz = tmp_path / "7Apie.txt.gz"
    gz.write_bytes(gzip.compress(text.encode()))
    rec = read_uci(gz)
    assert rec.emg.shape == (3000, 4) and rec.exercise == "standing" and rec.subject == "7A"
    assert exercise_from_name("2Nsen.txt") == "sitting"
    assert exercise_from_name("2Nmar.log") == "gait"
    assert exercise_from_name("trial.txt") is None


@pytest.mark.parametrize(("posture", "hanging"), [("sitting", math.pi / 2), ("standing", 0.0)])
def test_inverse_dynamics_signs_and_gravity_in_both_postures(posture, hanging):
    """docs/identification.md: sitting, holding the shank horizontal takes +tau_g (quadriceps);
    standing, holding it at 90 deg flexion takes -tau_g (hamstrings); hanging takes nothing."""
    from dataclasses import replace

    knee = replace(FES_HEALTHY, phi_r=hanging)
    p = POSTURES[posture]
    zero = np.zeros(1)
    hold = math.pi / 2 - hanging  # shank horizontal
    static = inverse_dynamics(np.array([hold]), zero, zero, knee, p)[0]
    expected = knee.tau_g if posture == "sitting" else -knee.tau_g
    assert static == pytest.approx(expected - knee.K * (hold - hanging))
    assert inverse_dynamics(np.array([hanging]), zero, zero, knee, p)[0] == pytest.approx(0.0)
    # accelerating into flexion needs flexion (negative) torque in both postures
    ddphi = np.array([10.0])
    assert inverse_dynamics(np.array([hanging]), zero, ddphi, knee, p)[0] == pytest.approx(
        -knee.J * 10.0
    )


# ------------------------------------------------------------------ the command on shipped data
def test_shipped_excerpt_is_small_and_credited():
    rec = shipped_recordings()
    assert set(rec) == {"5Nsen", "5Npie", "5Nmar"}
    assert sum(p.stat().st_size for p in rec.values()) < 300_000
    readme = (rec["5Nsen"].parent / "README.md").read_text()
    assert "Oscar Sanchez and Jose Sotelo" in readme and "CC BY 4.0" in readme
    sen = read_uci(rec["5Nsen"])
    assert sen.emg.shape == (13480, 4) and sen.angle_deg[0] == pytest.approx(64.1)
    assert not angle_is_held(sen)  # already interpolated to 1 kHz (0.1 deg steps)


def _emg_torque(args: list[str], capsys) -> tuple[int, str, str]:
    code = main(["identify", "emg-torque", *args])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def shipped_run(tmp_path_factory):
    """One run on the shipped sitting and standing recordings (both halves, LORO)."""
    out = tmp_path_factory.mktemp("emg")
    rec = shipped_recordings()
    code = main(
        ["identify", "emg-torque", str(rec["5Nsen"]), str(rec["5Npie"]), "--out-dir", str(out)]
    )
    assert code == 0
    return {
        name: json.loads((out / name / "emg_torque.json").read_text())
        for name in ("5Nsen", "5Npie")
    } | {"out": out}


def sitting_acceptance(summary: dict) -> bool:
    """The UCI targets: real-time estimator on the held-out half R^2 >= 0.5 and r >= 0.85, offline
    model R^2 >= 0.6, both halves."""
    ok = True
    for half in ("first", "second"):
        scores = summary["halves"][half]["scores"]
        rt, off = scores["rt_reduced"]["scored"], scores["offline_reduced"]["scored"]
        ok &= rt["r2"] >= 0.5 and rt["r"] >= 0.85 and off["r2"] >= 0.6
    return bool(ok)


@pytest.mark.slow
def test_sitting_recording_meets_the_acceptance_on_both_halves(shipped_run):
    summary = shipped_run["5Nsen"]
    assert summary["posture"] == "sitting"
    assert sitting_acceptance(summary), json.dumps(summary["halves"], indent=1)[:2000]
    figure = Path(summary["figure"])
    assert figure.is_file() and figure.stat().st_size > 50_000


def test_acceptance_check_fails_on_emg_that_does_not_belong_to_the_movement(tmp_path, capsys):
    """The same recording with the EMG rows shifted by half the record: the check must fail."""
    src = read_uci(shipped_recordings()["5Nsen"])
    emg = np.roll(src.emg, len(src.emg) // 2, axis=0)
    rows = np.column_stack([emg, src.angle_deg])
    path = tmp_path / "5Nsen.txt"
    body = "\n".join("\t".join(f"{v:g}" for v in row) for row in rows)
    path.write_text(_header().replace("3000", str(len(rows))) + body + "\n")
    code, _, err = _emg_torque([str(path), "--out-dir", str(tmp_path / "o")], capsys)
    assert code == 0, err
    summary = json.loads((tmp_path / "o" / "emg_torque.json").read_text())
    assert not sitting_acceptance(summary)


@pytest.mark.slow
def test_standing_recording_real_time_correlation_both_halves(shipped_run):
    """The UCI targets, standing: r >= 0.7 on the held-out half, both ways, with the labelled
    extension (causal fit + normalisation headroom, docs/identification.md §6b)."""
    summary = shipped_run["5Npie"]
    assert summary["posture"] == "standing"
    for half in ("first", "second"):
        scores = summary["halves"][half]["scores"]
        assert scores["rt_causal_headroom"]["scored"]["r"] >= 0.7, half
    assert summary["halves"]["first"]["headroom"] == 2.0


@pytest.mark.slow
def test_plain_standing_estimator_is_reported_beside_the_extension(shipped_run):
    """The plain real-time estimator stays reported: fitted on the 1st half it meets r >= 0.7;
    fitted on the 2nd it does not (r 0.63 measured), and the summary says so."""
    halves = shipped_run["5Npie"]["halves"]
    plain = {h: halves[h]["scores"]["rt_reduced"]["scored"]["r"] for h in ("first", "second")}
    assert plain["first"] >= 0.7
    assert 0.0 < plain["second"] < 0.7
    assert set(halves["second"]["causal_headroom"]) == set(halves["second"]["reduced"])


def test_standing_check_fails_on_emg_that_does_not_belong_to_the_movement(tmp_path, capsys):
    """5Npie with the EMG rows shifted by half the record: the extension must miss r >= 0.7."""
    src = read_uci(shipped_recordings()["5Npie"])
    rows = np.column_stack([np.roll(src.emg, len(src.emg) // 2, axis=0), src.angle_deg])
    path = tmp_path / "5Npie.txt"
    body = "\n".join("\t".join(f"{v:g}" for v in row) for row in rows)
    path.write_text(_header().replace("3000", str(len(rows))) + body + "\n")
    code, _, err = _emg_torque([str(path), "--out-dir", str(tmp_path / "o")], capsys)
    assert code == 0, err
    halves = json.loads((tmp_path / "o" / "emg_torque.json").read_text())["halves"]
    assert min(h["scores"]["rt_causal_headroom"]["scored"]["r"] for h in halves.values()) < 0.7


@pytest.mark.slow
def test_causal_headroom_extension_keeps_the_sitting_acceptance(shipped_run):
    for half in shipped_run["5Nsen"]["halves"].values():
        rt = half["scores"]["rt_causal_headroom"]["scored"]
        assert rt["r2"] >= 0.5 and rt["r"] >= 0.85


@pytest.mark.slow
def test_literature_set_is_shown_only_with_its_fitted_gain(shipped_run):
    for name in ("5Nsen", "5Npie"):
        for half in shipped_run[name]["halves"].values():
            # unscaled it is far off (tens of N m): it is reported only as a caveat
            assert half["literature_unscaled_rms"] > 10.0
            assert 0.0 <= half["literature_gain"] < 1.0


@pytest.mark.slow
def test_unidentifiable_parameters_are_flagged(shipped_run):
    for name, silent in (("5Nsen", "gain_flexors"), ("5Npie", "gain_extensors")):
        for half in shipped_run[name]["halves"].values():
            # one posture exercises one muscle group: the other group's gain is not identified
            assert silent not in half["reduced_identified"]
            entry = half["reduced"][silent]
            assert entry["fixed"] or entry["relative_se"] > 0.5
            assert len(half["full_at_bounds"]) > 5  # the full 32-parameter set sits on bounds


def test_figure_shows_posture_halves_delays_and_credit():
    import matplotlib.pyplot as plt

    from kneecosim.models.anthropometry import shank_foot_inertia
    from kneecosim.models.parameters import KneeParams
    from kneecosim.models.uci_analysis import analyse_half, prepare
    from kneecosim.tools.emg_torque_plot import emg_torque_figure

    seg = shank_foot_inertia(75.0, 1.75, "male")
    knee = KneeParams(J=seg.J, tau_g=seg.tau_g, B=FES_HEALTHY.B, K=FES_HEALTHY.K)
    prep = prepare(read_uci(shipped_recordings()["5Nsen"]), knee, POSTURES["sitting"])
    halves = [analyse_half(prep, "first"), analyse_half(prep, "second")]
    fig = emg_torque_figure(prep, halves)
    texts = [t.get_text() for t in fig.findobj(plt.Text)]
    plt.close(fig)
    joined = " | ".join(" ".join(t.split()) for t in texts)  # wrapped labels rejoined
    assert "posture sitting" in joined and "goniometer offset +27.4 deg" in joined
    assert "1st half" in texts and "2nd half" in texts
    assert "lead T = " in joined and "electromechanical delay d = " in joined
    assert "causal fit + normalisation headroom (extension beyond [AAN])" in joined
    assert "O. Sanchez and J. Sotelo, CC BY 4.0" in joined


def test_gait_recording_is_refused_with_one_line(tmp_path, capsys):
    code, out, err = _emg_torque([str(shipped_recordings()["5Nmar"])], capsys)
    assert code == 2
    assert err.count("\n") == 1 and "ground reaction forces" in err


def test_posture_needed_when_the_name_does_not_say(tmp_path, capsys):
    path = _write(tmp_path / "trial.txt")
    code, _, err = _emg_torque([str(path), "--out-dir", str(tmp_path / "o")], capsys)
    assert code == 2 and "give --posture" in err and err.count("\n") == 1


def test_constant_angle_and_malformed_recordings_exit_2(tmp_path, capsys):
    flat = tmp_path / "flatsen.txt"
    rows = np.column_stack([np.random.default_rng(0).normal(0, 0.01, (3000, 4)), np.full(3000, 60)])
    flat.write_text(_header() + "\n".join("\t".join(f"{v:g}" for v in r) for r in rows) + "\n")
    code, _, err = _emg_torque([str(flat), "--out-dir", str(tmp_path / "o")], capsys)
    assert code == 2 and "no movement" in err and err.count("\n") == 1
    silent = _write(tmp_path / "silentsen.txt", n=8000)
    lines = silent.read_text().split("\n")
    head = lines.index("") + 1
    for k in range(head, len(lines)):
        if lines[k]:
            cells = lines[k].split("\t")
            cells[2] = "0"  # VM silent
            lines[k] = "\t".join(cells)
    silent.write_text("\n".join(lines))
    code, _, err = _emg_torque([str(silent), "--out-dir", str(tmp_path / "o")], capsys)
    assert code == 2 and "EMG channel(s) VM constant" in err and err.count("\n") == 1
    bad = _write(tmp_path / "badsen.txt", row="1\t2\t3")
    code, _, err = _emg_torque([str(bad), "--out-dir", str(tmp_path / "o")], capsys)
    assert code == 2 and "expected 5 tab-separated columns" in err and err.count("\n") == 1
