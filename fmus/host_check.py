"""Checks behind ``kneecosim doctor``: does an FMU run in a host that is not Python?

A kneecosim Python FMU carries its own loader (``fmus/native/pyfmu_*.c``): it records which
Python built it (``resources/kneecosim_loader.txt``: libpython, prefix, site directories) and
loads that Python itself, so on the building machine a C host needs no setting at all. On
another machine, or to use another Python, the host's environment can say:

    KNEECOSIM_LIBPYTHON=<libpython>  KNEECOSIM_PYTHONHOME=<prefix>  KNEECOSIM_PYTHONPATH=<dirs>

The command (``kneecosim.app.doctor``) prints what the FMU recorded (or, without an FMU, what
this Python would record), checks the library, imports the run-time packages in a fresh
interpreter with exactly those settings and (with a C compiler) runs the FMU in a minimal C host
(``fmus/native/fmi2_host.c`` / ``fmi3_host.c``) started with an EMPTY environment.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import re
import shlex
import shutil
import subprocess
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path

from kneecosim.fmus.python_fmu import CONFIG_NAME, RUNTIME_PACKAGES, python_settings

HOSTS = {"2.0": "fmi2_host.c", "3.0": "fmi3_host.c"}
#: A line the C hosts print for a message the FMU logged with status Error or Fatal.
_LOGGED_ERROR = re.compile(r"\[[^|\]]*\|[34]\|[^\]]*\] (.*)")


@dataclass
class RuntimeSettings:
    """The Python an FMU loads: what ``resources/kneecosim_loader.txt`` records."""

    libpython: str | None
    pythonhome: str
    pythonpath: list[str]
    version: str = ""

    def environment(self) -> dict[str, str]:
        """The variables that make an FMU load this Python instead of the recorded one."""
        return {
            "KNEECOSIM_LIBPYTHON": self.libpython or "",
            "KNEECOSIM_PYTHONHOME": self.pythonhome,
            "KNEECOSIM_PYTHONPATH": os.pathsep.join(self.pythonpath),
        }

    def shell_lines(self) -> list[str]:
        """The environment as ``export NAME=value`` lines for a POSIX shell."""
        return [f"export {k}={shlex.quote(v)}" for k, v in self.environment().items()]


def runtime_settings() -> RuntimeSettings:
    """What this Python records in the FMUs it builds."""
    s = python_settings()
    return RuntimeSettings(s["library"] or None, s["home"], list(s["paths"]), s["version"])


def recorded_settings(fmu: Path) -> RuntimeSettings:
    """What a built FMU recorded (KeyError if it is not a kneecosim Python FMU)."""
    with zipfile.ZipFile(fmu) as zf:
        try:
            text = zf.read(f"resources/{CONFIG_NAME}").decode("utf-8")
        except KeyError:
            raise KeyError(
                f"{fmu}: not a kneecosim Python FMU (no resources/{CONFIG_NAME})"
            ) from None
    values: dict[str, list[str]] = {}
    for line in text.splitlines():
        if "=" in line and not line.startswith("#"):
            key, value = line.split("=", 1)
            values.setdefault(key, []).append(value)
    return RuntimeSettings(
        values.get("library", [""])[0] or None,
        values.get("home", [""])[0],
        values.get("path", []),
        values.get("version", [""])[0],
    )


def python_of(settings: RuntimeSettings) -> str | None:
    """The python executable of a prefix (for the import check)."""
    for name in (f"python{settings.version}", "python3"):
        exe = Path(settings.pythonhome, "bin", name)
        if settings.version and exe.is_file():
            return str(exe)
    return sys.executable if Path(sys.base_prefix) == Path(settings.pythonhome) else None


def check_imports(settings: RuntimeSettings) -> tuple[bool, str]:
    """Import the run-time packages in a fresh interpreter that sees only these settings."""
    exe = python_of(settings)
    if exe is None:
        return False, f"no python{settings.version} executable under {settings.pythonhome}"
    code = (
        "import importlib, site, sys\n"
        f"for p in {settings.pythonpath!r}: site.addsitedir(p)\n"
        f"names = {list(RUNTIME_PACKAGES)!r}\n"
        "mods = [importlib.import_module(n) for n in names]\n"
        "print(' '.join(f'{n} {getattr(m, \"__version__\", \"?\")}' for n, m in zip(names, mods)))"
    )
    env = {"PATH": os.defpath}
    result = subprocess.run(
        [exe, "-I", "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    if result.returncode != 0:
        lines = (result.stderr or result.stdout).strip().splitlines()
        return False, lines[-1] if lines else f"exit status {result.returncode}"
    return True, result.stdout.strip()


def check_libpython(settings: RuntimeSettings) -> tuple[bool, str]:
    """Whether this Python's shared libpython loads and exports ``Py_InitializeEx``.

    Parameters
    ----------
    settings : RuntimeSettings
        The Python an FMU is to load.

    Returns
    -------
    tuple of (bool, str)
        Whether a non-Python host can start this Python, and the reason in one line.
    """
    if settings.libpython is None:
        return False, (
            "this Python has no shared libpython (built without --enable-shared): a non-Python "
            "host cannot load it; build the FMUs with a Python that ships libpython"
        )
    try:
        lib = ctypes.CDLL(settings.libpython)
        lib.Py_InitializeEx  # noqa: B018 - the symbol lookup is the check
    except (OSError, AttributeError) as exc:
        return False, f"{settings.libpython}: {exc}"
    return True, f"{settings.libpython} exports Py_InitializeEx"


# -- minimal C hosts -----------------------------------------------------------------------------
def host_executable(build_dir: Path | None = None, fmi_version: str = "2.0") -> Path:
    """Compile fmus/native/fmi2_host.c or fmi3_host.c (once per source version)."""
    import importlib.resources

    from kneecosim.fmus.build import default_build_dir
    from kneecosim.fmus.native_fmu import NativeBuildError, find_compiler, fmi_headers_dir

    cc = find_compiler()
    if cc is None:
        raise NativeBuildError("no C compiler found (set $CC, or install cc/gcc/clang)")
    version = "3.0" if str(fmi_version).startswith("3") else "2.0"
    source = importlib.resources.files("kneecosim.fmus.native").joinpath(HOSTS[version])
    text = source.read_bytes()
    digest = hashlib.sha256(text).hexdigest()[:12]
    exe = Path(build_dir or default_build_dir()) / f"fmi{version[0]}_host-{digest}"
    if not exe.exists():
        exe.parent.mkdir(parents=True, exist_ok=True)
        tmp = exe.with_name(exe.name + f".{os.getpid()}.tmp")
        src = exe.with_name(exe.name + f".{os.getpid()}.c")
        src.write_bytes(text)
        cmd = [cc, "-std=c99", "-O1", f"-I{fmi_headers_dir()}", "-o", str(tmp), str(src)]
        result = subprocess.run([*cmd, "-ldl"], capture_output=True, text=True)
        src.unlink()
        if result.returncode != 0:
            raise NativeBuildError(f"cannot compile the C host: {result.stderr.strip()}")
        tmp.replace(exe)
    return exe


def run_in_c_host(
    fmu: Path,
    stop: float,
    step: float,
    set_values: dict[str, float] | None = None,
    outputs: list[str] | None = None,
    env: dict[str, str] | None = None,
    build_dir: Path | None = None,
    unpack_to: Path | None = None,
    instances: int = 1,
) -> subprocess.CompletedProcess:
    """Run an FMI 2.0 or 3.0 CS FMU in the C host; ``env`` replaces the environment entirely
    (default: empty). ``unpack_to``: the folder to extract into (default: a temporary one)."""

    import fmpy

    md = fmpy.read_model_description(str(fmu))
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    from kneecosim.orchestration.guard.safe_archive import extract_archive

    if unpack_to is not None:
        Path(unpack_to).mkdir(parents=True, exist_ok=True)
    folder = extract_archive(fmu, unpack_to, prefix="kneecosim_doctor_")
    version = "3.0" if md.fmiVersion.startswith("3") else "2.0"
    token = md.instantiationToken if version == "3.0" else md.guid
    args = [str(host_executable(build_dir, version)), str(folder)]
    args += [md.coSimulation.modelIdentifier, token, repr(float(stop)), repr(float(step))]
    if instances != 1:
        args += ["instances", str(instances)]
    for name, value in (set_values or {}).items():
        args += ["set", str(vrs[name]), repr(float(value))]
    for name in outputs or []:
        args += ["out", str(vrs[name])]
    try:
        return subprocess.run(
            args, env=env if env is not None else {}, capture_output=True, text=True, timeout=300
        )
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def check_host_run(fmu: Path, env: dict[str, str], build_dir: Path | None) -> tuple[bool, str]:
    """One run of 0.1 s in the C host; the first output's last value as the detail."""
    import fmpy

    md = fmpy.read_model_description(str(fmu))
    outputs = [
        v.name
        for v in md.modelVariables
        if v.causality == "output" and v.type in ("Real", "Float64")
    ][:1]
    step = float(md.defaultExperiment.stepSize) if md.defaultExperiment else 1e-3
    result = run_in_c_host(fmu, max(0.1, step), step, None, outputs, env, build_dir)
    if result.returncode != 0:
        lines = (result.stderr or result.stdout).strip().splitlines()
        # the FMU's own logged error says why (the host's last line only says which call failed)
        logged = [m.group(1) for m in map(_LOGGED_ERROR.match, lines) if m]
        return False, (logged or lines or [f"exit status {result.returncode}"])[-1]
    last = result.stdout.strip().splitlines()[-1].split(",")
    shown = f", {outputs[0]} = {float(last[1]):.6g}" if outputs else ""
    return True, f"ran to t = {float(last[0]):.3g} s{shown}"
