"""What the perf benches share: a baseline commit's tree laid out as installed, whole-process
CPU time and peak memory of a command, and the header of an output file (date, commit, command,
load)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: package -> folder of the tree (pyproject's package-dir)
LAYOUT = {
    "kneecosim": "kneecosim",
    "kneecosim/models": "models",
    "kneecosim/fmus": "fmus",
    "kneecosim/orchestration": "orchestration",
    "kneecosim/data/scenarios": "scenarios",
    "kneecosim/data/sweeps": "sweeps",
}


def baseline_tree(rev: str, where: Path) -> Path:
    """``rev``'s files laid out as the wheel lays them out; the folder to put on PYTHONPATH."""
    src = where / "src"
    src.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], capture_output=True)
    archive.check_returncode()
    subprocess.run(["tar", "-x", "-C", str(src)], input=archive.stdout, check=True)
    pkg = where / "pkg"
    for package, folder in LAYOUT.items():
        shutil.copytree(src / folder, pkg / package, dirs_exist_ok=True)
    return pkg


def environments(rev: str, tmp: Path) -> dict[str, dict[str, str]]:
    """{"baseline": env running ``rev``'s tree, "this tree": env running the installed one};
    both run in an empty working folder (``python -m`` puts it first on sys.path)."""
    cwd = tmp / "cwd"
    cwd.mkdir(parents=True, exist_ok=True)
    ours = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    ours["KNEECOSIM_BENCH_CWD"] = str(cwd)
    base = {**ours, "PYTHONPATH": str(baseline_tree(rev, tmp / "baseline"))}
    return {"baseline": base, "this tree": ours}


def measure(argv: list[str], env: dict[str, str]) -> dict[str, float]:
    """Run ``argv``; its CPU seconds (user + system, with the children it waited for), wall
    seconds and peak resident memory (MB, the largest process of the tree)."""
    import time

    t0 = time.perf_counter()
    proc = subprocess.Popen(
        argv,
        env=env,
        cwd=env.get("KNEECOSIM_BENCH_CWD"),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
    code = os.waitstatus_to_exitcode(status)
    if code != 0:
        raise RuntimeError(f"{' '.join(argv)} exited {code}: {err[-800:]}")
    return {
        "cpu": usage.ru_utime + usage.ru_stime,
        "wall": wall,
        "rss_mb": usage.ru_maxrss / 1024,
    }


def kneecosim(*words: str) -> list[str]:
    return [sys.executable, "-m", "kneecosim.cli", *words]


def header(title: str, baseline: str, load0: tuple[float, ...], load1: tuple[float, ...]) -> list:
    """The first lines of a bench's table (bench/record.py heads the file with the date, the
    commit, the command and the versions)."""
    return [
        f"# {title}",
        "",
        f"Baseline: {baseline}. Load average {load0[0]:.2f} at the start and {load1[0]:.2f} at "
        "the end of the measurements (other processes share the machine: CPU time is the figure; "
        "wall times are under that load).",
        "",
    ]
