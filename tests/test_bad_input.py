"""Bad scenario input: one line on stderr, exit status 2, never a traceback.

Every case goes end to end through the CLI (``kneecosim.cli.main``) on a scenario
of two RelProbe FMUs (ports of every type, with units and bounds; built by test_faults). The
line must name the file (and line, for TOML syntax), the instance and variable, and what is
wrong. :data:`BAD_INPUTS` is also what ``bench/reliability_table.py`` writes to
docs/reliability.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pytest
from test_faults import fault_fmus, run_cli  # noqa: F401 - fault_fmus: the shared FMU build

#: Two probes; {probe} is replaced by the RelProbe FMU's path, {dir} by the case's folder.
BASE = """\
connections = [
    "a.angle -> b.angle_in", "a.torque -> b.torque_in", "a.angle -> b.needed", "b.angle -> a.needed"
]
record = ["a.angle", "b.angle"]

[simulation]
stop_time = 0.1
step = 0.01

[components.a]
fmu = "{probe}"
parameters = { gain = 2.0 }

[components.b]
fmu = "{probe}"
"""


@dataclass(frozen=True)
class BadInput:
    name: str
    scenario: str = BASE  # text of {dir}/scenario.toml
    args: tuple[str, ...] = ()  # after `run {dir}/scenario.toml`
    expect: tuple[str, ...] = ()  # substrings of the stderr line
    code: int = 2
    replace: tuple[tuple[str, str], ...] = ()  # (old, new) edits of BASE
    files: dict[str, bytes] = field(default_factory=dict)  # extra files in {dir}
    argv: tuple[str, ...] | None = None  # the whole command line instead of `run ...`

    def text(self) -> str:
        text = self.scenario
        for old, new in self.replace:
            assert old in text, (self.name, old)
            text = text.replace(old, new, 1)
        return text


SCN = "scenario.toml"

BAD_INPUTS = [
    BadInput(
        "TOML syntax",
        replace=(("step = 0.01", "step = = 0.01"),),
        expect=(f"{SCN}:8:8: TOML syntax error: Invalid value",),
    ),
    BadInput(
        "TOML: unclosed table header",
        replace=(("[components.b]", "[components.b"),),
        expect=(f"{SCN}:14:", "TOML syntax error"),
    ),
    BadInput(
        "unknown section",
        replace=(("[simulation]", "[simulatoin]"),),
        expect=(SCN, "simulatoin: unknown key (expected: cases, components"),
    ),
    BadInput(
        "unknown [simulation] key",
        replace=(("stop_time = 0.1", "stoptime = 0.1"),),
        expect=(SCN, "simulation.stoptime: unknown key (expected: algorithm"),
    ),
    BadInput(
        "unknown key in a component",
        replace=(("parameters = { gain = 2.0 }", "params = { gain = 2.0 }"),),
        expect=(SCN, "components.a.params: unknown key (expected: fmu, parameters, step)"),
    ),
    BadInput(
        "[simulation] not a table",
        scenario='simulation = 5\n[components.a]\nfmu = "{probe}"\n',
        expect=(SCN, "simulation: must be a table, got 5"),
    ),
    BadInput(
        "events not a list",
        replace=(("record = [", "events = 3\nrecord = ["),),
        expect=(SCN, "events: must be a list, got 3"),
    ),
    BadInput(
        "unknown FMU name",
        replace=(('fmu = "{probe}"', 'fmu = "NoSuchFmu"'),),
        expect=(SCN, "component 'a'", "unknown FMU 'NoSuchFmu'"),
    ),
    BadInput(
        "FMU file missing",
        replace=(('fmu = "{probe}"', 'fmu = "missing.fmu"'),),
        expect=(SCN, "component 'a'", "missing.fmu does not exist"),
    ),
    BadInput(
        "corrupt .fmu (not a zip)",
        replace=(('fmu = "{probe}"', 'fmu = "corrupt.fmu"'),),
        files={"corrupt.fmu": b"this is not a zip archive\n" * 10},
        expect=(SCN, "component 'a'", "cannot read FMU", "corrupt.fmu"),
    ),
    BadInput(
        "corrupt .fmu (zip without modelDescription.xml)",
        replace=(('fmu = "{probe}"', 'fmu = "empty.fmu"'),),
        files={
            "empty.fmu": b"PK\x05\x06" + b"\x00" * 18  # an empty zip archive
        },
        expect=(SCN, "component 'a'", "cannot read FMU", "empty.fmu"),
    ),
    BadInput(
        "component name with a dot",
        replace=(("[components.b]", '[components."b.c"]'),),
        expect=(SCN, "instance name 'b.c' contains '.'"),
    ),
    BadInput(
        "connection without an arrow",
        replace=(('"a.angle -> b.angle_in"', '"a.angle b.angle_in"'),),
        expect=(SCN, "connection 'a.angle b.angle_in' must be"),
    ),
    BadInput(
        "connection: unknown instance",
        replace=(('"a.angle -> b.angle_in"', '"c.angle -> b.angle_in"'),),
        expect=(SCN, "connections[0] source 'c.angle'", "no component 'c'"),
    ),
    BadInput(
        "connection: unknown variable",
        replace=(('"a.angle -> b.angle_in"', '"a.angel -> b.angle_in"'),),
        expect=(SCN, "connection source 'a.angel'", "of instance 'a' has no variable 'angel'"),
    ),
    BadInput(
        "connection: two inputs",
        replace=(('"a.angle -> b.angle_in"', '"a.angle_in -> b.angle_in"'),),
        expect=(SCN, "a.angle_in -> b.angle_in", "a.angle_in is an input, not an output"),
    ),
    BadInput(
        "connection: two outputs",
        replace=(('"a.angle -> b.angle_in"', '"a.angle -> b.angle"'),),
        expect=(SCN, "a.angle -> b.angle", "b.angle is an output, not an input"),
    ),
    BadInput(
        "connection: type mismatch",  # Real -> Integer would lose values (Integer -> Real not)
        replace=(('"a.angle -> b.angle_in"', '"a.angle -> b.count_in"'),),
        expect=(SCN, "a.angle -> b.count_in", "type mismatch (real -> integer)", "lose values"),
    ),
    BadInput(
        "connection: unit mismatch",
        replace=(('"a.angle -> b.angle_in"', '"a.angle -> b.torque_in"'),),
        expect=(SCN, "a.angle -> b.torque_in", "unit mismatch (rad -> N.m)"),
    ),
    BadInput(
        "input driven twice",
        replace=(('"a.torque -> b.torque_in"', '"b.angle -> b.angle_in"'),),
        expect=(SCN, "input b.angle_in is driven twice (by a.angle and b.angle)"),
    ),
    BadInput(
        "required input left unconnected (warning)",
        replace=((', "a.angle -> b.needed", "b.angle -> a.needed"', ""),),
        code=0,
        expect=("warning", SCN, "inputs a.needed, b.needed are not connected and have no start"),
    ),
    BadInput(
        "start value for a connected input",
        replace=(
            (
                '[components.b]\nfmu = "{probe}"',
                '[components.b]\nfmu = "{probe}"\nparameters = { angle_in = 1.0 }',
            ),
        ),
        expect=(SCN, "b.angle_in is an input driven by a.angle"),
    ),
    BadInput(
        "component step not a multiple of the base step",
        replace=(
            ('[components.b]\nfmu = "{probe}"', '[components.b]\nfmu = "{probe}"\nstep = 0.015'),
        ),
        expect=(SCN, "components.b.step 0.015 s is not a whole multiple", "0.01 s"),
    ),
    BadInput(
        "component step below the base step",
        replace=(
            ('[components.b]\nfmu = "{probe}"', '[components.b]\nfmu = "{probe}"\nstep = 0.001'),
        ),
        expect=(SCN, "components.b.step 0.001 s is not a whole multiple"),
    ),
    BadInput(
        "run length not a multiple of the step",
        replace=(("stop_time = 0.1", "stop_time = 0.105"),),
        expect=(SCN, "stop_time - start_time = 0.105 s must be a whole number"),
    ),
    BadInput(
        "output interval not a multiple of the step",
        replace=(("step = 0.01", "step = 0.01\noutput_interval = 0.025"),),
        expect=(SCN, "simulation.output_interval 0.025 s must be a whole multiple"),
    ),
    BadInput(
        "stop before start",
        replace=(("stop_time = 0.1", "start_time = 1.0\nstop_time = 0.5"),),
        expect=(SCN, "stop_time (0.5) must be after start_time (1.0)"),
    ),
    BadInput(
        "zero step",
        replace=(("step = 0.01", "step = 0.0"),),
        expect=(SCN, "simulation.step: must be greater than 0"),
    ),
    BadInput(
        "non-finite step_timeout",
        replace=(("step = 0.01", "step = 0.01\nstep_timeout = inf"),),
        expect=(SCN, "simulation.step_timeout: must be a finite number"),
    ),
    BadInput(
        "parameter NaN",
        replace=(("gain = 2.0", "gain = nan"),),
        expect=(SCN, "parameter a.gain", "not finite"),
    ),
    BadInput(
        "parameter infinite",
        replace=(("gain = 2.0", "gain = -inf"),),
        expect=(SCN, "parameter a.gain", "not finite"),
    ),
    BadInput(
        "parameter above its declared max",
        replace=(("gain = 2.0", "gain = 11.0"),),
        expect=(SCN, "parameter a.gain: 11.0 is above the declared maximum 10.0"),
    ),
    BadInput(
        "parameter below its declared min",
        replace=(("gain = 2.0", "gain = -0.5"),),
        expect=(SCN, "parameter a.gain: -0.5 is below the declared minimum 0.0"),
    ),
    BadInput(
        "integer parameter out of range",
        replace=(("gain = 2.0", "level = 9"),),
        expect=(SCN, "parameter a.level: 9 is above the declared maximum 5"),
    ),
    BadInput(
        "parameter of the wrong type",
        replace=(("gain = 2.0", 'gain = "high"'),),
        expect=(SCN, "parameter a.gain: expected a number, got 'high'"),
    ),
    BadInput(
        "integer parameter given a float",
        replace=(("gain = 2.0", "level = 2.5"),),
        expect=(SCN, "parameter a.level: expected an integer, got 2.5"),
    ),
    BadInput(
        "unknown parameter",
        replace=(("gain = 2.0", "gian = 2.0"),),
        expect=(SCN, "parameter 'a.gian'", "has no variable 'gian'"),
    ),
    BadInput(
        "start value for an output",
        replace=(("gain = 2.0", "angle = 2.0"),),
        expect=(SCN, "parameter a.angle is an output"),
    ),
    BadInput(
        "event on an unknown variable",
        scenario=BASE + '[[events]]\ntime = 0.05\nset = { "b.nosuch" = 1.0 }\n',
        expect=(SCN, "event at t=0.05 'b.nosuch'", "has no variable 'nosuch'"),
    ),
    BadInput(
        "event before the start",
        scenario=BASE + '[[events]]\ntime = -1.0\nset = { "b.count_in" = 1 }\n',
        expect=(SCN, "events: the event at t=-1.0 s is outside the run"),
    ),
    BadInput(
        "event on a connected input",
        scenario=BASE + '[[events]]\ntime = 0.05\nset = { "b.angle_in" = 1.0 }\n',
        expect=(SCN, "b.angle_in is driven by a.angle"),
    ),
    BadInput(
        "recording an unknown variable",
        replace=(('record = ["a.angle", "b.angle"]', 'record = ["a.angle", "b.angel"]'),),
        expect=(SCN, "recorded variable 'b.angel'", "has no variable 'angel'"),
    ),
    BadInput(
        "metric on a column not recorded",
        scenario=BASE + '[[metrics]]\nname = "m"\nkind = "max"\nsignal = "b.torque"\n',
        expect=(SCN, "metrics[0].signal: 'b.torque' of metric 'm' is not recorded"),
    ),
    BadInput(
        "--set on an unknown variable",
        args=("--set", "a.gian=3"),
        expect=(SCN, "--set a.gian", "has no variable 'gian'"),
    ),
    BadInput(
        "--set on an unknown instance",
        args=("--set", "c.gain=3"),
        expect=("--set c.gain", "no component 'c'", SCN),
    ),
    BadInput(
        "--set out of range",
        args=("--set", "a.gain=100"),
        expect=(SCN, "--set a.gain: parameter a.gain: 100.0 is above the declared maximum"),
    ),
    BadInput(
        "--set without '='",
        args=("--set", "a.gain"),
        expect=("--set 'a.gain': expected instance.variable=value",),
    ),
    BadInput(
        "--set without an instance",
        args=("--set", "gain=3"),
        expect=("--set 'gain=3': the name must be written 'instance.variable'",),
    ),
    BadInput(
        "--stop-time before the start",
        args=("--stop-time", "-1"),
        expect=("--stop-time -1.0: must be a finite time after the start time 0.0",),
    ),
    BadInput(
        "--stop-time not a number",
        args=("--stop-time", "soon"),
        expect=("argument --stop-time: invalid float value: 'soon'",),
    ),
    BadInput(
        "--stop-time NaN",
        args=("--stop-time", "nan"),
        expect=("--stop-time nan: must be a finite time after the start time",),
    ),
    BadInput(
        "--out under a file",
        args=("--out", "{dir}/scenario.toml/out"),
        expect=("--out", "cannot write the output folder", "Not a directory"),
    ),
    BadInput(
        "scenario file missing",
        argv=("run", "{dir}/nothere.toml"),
        expect=("nothere.toml: no such scenario file",),
    ),
    BadInput(
        "scenario is a folder",
        argv=("run", "{dir}/folder.toml"),
        files={"folder.toml/x": b""},
        expect=("folder.toml: not a file (a scenario file is TOML text)",),
    ),
    BadInput(
        "scenario not UTF-8",
        argv=("run", "{dir}/latin1.toml"),
        files={"latin1.toml": "# caf\xe9\n".encode("latin-1")},
        expect=("latin1.toml: not a UTF-8 text file",),
    ),
    BadInput(
        "unsupported scenario format",
        argv=("run", "{dir}/scenario.json"),
        files={"scenario.json": b"{}"},
        expect=("scenario.json: unsupported scenario format '.json'",),
    ),
    BadInput(
        "unknown command",
        argv=("frobnicate",),
        expect=("invalid choice: 'frobnicate'",),
    ),
]


def run_bad_input(case: BadInput, fmus: dict[str, Path], folder: Path):
    """Write the case's files into folder and run it through the CLI (in this process)."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / SCN).write_text(case.text().replace("{probe}", str(fmus["RelProbe"])))
    for name, data in case.files.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_bytes(data)
    argv = case.argv if case.argv is not None else ("run", str(folder / SCN), *case.args)
    argv = [a.replace("{dir}", str(folder)) for a in argv]
    if "--out" in argv:
        return run_cli(argv, Path(argv[argv.index("--out") + 1]), add_out=False)
    if argv[0] != "run":
        return run_cli(argv, folder / "out", add_out=False)
    return run_cli(argv, folder / "out")


@pytest.fixture
def probe_fmus(fault_fmus: dict[str, Path]) -> dict[str, Path]:  # noqa: F811
    return fault_fmus


@pytest.mark.parametrize("case", BAD_INPUTS, ids=[c.name for c in BAD_INPUTS])
def test_bad_input_gets_one_line(case: BadInput, probe_fmus: dict[str, Path], tmp_path: Path):
    outcome = run_bad_input(case, probe_fmus, tmp_path)
    lines = outcome.stderr.strip().splitlines()
    assert outcome.code == case.code, outcome.stderr
    assert "Traceback" not in outcome.stderr
    assert len(lines) == 1, outcome.stderr
    prefix = "kneecosim: warning: " if case.code == 0 else "kneecosim: error: "
    assert lines[0].startswith(prefix), lines[0]
    for text in case.expect:
        assert text in lines[0], lines[0]
    if case.code != 0:
        assert not (outcome.out / "results.csv").exists()  # nothing ran


def test_the_good_base_scenario_runs(probe_fmus: dict[str, Path], tmp_path: Path) -> None:
    """The cases above break a scenario that is itself fine (so each failure is the edit's)."""
    outcome = run_bad_input(BadInput("base"), probe_fmus, tmp_path)
    assert outcome.code == 0, outcome.stderr
    assert outcome.stderr == ""
    assert outcome.summary["status"] == "ok"


def test_unexpected_exception_is_one_line_and_debug_shows_it(
    probe_fmus: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A bug (any exception the CLI does not expect) still prints one line, exit status 3;
    --debug adds the traceback."""
    from kneecosim.orchestration import runner

    def broken(*args, **kwargs):
        raise AttributeError("a bug in the runner")

    monkeypatch.setattr(runner, "run_scenario", broken)
    case = BadInput("bug")
    outcome = run_bad_input(case, probe_fmus, tmp_path)
    assert outcome.code == 3
    assert outcome.stderr.strip().splitlines() == [
        "kneecosim: internal error: AttributeError: a bug in the runner "
        "(rerun with --debug for the traceback)"
    ]
    debug = run_bad_input(BadInput("bug", args=("--debug",)), probe_fmus, tmp_path / "d")
    assert debug.code == 3
    assert "Traceback (most recent call last)" in debug.stderr
    assert "a bug in the runner" in debug.stderr
