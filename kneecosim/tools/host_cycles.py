"""Run FMUs through other hosts, one new process per cycle (the host counts).

A cycle: load, instantiate, initialise, step 1 s at the FMU's DefaultExperiment step (Ts for a
sampled controller), terminate, free, exit. Hosts:

- ``c``: the minimal C host (``fmus/native/fmi2_host.c`` / ``fmi3_host.c``) started with an
  empty environment (``env -i``);
- ``fmpy``: ``fmpy.simulate_fmu`` in a fresh Python process;
- ``libcosim``: libcosimpy (the OSP C++ master) in a fresh Python process.

Every second cycle unpacks into a folder whose name has spaces and non-ASCII letters (libcosim
unpacks into its cache under ``$TMPDIR``, so its ``TMPDIR`` is that folder).
``tests/test_any_host.py`` runs a few cycles, ``bench/bench_hosts.py`` the full counts.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import fmpy

#: Folder name with spaces and non-ASCII letters (every second cycle).
AWKWARD = "dïr ñ Ünïcode"
HOSTS = ("c", "fmpy", "libcosim")

_FMPY = """
import sys, fmpy
fmu, unpack = sys.argv[1], sys.argv[2]
md = fmpy.read_model_description(fmu)
fmpy.extract(fmu, unpack)
step = float(md.defaultExperiment.stepSize)
result = fmpy.simulate_fmu(unpack, model_description=md, stop_time=1.0, output_interval=step)
assert abs(result["time"][-1] - 1.0) < 1e-9, result["time"][-1]
"""

_LIBCOSIM = """
import sys, fmpy
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimSlave import CosimLocalSlave
log_output_level(CosimLogLevel.WARNING)  # a failure shows the FMU's error, not libcosim's debug
fmu = sys.argv[1]
step = float(fmpy.read_model_description(fmu).defaultExperiment.stepSize)
execution = CosimExecution.from_step_size(step_size=round(step * 1e9))
assert execution.add_local_slave(CosimLocalSlave(fmu_path=fmu, instance_name="one")) == 0
assert execution.simulate_until(target_time=round(1e9)), "libcosim failed"
assert abs(execution.status().current_time * 1e-9 - 1.0) < 1e-6, execution.status().current_time
"""


@dataclass
class Tally:
    """Outcome of the cycles of one FMU in one host."""

    runs: int = 0
    ok: int = 0
    failures: list[str] = field(default_factory=list)

    def add(self, result: subprocess.CompletedProcess) -> None:
        self.runs += 1
        if result.returncode == 0:
            self.ok += 1
        else:
            lines = (result.stderr or result.stdout).strip().splitlines()
            self.failures.append(f"exit {result.returncode}: {lines[-1] if lines else ''}")


def default_step(fmu: Path) -> float:
    md = fmpy.read_model_description(str(fmu))
    return float(md.defaultExperiment.stepSize) if md.defaultExperiment else 1e-3


def cycle(
    host: str, fmu: Path, folder: Path, build_dir: Path | None
) -> subprocess.CompletedProcess:
    """One cycle of ``fmu`` in ``host`` (a new process), using ``folder`` for its files."""
    folder.mkdir(parents=True, exist_ok=True)
    if host == "c":
        from kneecosim.fmus.host_check import run_in_c_host

        unpack = folder / "unpacked"
        return run_in_c_host(fmu, 1.0, default_step(fmu), None, None, {}, build_dir, unpack)
    if host == "fmpy":
        args = [sys.executable, "-c", _FMPY, str(fmu), str(folder / "unpacked")]
    elif host == "libcosim":
        copy = folder / fmu.name
        shutil.copyfile(fmu, copy)
        args = [sys.executable, "-c", _LIBCOSIM, str(copy)]
        env = {**os.environ, "TMPDIR": str(folder)}  # libcosim's FMU cache: libcosim_<uuid>/
        return subprocess.run(args, capture_output=True, text=True, timeout=300, env=env)
    else:
        raise ValueError(f"unknown host '{host}' (known: {', '.join(HOSTS)})")
    return subprocess.run(args, capture_output=True, text=True, timeout=300)


def run_cycles(
    host: str, fmus: Iterable[Path], n: int, build_dir: Path | None = None, jobs: int = 1
) -> dict[str, Tally]:
    """``n`` cycles of each FMU in ``host``; half of them in the awkward folder. ``jobs``: how
    many cycles (each its own process and folder) run at the same time."""
    fmus = list(fmus)
    tallies = {fmu.stem: Tally() for fmu in fmus}
    if host == "c":  # compile each C host once, before cycles run side by side
        from kneecosim.fmus.host_check import host_executable

        for version in {fmpy.read_model_description(str(f)).fmiVersion for f in fmus}:
            host_executable(build_dir, version)
    with tempfile.TemporaryDirectory(prefix="kneecosim_cycles_") as tmp:

        def one(fmu: Path, k: int) -> subprocess.CompletedProcess:
            name = f"{AWKWARD} {fmu.stem} {k}" if k % 2 else f"plain {fmu.stem} {k}"
            folder = Path(tmp, name)
            try:
                return cycle(host, fmu, folder, build_dir)
            finally:
                shutil.rmtree(folder, ignore_errors=True)

        tasks = [(fmu, k) for fmu in fmus for k in range(n)]
        with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
            results = list(pool.map(lambda task: one(*task), tasks))
    for (fmu, _), result in zip(tasks, results, strict=True):
        tallies[fmu.stem].add(result)
    return tallies
