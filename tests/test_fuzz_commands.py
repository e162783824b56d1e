"""Random TOML, SSP and CSV documents fed to every command that reads a
file never give exit 3, a traceback, or a file written outside the output folder.

Each example runs in a fresh folder: inputs in ``in/``, ``--out`` under ``out/``, the working
directory ``cwd/`` and the temporary folder ``tmp/`` private to it. After the command, every
file that appeared outside ``out/`` (the inputs and the build folder aside) is a defect, and
``tmp/`` must be empty. The example counts are modest so the suite stays fast.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import shutil
import tempfile
import zipfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from kneecosim import cli

EXAMPLES = 15
SETTINGS = settings(
    max_examples=EXAMPLES,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)

# -- documents ------------------------------------------------------------------------------------
_words = st.sampled_from(
    [
        "simulation", "components", "connections", "record", "events", "metrics", "criteria",
        "plot", "cases", "sweep", "parameters", "figure", "name", "base", "fmu", "step",
        "stop_time", "start_time", "output_interval", "order", "algorithm", "set", "values",
        "samples", "seed", "kind", "signal", "knee", "phi0", "knee.phi0", "KneeJoint", "time",
        "../x", "/etc/passwd", "a,b", "", "isolation", "normal", "uniform", "relative_sd",
    ]
)  # fmt: skip
_scalars = st.one_of(
    st.booleans(),
    st.integers(-(2**63), 2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=10),
    _words,
)
_values = st.recursive(
    _scalars,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(_words, inner, max_size=4),
    max_leaves=20,
)
_documents = st.dictionaries(_words, _values, max_size=6)


def _key(key: str) -> str:
    return json.dumps(key)


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if value != value:
            return "nan"
        if value in (float("inf"), float("-inf")):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return "{" + ", ".join(f"{_key(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"


def toml_text(document: dict) -> str:
    """A TOML text of ``document``: scalars and arrays first, then one table per dict."""
    lines = [
        f"{_key(k)} = {_toml_value(v)}" for k, v in document.items() if not isinstance(v, dict)
    ]
    for key, value in document.items():
        if isinstance(value, dict):
            lines.append(f"[{_key(key)}]")
            lines += [f"{_key(k)} = {_toml_value(v)}" for k, v in value.items()]
    return "\n".join(lines) + "\n"


KNEE = """
record = ["knee.phi"]
[simulation]
stop_time = 0.01
step = 0.001
[components.knee]
fmu = "KneeJoint"
parameters = { phi0 = 0.3 }
[[metrics]]
name = "end"
kind = "final_value"
signal = "knee.phi"
"""


@st.composite
def tomls(draw) -> bytes:
    """Random TOML: generated documents, a valid scenario mutated, or raw bytes."""
    kind = draw(st.sampled_from(["generated", "mutated", "bytes"]))
    if kind == "generated":
        return toml_text(draw(_documents)).encode()
    if kind == "bytes":
        return draw(st.binary(max_size=200))
    text = KNEE
    for _ in range(draw(st.integers(1, 3))):
        i = draw(st.integers(0, len(text)))
        j = draw(st.integers(i, min(len(text), i + 6)))
        text = text[:i] + draw(st.text(max_size=5)) + text[j:]
    return text.encode("utf-8", "surrogatepass")


SSD_HEAD = (
    '<ssd:SystemStructureDescription version="1.0" name="{name}" '
    'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
    'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon">'
    '<ssd:System name="s"><ssd:Elements>'
    '<ssd:Component name="{comp}" source="{source}"/></ssd:Elements></ssd:System>'
    '<ssd:DefaultExperiment startTime="{start}" stopTime="{stop}"/>'
    '<ssd:Annotations><ssc:Annotation type="org.kneecosim.scenario">'
    '<kc:Scenario xmlns:kc="urn:kneecosim:ssp:1" format="json">{json}</kc:Scenario>'
    "</ssc:Annotation></ssd:Annotations></ssd:SystemStructureDescription>"
)
_xml_text = st.text(alphabet=st.characters(blacklist_categories=["Cs", "Cc"]), max_size=12)


@st.composite
def ssps(draw) -> dict[str, bytes]:
    """Members of a random SSP package (names included)."""
    ssd = SSD_HEAD.format(
        name=draw(st.sampled_from(["p", "../p", "", "a b"])),
        comp=draw(st.sampled_from(["leg", "a.b", "", "x,y"])),
        source=draw(
            st.sampled_from(["resources/leg.fmu", "/etc/passwd", "../../x.fmu", "file:///x", ""])
        ),
        start=draw(st.sampled_from(["0", "abc", "-1", "1e308", "nan"])),
        stop=draw(st.sampled_from(["0.01", "abc", "0", "inf"])),
        json=draw(st.sampled_from(["{}", "{", "[]", '{"simulation": 5}', '{"cases": [{}]}'])) + "",
    ).replace("&", "&amp;")
    if draw(st.booleans()):
        i = draw(st.integers(0, len(ssd)))
        ssd = ssd[:i] + draw(_xml_text) + ssd[i:]
    members = {"SystemStructure.ssd": ssd.encode()}
    if draw(st.booleans()):
        members["resources/leg.fmu"] = draw(st.binary(max_size=64))
    for name in draw(
        st.lists(st.sampled_from(["resources/x.ssv", "a/b.txt", "c.bin"]), max_size=2)
    ):
        members[name] = draw(st.binary(max_size=32))
    return members


_csv_cells = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-5, 5).map(str),
    st.sampled_from(["", "abc", "1e999", "-"]),
)


@st.composite
def csvs(draw) -> bytes:
    columns = draw(
        st.lists(
            st.sampled_from(["time", "phi", "phi_deg", "tau_e", "tau_h", "emg_1", "c_1", "x"]),
            min_size=0,
            max_size=5,
        )
    )
    rows = draw(
        st.lists(st.lists(_csv_cells, min_size=len(columns), max_size=len(columns)), max_size=30)
    )
    text = ",".join(columns) + "\n" + "".join(",".join(r) + "\n" for r in rows)
    return text.encode()


# -- running a command in a private folder ------------------------------------------------------
def _files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def build_dir(fmu_dir) -> Path:
    return fmu_dir


def run_command(argv_for, inputs: dict[str, bytes], build_dir: Path) -> None:
    """Write ``inputs`` into a fresh folder, run ``argv_for(folder)``, check the outcome."""
    root = Path(tempfile.mkdtemp(prefix="kneecosim_fuzz_"))
    try:
        (root / "in").mkdir()
        (root / "cwd").mkdir()
        (root / "tmp").mkdir()
        for name, data in inputs.items():
            (root / "in" / name).write_bytes(data)
        argv = argv_for(root)
        if "--build-dir" not in argv and argv[0] in ("run", "sweep", "export-ssp", "info"):
            argv += ["--build-dir", str(build_dir)]
        before = _files(root)
        stdout, stderr = io.StringIO(), io.StringIO()
        saved_tmp, saved_cwd = tempfile.tempdir, os.getcwd()
        tempfile.tempdir = str(root / "tmp")
        os.chdir(root / "cwd")
        try:
            with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
                code = cli.main(argv)
        finally:
            os.chdir(saved_cwd)
            tempfile.tempdir = saved_tmp
        err = stderr.getvalue()
        assert code in (0, 1, 2), (argv, code, err)
        assert "Traceback" not in err and "internal error" not in err, (argv, err)
        outside = {f for f in _files(root) - before if not f.startswith("out")}
        assert not outside, (argv, outside, err)
        assert not list((root / "tmp").iterdir()), (argv, list((root / "tmp").iterdir()))
    finally:
        shutil.rmtree(root, ignore_errors=True)


# -- every command that reads a file -----------------------------------------------------------
@SETTINGS
@given(document=tomls())
def test_run_toml(document, build_dir):
    run_command(
        lambda r: ["run", str(r / "in" / "s.toml"), "--out", str(r / "out"), "--quiet"],
        {"s.toml": document},
        build_dir,
    )


@SETTINGS
@given(members=ssps())
def test_run_ssp(members, build_dir):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    run_command(
        lambda r: ["run", str(r / "in" / "p.ssp"), "--out", str(r / "out"), "--quiet"],
        {"p.ssp": buf.getvalue()},
        build_dir,
    )


@SETTINGS
@given(document=tomls())
def test_run_params_file(document, build_dir):
    run_command(
        lambda r: [
            "run", str(r / "in" / "s.toml"), "--params", str(r / "in" / "p.toml"),
            "--out", str(r / "out"), "--quiet",
        ],
        {"s.toml": KNEE.encode(), "p.toml": document},
        build_dir,
    )  # fmt: skip


@SETTINGS
@given(sweep=tomls(), base=tomls())
def test_sweep(sweep, base, build_dir):
    run_command(
        lambda r: [
            "sweep", str(r / "in" / "sw.toml"), "--out", str(r / "out"), "--workers", "0",
            "--quiet",
        ],
        {"sw.toml": sweep, "base.toml": base},
        build_dir,
    )  # fmt: skip


@SETTINGS
@given(document=tomls())
def test_export_ssp(document, build_dir):
    run_command(
        lambda r: ["export-ssp", str(r / "in" / "s.toml"), "--out", str(r / "out" / "x.ssp")],
        {"s.toml": document},
        build_dir,
    )


@SETTINGS
@given(document=tomls())
def test_info(document, build_dir):
    run_command(lambda r: ["info", str(r / "in" / "s.toml")], {"s.toml": document}, build_dir)


@SETTINGS
@given(data=csvs(), which=st.sampled_from(["pendulum", "orthosis", "muscles"]))
def test_identify(data, which, build_dir):
    extra = ["--mass", "70", "--height", "1.75"] if which == "pendulum" else []
    run_command(
        lambda r: [
            "identify", which, str(r / "in" / "d.csv"), *extra, "--out", str(r / "out" / "p.toml"),
        ],
        {"d.csv": data},
        build_dir,
    )  # fmt: skip


def test_the_check_sees_a_file_written_outside_the_output_folder(build_dir):
    """The control: a command that writes beside its input (not under out/) is caught."""
    with pytest.raises(AssertionError):
        run_command(
            lambda r: ["export-ssp", str(r / "in" / "s.toml"), "--out", str(r / "in" / "x.ssp")],
            {"s.toml": KNEE.encode()},
            build_dir,
        )
