"""Build kneecosim's wheel, install it into a new venv and run commands from an empty folder.

Shared by ``tests/test_wheel.py`` (a venv that sees the system's packages, so nothing big is
downloaded) and ``bench/wheel_acceptance.py`` (a venv with nothing in it: every dependency comes
from PyPI, as on a user's machine).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
import venv
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


@dataclass
class Step:
    """One command run in the installed environment."""

    command: list[str]
    returncode: int
    seconds: float
    stdout: str
    stderr: str

    def check(self) -> Step:
        if self.returncode != 0:
            raise AssertionError(
                f"{' '.join(self.command)} exited {self.returncode}\n"
                f"stdout:\n{self.stdout[-3000:]}\nstderr:\n{self.stderr[-3000:]}"
            )
        return self


def run(command: list[str], cwd: Path, env: dict[str, str] | None = None, timeout=1800) -> Step:
    t0 = time.perf_counter()
    proc = subprocess.run(
        command, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout, check=False
    )
    return Step(command, proc.returncode, time.perf_counter() - t0, proc.stdout, proc.stderr)


def build_wheel(dist: Path) -> Path:
    """``pip wheel --no-deps`` of the repository into ``dist`` (build isolation: the build
    backend pyproject names is fetched into a throw-away environment)."""
    dist.mkdir(parents=True, exist_ok=True)
    run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dist), str(REPO)],
        cwd=dist).check()  # fmt: skip
    wheels = sorted(dist.glob("kneecosim-*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0]


def make_venv(where: Path, system_site_packages: bool) -> Path:
    """A new venv; returns its ``bin`` folder."""
    venv.EnvBuilder(with_pip=True, system_site_packages=system_site_packages).create(where)
    return where / "bin"


def clean_env(bin_dir: Path, fmu_dir: Path) -> dict[str, str]:
    """The environment of a user who has only this venv: its bin first, no PYTHONPATH, no
    editable checkout on the path; FMUs built into ``fmu_dir``."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
    env["PATH"] = f"{bin_dir}{os.pathsep}{env.get('PATH', '')}"
    env["VIRTUAL_ENV"] = str(bin_dir.parent)
    env["KNEECOSIM_FMU_DIR"] = str(fmu_dir)
    env["MPLBACKEND"] = "Agg"
    return env
