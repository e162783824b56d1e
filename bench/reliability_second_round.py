"""Reliability from outside, second round: the output folder, crash isolation in the API, checks
before the first step, exit codes, sweeps that respect cases; one live case or more per class,
for ``bench/reliability_table.py``. Each case is also a test (tests/test_out_folder.py,
test_api_isolation.py, test_checks_before_run.py, test_promised_exits.py, test_sweep.py)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from reliability_outside import Case, _line, _subprocess, _toml, _two, bad_input

from kneecosim.orchestration.outputs.run_folder import lock_output_folder

CASES = '[[cases]]\nname = "a"\n[[cases]]\nname = "b"\n'


def _run(folder: Path, path: Path, out: Path, *extra: str) -> tuple[int, str]:
    proc = _subprocess(["run", str(path), "--out", str(out), "--quiet", *extra], folder)
    return proc.returncode, _line(proc.stderr)


def link_inside(entry: str):
    """A link at ``entry`` inside --out pointing outside it."""

    def run(folder: Path, fmus: dict) -> tuple[int, str]:
        victim = folder / "victim.txt"
        victim.write_text("precious\n")
        out = folder / "out"
        (out / "b").mkdir(parents=True)
        (out / entry).symlink_to(folder if entry == "a" else victim)
        code, line = _run(folder, _toml(folder, _two(fmus["crash"], extra=CASES)), out)
        kept = "victim kept" if victim.read_text() == "precious\n" else "VICTIM CHANGED"
        return code, f"{line} ({kept})"

    return run


def users_files(folder: Path, fmus: dict) -> tuple[int, str]:
    path = _toml(folder, _two(fmus["crash"], extra=CASES))
    out = folder / "out"
    _run(folder, path, out)
    (out / "notes").mkdir()
    (out / "notes" / "summary.json").write_text("{}\n")
    (out / "a" / "mine.txt").write_text("mine\n")
    code, _ = _run(folder, path, out)
    kept = [p for p in ("notes/summary.json", "a/mine.txt") if (out / p).is_file()]
    return code, f"rerun kept the user's {', '.join(kept)}"


def bad_set_rerun(folder: Path, fmus: dict) -> tuple[int, str]:
    path = _toml(folder, _two(fmus["crash"], extra=CASES))
    out = folder / "out"
    _run(folder, path, out)
    before = (out / "a" / "results.csv").read_bytes()
    code, line = _run(folder, path, out, "--set", "a.fail_stauts=1")
    same = (out / "a" / "results.csv").read_bytes() == before
    return code, f"{line} ({'earlier results kept' if same else 'EARLIER RESULTS LOST'})"


def nested_lock(held: str, target: str):
    def run(folder: Path, fmus: dict) -> tuple[int, str]:
        code = (
            "import sys, time; from pathlib import Path\n"
            "from kneecosim.orchestration.outputs.run_folder import lock_output_folder\n"
            "lock_output_folder(Path(sys.argv[1])); print('held', flush=True); time.sleep(60)\n"
        )
        (folder / held).mkdir(parents=True)
        holder = subprocess.Popen(
            [sys.executable, "-c", code, str(folder / held)], stdout=subprocess.PIPE, text=True
        )
        try:
            holder.stdout.readline()
            path = _toml(folder, _two(fmus["crash"], extra=CASES))
            status, line = _run(folder, path, folder / target)
        finally:
            holder.kill()
            holder.wait()
        return status, line.replace(str(holder.pid), "N")

    return run


def api_crash(status: int):
    """kneecosim.run in a script; the script's last line shows whether the caller went on."""

    def run(folder: Path, fmus: dict) -> tuple[int, str]:
        params = f"parameters = {{ fail_status = {status}, fail_at = 0.05 }}"
        path = _toml(folder, _two(fmus["crash"], b_params=params))
        script = (
            "import kneecosim\n"
            f"r = kneecosim.run({str(path)!r}, progress=False)\n"
            "print(r.status, '/', r.summary['message'], '/ the caller goes on')\n"
        )
        proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
        return proc.returncode, _line(proc.stdout or proc.stderr)

    return run


def life_cycle_crash(instance: str):
    def run(folder: Path, fmus: dict) -> tuple[int, str]:
        text = _two(fmus["crash"]).replace("[components.b]", f"[components.{instance}]")
        text = text.replace('"b.y"', f'"{instance}.y"')
        out = folder / "out"
        code, line = _run(folder, _toml(folder, text), out)
        try:
            return code, json.loads((out / "summary.json").read_text())["message"]
        except (OSError, ValueError):
            return code, f"no summary.json; {line}"

    return run


def orphan(folder: Path, fmus: dict) -> tuple[int, str]:
    import os
    import signal
    import time

    slow = _two(fmus["crash"]).replace(
        "stop_time = 0.1\nstep = 0.01", "stop_time = 2000.0\nstep = 0.0001"
    )
    out = folder / "out"
    parent = subprocess.Popen(
        [sys.executable, "-m", "kneecosim.cli", "run", str(_toml(folder, slow)), "--out", str(out)]
    )
    while not (out / "results.csv").exists():
        time.sleep(0.05)
    child = int(Path(f"/proc/{parent.pid}/task/{parent.pid}/children").read_text().split()[0])
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    for _ in range(200):
        try:
            os.kill(child, 0)
        except ProcessLookupError:
            lock_output_folder(out)  # free again
            return 0, "kill -9 of kneecosim: its child ended with it, the --out lock is free"
        time.sleep(0.05)
    os.kill(child, signal.SIGKILL)
    return 1, "the child outlived its parent"


def _cli(*argv: str):
    def run(folder: Path, fmus: dict) -> tuple[int, str]:
        proc = _subprocess([a.format(folder=folder) for a in argv], folder)
        return proc.returncode, _line(proc.stderr)

    return run


def export_itself(folder: Path, fmus: dict) -> tuple[int, str]:
    path = _toml(folder, _two(fmus["crash"]))
    package = folder / "s.ssp"
    _subprocess(["export-ssp", str(path), "--out", str(package)], folder)
    before = package.read_bytes()
    proc = _subprocess(["export-ssp", str(package)], folder)
    kept = "input kept" if package.read_bytes() == before else "INPUT OVERWRITTEN"
    return proc.returncode, f"{_line(proc.stderr)} ({kept})"


LATE = "start_time = 1e15\nstop_time = 1000000000000001.0"
EVENT = '[[events]]\ntime = {t}\nset = {{ "a.fail_at" = 9.0 }}\n'


def cases() -> list[Case]:
    c = Case
    two = _two
    return [
        c("1 links inside --out", "a .kneecosim.lock link", link_inside(".kneecosim.lock")),
        c("1 links inside --out", "a case folder that is a link", link_inside("a")),
        c("1 links inside --out", "b/summary.json a link", link_inside("b/summary.json")),
        c(
            "2 clearing an earlier run",
            "a user's notes/summary.json, a file in a case folder",
            users_files,
        ),
        c("2 clearing an earlier run", "a rerun with a misspelt --set", bad_set_rerun),
        c(
            "3 the lock covers the tree",
            "a run into D/a while D is locked",
            nested_lock("D", "D/a"),
        ),
        c(
            "3 the lock covers the tree",
            "a run into D while D/a is locked",
            nested_lock("D/a", "D"),
        ),
        c("4 FMUs in the caller's process", "kneecosim.run, doStep segfaults", api_crash(5)),
        c("4 FMUs in the caller's process", "kneecosim.run, doStep calls exit(0)", api_crash(7)),
        c("5 crash-guard gaps", "fmi2Instantiate segfaults", life_cycle_crash("boom_instantiate")),
        c("5 crash-guard gaps", "fmi2Terminate segfaults", life_cycle_crash("boom_terminate")),
        c("5 crash-guard gaps", "fmi2FreeInstance segfaults", life_cycle_crash("boom_free")),
        c("5 crash-guard gaps", "kill -9 of kneecosim", orphan),
        c(
            "6 metric windows",
            "fes_step --stop-time 1",
            _cli("run", "fes_step", "--stop-time", "1", "--out", "{folder}/out"),
        ),
        c(
            "7 exit 3 where 2 is promised",
            "doctor on a folder",
            _cli("doctor", "{folder}", "--no-host"),
        ),
        c(
            "7 exit 3 where 2 is promised",
            "--set beyond a float",
            bad_input(
                lambda f: two(f["crash"]), "run", "{file}", "--set", "a.fail_at=1" + "0" * 400
            ),
        ),
        c(
            "7 exit 3 where 2 is promised",
            "a plot scale = 1e308",
            bad_input(
                lambda f: two(
                    f["crash"], extra='[[plot.panels]]\nsignals = ["a.y"]\nscale = 1e308\n'
                )
            ),
        ),
        c(
            "9 criteria case selectors",
            'cases = ["alpah"]',
            bad_input(
                lambda f: two(
                    f["crash"],
                    extra='[[cases]]\nname = "alpha"\n[[metrics]]\nname = "m"\n'
                    'kind = "max"\nsignal = "a.y"\n[[criteria]]\nmetric = "m"\nmax = 1.0\n'
                    'cases = ["alpah"]\n',
                )
            ),
        ),
        c(
            "10 case names",
            'a case named "summary.json"',
            bad_input(lambda f: two(f["crash"], extra='[[cases]]\nname = "summary.json"\n')),
        ),
        c(
            "10 case names",
            "NFC and NFD spellings of one name",
            bad_input(
                lambda f: two(
                    f["crash"],
                    extra='[[cases]]\nname = "caf\u00e9"\n[[cases]]\nname = "cafe\u0301"\n',
                )
            ),
        ),
        c(
            "11 bad input writes files",
            "sweep --scheduler foo",
            _cli("sweep", "fes_patients", "--scheduler", "foo", "--out", "{folder}/out"),
        ),
        c(
            "12 export-ssp overwrites",
            "export-ssp X.ssp (its default --out is its input)",
            export_itself,
        ),
        c(
            "14 identify instance names",
            "--instance knee --instance knee",
            _cli(
                "identify",
                "pendulum",
                "{folder}/d.csv",
                "--mass",
                "70",
                "--height",
                "1.75",
                "--instance",
                "knee",
                "--instance",
                "knee",
            ),
        ),
        c(
            "16 silent numeric problems",
            "an event off the step grid",
            bad_input(lambda f: two(f["crash"], extra=EVENT.format(t=0.055))),
        ),
        c(
            "16 silent numeric problems",
            "two events setting one variable at one time",
            bad_input(lambda f: two(f["crash"], extra=EVENT.format(t=0.05) * 2)),
        ),
        c(
            "16 silent numeric problems",
            "an event at the stop time",
            bad_input(lambda f: two(f["crash"], extra=EVENT.format(t=0.1))),
        ),
        c(
            "16 silent numeric problems",
            "start_time = 1e15",
            bad_input(lambda f: two(f["crash"]).replace("stop_time = 0.1", LATE)),
        ),
    ]
