"""The Python API steps FMUs in a supervised child: an FMU that crashes or calls exit() gives a
failed Result and the caller goes on; the crash report names the instance in instantiate,
terminate and free too; the child dies with its parent; the API checks its arguments' types.
The caller here is a fresh interpreter (a script, as a user writes one), so a crash that got
through would end it before it prints its last line."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from test_crash_guard import _scenario, build_crash_fmu
from test_faults import CLI, scenario_text

import kneecosim
from kneecosim.errors import UsageError

TESTS = Path(__file__).resolve().parent


@pytest.fixture(scope="module")
def fmu(tmp_path_factory) -> Path:
    return build_crash_fmu(tmp_path_factory.mktemp("api_isolation_fmu"))


def script(body: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    code = "import json, sys\nimport kneecosim\n" + textwrap.dedent(body)
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout
    )


@pytest.mark.parametrize("status, cause", [(5, "SIGSEGV"), (7, "exit 0")])
def test_a_crashing_fmu_gives_a_failed_result_and_the_caller_goes_on(tmp_path, fmu, status, cause):
    path = _scenario(tmp_path, fmu, status)
    proc = script(
        f"""
        r = kneecosim.run({str(path)!r}, progress=False)
        print(json.dumps([r.status, r.summary.get("crash"), r.summary.get("failed_instance"),
                          len(r.data.get("time", []))]))
        print("the caller goes on")
        """
    )
    assert proc.returncode == 0, proc.stderr
    first, last = proc.stdout.strip().splitlines()
    assert last == "the caller goes on"
    assert json.loads(first)[:3] == ["failed", cause, "bad"]
    assert json.loads(first)[3] >= 5  # the rows recorded before the crash (0 to 0.04 s)


def test_an_in_process_run_is_the_documented_option(tmp_path, fmu):
    result = kneecosim.run(_scenario(tmp_path, fmu, 0), progress=False, isolate=False)
    assert result.ok and len(result.data["time"]) == 11


@pytest.mark.parametrize(
    "instance, call", [("boom_instantiate", "fmi2Instantiate"), ("boom_terminate", "fmi2Terminate"),
                       ("boom_free", "fmi2FreeInstance")],
)  # fmt: skip
def test_a_crash_in_instantiate_terminate_or_free_names_the_instance(tmp_path, fmu, instance, call):
    path = tmp_path / "s.toml"
    components = {"good": {"fmu": fmu}, instance: {"fmu": fmu}}
    path.write_text('record = ["good.y"]\n' + scenario_text(components))
    out = tmp_path / "out"
    proc = subprocess.run(
        [*CLI, "run", str(path), "--out", str(out), "--quiet"], capture_output=True, text=True
    )
    assert proc.returncode == 1, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["failed_instance"] == instance and call in summary["message"], summary
    result = kneecosim.run(path, progress=False)
    assert result.status == "failed" and result.summary["failed_instance"] == instance


def test_the_child_dies_with_its_parent(tmp_path, fmu):
    path = _scenario(tmp_path, fmu, 0, stop_time=2000.0, step=0.0001)
    out = tmp_path / "out"
    parent = subprocess.Popen([*CLI, "run", str(path), "--out", str(out), "--quiet"])
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (out / "results.csv").exists():
        time.sleep(0.05)
    children = Path(f"/proc/{parent.pid}/task/{parent.pid}/children").read_text().split()
    assert children, "the supervised child did not start"
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    child = int(children[0])
    for _ in range(200):
        try:
            os.kill(child, 0)
        except ProcessLookupError:
            break
        time.sleep(0.05)
    else:
        os.kill(child, signal.SIGKILL)
        pytest.fail("the child outlived its parent")
    # its lock died with it: the folder is free again
    from kneecosim.orchestration.outputs.run_folder import lock_output_folder, release_output_folder

    lock_output_folder(out)
    release_output_folder(out)


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda p: kneecosim.run(p, stop_time=True), "stop_time: expected a number"),
        (
            lambda p: kneecosim.run(p, output_variables="good.y"),
            "output_variables: expected a list",
        ),
        (lambda p: kneecosim.run(p, stepping="bogus"), "stepping: expected 'auto'"),
        (lambda p: kneecosim.run(p, set=["good.y"]), "set: expected a mapping"),
        (lambda p: kneecosim.run(3), "scenario: expected a name"),
        (lambda p: kneecosim.build("KneeJoint"), "names: expected a list of FMU names"),
    ],
)
def test_api_arguments_of_the_wrong_type_raise_usage_error(tmp_path, fmu, call, message):
    with pytest.raises(UsageError, match=message):
        call(_scenario(tmp_path, fmu, 0))
