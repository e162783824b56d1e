"""``kneecosim doctor``: the exact run-time settings a non-Python host needs on this machine.

A pythonfmu FMU is a small C++ library that embeds Python: it calls ``Py_Initialize`` in the host
process, imports its entry module from ``resources/`` and from there numpy, scipy, daqp and
control. On Linux the library is *not* linked against libpython (pythonfmu >= 0.6.3 leaves the
``Py*`` symbols undefined, to be resolved from the process), so a host that is not itself Python
(OpenModelica, Simulink, a C program, FMUChecker) must preload libpython, and the embedded
interpreter must find its standard library and the site-packages holding the dependencies:

    LD_PRELOAD=<libpython>  PYTHONHOME=<prefix>  PYTHONPATH=<site-packages...>

This command prints those values for the Python running it, checks that a fresh interpreter with
exactly these settings imports the dependencies, and (with a C compiler) runs a built FMU in a
minimal C host (``fmus/native/fmi2_host.c``), with the settings for the pythonfmu KneeJoint and
with no Python at all for the native KneeJointC.
"""

from __future__ import annotations

import argparse
import ctypes
import hashlib
import importlib.util
import os
import platform
import shlex
import subprocess
import sys
import sysconfig
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: What the kneecosim FMUs import at run time (kneecosim itself is bundled in each FMU).
RUNTIME_PACKAGES = ("numpy", "scipy", "daqp", "control")
HOST_SOURCE = Path(__file__).resolve().parent.parent / "fmus" / "native" / "fmi2_host.c"


@dataclass
class RuntimeSettings:
    executable: str
    version: str
    libpython: str | None  # None: this Python has no shared libpython
    pythonhome: str
    pythonpath: list[str]
    missing: list[str] = field(default_factory=list)  # runtime packages not installed

    def environment(self) -> dict[str, str]:
        """The variables to set in the host's environment."""
        env = {"PYTHONHOME": self.pythonhome, "PYTHONPATH": os.pathsep.join(self.pythonpath)}
        if self.libpython and platform.system() == "Linux":
            env["LD_PRELOAD"] = self.libpython
        return env

    def shell_lines(self) -> list[str]:
        return [f"export {k}={shlex.quote(v)}" for k, v in self.environment().items()]


def find_libpython() -> str | None:
    """The shared libpython of the running interpreter (the file a host must preload)."""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        return None
    libdir = Path(sysconfig.get_config_var("LIBDIR") or "")
    for name in (sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY")):
        if name and (libdir / name).is_file():
            return str((libdir / name).resolve())
    return None


def _package_root(name: str) -> str | None:
    spec = importlib.util.find_spec(name)
    if spec is None or not spec.origin:
        return None
    origin = Path(spec.origin)
    top = origin.parent.parent if origin.name == "__init__.py" else origin.parent
    return str(top.resolve())


def runtime_settings() -> RuntimeSettings:
    roots: list[str] = []
    missing: list[str] = []
    for name in RUNTIME_PACKAGES:
        root = _package_root(name)
        if root is None:
            missing.append(name)
        elif root not in roots:
            roots.append(root)
    return RuntimeSettings(
        executable=sys.executable,
        version=platform.python_version(),
        libpython=find_libpython(),
        pythonhome=sys.base_prefix,
        pythonpath=roots,
        missing=missing,
    )


def check_imports(settings: RuntimeSettings) -> tuple[bool, str]:
    """Import the runtime packages in a fresh interpreter that sees only the printed settings."""
    env = {"PATH": os.defpath, **settings.environment()}
    env.pop("LD_PRELOAD", None)  # the interpreter is linked to libpython already
    code = (
        "import importlib, sys\n"
        f"names = {list(RUNTIME_PACKAGES)!r}\n"
        "mods = [importlib.import_module(n) for n in names]\n"
        "print(' '.join(f'{n} {getattr(m, \"__version__\", \"?\")}' for n, m in zip(names, mods)))"
    )
    result = subprocess.run(
        [settings.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    if result.returncode != 0:
        lines = (result.stderr or result.stdout).strip().splitlines()
        return False, lines[-1] if lines else f"exit status {result.returncode}"
    return True, result.stdout.strip()


def check_libpython(settings: RuntimeSettings) -> tuple[bool, str]:
    if settings.libpython is None:
        return False, (
            "this Python has no shared libpython (built without --enable-shared): a non-Python "
            "host cannot load pythonfmu FMUs with it; use a Python that ships libpython"
        )
    try:
        lib = ctypes.CDLL(settings.libpython)
        lib.Py_Initialize  # noqa: B018 - the symbol lookup is the check
    except (OSError, AttributeError) as exc:
        return False, f"{settings.libpython}: {exc}"
    return True, f"{settings.libpython} exports Py_Initialize"


# -- a minimal C host ----------------------------------------------------------------------------
def host_executable(build_dir: Path | None = None) -> Path:
    """Compile fmus/native/fmi2_host.c (once per source version) and return the executable."""
    from kneecosim.fmus.build import default_build_dir
    from kneecosim.fmus.native_fmu import NativeBuildError, find_compiler, fmi_headers_dir

    cc = find_compiler()
    if cc is None:
        raise NativeBuildError("no C compiler found (set $CC, or install cc/gcc/clang)")
    digest = hashlib.sha256(HOST_SOURCE.read_bytes()).hexdigest()[:12]
    exe = Path(build_dir or default_build_dir()) / f"fmi2_host-{digest}"
    if not exe.exists():
        exe.parent.mkdir(parents=True, exist_ok=True)
        tmp = exe.with_name(exe.name + f".{os.getpid()}.tmp")
        cmd = [cc, "-std=c99", "-O1", f"-I{fmi_headers_dir()}", "-o", str(tmp), str(HOST_SOURCE)]
        result = subprocess.run([*cmd, "-ldl"], capture_output=True, text=True)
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
) -> subprocess.CompletedProcess:
    """Run an FMI 2.0 CS FMU in the C host; ``env`` replaces the environment entirely."""
    import fmpy

    md = fmpy.read_model_description(str(fmu))
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    from kneecosim.orchestration.safe_archive import extract_archive

    unzipdir = str(extract_archive(fmu, prefix="kneecosim_doctor_"))
    args = [
        str(host_executable(build_dir)),
        unzipdir,
        md.coSimulation.modelIdentifier,
        md.guid,
        repr(float(stop)),
        repr(float(step)),
    ]
    for name, value in (set_values or {}).items():
        args += ["set", str(vrs[name]), repr(float(value))]
    for name in outputs or []:
        args += ["out", str(vrs[name])]
    try:
        return subprocess.run(
            args, env=env if env is not None else {}, capture_output=True, text=True, timeout=120
        )
    finally:
        import shutil

        shutil.rmtree(unzipdir, ignore_errors=True)


def check_host_run(fmu_name: str, env: dict[str, str], build_dir: Path | None) -> tuple[bool, str]:
    from kneecosim.fmus.build import build_fmu

    fmu = build_fmu(fmu_name, build_dir)
    result = run_in_c_host(fmu, 0.1, 0.001, {"tau_disturbance": 1.0}, ["phi"], env, build_dir)
    if result.returncode != 0:
        lines = (result.stderr or result.stdout).strip().splitlines()
        return False, lines[-1] if lines else f"exit status {result.returncode}"
    last = result.stdout.strip().splitlines()[-1].split(",")
    return True, f"ran 100 steps, phi(0.1 s) = {float(last[1]):.6f} rad"


# -- command line --------------------------------------------------------------------------------
def _report(ok: bool, label: str, detail: str) -> bool:
    print(f"  [{'ok' if ok else 'FAIL'}] {label}: {detail}")
    return ok


def _cmd_doctor(args: argparse.Namespace) -> int:
    s = runtime_settings()
    print("Run-time settings for hosts that are not Python (OpenModelica, Simulink, C programs):")
    print(f"  Python executable : {s.executable} ({s.version})")
    print(f"  libpython         : {s.libpython or '(none: static Python)'}")
    print(
        f"  sysconfig         : LDLIBRARY={sysconfig.get_config_var('LDLIBRARY')} "
        f"LIBDIR={sysconfig.get_config_var('LIBDIR')}"
    )
    print(f"  PYTHONHOME        : {s.pythonhome}")
    print(f"  PYTHONPATH        : {os.pathsep.join(s.pythonpath)}")
    print("\nSet these in the environment the host is started from (bash):")
    for line in s.shell_lines():
        print(f"  {line}")
    if platform.system() == "Linux":
        print("  # then start the host from that shell, e.g.  OMEdit &   or   matlab &")
    print("\nChecks:")
    ok = True
    good, detail = check_libpython(s)
    ok &= _report(good, "libpython", detail)
    if s.missing:
        ok &= _report(False, "packages", f"not installed here: {', '.join(s.missing)}")
    good, detail = check_imports(s)
    ok &= _report(good, "imports with these settings", detail)
    if not args.no_host:
        from kneecosim.fmus.native_fmu import NativeBuildError, find_compiler

        if find_compiler() is None:
            _report(False, "C compiler", "none found: KneeJointC cannot be built (optional)")
        else:
            try:
                good, detail = check_host_run("KneeJoint", s.environment(), args.build_dir)
                ok &= _report(good, "KneeJoint (pythonfmu) in a C host with these settings", detail)
                good, detail = check_host_run("KneeJointC", {}, args.build_dir)
                ok &= _report(good, "KneeJointC (native) in a C host, empty environment", detail)
            except NativeBuildError as exc:
                ok &= _report(False, "C host", str(exc).splitlines()[0])
    print("\nkneecosim doctor: " + ("all checks passed" if ok else "some checks FAILED"))
    return 0 if ok else 1


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "doctor",
        help="print the run-time settings non-Python hosts need for these FMUs, and check them",
    )
    p.add_argument("--no-host", action="store_true", help="skip running FMUs in the minimal C host")
    p.add_argument("--build-dir", type=Path, default=None, help="where the FMUs are built")
    p.set_defaults(func=_cmd_doctor)
