"""Identification (docs/physics.md §6): De Leva anthropometry, [FES] pendulum, [AAN] steps
I and II, proven on data from our own co-simulation/models with known parameters and noise, and
the ``kneecosim identify`` / ``run --params`` command lines."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from kneecosim.cli import main
from kneecosim.models import hill
from kneecosim.models import identification as ident
from kneecosim.models.aan import AanController
from kneecosim.models.aan_closed_loop import SinusoidTrajectory
from kneecosim.models.anthropometry import shank_foot_inertia
from kneecosim.models.emg import envelope_offline
from kneecosim.models.emg_estimator import AAN_CHANNEL_MAP
from kneecosim.models.knee import integrate
from kneecosim.models.parameters import (
    AAN_IDENTIFIED,
    AAN_LITERATURE,
    AAN_SUBJECT,
    DEFAULT_IDENTIFICATION,
    FES_HEALTHY,
    G,
    KneeParams,
)
from kneecosim.models.wearer import AAN_EMG_CHANNELS, SimulatedWearer, contribute, resist
from kneecosim.orchestration.runner import run_single
from kneecosim.orchestration.scenario.schema import scenario_from_dict

TOL = 0.05  # recovered parameters within 5 %
ANGLE_NOISE = math.radians(0.2)  # rad rms, an optical / goniometer knee angle (chosen)


def _rel(value: float, truth: float) -> float:
    return abs(value / truth - 1.0)


# ------------------------------------------------------------------ De Leva (1996)
def test_de_leva_shank_matches_table_4_for_its_reference_man():
    # De Leva Table 4 reference male: 1741 mm, 73.0 kg; shank 434.0 mm, 4.33 %, CoM 44.59 %,
    # sagittal radius of gyration 25.5 % (about the CoM).
    s = shank_foot_inertia(73.0, 1.741, "male", include_foot=False)
    assert s.shank_length == pytest.approx(0.4340, rel=1e-9)
    assert s.mass == pytest.approx(0.0433 * 73.0, rel=1e-9)
    assert s.com_distance == pytest.approx(0.4459 * 0.434, rel=1e-9)
    assert s.J == pytest.approx(0.0433 * 73.0 * 0.434**2 * (0.255**2 + 0.4459**2), rel=1e-9)
    assert s.tau_g == pytest.approx(s.mass * G * s.com_distance)
    f = shank_foot_inertia(61.9, 1.735, "female", include_foot=False)
    assert f.shank_length == pytest.approx(0.4323, rel=1e-9)
    assert f.mass == pytest.approx(0.0481 * 61.9, rel=1e-9)


def test_shank_foot_pendulum_is_a_rigid_body_heavier_and_longer_than_the_shank():
    for sex in ("male", "female"):
        both = shank_foot_inertia(75.0, 1.75, sex)
        shank = shank_foot_inertia(75.0, 1.75, sex, include_foot=False)
        # parallel-axis theorem: J >= m l_c^2 about the knee for any rigid body
        assert both.J >= both.mass * both.com_distance**2
        assert shank.J >= shank.mass * shank.com_distance**2
        assert both.mass > shank.mass and both.com_distance > shank.com_distance
        assert both.J > shank.J
    # [FES] Table 3's healthy l_c = 0.1946 m is De Leva's shank CoM for a 1.75 m man
    assert shank_foot_inertia(77.0, 1.75, include_foot=False).com_distance == pytest.approx(
        0.1946, abs=5e-4
    )
    with pytest.raises(ValueError):
        shank_foot_inertia(75.0, 1.75, "other")


# ------------------------------------------------------------------ pendulum test
def _pendulum_run(resolve, knee: KneeParams, duration: float = 21.0) -> tuple[np.ndarray, ...]:
    """A free release from 45 deg through the KneeJoint FMU (real master), recorded at 100 Hz.
    The flexion stop is moved to 150 deg: the lightly damped swing passes 120 deg."""
    scenario = scenario_from_dict(
        {
            "simulation": {
                "name": "pendulum",
                "stop_time": duration,
                "step": 0.001,
                "output_interval": 0.01,
            },
            "components": {
                "knee": {
                    "fmu": "KneeJoint",
                    "parameters": {
                        "J": knee.J,
                        "tau_g": knee.tau_g,
                        "B": knee.B,
                        "K": knee.K,
                        "phi_r": knee.phi_r,
                        "phi0": math.radians(45.0),
                        "phi_stop_high": math.radians(150.0),
                    },
                }
            },
            "record": ["knee.phi"],
        }
    )
    summary, data = run_single(scenario, None, resolve)
    assert summary["status"] == "ok", summary["message"]
    assert np.max(data["knee.phi"]) < math.radians(150.0)  # never touched the stop
    return np.asarray(data["time"]), np.asarray(data["knee.phi"])


@pytest.fixture(scope="module")
def de_leva_swing(resolve):
    """[FES] Table 4 healthy B, K with J, tau_g of De Leva for a 75 kg, 1.75 m man, + noise."""
    seg = shank_foot_inertia(75.0, 1.75, "male")
    knee = KneeParams(J=seg.J, tau_g=seg.tau_g, B=FES_HEALTHY.B, K=FES_HEALTHY.K)
    t, phi = _pendulum_run(resolve, knee)
    noisy = phi + np.random.default_rng(5).normal(0.0, ANGLE_NOISE, len(phi))
    return knee, t, noisy


def test_pendulum_test_recovers_table_4_damping_and_elasticity(de_leva_swing):
    knee, t, phi = de_leva_swing
    res = ident.identify_pendulum(t, phi, knee.J, knee.tau_g, knee.phi_r)
    assert _rel(res.B, FES_HEALTHY.B) < TOL, res.B
    assert _rel(res.K, FES_HEALTHY.K) < TOL, res.K
    # the reported uncertainty covers the truth
    assert abs(res.B - FES_HEALTHY.B) < 3.0 * res.B_std
    assert abs(res.K - FES_HEALTHY.K) < 3.0 * res.K_std
    assert res.t_start > 0.9  # the filter transient after the release is skipped


def test_pendulum_test_with_table_3_inertia_given(resolve):
    # [FES] Tables 3-4 healthy subject exactly (J, tau_g given as the truth): B, K recovered.
    t, phi = _pendulum_run(resolve, FES_HEALTHY, duration=16.0)
    noisy = phi + np.random.default_rng(6).normal(0.0, ANGLE_NOISE, len(phi))
    res = ident.identify_pendulum(t, noisy, FES_HEALTHY.J, FES_HEALTHY.tau_g)
    assert _rel(res.B, FES_HEALTHY.B) < TOL and _rel(res.K, FES_HEALTHY.K) < TOL


def test_derivatives_are_exact_for_a_sampled_sinusoid():
    fs, w = 100.0, 5.5
    t = np.arange(0.0, 5.0, 1.0 / fs)
    d, dd = ident.derivatives(np.sin(w * t), fs)
    inner = slice(6, -6)
    np.testing.assert_allclose(d[inner], w * np.cos(w * t[inner]), atol=1e-7)
    np.testing.assert_allclose(dd[inner], -w * w * np.sin(w * t[inner]), atol=1e-6)


# ------------------------------------------------------------------ [AAN] step I
def test_step_i_protocol_holds_every_15_degrees_then_a_chirp_over_0_01_to_0_3_hz():
    p = ident.StepIProtocol()
    holds = [
        math.degrees(p(k * (p.hold_duration + p.move_duration) + 1.0)[0])
        for k in range(len(p.hold_angles_deg))
    ]
    np.testing.assert_allclose(holds, [80.0, 65.0, 50.0, 35.0, 20.0, 5.0])
    assert np.all(np.diff(holds) == -15.0)
    # instantaneous frequency psi' / 2 pi at the start and end of the chirp
    amp = math.radians(p.chirp_amplitude_deg)
    rate = (p.chirp_f1 - p.chirp_f0) / p.chirp_duration
    for tc, f in ((0.0, 0.01), (p.chirp_duration, 0.3)):
        assert p.chirp_f0 + rate * tc == pytest.approx(f)
    # continuous at the hand-over from the last hold (zero velocity there)
    y0, dy0, _ = p(p.chirp_start)
    assert y0 == pytest.approx(math.radians(5.0)) and dy0 == pytest.approx(0.0, abs=1e-12)
    assert max(abs(p(p.chirp_start + s)[0] - math.radians(40.0)) for s in range(60)) <= amp


@pytest.fixture(scope="module")
def orthosis_run():
    """The [AAN] orthosis law (models.aan) moving the AAN_SUBJECT knee plant through the step I
    protocol, passive wearer; measured angle (0.05 deg noise) and motor torque (0.2 N m)."""
    proto = ident.StepIProtocol()
    ctrl = AanController(AAN_SUBJECT)
    dt = 0.001
    n = int(round(proto.duration / dt))
    phi, dphi = proto(0.0)[0], 0.0
    phis, taus = np.empty(n), np.empty(n)
    for k in range(n):
        t = k * dt
        tau, _, _, fault = ctrl.update(t, dt, phi, dphi, *proto(t), 0.0, 0.0)
        assert not fault
        phis[k], taus[k] = phi, tau
        phi, dphi = integrate(AAN_SUBJECT, phi, dphi, tau, dt)
    rng = np.random.default_rng(7)
    time = np.arange(n) * dt
    return (time, phis + rng.normal(0.0, math.radians(0.05), n), taus + rng.normal(0.0, 0.2, n))


def test_step_i_recovers_table_i_parameters(orthosis_run):
    t, phi, tau_e = orthosis_run
    res = ident.identify_orthosis(t, phi, tau_e)
    assert len(res.holds) == 6
    for name, truth in (("J", 0.7), ("B", 2.0), ("K", 4.0), ("tau_g", 18.0)):
        assert _rel(getattr(res, name), truth) < TOL, (name, getattr(res, name))
    given = ident.identify_orthosis(t, phi, tau_e, tau_g=18.0)
    assert not given.tau_g_identified and given.tau_g == 18.0
    assert _rel(given.K, 4.0) < TOL and _rel(given.J, 0.7) < TOL and _rel(given.B, 2.0) < TOL


def test_step_i_needs_static_holds():
    t = np.arange(0.0, 20.0, 0.01)
    phi = 0.7 + 0.5 * np.sin(2.0 * np.pi * 0.5 * t)
    with pytest.raises(ValueError, match="static hold"):
        ident.identify_orthosis(t, phi, np.zeros_like(t))


# ------------------------------------------------------------------ [AAN] step II
def test_vectorised_muscle_torque_equals_hill_model():
    rng = np.random.default_rng(0)
    n = 300
    phi = rng.uniform(-0.3, 2.4, n)
    dphi = rng.uniform(-20.0, 20.0, n)
    a = rng.uniform(0.0, 1.0, (n, 8))
    for params in (AAN_LITERATURE, AAN_IDENTIFIED):
        series = ident.muscle_torque(params, phi, dphi, a)
        ref = [hill.knee_torques(a[i], phi[i], dphi[i], params)[0] for i in range(n)]
        np.testing.assert_allclose(series, ref, rtol=1e-10, atol=1e-9)


def test_activation_series_follows_eq_5_time_constants():
    fs = 1000.0
    c = np.zeros((1000, 1))
    c[100:, 0] = 1.0
    a = ident.activation_series(c, fs)[:, 0]
    # at c = 1 the rise has time constant tau_act = 20 ms: 1 - 1/e after 20 ms
    assert a[100 + 20] == pytest.approx(1.0 - math.exp(-1.0), abs=0.02)
    assert a[0] == 0.0 and a[-1] == pytest.approx(1.0, abs=1e-6)


@pytest.fixture(scope="module")
def wearer_record():
    """EMG-driven torques: the simulated wearer (truth: [AAN] Table II literature set) moving
    along a 4 s sinusoid with extension efforts (quadriceps) and flexion efforts (hamstrings);
    [AAN]'s 4 EMG channels at 1 kHz, torque noise 0.3 N m, angle noise 0.05 deg."""
    traj = SinusoidTrajectory(period=4.0)
    schedule = []
    for k, (share, flex, ext) in enumerate(
        [
            (0.9, -15, 25),
            (0.5, -25, 40),
            (0.7, -8, 15),
            (0.3, -20, 30),
            (0.8, -12, 20),
            (0.6, -30, 35),
        ]
    ):
        t0 = 10.0 * k
        schedule += [
            contribute(t0, t0 + 4.0, share=share),
            resist(t0 + 4.5, t0 + 7.0, flex),
            resist(t0 + 7.3, t0 + 9.7, ext),
        ]
    wearer = SimulatedWearer(
        schedule, traj, AAN_SUBJECT, AAN_LITERATURE, channels=AAN_EMG_CHANNELS, seed=3
    )
    dt, n = 0.001, 60000
    emg, tau, phi, dphi = np.empty((n, 4)), np.empty(n), np.empty(n), np.empty(n)
    for k in range(n):
        p, dp, _ = traj(k * dt)
        tau[k], _, e = wearer.step(k * dt, dt, p, dp)
        emg[k], phi[k], dphi[k] = e, p, dp
    mvc = envelope_offline(wearer.record(1.0, 4.0))[1000:3000].mean(axis=0)  # MVC trial
    rng = np.random.default_rng(0)
    return (
        np.arange(n) * dt,
        phi + rng.normal(0.0, math.radians(0.05), n),
        tau + rng.normal(0.0, 0.3, n),
        emg,
        mvc,
    )


def test_step_ii_fit_predicts_held_out_torque(wearer_record):
    t, phi, tau, emg, mvc = wearer_record
    fs = 1000.0
    phi_f, dphi, _ = ident.filtered_kinematics(phi, fs, 3.0)
    tau_f = ident.zero_lag_lowpass(tau, fs, 3.0)
    c = envelope_offline(emg, mvc=mvc)[:, list(AAN_CHANNEL_MAP)]
    a = ident.activation_series(c, fs)
    inside = (t > 1.0) & (t < t[-1] - 1.0)
    test = inside & ((t % 20.0) >= 14.0)  # 30 % held out, both efforts in each part
    train = inside & ~test
    # start from the other Table II column than the truth
    before = ident.r_squared(tau_f[test], ident.muscle_torque(AAN_IDENTIFIED, phi_f, dphi, a)[test])
    res = ident.identify_muscles(fs, phi_f, dphi, a, tau_f, train, test, start=AAN_IDENTIFIED)
    assert res.r2_test > 0.95, res.r2_test
    assert res.r2_test > before
    assert res.correlation_test > 0.97
    # physiology stays inside the bounds (factors of the start values)
    for name, (lo, hi) in dict(DEFAULT_IDENTIFICATION.muscle_bounds).items():
        ratio = np.array(getattr(res.params, name)) / np.array(getattr(AAN_IDENTIFIED, name))
        assert np.all(ratio >= lo - 1e-9) and np.all(ratio <= hi + 1e-9), name


# ------------------------------------------------------------------ command lines
def _write_csv(path: Path, header: str, columns: list[np.ndarray]) -> Path:
    data = np.column_stack(columns)
    path.write_text(
        header + "\n" + "\n".join(",".join(f"{v:.9g}" for v in row) for row in data) + "\n"
    )
    return path


def test_identify_pendulum_command_writes_a_loadable_parameter_file(
    de_leva_swing, tmp_path, capsys
):
    knee, t, phi = de_leva_swing
    data = _write_csv(tmp_path / "swing.csv", "# free swing\ntime,phi_deg", [t, np.degrees(phi)])
    out = tmp_path / "knee.toml"
    assert (
        main(
            [
                "identify",
                "pendulum",
                str(data),
                "--mass",
                "75",
                "--height",
                "1.75",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "knee.B" in printed and "+-" in printed
    values = tomllib.loads(out.read_text())
    assert values["knee.J"] == pytest.approx(knee.J, rel=1e-5)
    assert values["knee.tau_g"] == pytest.approx(knee.tau_g, rel=1e-5)
    assert _rel(values["knee.B"], FES_HEALTHY.B) < TOL
    assert _rel(values["knee.K"], FES_HEALTHY.K) < TOL


def test_identify_orthosis_command(orthosis_run, tmp_path, capsys):
    t, phi, tau_e = orthosis_run
    k = slice(None, None, 5)  # 200 Hz is plenty for a 3 Hz filter
    data = _write_csv(tmp_path / "chirp.csv", "time,phi,tau_e", [t[k], phi[k], tau_e[k]])
    out = tmp_path / "orthosis.toml"
    assert (
        main(
            [
                "identify",
                "orthosis",
                str(data),
                "--out",
                str(out),
                "--instance",
                "knee",
                "--instance",
                "orthosis",
            ]
        )
        == 0
    )
    values = tomllib.loads(out.read_text())
    for inst in ("knee", "orthosis"):
        assert _rel(values[f"{inst}.J"], 0.7) < TOL and _rel(values[f"{inst}.K"], 4.0) < TOL
    assert "6 static holds" in capsys.readouterr().out


def test_identify_muscles_command_on_normalised_emg(wearer_record, tmp_path, capsys):
    from kneecosim.tools.identify import muscles_from_params

    t, phi, tau, emg, mvc = wearer_record
    c = envelope_offline(emg, mvc=mvc)
    k = slice(None, 36000, 5)  # 36 s at 200 Hz
    data = _write_csv(
        tmp_path / "emg.csv", "time,phi,tau_h,c_1,c_2,c_3,c_4", [t[k], phi[k], tau[k], *c[k].T]
    )
    out = tmp_path / "muscles.toml"
    assert (
        main(
            [
                "identify",
                "muscles",
                str(data),
                "--start",
                "identified",
                "--out",
                str(out),
                "--test-fraction",
                "0.25",
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    r2 = float(printed.split("held-out last 25%: R^2 ")[1].split(",")[0])
    assert r2 > 0.95
    fitted = muscles_from_params(out)
    assert fitted.F_max != AAN_LITERATURE.F_max and len(fitted.S_c) == 8


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("time,angle\n0,1\n", "missing column 'phi'"),
        ("time,phi\n0,0.1\n0.01,abc\n", "'abc' is not a number"),
        ("time,phi\n0,0.1\n0.02,0.1\n0.01,0.1\n", "is not after the previous"),
        ("time,phi\n0,0.1\n0.01,0.2\n", "too short"),
        ("time,phi\n0,0.1,3\n", "3 fields, the header has 2"),
        ("", "empty file"),
    ],
)
def test_malformed_files_give_one_line_and_exit_2(tmp_path, capsys, content, message):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    assert main(["identify", "pendulum", str(path), "--mass", "75", "--height", "1.75"]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and "Traceback" not in err


def _constant(columns: str, n: int, values: str) -> str:
    return columns + "\n" + "".join(f"{k * 0.01:g},{values}\n" for k in range(n))


DATA_PROBLEMS = [
    ("pendulum", "time,phi\n", [], "a header (time,phi) but no data rows"),
    ("pendulum", "", [], "empty file"),
    ("pendulum", "time,phi\n0,0.5\n", [], "too short"),
    ("pendulum", _constant("time,phi", 2000, "0.5"), [], "the knee angle spans only 0 deg"),
    ("pendulum", "time,phi\n0,0.5\n0.01,nan\n", [], "nan is not finite"),
    ("pendulum", _constant("time,phi", 2000, "0.5"), ["--cutoff", "0"], "above 0"),
    ("orthosis", "time,phi,tau_e\n", [], "no data rows"),
    ("orthosis", _constant("time,phi,tau_e", 9000, "0.5,1"), [], "spans only 0 deg"),
    ("orthosis", _constant("time,phi,tau_e", 9000, "0.5,1"), ["--cutoff", "0"], "above 0"),
    ("muscles", "time,phi,tau_h,c_1\n", [], "no data rows"),
    ("muscles", _constant("time,phi,tau_h,c_1", 3000, "0.5,1,0.1"), [], "spans only 0 deg"),
    (
        "muscles",
        _constant("time,phi,tau_h,c_1", 3000, "0.5,1,0.1"),
        ["--test-fraction", "2"],
        "below 1",
    ),
]


@pytest.mark.parametrize(("command", "content", "extra", "message"), DATA_PROBLEMS)
def test_data_problems_exit_2_with_one_line_and_write_nothing(
    tmp_path, capsys, command, content, extra, message
):
    """Header only, empty, one row, constant angle, NaN, a zero cut-off: exit 2,
    one line, no warning noise, and no parameter file (a constant angle once wrote K = -9.3)."""
    path = tmp_path / "bad.csv"
    path.write_text(content)
    out = tmp_path / "out.toml"
    body = ["--mass", "75", "--height", "1.75"] if command == "pendulum" else []
    code = main(["identify", command, str(path), "--out", str(out), *body, *extra])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert message in err and "\n" not in err and "Traceback" not in err and "Warning" not in err
    assert not out.exists()


def test_linear_least_squares_refuses_dependent_regressors():
    A = np.column_stack((np.zeros(50), np.ones(50)))
    with pytest.raises(ValueError, match="linearly dependent"):
        ident.linear_least_squares(A, np.ones(50), ("B", "K"))


def test_missing_torque_column_and_missing_file(tmp_path, capsys):
    path = _write_csv(tmp_path / "a.csv", "time,phi", [np.arange(0, 30, 0.01), np.zeros(3000)])
    assert main(["identify", "orthosis", str(path)]) == 2
    assert "missing column(s) tau_e" in capsys.readouterr().err
    assert main(["identify", "muscles", str(tmp_path / "nope.csv")]) == 2
    assert "no such file" in capsys.readouterr().err


def _tiny_scenario(tmp_path: Path) -> Path:
    path = tmp_path / "hold.toml"
    path.write_text(
        'record = ["knee.phi"]\n[simulation]\nname = "hold"\nstop_time = 0.01\n'
        'step = 0.001\n[components.knee]\nfmu = "KneeJoint"\n'
        "parameters = { phi0 = 1.0 }\n"
    )
    return path


def test_run_params_file_sets_start_values_and_set_wins(tmp_path, capsys):
    scenario = _tiny_scenario(tmp_path)
    params = tmp_path / "p.toml"
    params.write_text('"knee.phi0" = 0.5  # rad\n[knee]\ndphi0 = 0.0\n')

    def first_phi(out: Path) -> float:
        rows = (out / "results.csv").read_text().splitlines()
        return float(rows[1].split(",")[1])

    out = tmp_path / "a"
    assert main(["run", str(scenario), "--params", str(params), "--out", str(out), "--quiet"]) == 0
    assert first_phi(out) == pytest.approx(0.5)
    out = tmp_path / "b"
    assert (
        main(
            [
                "run",
                str(scenario),
                "--params",
                str(params),
                "--set",
                "knee.phi0=0.25",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    assert first_phi(out) == pytest.approx(0.25)
    bad = tmp_path / "bad.toml"
    bad.write_text('"orthosis.J" = 0.7\n')
    capsys.readouterr()
    assert main(["run", str(scenario), "--params", str(bad), "--out", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err.strip()
    assert "orthosis.J" in err and "components: knee" in err and "\n" not in err
    assert main(["run", str(scenario), "--params", str(tmp_path / "none.toml")]) == 2
