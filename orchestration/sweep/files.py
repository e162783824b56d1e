"""What a sweep keeps beside its runs: the FMU copies it runs, and sweep.json (the manifest)."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from kneecosim.orchestration.scenario.schema import Scenario, ScenarioError
from kneecosim.orchestration.sweep.schema import SweepCase, SweepSpec
from kneecosim.orchestration.sweep.tasks import _write_atomic


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def prepare_fmus(base: Scenario, out: Path, resolve: Callable[[str], Path]) -> dict[str, str]:
    """Build (if stale) every FMU named by the base scenario and keep a copy in ``out/fmus``.

    Returns component -> absolute FMU path. The runs use the copies, so a rebuild elsewhere
    during the sweep cannot mix FMU versions, and a resumed sweep keeps the copies it started
    with (with a warning if the current build differs). FMUs given as paths are used in place.
    """
    snapshot = out / "fmus"
    paths: dict[str, str] = {}
    built: dict[str, Path] = {}
    differ = []
    for comp in base.components.values():
        given = base.resolve_fmu(comp.fmu)
        if given is not None:
            paths[comp.name] = str(given.resolve())
            continue
        if comp.fmu not in built:
            source = Path(resolve(comp.fmu))
            target = snapshot / f"{comp.fmu}.fmu"
            if not target.exists():
                snapshot.mkdir(parents=True, exist_ok=True)
                tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
                shutil.copyfile(source, tmp)
                os.replace(tmp, target)
            elif _sha256(target) != _sha256(source):
                differ.append(comp.fmu)
            built[comp.fmu] = target.resolve()
        paths[comp.name] = str(built[comp.fmu])
    if differ:
        print(
            f"kneecosim sweep: warning: the current build of {', '.join(differ)} differs from "
            f"the copies this sweep started with; it goes on with {snapshot} (delete it, or use "
            "a new --out, to run the new build)",
            file=sys.stderr,
        )
    return paths


def fmu_variables(paths: dict[str, str]) -> dict[str, dict[str, Any]]:
    """The variables of each component's FMU, each FMU file read once.

    Parameters
    ----------
    paths : dict of str to str
        Component name to FMU path.

    Returns
    -------
    dict
        Component name to its variables by name.

    Raises
    ------
    ScenarioError
        When a file is not a readable FMU (exit status 2).
    """
    from kneecosim.orchestration.master.fmu_file import FmuFile, is_unreadable_fmu

    files: dict[str, Any] = {}
    result = {}
    for comp, path in paths.items():
        if path not in files:
            try:
                files[path] = FmuFile(path).variables
            except Exception as exc:
                if not is_unreadable_fmu(exc):
                    raise  # a bug of the master, not bad input
                raise ScenarioError(f"component '{comp}': cannot read FMU {path}: {exc}") from None
        result[comp] = files[path]
    return result


def write_manifest(
    out: Path, spec: SweepSpec, cases: list[SweepCase], paths: dict[str, str]
) -> None:
    """Write ``sweep.json``: the sweep, its cases and the hashes of the FMUs it runs.

    A sweep resumed into the same folder checks these, so that it does not mix runs of
    different FMUs or cases.

    Parameters
    ----------
    out : Path
        The sweep's output folder.
    spec : SweepSpec
        The sweep file.
    cases : list of SweepCase
        Every run of the sweep.
    paths : dict of str to str
        Component name to FMU path.
    """
    from kneecosim import __version__

    hashes = {Path(p).name: _sha256(Path(p)) for p in sorted(set(paths.values()))}
    manifest_path = out / "sweep.json"
    previous: dict[str, Any] = {}
    if manifest_path.exists():
        try:
            previous = json.loads(manifest_path.read_text(encoding="utf-8"))
        except ValueError:
            previous = {}
    changed = sorted(
        k for k, v in previous.get("fmus", {}).items() if k in hashes and hashes[k] != v
    )
    if changed:
        print(
            f"kneecosim sweep: warning: {', '.join(changed)} changed since this sweep started; "
            "finished runs are kept (use a new --out to redo them)",
            file=sys.stderr,
        )
    manifest = {
        "name": spec.name,
        "description": spec.description,
        "sweep_file": str(spec.path),
        "base": str(spec.base),
        "seed": spec.seed,
        "samples": spec.samples,
        "runs": len(cases),
        "isolation": spec.isolation,
        "kneecosim": __version__,
        "fmus": hashes,
        "cases": [
            {
                "run_id": c.run_id,
                "sample": c.sample,
                "case": c.case,
                "group": c.group,
                "parameters": c.values,
            }
            for c in cases
        ],
    }
    _write_atomic(manifest_path, json.dumps(manifest, indent=2) + "\n")
