"""Building and loading the compiled stepping kernel (see :mod:`.step_kernel`).

``native/step_kernel.c`` ships as package data; it is compiled with the system C compiler into
the build folder once per source and flags (``step_kernel-<hash>.so``, by content hash), never
into the package or the repository. The ctypes structures here mirror its ``kc_component`` and
``kc_plan`` (``kc_sizes`` checks the layout when the library is loaded).
"""

from __future__ import annotations

import ctypes
import hashlib
import importlib.resources
import os
import shutil
import subprocess
from functools import lru_cache
from pathlib import Path
from typing import Any

SOURCE = "step_kernel.c"
CFLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-fPIC", "-shared")
KC_SET, KC_DO_STEP, KC_GET, KC_NON_FINITE, KC_TERMINATE = 1, 2, 3, 4, 5
KC_DONE, KC_FAULT = 0, 1


class KernelUnavailable(RuntimeError):
    """The kernel cannot be built here (no C compiler, or it fails)."""


class KernelComponent(ctypes.Structure):
    _fields_ = [
        ("handle", ctypes.c_void_p),
        ("set_real", ctypes.c_void_p),
        ("get_real", ctypes.c_void_p),
        ("do_step", ctypes.c_void_p),
        ("fmi3", ctypes.c_int64),
        ("multiple", ctypes.c_int64),
        ("h", ctypes.c_double),
        ("index", ctypes.c_double),
        ("n_in", ctypes.c_int64),
        ("in_vrs", ctypes.c_void_p),
        ("in_values", ctypes.c_void_p),
        ("in_sources", ctypes.c_void_p),
        ("n_out", ctypes.c_int64),
        ("out_vrs", ctypes.c_void_p),
        ("out_values", ctypes.c_void_p),
        ("spent", ctypes.c_double),
        ("overruns", ctypes.c_int64),
    ]


class KernelPlan(ctypes.Structure):
    _fields_ = [
        ("n_comp", ctypes.c_int64),
        ("comps", ctypes.c_void_p),
        ("jacobi", ctypes.c_int64),
        ("start", ctypes.c_double),
        ("base", ctypes.c_double),
        ("every", ctypes.c_int64),
        ("n_rec", ctypes.c_int64),
        ("rec", ctypes.c_void_p),
        ("rows", ctypes.c_void_p),
        ("row_capacity", ctypes.c_int64),
        ("n_rows", ctypes.c_int64),
        ("where", ctypes.c_void_p),
        ("in_master", ctypes.c_double),
        ("timed", ctypes.c_int64),
        ("k", ctypes.c_int64),
        ("fail_comp", ctypes.c_int64),
        ("fail_call", ctypes.c_int64),
        ("fail_status", ctypes.c_int64),
        ("period_ns", ctypes.c_int64),
        ("t0_ns", ctypes.c_int64),
        ("k0", ctypes.c_int64),
        ("late_us", ctypes.c_void_p),
        ("n_late", ctypes.c_int64),
        ("misses", ctypes.c_int64),
    ]


# -- building ------------------------------------------------------------------------------------
def kernel_source() -> bytes:
    return (
        importlib.resources.files("kneecosim.orchestration.master.native")
        .joinpath(SOURCE)
        .read_bytes()
    )


def build_folder() -> Path:
    """The folder kneecosim builds into (``$KNEECOSIM_FMU_DIR``, else ``build/fmus`` in a source
    checkout, else a user cache): ``kneecosim.fmus.build.default_build_dir``'s answer, found
    without the fmus package (the master names no block; a test keeps the two equal)."""
    env = os.environ.get("KNEECOSIM_FMU_DIR")
    if env:
        return Path(env)
    root = Path(__file__).resolve().parents[2]  # orchestration/master/ -> the checkout
    if (root / "pyproject.toml").exists():
        return root / "build" / "fmus"
    return Path.home() / ".cache" / "kneecosim" / "fmus"


def find_compiler() -> str | None:
    """``$CC`` or the first of cc, gcc, clang on PATH (None if there is none)."""
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        found = shutil.which(name) if name else None
        if found:
            return found
    return None


def kernel_path(build_dir: Path | None = None) -> Path:
    """Where the kernel of this source and these flags is (or will be) built."""
    digest = hashlib.sha256(kernel_source() + " ".join(CFLAGS).encode()).hexdigest()[:12]
    return Path(build_dir or build_folder()) / f"step_kernel-{digest}.so"


@lru_cache(maxsize=4)
def kernel_library(build_dir: Path | None = None) -> ctypes.CDLL:
    """The compiled kernel, built into the build folder once per source (by its content hash).

    Raises
    ------
    KernelUnavailable
        No C compiler, or the compiler failed (its message).
    """
    path = kernel_path(build_dir)
    if not path.exists():
        cc = find_compiler()
        if cc is None:
            raise KernelUnavailable("no C compiler found (set $CC, or install cc/gcc/clang)")
        try:
            _compile(cc, path)
        except OSError as exc:  # a read-only build folder, a compiler that cannot start
            raise KernelUnavailable(f"cannot build {path}: {exc}") from None
    lib = ctypes.CDLL(str(path))
    lib.kc_run.argtypes = [ctypes.POINTER(KernelPlan), ctypes.c_int64, ctypes.c_double]
    lib.kc_run.restype = ctypes.c_int
    lib.kc_sizes.argtypes = [ctypes.c_int64]
    lib.kc_sizes.restype = ctypes.c_int64
    if lib.kc_sizes(0) != ctypes.sizeof(KernelComponent) or lib.kc_sizes(1) != ctypes.sizeof(
        KernelPlan
    ):
        raise KernelUnavailable(f"{path}: structure layout differs from {__name__}'s")
    return lib


def _compile(cc: str, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    src = path.with_name(f"{path.stem}.{os.getpid()}.c")
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    src.write_bytes(kernel_source())
    try:
        cmd = [cc, *CFLAGS, "-o", str(tmp), str(src), "-lm"]
        result = subprocess.run(cmd, capture_output=True, text=True)
    finally:
        src.unlink()
    if result.returncode != 0:
        tmp.unlink(missing_ok=True)
        raise KernelUnavailable(f"cannot compile {SOURCE}: {result.stderr.strip()}")
    tmp.replace(path)  # atomic: a concurrent build finds a whole file or none


@lru_cache(maxsize=4)
def kc_run_holding_gil(build_dir: Path | None = None) -> Any:
    """``kc_run`` of the same library through ``ctypes.PyDLL``: the GIL stays held during the
    call, so the Python FMUs' loader takes it at no cost in each FMI call (PyGILState_Ensure in
    the thread that holds it), as the Python loop's PyDLL calls do; their Python code still
    lets other threads run (the interpreter's periodic switch)."""
    kernel_library(build_dir)  # built and its layout checked
    fn = ctypes.PyDLL(str(kernel_path(build_dir))).kc_run
    fn.argtypes = [ctypes.POINTER(KernelPlan), ctypes.c_int64, ctypes.c_double]
    fn.restype = ctypes.c_int
    return fn
