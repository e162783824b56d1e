"""``kneecosim doctor [FMU]``: the command; the checks are in :mod:`kneecosim.fmus.host_check`.

Without an FMU it checks the kneecosim KneeJoint plant (and its native twin KneeJointC): naming
blocks is the app layer's business, not orchestration's.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from kneecosim.fmus.host_check import (
    check_host_run,
    check_imports,
    check_libpython,
    recorded_settings,
    runtime_settings,
)


# -- command line --------------------------------------------------------------------------------
def _report(ok: bool, label: str, detail: str) -> bool:
    print(f"  [{'ok' if ok else 'FAIL'}] {label}: {detail}")
    return ok


def _resolve(fmu: str | None, build_dir: Path | None) -> Path:
    from kneecosim.fmus.build import ADAPTERS, build_fmu

    if fmu is None:
        return build_fmu("KneeJoint", build_dir)
    if fmu in ADAPTERS:
        return build_fmu(fmu, build_dir)
    from kneecosim.errors import UsageError
    from kneecosim.orchestration.master.fmu_file import FmuFile

    path = Path(fmu)
    if path.is_dir():
        raise UsageError(f"{fmu}: is a folder, not an FMU file")
    if not path.is_file():
        raise UsageError(f"{fmu}: no such FMU file or kneecosim FMU name")
    try:
        FmuFile(path)  # its model description read (bounded): an FMU, or bad input
    except Exception as exc:  # noqa: BLE001 - any unreadable file is the user's input
        raise UsageError(f"{fmu}: not a usable FMU: {' '.join(str(exc).split())}") from None
    return path


def _cmd_doctor(args: argparse.Namespace) -> int:
    ok = True
    fmu = None if args.no_host and args.fmu is None else _resolve(args.fmu, args.build_dir)
    try:
        s = recorded_settings(fmu) if fmu is not None else runtime_settings()
        source = f"recorded in {fmu}" if fmu is not None else f"this Python ({sys.executable})"
    except KeyError as exc:  # a foreign FMU: only the host run applies
        s, source = runtime_settings(), str(exc).strip("'")
    print(f"The Python a kneecosim FMU loads ({source}):")
    print(f"  libpython : {s.libpython or '(none: static Python)'}")
    print(f"  home      : {s.pythonhome}  (Python {s.version or '?'})")
    print(f"  site dirs : {os.pathsep.join(s.pythonpath)}")
    print("\nOn this machine a host needs no setting. To run the FMUs with another Python, or on")
    print("another machine, set in the host's environment (bash), e.g. for this Python:")
    for line in runtime_settings().shell_lines():
        print(f"  {line}")
    print("\nChecks:")
    good, detail = check_libpython(s)
    ok &= _report(good, "libpython", detail)
    good, detail = check_imports(s)
    ok &= _report(good, "run-time packages import with these settings", detail)
    if not args.no_host:
        from kneecosim.fmus.native_fmu import NativeBuildError, find_compiler

        if find_compiler() is None:
            _report(False, "C compiler", "none found: the C host cannot be built (optional)")
        else:
            try:
                good, detail = check_host_run(fmu, {}, args.build_dir)
                ok &= _report(good, f"{fmu.name} in a C host, empty environment", detail)
                if args.fmu is None:
                    from kneecosim.fmus.build import build_fmu

                    native = build_fmu("KneeJointC", args.build_dir)
                    good, detail = check_host_run(native, {}, args.build_dir)
                    ok &= _report(
                        good, "KneeJointC (native) in a C host, empty environment", detail
                    )
            except NativeBuildError as exc:
                ok &= _report(False, "C host", str(exc).splitlines()[0])
    print("\nkneecosim doctor: " + ("all checks passed" if ok else "some checks FAILED"))
    return 0 if ok else 1


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "doctor",
        help="check that an FMU runs in a host that is not Python (empty environment)",
    )
    p.add_argument(
        "fmu", nargs="?", default=None, help="FMU file or kneecosim FMU name (default KneeJoint)"
    )
    p.add_argument("--no-host", action="store_true", help="skip running FMUs in the minimal C host")
    p.add_argument("--build-dir", type=Path, default=None, help="where the FMUs are built")
    p.set_defaults(func=_cmd_doctor)
