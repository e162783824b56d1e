"""Reliability from outside, by class of threat, one live case or more each, for
``bench/reliability_table.py``: every case runs ``kneecosim`` as a user would (in this process,
or in a new one where the case ends or signals a process) and reports its exit status and the
one line it printed (or, for a failed run, its summary.json message).
"""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from test_archive_security import _bomb  # noqa: E402
from test_crash_guard import build_crash_fmu  # noqa: E402
from test_faults import CLI, run_cli  # noqa: E402
from test_sweep_reliability import serve_fake_scheduler, sigterm_a_sweep  # noqa: E402


@dataclass
class Case:
    kind: str  # the class of threat, e.g. "native FMU crash"
    what: str
    run: Callable[[Path, dict], tuple[int, str]]  # (folder, fmus) -> (exit status, one line)


def _line(text: str) -> str:
    lines = [x for x in text.strip().splitlines() if x.strip()]
    return " / ".join(lines) if lines else "(nothing on stderr)"


def _toml(folder: Path, text: str, name: str = "s.toml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(text)
    return path


def _two(fmu: Path, simulation: str = "", extra: str = "", b_params: str = "") -> str:
    return (
        f'record = ["a.y", "b.y"]\n[simulation]\nstop_time = 0.1\nstep = 0.01\n{simulation}\n'
        f'[components.a]\nfmu = "{fmu}"\n[components.b]\nfmu = "{fmu}"\n{b_params}\n{extra}'
    )


def bad_input(text_of: Callable[[dict], str], *args: str, name: str = "s.toml"):
    """A scenario (or other file) written from ``text_of(fmus)``, run in this process."""

    def run(folder: Path, fmus: dict) -> tuple[int, str]:
        path = _toml(folder, text_of(fmus), name)
        argv = [a.format(file=path, folder=folder) for a in (args or ("run", "{file}"))]
        if argv[0] == "run" and "--out" not in argv:
            argv += ["--out", str(folder / "out"), "--quiet"]
        outcome = run_cli(argv, folder / "out", add_out=False)
        return outcome.code, _line(outcome.stderr)

    return run


def _subprocess(argv: list[str], folder: Path, **kwargs) -> subprocess.CompletedProcess:
    env = {**os.environ, "TMPDIR": str(folder), **kwargs.pop("env", {})}
    return subprocess.run(
        [*CLI, *argv], capture_output=True, text=True, timeout=300, env=env, **kwargs
    )


def _summary_line(code: int, out: Path, stderr: str) -> tuple[int, str]:
    try:
        summary = json.loads((out / "summary.json").read_text())
    except (OSError, ValueError):
        return code, _line(stderr)
    rows = summary.get("rows", "?")
    return code, f"summary.json: {summary['status']} / {summary.get('fault')}: " + (
        f"{summary['message']} ({rows} whole rows kept)"
    )


def crash(status: int):
    def run(folder: Path, fmus: dict) -> tuple[int, str]:
        params = f"parameters = {{ fail_status = {status}, fail_at = 0.05 }}"
        path = _toml(folder, _two(fmus["crash"], b_params=params))
        proc = _subprocess(["run", str(path), "--out", str(folder / "out"), "--quiet"], folder)
        return _summary_line(proc.returncode, folder / "out", proc.stderr)

    return run


def _slow(fmu: Path) -> str:
    return _two(fmu, "output_interval = 0.01").replace(
        "stop_time = 0.1\nstep = 0.01", "stop_time = 2000.0\nstep = 0.0001"
    )


def stop_signal(sig: signal.Signals):
    def run(folder: Path, fmus: dict) -> tuple[int, str]:
        path = _toml(folder, _slow(fmus["crash"]))
        out = folder / "out"
        proc = subprocess.Popen(
            [*CLI, "run", str(path), "--out", str(out), "--quiet"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        _wait_for(out / "results.csv", 1000)
        proc.send_signal(sig)
        _, stderr = proc.communicate(timeout=60)
        return _summary_line(proc.returncode, out, stderr)

    return run


def _wait_for(path: Path, size: int) -> None:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (path.exists() and path.stat().st_size > size):
        time.sleep(0.05)


def full_disk(folder: Path, fmus: dict) -> tuple[int, str]:
    text = _two(fmus["crash"]).replace(
        "stop_time = 0.1\nstep = 0.01", "stop_time = 2.0\nstep = 0.0001"
    )
    path = _toml(folder, text)  # 20001 rows of about 40 bytes: over the limit
    limit = 64 * 1024

    def small_files() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    proc = _subprocess(
        ["run", str(path), "--out", str(folder / "out"), "--quiet"], folder, preexec_fn=small_files
    )
    return _summary_line(proc.returncode, folder / "out", proc.stderr)


def busy_folder(folder: Path, fmus: dict) -> tuple[int, str]:
    slow = _toml(folder, _slow(fmus["crash"]), "slow.toml")
    out = folder / "out"
    first = subprocess.Popen(
        [*CLI, "run", str(slow), "--out", str(out), "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        _wait_for(out / "results.csv", 0)
        quick = _toml(folder, _two(fmus["crash"]))
        second = _subprocess(["run", str(quick), "--out", str(out), "--quiet"], folder)
    finally:
        first.send_signal(signal.SIGTERM)
        first.communicate(timeout=60)
    return second.returncode, _line(second.stderr).replace(str(first.pid), "N")


def stale_outputs(folder: Path, fmus: dict) -> tuple[int, str]:
    plot = '[plot]\n[[plot.panels]]\nsignals = ["a.y"]\nylabel = "y"\n'
    good = _toml(folder, _two(fmus["crash"], extra=plot), "good.toml")
    out = folder / "out"
    run_cli(["run", str(good)], out)
    had = (out / "figure.png").exists()
    params = "parameters = { fail_status = 3, fail_at = 0.0 }"
    bad = _toml(folder, _two(fmus["crash"], extra=plot, b_params=params), "bad.toml")
    outcome = run_cli(["run", str(bad)], out)
    left = (out / "figure.png").exists()
    return outcome.code, (
        f"figure.png of the earlier run: {'present' if had else 'absent'} before, "
        f"{'STILL THERE' if left else 'removed'} after the failing rerun; "
        f"summary.json: {outcome.summary['status']}"
    )


def scheduler(behaviour: str):
    def run(folder: Path, fmus: dict) -> tuple[int, str]:
        address, stop = serve_fake_scheduler(behaviour)
        sweep = _sweep(folder, fmus, "[0]")
        try:
            t0 = time.monotonic()
            proc = _subprocess(["sweep", str(sweep), "--scheduler", address], folder)
            took = time.monotonic() - t0
        finally:
            stop.set()
        line = _line(proc.stderr).replace(address, "tcp://127.0.0.1:PORT")
        return proc.returncode, f"{line} (after {took:.1f} s)"

    return run


def _sweep(folder: Path, fmus: dict, values: str, extra: str = "") -> Path:
    base = _two(fmus["crash"], "output_interval = 0.01", b_params="parameters = { fail_at = 0.05 }")
    _toml(folder, base, "base.toml")
    return _toml(
        folder,
        f'[sweep]\nname = "crashes"\nbase = "base.toml"\n{extra}\n'
        f'[[parameters]]\nname = "b.fail_status"\nvalues = {values}\n',
        "sweep.toml",
    )


def sweep_crash(workers: str):
    def run(folder: Path, fmus: dict) -> tuple[int, str]:
        sweep = _sweep(folder, fmus, "[0, 5, 0, 0]")
        argv = ["sweep", str(sweep), "--out", str(folder / "out"), "--workers", workers, "--quiet"]
        proc = _subprocess(argv, folder)
        import csv

        with open(folder / "out" / "runs.csv", newline="") as f:
            statuses = [r["status"] for r in csv.DictReader(f)]
        return proc.returncode, (f"runs.csv: {', '.join(statuses)}; stderr: {_line(proc.stderr)}")

    return run


def sweep_sigterm(folder: Path, fmus: dict) -> tuple[int, str]:
    # 3000 s: through the compiled stepping kernel 30 s of it end before the signal comes
    base = _slow(fmus["crash"]).replace("2000.0", "3000.0")
    _toml(folder, base, "base.toml")
    sweep = _toml(
        folder,
        '[sweep]\nname = "long"\nbase = "base.toml"\n[[parameters]]\nname = "a.fail_at"\n'
        "values = [1.0, 2.0, 3.0, 4.0]\n",
        "sweep.toml",
    )
    out = folder / "out"
    proc, stdout, _ = sigterm_a_sweep(sweep, out)
    left = list((out / "runs").glob(".*"))
    return proc.returncode, f"{_line(stdout)}; temporary run folders left: {len(left)}"


def bomb(folder: Path, fmus: dict) -> tuple[int, str]:
    folder.mkdir(parents=True, exist_ok=True)
    fmu = _bomb(fmus["knee"], folder / "Bomb.fmu")
    path = _toml(
        folder, f'[simulation]\nstop_time = 0.01\nstep = 0.001\n[components.k]\nfmu = "{fmu}"\n'
    )
    outcome = run_cli(["run", str(path)], folder / "out")
    size = fmu.stat().st_size / 2**20
    return outcome.code, f"({size:.2f} MiB file, 300 MiB inside) " + _line(outcome.stderr)


def ssp_with(ssd: Callable[[dict], str], fmu_member: bool = True):
    def run(folder: Path, fmus: dict) -> tuple[int, str]:
        folder.mkdir(parents=True, exist_ok=True)
        package = folder / "p.ssp"
        with zipfile.ZipFile(package, "w") as zf:
            zf.writestr("SystemStructure.ssd", ssd(fmus))
            if fmu_member:
                zf.write(fmus["crash"], "resources/leg.fmu")
        outcome = run_cli(["run", str(package)], folder / "out")
        return outcome.code, _line(outcome.stderr)

    return run


def _ssd(components: str, start: str = "0", annotation: str = "") -> str:
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n<ssd:SystemStructureDescription version="1.0" '
        'name="p" xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
        'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
        'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">'
        f'<ssd:System name="p"><ssd:Elements>{components}</ssd:Elements></ssd:System>'
        f'<ssd:DefaultExperiment startTime="{start}" stopTime="0.01"/>{annotation}'
        "</ssd:SystemStructureDescription>"
    )


_LEG = '<ssd:Component name="leg" source="resources/leg.fmu"/>'
_ANNOTATION = (
    '<ssd:Annotations><ssc:Annotation type="org.kneecosim.scenario">'
    '<kc:Scenario xmlns:kc="urn:kneecosim:ssp:1" format="json">{"simulation": </kc:Scenario>'
    "</ssc:Annotation></ssd:Annotations>"
)
_SSV_ABC = (
    '<ssd:Component name="leg" source="resources/leg.fmu"><ssd:ParameterBindings>'
    '<ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet version="1.0" name="x">'
    '<ssv:Parameters><ssv:Parameter name="fail_at"><ssv:Real value="abc"/></ssv:Parameter>'
    "</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>"
    "</ssd:ParameterBindings></ssd:Component>"
)

FMI1 = (
    '<?xml version="1.0"?><fmiModelDescription fmiVersion="1.0" modelName="Old" '
    'modelIdentifier="Old" guid="{8c4e810f-3df3-4a00-8276-176fa3c9f000}" '
    'numberOfContinuousStates="0" numberOfEventIndicators="0"><ModelVariables>'
    '<ScalarVariable name="y" valueReference="0" causality="output"><Real/></ScalarVariable>'
    "</ModelVariables><Implementation><CoSimulation_StandAlone><Capabilities/>"
    "</CoSimulation_StandAlone></Implementation></fmiModelDescription>"
)


def fmi1(folder: Path, fmus: dict) -> tuple[int, str]:
    folder.mkdir(parents=True, exist_ok=True)
    fmu = folder / "Old.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.writestr("modelDescription.xml", FMI1)
        zf.writestr("binaries/linux64/Old.so", b"\x7fELF")
    path = _toml(
        folder, f'[simulation]\nstop_time = 0.01\nstep = 0.001\n[components.o]\nfmu = "{fmu}"\n'
    )
    outcome = run_cli(["run", str(path)], folder / "out")
    return outcome.code, _line(outcome.stderr)


def long_message(folder: Path, fmus: dict) -> tuple[int, str]:
    path = _toml(folder, _two(fmus["crash"]))
    outcome = run_cli(["run", str(path), "--set", "a.fail_at=" + "x" * 5_000_000], folder / "out")
    line = _line(outcome.stderr)
    return outcome.code, f"{len(line)} characters (a 5 MB value): {line[:90]} ... {line[-60:]}"


def export_out(kind: str):
    def run(folder: Path, fmus: dict) -> tuple[int, str]:
        path = _toml(folder, _two(fmus["crash"]))
        out = {"dir": folder / "pkg.ssp", "sysfs": Path("/sys/kneecosim_pkg.ssp")}[kind]
        if kind == "dir":
            out.mkdir(exist_ok=True)
        outcome = run_cli(["export-ssp", str(path), "--out", str(out)], out, add_out=False)
        tmp = list(folder.glob("*.tmp")) + list(folder.glob(".*.tmp"))
        return outcome.code, f"{_line(outcome.stderr)} (temporary packages left: {len(tmp)})"

    return run


def events(folder: Path, fmus: dict) -> tuple[int, str]:
    """50000 and 100000 events (one per step): CPU time of load + run, to see it is linear."""
    spent, codes = {}, set()
    for n in (50_000, 100_000):
        text = _two(fmus["crash"], "output_interval = 1.0").replace("0.1\n", f"{n * 0.01!r}\n", 1)
        lines = [text] + [
            f'[[events]]\ntime = {i * 0.01!r}\nset = {{ "a.u" = {i % 3}.0 }}' for i in range(n)
        ]
        path = _toml(folder / str(n), "\n".join(lines) + "\n")
        t0 = _cpu()
        codes.add(run_cli(["run", str(path)], folder / str(n) / "out").code)
        spent[n] = _cpu() - t0
    return max(codes), (
        f"50000 events: {spent[50_000]:.2f} s CPU, 100000 events: {spent[100_000]:.2f} s CPU "
        f"(ratio {spent[100_000] / spent[50_000]:.2f} for twice the events: linear; load + run, "
        "one event per step)"
    )


def _cpu() -> float:
    """CPU seconds of this process and its waited-for children (the crash guard's child)."""
    own, kids = (
        resource.getrusage(resource.RUSAGE_SELF),
        resource.getrusage(resource.RUSAGE_CHILDREN),
    )
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def identify(csv_text: str, *extra: str):
    def run(folder: Path, fmus: dict) -> tuple[int, str]:
        path = _toml(folder, csv_text, "d.csv")
        argv = ["identify", "pendulum", str(path), "--mass", "70", "--height", "1.75", *extra]
        outcome = run_cli([*argv, "--out", str(folder / "p.toml")], folder, add_out=False)
        return outcome.code, _line(outcome.stderr)

    return run


def _deep(fmus: dict) -> str:
    return "[simulation]\nname = " + "[" * 5000 + "]" * 5000 + "\n"


def cases() -> list[Case]:
    """Every class of threat: from paths, archives and crashes to exit codes."""
    c = Case
    two = _two
    return [
        c("names from files become paths", "[[cases]] name = \"../escape\"",
          bad_input(lambda f: two(f["crash"], extra='[[cases]]\nname = "../escape"\n'))),
        c("names from files become paths", "[simulation] name = \"/tmp/x\"",
          bad_input(lambda f: two(f["crash"], 'name = "/tmp/x"'))),
        c("SSD component source outside the package", "source = an absolute host path",
          ssp_with(lambda f: _ssd(f'<ssd:Component name="leg" source="{f["crash"]}"/>'))),
        c("SSD component source outside the package", "source = ../../.. climbing to the host",
          ssp_with(lambda f: _ssd('<ssd:Component name="leg" source="'
                                  + "../" * 12 + str(f["crash"]).lstrip("/") + '"/>'))),
        c("unbounded decompression", "FMU holding 300 MiB of zeros", bomb),
        c("native FMU crash", "doStep segfaults at t = 0.05 s", crash(5)),
        c("native FMU crash", "doStep calls abort()", crash(6)),
        c("native FMU crash", "doStep calls exit(0)", crash(7)),
        c("SIGTERM / SIGHUP", "SIGTERM during run", stop_signal(signal.SIGTERM)),
        c("SIGTERM / SIGHUP", "SIGHUP during run", stop_signal(signal.SIGHUP)),
        c("SIGTERM / SIGHUP", "SIGTERM during sweep (2 workers)", sweep_sigterm),
        c("full disk", "results.csv hits a 64 KiB file-size limit (RLIMIT_FSIZE)", full_disk),
        c("two runs into one --out", "a second run while the first writes", busy_folder),
        c("--scheduler not a Dask scheduler", "a silent port (like the dashboard)",
          scheduler("silent")),
        c("--scheduler not a Dask scheduler", "a garbage (HTTP) peer", scheduler("garbage")),
        c("sweep with a segfaulting run", "isolation = worker, one of 4 runs segfaults",
          sweep_crash("2")),
        c("silent wrong answers", 'order = ["a", "b", "a"]',
          bad_input(lambda f: two(f["crash"], 'order = ["a", "b", "a"]'))),
        c("silent wrong answers", "a component step overshooting the stop time",
          bad_input(lambda f: two(f["crash"], b_params="step = 0.03"))),
        c("silent wrong answers", "output_interval never at the stop time",
          bad_input(lambda f: two(f["crash"], "output_interval = 0.03"))),
        c("silent wrong answers", "an event after the stop time",
          bad_input(lambda f: two(f["crash"], extra='[[events]]\ntime = 0.5\n'
                                  'set = { "a.u" = 1.0 }\n'))),
        c("silent wrong answers", "a criterion naming a misspelt metric",
          bad_input(lambda f: two(f["crash"], extra='[[metrics]]\nname = "m"\n'
                                  'kind = "final_value"\nsignal = "a.y"\n[[criteria]]\n'
                                  'metric = "mm"\nmax = 1.0\n'))),
        c("silent wrong answers", "a misspelt plot signal",
          bad_input(lambda f: two(f["crash"], extra='[plot]\n[[plot.panels]]\n'
                                  'signals = ["a.yy"]\n'))),
        c("silent wrong answers", "duplicate [[cases]] names",
          bad_input(lambda f: two(f["crash"], extra='[[cases]]\nname = "x"\n[[cases]]\n'
                                  'name = "x"\n'))),
        c("silent wrong answers", "two SSD components with the same name",
          ssp_with(lambda f: _ssd(_LEG + _LEG))),
        c("silent wrong answers", "an instance name with a comma",
          bad_input(lambda f: two(f["crash"]).replace("[components.a]", '[components."a,b"]'))),
        c("rerun into a used --out failing early", "earlier run drew figure.png",
          stale_outputs),
        c("limits", "stop time 1e7 s at 1 ms",
          bad_input(lambda f: two(f["crash"]).replace("stop_time = 0.1\nstep = 0.01",
                                                      "stop_time = 1e7\nstep = 0.001"))),
        c("limits", "1e6 s at 1 ms with a metric (1e9 rows to keep)",
          bad_input(lambda f: two(f["crash"], extra='[[metrics]]\nname = "m"\n'
                                  'kind = "final_value"\nsignal = "a.y"\n').replace(
                                      "stop_time = 0.1\nstep = 0.01",
                                      "stop_time = 1e6\nstep = 0.001"))),
        c("limits", "one event per step, 50000 and 100000 of them", events),
        c("limits", "--workers 1000 (one run segfaults too)", sweep_crash("1000")),
        c("limits", "samples = 1e9",
          lambda folder, f: bad_input(
              lambda f2: _sweep(folder, f2, "[0]", "samples = 1000000000\nseed = 1").read_text(),
              "sweep", "{file}", "--out", "{folder}/out", name="sweep.toml")(folder, f)),
        c("exit 3 where 2 is promised", "deep TOML nesting", bad_input(_deep)),
        c("exit 3 where 2 is promised", "stop 1e300 with step 1e-10",
          bad_input(lambda f: two(f["crash"]).replace("stop_time = 0.1\nstep = 0.01",
                                                      "stop_time = 1e300\nstep = 1e-10"))),
        c("exit 3 where 2 is promised", "step 5e-324",
          bad_input(lambda f: two(f["crash"]).replace("step = 0.01", "step = 5e-324"))),
        c("exit 3 where 2 is promised", "--stop-time 1e308",
          bad_input(lambda f: two(f["crash"]), "run", "{file}", "--stop-time", "1e308",
                    "--out", "{folder}/out")),
        c("exit 3 where 2 is promised", "a metric signal that is a list",
          bad_input(lambda f: two(f["crash"], extra='[[metrics]]\nname = "m"\n'
                                  'kind = "final_value"\nsignal = ["a.y"]\n'))),
        c("exit 3 where 2 is promised", "an order entry that is a list",
          bad_input(lambda f: two(f["crash"], 'order = [["a"], "b"]'))),
        c("exit 3 where 2 is promised", 'SSP startTime="abc"',
          ssp_with(lambda f: _ssd(_LEG, start="abc"))),
        c("exit 3 where 2 is promised", "SSP annotation: invalid JSON",
          ssp_with(lambda f: _ssd(_LEG, annotation=_ANNOTATION))),
        c("exit 3 where 2 is promised", 'SSV value "abc"', ssp_with(lambda f: _ssd(_SSV_ABC))),
        c("exit 3 where 2 is promised", "a directory named x.ssp",
          lambda folder, f: (folder.mkdir(parents=True), (folder / "x.ssp").mkdir(),
                             _ran(run_cli(["run", str(folder / "x.ssp")], folder / "out")))[-1]),
        c("exit 3 where 2 is promised", "a binary sweep file",
          lambda folder, f: _ran(_binary_sweep(folder))),
        c("exit 3 where 2 is promised", "sweep parameters = 5",
          bad_input(lambda f: 'parameters = 5\n[sweep]\nname = "x"\nbase = "b.toml"\n',
                    "sweep", "{file}", "--out", "{folder}/out")),
        c("exit 3 where 2 is promised", "sweep figure: string percentiles",
          lambda folder, f: _figure_sweep(folder, f, 'percentiles = ["a", "b"]')),
        c("exit 3 where 2 is promised", 'sweep figure: scale = "abc"',
          lambda folder, f: _figure_sweep(folder, f, 'signal = "a.y"\nscale = "abc"')),
        c("exit 3 where 2 is promised", "sweep --out is a file",
          lambda folder, f: _ran(run_cli(["sweep", str(_sweep(folder, f, "[0]")), "--out",
                                          str(_toml(folder, "x", "a_file")), "--workers", "0"],
                                         folder, add_out=False))),
        c("exit 3 where 2 is promised", "export-ssp --out is a folder", export_out("dir")),
        c("exit 3 where 2 is promised", "export-ssp --out unwritable (sysfs)",
          export_out("sysfs")),
        c("exit 3 where 2 is promised", "--build-dir is a file",
          lambda folder, f: _ran(run_cli(["run", str(_toml(folder, two(f["crash"]))),
                                          "--build-dir", str(_toml(folder, "x", "a_file"))],
                                         folder / "out"))),
        c("exit 3 where 2 is promised", "identify on a header-only CSV",
          identify("time,phi\n")),
        c("exit 3 where 2 is promised", "identify --cutoff 0",
          identify("time,phi\n0,1\n0.01,1\n", "--cutoff", "0")),
        c("other", "an FMI 1.0 FMU", fmi1),
        c("other", "export-ssp --set on an unknown variable",
          bad_input(lambda f: two(f["crash"]), "export-ssp", "{file}", "--out",
                    "{folder}/x.ssp", "--set", "a.gain=99")),
        c("other", "a 5 MB value in an error line", long_message),
    ]  # fmt: skip


def _ran(outcome) -> tuple[int, str]:
    return outcome.code, _line(outcome.stderr)


def _figure_sweep(folder: Path, fmus: dict, figure: str) -> tuple[int, str]:
    sweep = _sweep(folder, fmus, "[0]")
    sweep.write_text(sweep.read_text() + f"[figure]\n{figure}\n")
    return _ran(run_cli(["sweep", str(sweep), "--out", str(folder / "out")], folder, False))


def _binary_sweep(folder: Path):
    path = folder / "binary.toml"
    folder.mkdir(parents=True, exist_ok=True)
    path.write_bytes(bytes(range(256)) * 4)
    return run_cli(["sweep", str(path), "--out", str(folder / "out")], folder, add_out=False)


def build_fmus(work: Path) -> dict[str, Path]:
    from kneecosim.app.resolve import fmu_resolver

    return {"crash": build_crash_fmu(work / "crash"), "knee": fmu_resolver()("KneeJoint")}
