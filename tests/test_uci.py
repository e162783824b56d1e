"""UCI lower-limb EMG recordings (docs/physics.md §4b): reader, ``kneecosim identify emg-torque``.

Data: UCI "EMG dataset in Lower Limb", O. Sanchez and J. Sotelo, CC BY 4.0. Tests that need
../shared/data skip where it is absent; format tests use small files written here.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from kneecosim.models.uci_emg import UciFormatError, angle_is_held, knee_angle, read_uci
from kneecosim.orchestration.cli import main

UCI = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "uci_lower_limb"
SEATED = UCI / "5Nsen.txt"
needs_data = pytest.mark.skipif(not SEATED.is_file(), reason="../shared UCI data not present")

HEADER = (
    "File Name: test.log\n"
    "Channel 1: 'RF', 3000 values, engineering units: mV, no filters.\n"
    "Channel 2: 'BF', 3000 values, engineering units: mV, no filters.\n"
    "Channel 3: 'VM', 3000 values, engineering units: mV, no filters.\n"
    "Channel 4: 'ST', 3000 values, engineering units: mV, no filters.\n"
    "Channel 5: 'FX', 150 values, engineering units: deg, no filters, extrapolated from 50 to "
    "1000 samples per second.\n\n"
)


def _synthetic(path: Path, n: int = 3000, row: str | None = None) -> Path:
    rng = np.random.default_rng(1)
    lines = []
    for k in range(n):
        angle = 60.0 - 10.0 * math.sin(2 * math.pi * 0.5 * (k // 20) * 20 / 1000.0)
        emg = rng.normal(0.0, 0.01, 4)
        lines.append("\t".join(f"{v:.4f}" for v in emg) + f"\t{angle:.1f}")
    if row is not None:
        lines[10] = row
    path.write_text(HEADER + "\n".join(lines) + "\n")
    return path


def test_reader_parses_header_columns_and_the_held_angle(tmp_path):
    rec = read_uci(_synthetic(tmp_path / "x.txt"))
    assert rec.channels == ("RF", "BF", "VM", "ST")
    assert rec.emg.shape == (3000, 4) and rec.fs == 1000.0 and rec.angle_rate == 50.0
    assert angle_is_held(rec)
    phi = knee_angle(rec)
    # the held 50 Hz samples are kept at the start of each block, interpolated in between
    np.testing.assert_allclose(phi[::20], np.radians(rec.angle_deg[::20]))
    assert np.all(np.abs(np.diff(phi)) < np.abs(np.diff(np.radians(rec.angle_deg))).max())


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
        read_uci(_synthetic(tmp_path / "bad.txt", row=row))
    assert ":18:" in str(info.value)  # 6 header lines, a blank line, the 11th data row


def test_reader_rejects_files_without_the_blank_line_or_too_short(tmp_path):
    p = tmp_path / "nohead.txt"
    p.write_text("0.1\t0.2\t0.3\t0.4\t60\n" * 10)
    with pytest.raises(UciFormatError, match="no blank line"):
        read_uci(p)
    with pytest.raises(UciFormatError, match="only 100 samples"):
        read_uci(_synthetic(tmp_path / "short.txt", n=100))
    with pytest.raises(UciFormatError, match="no such file"):
        read_uci(tmp_path / "missing.txt")


def test_emg_torque_command_rejects_a_malformed_recording(tmp_path, capsys):
    bad = _synthetic(tmp_path / "bad.txt", row="1\t2\t3")
    assert main(["identify", "emg-torque", str(bad), "--out-dir", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "expected 5 tab-separated columns" in err and "\n" not in err


@needs_data
def test_seated_recording_matches_models_md_4b():
    rec = read_uci(SEATED)
    assert rec.channels == ("RF", "BF", "VM", "ST")
    assert rec.emg.shape == (13480, 4) and rec.fs == 1000.0
    # docs/physics.md §4b: rests near 64 deg and extends to about 1 deg
    assert rec.angle_deg[0] == pytest.approx(64.1)
    assert rec.angle_deg.min() < 3.0
    # not held as docs/physics.md §4b says: already interpolated to 1 kHz (0.1 deg steps)
    assert not angle_is_held(rec)
    np.testing.assert_array_equal(knee_angle(rec), np.radians(rec.angle_deg))
    moving = np.abs(np.diff(rec.angle_deg)) > 0
    assert np.max(np.abs(np.diff(rec.angle_deg))) <= 0.5 and moving.mean() > 0.2


@needs_data
def test_emg_torque_on_5nsen_fits_the_first_half_and_reports_the_second(tmp_path, capsys):
    out = tmp_path / "et"
    assert (
        main(
            [
                "identify",
                "emg-torque",
                str(SEATED),
                "--mass",
                "75",
                "--height",
                "1.75",
                "--out-dir",
                str(out),
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "Sanchez and J. Sotelo, CC BY 4.0" in printed
    figure = out / "emg_torque.png"
    assert figure.is_file() and figure.stat().st_size > 20_000
    assert (out / "muscles.toml").is_file()

    def held_out(label: str) -> tuple[float, float, float]:
        line = next(x for x in printed.splitlines() if label in x)
        r2 = float(line.split("R^2")[1].split()[0])
        r = float(line.split("correlation")[1].split()[0])
        rmse = float(line.split("rms error")[1].split()[0])
        return r2, r, rmse

    start = held_out("real-time estimator, literature set")
    fitted = held_out("real-time estimator, fitted set")
    offline = held_out("offline step II model, fitted set")
    for values in (start, fitted, offline):
        assert all(math.isfinite(v) for v in values)
    # with MVC = the recording's maxima the literature set is far off in scale; step II on the
    # first half brings the second half's error down to the order of the torque's own spread
    assert fitted[2] < 0.2 * start[2] and offline[2] < 0.2 * start[2]
