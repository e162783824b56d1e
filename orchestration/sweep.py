"""Parameter sweeps: many independent co-simulations of one scenario, run in parallel on Dask.

A sweep file (TOML, kept in ``sweeps/`` beside ``scenarios/``) names a base scenario and what
to vary::

    [sweep]
    name = "fes_patients"
    base = "../scenarios/fes_step.toml"   # relative to this file
    samples = 200             # random draws; runs = samples x the grid of listed values
    seed = 2012
    stop_time = 10.0          # optional overrides of the base [simulation]
    output_interval = 0.01
    set = { "knee.phi0" = 1.5708 }        # optional fixed overrides for every run
    isolation = "worker"      # "worker" (default) or "process": each run in a fresh interpreter

    [[parameters]]
    name = "knee.B"
    normal = { relative_sd = 0.064845 }   # mean: the base value (scenario, else FMU start)
    # normal = { mean = 0.08, sd = 0.005 } | uniform = { low = 0.05, high = 0.1 }
    # uniform = { relative = 0.2 }  (base value x [0.8, 1.2])
    # values = ["mpc", "pole_placement"] | grid = { start = 0.0, stop = 1.0, num = 5 }

    [[metrics]]               # added to the base scenario's own [[metrics]] (same kinds)
    name = "peak_torque"
    kind = "max_abs"
    signal = "muscle.torque"

    [figure]                  # envelope of one recorded signal + histograms of the metrics
    signal = "knee.phi"
    scale = 57.29577951308232
    ylabel = "knee angle (deg)"
    reference = "reference.phi_ref"
    percentiles = [5, 95]

Every random sample is combined with every point of the grid (the product of all ``values`` and
``grid`` parameters), so a listed parameter such as a controller mode compares its values on the
same virtual patients. Draws are made up front in the client, one random stream per parameter
(seeded by the sweep seed and the parameter name), so the same seed gives the same cases whatever
runs them.

Where it runs: by default a LocalCluster with one single-threaded worker process per core (the
pythonfmu FMUs of one process share its interpreter, so parallel runs need processes);
``--scheduler ADDRESS`` sends the same tasks to a running cluster, whose workers must import
kneecosim and see ``--out`` (a shared filesystem: they write the run folders and read the FMUs
there); ``--workers 0`` runs them one after another in this process, without Dask. The FMUs are
built once, in the client, before anything is sent.

Outputs in ``--out DIR``: ``runs.csv`` (one row per run, sorted by run id: ``run_id, sample``,
the varied parameters, ``status`` (ok / failed / pending), ``reason``, ``criteria_passed`` when
the base has criteria, then the base's metrics and the sweep's; floats written with ``repr``
so that the file is byte-identical for the same seed whatever the number of workers),
``timing.csv`` (wall times and workers: they differ from one execution to the next, so they are
kept out of runs.csv), ``runs/<id>/`` (the run's results.csv and summary.json), ``sweep.png``,
``sweep.json`` (the expanded cases and FMU hashes) and ``fmus/`` (the FMUs the runs used).

A run folder is written under a temporary name and renamed when complete, so a run counts as
finished exactly when ``runs/<id>/summary.json`` exists with the same case; starting a sweep again
with the same ``--out`` skips those. A run that fails (rejected parameter, FMU error) is recorded
as failed with its reason and the sweep goes on; a run lost with its worker is retried next time.
"""

from __future__ import annotations

import copy
import csv
import datetime as _dt
import hashlib
import io
import json
import math
import os
import pickle
import shutil
import subprocess
import sys
import time
import uuid
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import tomllib

from kneecosim.errors import UsageError
from kneecosim.orchestration.scenario import (
    Scenario,
    ScenarioError,
    apply_overrides,
    load_scenario,
)

ISOLATION = ("worker", "process")
FINISHED = ("ok", "failed")


# -- sweep description ---------------------------------------------------------------------------
@dataclass(frozen=True)
class ParameterSpec:
    """One varied ``instance.variable``: a list of values (grid axis) or a distribution."""

    name: str
    kind: str  # "values" | "normal" | "uniform"
    values: tuple[Any, ...] = ()
    options: dict[str, float] = field(default_factory=dict)

    @property
    def random(self) -> bool:
        return self.kind in ("normal", "uniform")


@dataclass
class SweepSpec:
    path: Path
    name: str
    description: str
    base: Path
    samples: int
    seed: int
    parameters: list[ParameterSpec]
    fixed: dict[str, Any]
    metrics: list[dict[str, Any]]
    figure: dict[str, Any]
    stop_time: float | None
    output_interval: float | None
    isolation: str
    raw: dict[str, Any]


def _table(data: dict[str, Any], key: str, where: str) -> dict[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise ScenarioError(f"{where}: [{key}] must be a table")
    return value


def _check_keys(table: dict[str, Any], allowed: set[str], where: str) -> None:
    unknown = set(table) - allowed
    if unknown:
        raise ScenarioError(
            f"{where}: unknown key(s) {', '.join(sorted(unknown))} "
            f"(expected {', '.join(sorted(allowed))})"
        )


def _real(value: Any, where: str, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f"{where} must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise ScenarioError(f"{where} must be positive, got {value!r}")
    return float(value)


def _parameter(item: Any, index: int, where: str) -> ParameterSpec:
    loc = f"{where}: parameters[{index}]"
    if not isinstance(item, dict) or not isinstance(item.get("name"), str):
        raise ScenarioError(f'{loc} needs name = "instance.variable"')
    name = item["name"]
    loc = f"{where}: parameter {name}"
    if name.count(".") < 1 or name.startswith(".") or name.endswith("."):
        raise ScenarioError(f"{loc}: the name must be written 'instance.variable'")
    how = [k for k in ("values", "grid", "normal", "uniform") if k in item]
    _check_keys(item, {"name", "values", "grid", "normal", "uniform", "source"}, loc)
    if len(how) != 1:
        raise ScenarioError(f"{loc}: give exactly one of values, grid, normal, uniform")
    kind = how[0]
    spec = item[kind]
    if kind == "values":
        if not isinstance(spec, list) or not spec:
            raise ScenarioError(f"{loc}: values must be a non-empty list")
        return ParameterSpec(name, "values", tuple(spec))
    if not isinstance(spec, dict):
        raise ScenarioError(f"{loc}: {kind} must be a table, e.g. {kind} = {{ ... }}")
    if kind == "grid":
        _check_keys(spec, {"start", "stop", "num"}, f"{loc} grid")
        if not {"start", "stop", "num"} <= set(spec):
            raise ScenarioError(f"{loc}: grid needs start, stop and num")
        num = spec["num"]
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            raise ScenarioError(f"{loc}: grid num must be a positive integer, got {num!r}")
        start = _real(spec["start"], f"{loc} grid start")
        stop = _real(spec["stop"], f"{loc} grid stop")
        return ParameterSpec(name, "values", tuple(np.linspace(start, stop, num).tolist()))
    allowed = (
        {"mean", "sd", "relative_sd"} if kind == "normal" else {"low", "high", "mean", "relative"}
    )
    _check_keys(spec, allowed, f"{loc} {kind}")
    options = {k: _real(v, f"{loc} {kind}.{k}") for k, v in spec.items()}
    if kind == "normal" and ("sd" in options) == ("relative_sd" in options):
        raise ScenarioError(f"{loc}: normal needs one of sd or relative_sd")
    if kind == "normal" and options.get("sd", options.get("relative_sd", 0.0)) < 0:
        raise ScenarioError(f"{loc}: the standard deviation must not be negative")
    if kind == "uniform":
        bounds, relative = {"low", "high"} & set(options), "relative" in options
        if relative == bool(bounds) or (bounds and bounds != {"low", "high"}):
            raise ScenarioError(f"{loc}: uniform needs low and high, or relative")
        if bounds and options["high"] < options["low"]:
            raise ScenarioError(f"{loc}: uniform high is below low")
        if "mean" in options and not relative:
            raise ScenarioError(f"{loc}: uniform mean goes with relative only")
    return ParameterSpec(name, kind, (), options)


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and check a sweep file (its parameters are checked against the FMUs later)."""
    path = Path(path).resolve()
    where = str(path)
    if not path.exists():
        raise ScenarioError(f"{path}: no such sweep file")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: TOML syntax error: {exc}") from None
    _check_keys(data, {"sweep", "parameters", "metrics", "figure"}, where)
    sw = _table(data, "sweep", where)
    _check_keys(
        sw,
        {
            "name",
            "description",
            "base",
            "samples",
            "seed",
            "stop_time",
            "output_interval",
            "set",
            "isolation",
        },
        f"{where}: [sweep]",
    )
    if not isinstance(sw.get("base"), str):
        raise ScenarioError(f'{where}: [sweep] needs base = "path/to/scenario.toml"')
    params = [_parameter(p, i, where) for i, p in enumerate(data.get("parameters", []))]
    names = [p.name for p in params]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ScenarioError(f"{where}: parameter(s) {', '.join(duplicates)} given twice")
    random = any(p.random for p in params)
    samples = sw.get("samples", None if random else 1)
    if samples is None:
        raise ScenarioError(f"{where}: [sweep] samples = N is needed with random parameters")
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ScenarioError(f"{where}: [sweep] samples must be a positive integer")
    seed = sw.get("seed", None if random else 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ScenarioError(f"{where}: [sweep] seed = N (an integer >= 0) is needed")
    isolation = str(sw.get("isolation", "worker"))
    if isolation not in ISOLATION:
        raise ScenarioError(f"{where}: [sweep] isolation must be one of {', '.join(ISOLATION)}")
    fixed = _table(sw, "set", f"{where}: [sweep]")
    clash = sorted(set(fixed) & set(names))
    if clash:
        raise ScenarioError(f"{where}: {', '.join(clash)} is both set and varied")
    metrics = data.get("metrics", [])
    if not isinstance(metrics, list) or not all(isinstance(m, dict) for m in metrics):
        raise ScenarioError(f"{where}: [[metrics]] must be tables")
    figure = _table(data, "figure", where)
    _check_keys(
        figure,
        {"signal", "scale", "ylabel", "reference", "percentiles", "metrics"},
        f"{where}: [figure]",
    )
    pct = figure.get("percentiles", [5, 95])
    if not (isinstance(pct, list) and len(pct) == 2 and 0 <= pct[0] < pct[1] <= 100):
        raise ScenarioError(f"{where}: [figure] percentiles must be [low, high] within 0..100")

    def optional(key: str) -> float | None:
        return None if key not in sw else _real(sw[key], f"{where}: [sweep] {key}", True)

    return SweepSpec(
        path=path,
        name=str(sw.get("name", path.stem)),
        description=str(sw.get("description", "")),
        base=(path.parent / sw["base"]).resolve(),
        samples=samples,
        seed=seed,
        parameters=params,
        fixed=dict(fixed),
        metrics=[dict(m) for m in metrics],
        figure=dict(figure),
        stop_time=optional("stop_time"),
        output_interval=optional("output_interval"),
        isolation=isolation,
        raw=data,
    )


# -- cases -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepCase:
    run_id: str
    sample: int
    values: dict[str, Any]  # varied parameter -> value, in the sweep file's order
    group: str  # the grid point, e.g. "controller.mode=mpc" ("" without a grid)


def _parameter_stream(seed: int, name: str) -> np.random.Generator:
    """One independent stream per parameter: adding a parameter leaves the others' draws."""
    return np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(name.encode())]))


def draw(spec: ParameterSpec, center: float | None, samples: int, seed: int) -> list[float]:
    """The ``samples`` random values of one parameter (``center``: its base value)."""
    o = spec.options
    mean = o.get("mean", center)
    rng = _parameter_stream(seed, spec.name)
    if spec.kind == "normal":
        if mean is None:
            raise ScenarioError(f"parameter {spec.name}: no mean and no base value to centre on")
        sd = o["sd"] if "sd" in o else o["relative_sd"] * abs(mean)
        return rng.normal(mean, sd, samples).tolist()
    if "relative" in o:
        if mean is None:
            raise ScenarioError(f"parameter {spec.name}: no mean and no base value to centre on")
        low, high = mean - o["relative"] * abs(mean), mean + o["relative"] * abs(mean)
    else:
        low, high = o["low"], o["high"]
    return rng.uniform(low, high, samples).tolist()


def expand_cases(spec: SweepSpec, centers: dict[str, float | None]) -> list[SweepCase]:
    """Every sample x every grid point, with run ids that sort in that order."""
    drawn = {
        p.name: draw(p, centers.get(p.name), spec.samples, spec.seed)
        for p in spec.parameters
        if p.random
    }
    axes = [p for p in spec.parameters if not p.random]
    grid: list[dict[str, Any]] = [{}]
    for axis in axes:
        grid = [{**point, axis.name: v} for point in grid for v in axis.values]
    width = max(4, len(str(spec.samples - 1)))
    gwidth = len(str(len(grid) - 1))
    cases = []
    for s in range(spec.samples):
        for g, point in enumerate(grid):
            run_id = f"{s:0{width}d}" + (f"-{g:0{gwidth}d}" if len(grid) > 1 else "")
            values = {
                p.name: drawn[p.name][s] if p.random else point[p.name] for p in spec.parameters
            }
            group = ", ".join(f"{k}={_cell(v)}" for k, v in point.items())
            cases.append(SweepCase(run_id, s, values, group))
    return cases


# -- CSV cells ---------------------------------------------------------------------------------
def _cell(value: Any) -> str:
    """Deterministic text of a value: floats by repr (shortest exact), bools true/false."""
    if value is None:
        return ""
    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    if isinstance(value, float | np.floating):
        return repr(float(value))
    return str(value)


def _csv_text(header: list[str], rows: list[list[str]]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return buf.getvalue()


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


# -- running one case (on a worker) ----------------------------------------------------------
@dataclass
class CaseTask:
    """Everything a worker needs for one run (picklable, no reference to the client)."""

    run_id: str
    scenario: Scenario  # overrides applied, every FMU an absolute path
    run_dir: str
    fingerprint: str
    prefix: list[str]  # the row's first cells: run id, sample, parameter values
    metric_columns: list[str]
    extra_metrics: list[dict[str, Any]]
    has_criteria: bool
    isolation: str


def _no_resolver(name: str) -> Path:
    raise ScenarioError(f"FMU '{name}' was not prepared by the sweep client")


def _failed_row(task: CaseTask, reason: str) -> list[str]:
    empty = [""] * (int(task.has_criteria) + len(task.metric_columns))
    return [*task.prefix, "failed", " ".join(reason.split()), *empty]


def _execute(task: CaseTask, folder: Path) -> dict[str, Any]:
    """Run the case into ``folder`` in this process; return the summary (also written there)."""
    from kneecosim.orchestration.metrics import MetricError, compute_metrics
    from kneecosim.orchestration.recorder import write_summary
    from kneecosim.orchestration.runner import run_single

    wall0 = time.perf_counter()
    folder.mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any]
    metrics: dict[str, Any] = {}
    try:
        summary, data = run_single(task.scenario, folder, _no_resolver)
        if summary["status"] == "ok":
            metrics = dict(summary.get("metrics", {}))
            if task.extra_metrics:
                metrics.update(compute_metrics(task.extra_metrics, data))
    except MetricError as exc:
        summary = {"status": "failed", "message": f"sweep metric: {exc}"}
    except ScenarioError as exc:
        summary = {"status": "failed", "message": str(exc)}
    except Exception as exc:  # noqa: BLE001 - a case must not stop the sweep
        summary = {"status": "failed", "message": f"{type(exc).__name__}: {exc}"}
    if summary.get("status") == "interrupted":  # Ctrl-C with workers = 0: not a result
        raise KeyboardInterrupt
    if summary.get("status") != "ok":
        summary["status"] = "failed"
        metrics = {}
    if summary["status"] == "ok":
        row = [*task.prefix, "ok", ""]
        if task.has_criteria:
            row.append(_cell(summary.get("all_criteria_passed")))
        row += [_cell(metrics.get(name)) for name in task.metric_columns]
    else:
        row = _failed_row(task, str(summary.get("message", "")))
    summary["sweep"] = {
        "run_id": task.run_id,
        "fingerprint": task.fingerprint,
        "row": row,
        "metrics": {k: _cell(v) for k, v in metrics.items()},
        "wall_time": time.perf_counter() - wall0,
        "simulation_wall_time": summary.get("wall_time"),
        "worker": f"{os.uname().nodename}:{os.getpid()}",
        "finished_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds"),
    }
    write_summary(folder / "summary.json", summary)  # atomic: the folder is renamed when done
    return summary


def _execute_in_subprocess(task: CaseTask, folder: Path) -> dict[str, Any]:
    """Run the case in a fresh interpreter (``isolation = "process"``): survives any crash."""
    folder.mkdir(parents=True, exist_ok=True)
    task_file = folder / "task.pickle"
    task_file.write_bytes(pickle.dumps(task))
    proc = subprocess.run(
        [sys.executable, "-m", "kneecosim.orchestration.sweep", str(task_file), str(folder)],
        capture_output=True,
        text=True,
    )
    task_file.unlink(missing_ok=True)
    summary_file = folder / "summary.json"
    if proc.returncode == 0 and summary_file.exists():
        return json.loads(summary_file.read_text(encoding="utf-8"))
    tail = " ".join(proc.stderr.strip().splitlines()[-1:])
    how = f"signal {-proc.returncode}" if proc.returncode < 0 else f"exit status {proc.returncode}"
    summary = {"status": "failed", "message": f"the run's process died ({how}): {tail}"}
    summary["sweep"] = {
        "run_id": task.run_id,
        "fingerprint": task.fingerprint,
        "row": _failed_row(task, summary["message"]),
        "worker": f"{os.uname().nodename}:{os.getpid()}",
    }
    summary_file.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    return summary


def run_case(task: CaseTask) -> dict[str, Any]:
    """Dask task: run one case into a temporary folder, then rename it to ``runs/<id>``."""
    final = Path(task.run_dir)
    tmp = final.with_name(f".{final.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    wall0 = time.perf_counter()
    try:
        if task.isolation == "process":
            summary = _execute_in_subprocess(task, tmp)
        else:
            summary = _execute(task, tmp)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    summary["sweep"]["wall_time"] = time.perf_counter() - wall0
    return summary["sweep"]


def _child_main(argv: list[str]) -> int:
    task = pickle.loads(Path(argv[0]).read_bytes())
    _execute(task, Path(argv[1]))
    return 0


# -- the client ----------------------------------------------------------------------------------
@dataclass
class SweepReport:
    name: str
    out: Path
    runs: int
    ok: int
    failed: int
    skipped: int  # finished earlier (resume)
    pending: int  # not finished (interrupted, or lost with a worker: retried next time)
    interrupted: bool
    figure: Path | None
    records: dict[str, dict[str, Any]]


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


def _fmu_variables(paths: dict[str, str]) -> dict[str, dict[str, Any]]:
    from kneecosim.orchestration.fmi import FmuFile

    files: dict[str, Any] = {}
    result = {}
    for comp, path in paths.items():
        if path not in files:
            try:
                files[path] = FmuFile(path).variables
            except Exception as exc:  # noqa: BLE001
                raise ScenarioError(f"component '{comp}': cannot read FMU {path}: {exc}") from None
        result[comp] = files[path]
    return result


def _centers(
    spec: SweepSpec, base: Scenario, variables: dict[str, dict[str, Any]]
) -> dict[str, float | None]:
    """Check every varied/set name against the FMUs; the base value of each random parameter."""
    centers: dict[str, float | None] = {}
    names = [(p.name, p) for p in spec.parameters] + [(n, None) for n in spec.fixed]
    for name, param in names:
        instance, var_name = name.split(".", 1)
        where = f"{spec.path}: parameter {name}"
        if instance not in base.components:
            raise ScenarioError(
                f"{where}: no component '{instance}' in {base.where} "
                f"(components: {', '.join(base.components)})"
            )
        var = variables[instance].get(var_name)
        if var is None:
            raise ScenarioError(f"{where}: the FMU of '{instance}' has no variable '{var_name}'")
        if var.causality not in ("parameter", "input"):
            raise ScenarioError(f"{where}: {name} is an {var.causality}, not a parameter")
        if param is not None and param.random:
            if var.kind != "real":
                raise ScenarioError(f"{where}: only Real parameters can be drawn at random")
            value = base.components[instance].parameters.get(var_name, var.start)
            try:
                centers[name] = None if value is None else float(value)
            except (TypeError, ValueError):
                centers[name] = None
    return centers


def _metric_columns(spec: SweepSpec, base: Scenario) -> list[str]:
    names = [str(m.get("name")) for m in base.metrics] + [str(m.get("name")) for m in spec.metrics]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ScenarioError(f"{spec.path}: metric(s) {', '.join(duplicates)} defined twice")
    return names


def _figure_signal(spec: SweepSpec, base: Scenario) -> tuple[str | None, float, str, str | None]:
    fig = spec.figure
    if "signal" in fig:
        signal = str(fig["signal"])
        scale = float(fig.get("scale", 1.0))
    else:  # the base figure's first own signal, else the first recorded variable
        signal, scale = None, 1.0
        for panel in base.plot.get("panels", []):
            shared = panel.get("shared", [])
            own = [(i, s) for i, s in enumerate(panel.get("signals", [])) if s not in shared]
            if own:
                i, signal = own[0]
                scales = panel.get("scale", 1.0)
                scale = float(scales[i] if isinstance(scales, list) else scales)
                break
        if signal is None and base.record:
            signal = base.record[0]
    if signal is not None and base.record is not None and signal not in base.record:
        raise ScenarioError(f"{spec.path}: [figure] signal {signal} is not recorded by the base")
    return signal, scale, str(fig.get("ylabel", signal or "")), fig.get("reference")


def _fingerprint(base_text: str, scenario: Scenario, spec: SweepSpec) -> str:
    """What makes a finished run reusable: the base file, its overrides, the sweep settings."""
    content = {
        "base": hashlib.sha256(base_text.encode()).hexdigest(),
        "parameters": {c.name: c.parameters for c in scenario.components.values()},
        "stop_time": scenario.stop_time,
        "output_interval": scenario.output_interval,
        "metrics": spec.metrics,
    }
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()[:16]


def _finished(run_dir: Path, fingerprint: str) -> dict[str, Any] | None:
    try:
        summary = json.loads((run_dir / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    record = summary.get("sweep") if isinstance(summary, dict) else None
    if (
        isinstance(record, dict)
        and record.get("fingerprint") == fingerprint
        and summary.get("status") in FINISHED
        and isinstance(record.get("row"), list)
    ):
        return record
    return None


def _run_here(tasks: list[CaseTask], progress: bool, records: dict[str, dict[str, Any]]) -> bool:
    """``workers = 0``: the runs one after another in this process, no Dask (debugging, and the
    baseline of bench/sweep_speedup.py)."""
    from tqdm import tqdm

    try:
        for task in tqdm(tasks, unit="run", desc="sweep", disable=not progress):
            records[task.run_id] = run_case(task)
    except KeyboardInterrupt:
        return False
    return True


def _sees(folder: str) -> bool:
    """On a worker: kneecosim imports (this runs) and the sweep's folder is visible."""
    return os.path.isdir(folder)


def _connect(client_class: Any, scheduler: str, runs_dir: Path) -> Any:
    """A client of an existing cluster whose workers share the output folder's filesystem."""
    try:
        client = client_class(scheduler, timeout=20)
    except (OSError, ValueError, TypeError) as exc:
        raise UsageError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
    try:
        seen = client.run(_sees, str(runs_dir.resolve()))
    except Exception as exc:  # noqa: BLE001 - typically kneecosim missing on the workers
        client.close()
        raise UsageError(
            f"--scheduler {scheduler}: the workers cannot run kneecosim ({exc})"
        ) from None
    blind = sorted(w for w, ok in seen.items() if not ok)
    if not seen or blind:
        client.close()
        raise UsageError(
            f"--scheduler {scheduler}: "
            + (f"worker(s) {', '.join(blind)} do not see {runs_dir}" if blind else "no workers")
            + " (--out must be on a filesystem the workers share)"
        )
    return client


def _dispatch(
    tasks: list[CaseTask],
    scheduler: str | None,
    workers: int | None,
    progress: bool,
    records: dict[str, dict[str, Any]],
) -> bool:
    """Run the tasks on Dask, filling ``records``; False if interrupted."""
    import logging

    from dask.distributed import Client, LocalCluster, as_completed
    from tqdm import tqdm

    cluster = None
    if scheduler:
        client = _connect(Client, scheduler, Path(tasks[0].run_dir).parent)
    else:
        n = max(1, min(workers or os.cpu_count() or 1, len(tasks)))
        import dask

        # forked workers start with this process's imports (numpy, scipy, fmpy, kneecosim)
        # instead of importing them again: seconds saved per worker. Safe here: the client has
        # loaded no FMU, so no embedded interpreter state is copied into the workers.
        method = "fork" if sys.platform.startswith("linux") else "spawn"
        with dask.config.set({"distributed.worker.multiprocessing-method": method}):
            cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",  # a free port: never clash with another cluster
                silence_logs=logging.ERROR,
            )
        client = Client(cluster)
    futures = []
    try:
        token = uuid.uuid4().hex[:8]
        futures = [
            client.submit(run_case, t, key=f"kneecosim-sweep-{token}-{t.run_id}", pure=False)
            for t in tasks
        ]
        by_key = {f.key: t for f, t in zip(futures, tasks)}
        bar = tqdm(total=len(futures), unit="run", desc="sweep", disable=not progress)
        with bar:
            for future in as_completed(futures):
                task = by_key[future.key]
                try:
                    records[task.run_id] = future.result()
                except Exception as exc:  # noqa: BLE001 - lost worker etc.: retried on resume
                    reason = f"lost on the cluster: {type(exc).__name__}: {exc}"
                    records[task.run_id] = {
                        "run_id": task.run_id,
                        "row": _failed_row(task, reason),
                        "persisted": False,
                    }
                bar.update(1)
        return True
    except KeyboardInterrupt:
        client.cancel(futures)
        return False
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_sweep(
    sweep_file: str | Path,
    resolve_fmu: Callable[[str], Path],
    out: str | Path | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = False,
    figure: bool = True,
) -> SweepReport:
    """Run (or resume) a sweep into ``out``; see the module docstring for the files written.

    ``resolve_fmu`` turns an FMU name of the base scenario into a file (the app layer's
    resolver builds kneecosim FMUs; see :func:`kneecosim.sweep`).
    """
    spec = load_sweep(sweep_file)
    base = load_scenario(spec.base)
    base.path = spec.base
    if base.cases:
        raise ScenarioError(
            f"{spec.path}: the base {spec.base.name} has [[cases]]; a sweep makes its own cases "
            "(vary the cases' settings with a values parameter instead)"
        )
    if spec.stop_time is not None:
        if spec.stop_time <= base.start_time:
            raise ScenarioError(f"{spec.path}: stop_time must be after the base start time")
        base.stop_time = spec.stop_time
    if spec.output_interval is not None:
        base.output_interval = spec.output_interval
    out = Path(out) if out is not None else Path("runs") / spec.name
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    for stale in runs_dir.glob(".*.tmp-*"):  # left by an interrupted sweep
        shutil.rmtree(stale, ignore_errors=True)

    paths = prepare_fmus(base, out, resolve_fmu)
    for name, path in paths.items():
        base.components[name].fmu = path
    variables = _fmu_variables(paths)
    centers = _centers(spec, base, variables)
    cases = expand_cases(spec, centers)
    metric_columns = _metric_columns(spec, base)
    signal, scale, ylabel, reference = _figure_signal(spec, base)
    for name in (signal, reference):
        instance, _, var = (name or "").partition(".")
        if name and var not in variables.get(instance, {}):
            raise ScenarioError(f"{spec.path}: [figure] {name} is not a variable of the base")
    base_text = spec.base.read_text(encoding="utf-8")
    header = ["run_id", "sample", *[p.name for p in spec.parameters], "status", "reason"]
    if base.criteria:
        header.append("criteria_passed")
    header += metric_columns

    records: dict[str, dict[str, Any]] = {}
    tasks: list[CaseTask] = []
    skipped = 0
    for case in cases:
        sc = copy.deepcopy(base)
        apply_overrides(sc, spec.fixed, where=f"{spec.path}: set")
        apply_overrides(sc, case.values, where=f"{spec.path}: run {case.run_id}")
        sc.name = f"{spec.name}/{case.run_id}"
        fingerprint = _fingerprint(base_text, sc, spec)
        run_dir = runs_dir / case.run_id
        done = _finished(run_dir, fingerprint)
        if done is not None:
            records[case.run_id] = done
            skipped += 1
            continue
        prefix = [case.run_id, str(case.sample), *[_cell(v) for v in case.values.values()]]
        tasks.append(
            CaseTask(
                case.run_id,
                sc,
                str(run_dir.resolve()),
                fingerprint,
                prefix,
                metric_columns,
                spec.metrics,
                bool(base.criteria),
                spec.isolation,
            )
        )
    _write_manifest(out, spec, cases, paths)
    completed = True
    if tasks:
        if workers == 0 and not scheduler:
            completed = _run_here(tasks, progress, records)
        else:
            completed = _dispatch(tasks, scheduler, workers, progress, records)

    rows, timing = [], []
    for case in cases:
        rec = records.get(case.run_id)
        if rec is None:
            prefix = [case.run_id, str(case.sample), *[_cell(v) for v in case.values.values()]]
            rows.append(prefix + ["pending", ""] + [""] * (len(header) - len(prefix) - 2))
            continue
        rows.append([str(c) for c in rec["row"]])
        timing.append(
            [
                case.run_id,
                rows[-1][header.index("status")],
                _cell(rec.get("wall_time")),
                _cell(rec.get("simulation_wall_time")),
                str(rec.get("worker", "")),
                str(rec.get("finished_at", "")),
            ]
        )
    _write_atomic(out / "runs.csv", _csv_text(header, rows))
    timing_header = [
        "run_id",
        "status",
        "wall_time_s",
        "simulation_wall_time_s",
        "worker",
        "finished_at",
    ]
    _write_atomic(out / "timing.csv", _csv_text(timing_header, timing))
    status = [r[header.index("status")] for r in rows]
    lost = sum(1 for r in records.values() if r.get("persisted") is False)
    figure_path = None
    if figure and signal is not None:
        figure_path = plot_sweep(
            out / "sweep.png",
            out / "runs",
            header,
            rows,
            [c.group for c in cases],
            signal=signal,
            scale=scale,
            ylabel=ylabel,
            reference=reference,
            percentiles=tuple(spec.figure.get("percentiles", [5, 95])),
            metrics=list(spec.figure.get("metrics", metric_columns)),
            title=f"{spec.name}: {len(cases)} runs",
        )
    return SweepReport(
        name=spec.name,
        out=out,
        runs=len(cases),
        ok=status.count("ok"),
        failed=status.count("failed"),
        skipped=skipped,
        pending=status.count("pending") + lost,
        interrupted=not completed,
        figure=figure_path,
        records=records,
    )


def _write_manifest(
    out: Path, spec: SweepSpec, cases: list[SweepCase], paths: dict[str, str]
) -> None:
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
            {"run_id": c.run_id, "sample": c.sample, "group": c.group, "parameters": c.values}
            for c in cases
        ],
    }
    _write_atomic(manifest_path, json.dumps(manifest, indent=2) + "\n")


# -- figure ------------------------------------------------------------------------------------
def _trajectory(results: Path, signal: str) -> tuple[np.ndarray, np.ndarray] | None:
    try:
        with open(results, encoding="utf-8") as f:
            names = f.readline().strip().split(",")
        column = names.index(signal)
        data = np.loadtxt(results, delimiter=",", skiprows=1, usecols=(0, column), ndmin=2)
    except (OSError, ValueError):
        return None
    return data[:, 0], data[:, 1]


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def plot_sweep(
    path: Path,
    runs_dir: Path,
    header: list[str],
    rows: list[list[str]],
    groups: list[str],
    signal: str,
    scale: float,
    ylabel: str,
    reference: str | None,
    percentiles: tuple[float, float],
    metrics: list[str],
    title: str,
) -> Path:
    """Envelope (min/max, percentile band, median) of ``signal`` over the successful runs, one
    colour per grid point (up to 6, else all together), and a histogram of each metric."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    status = header.index("status")
    if len(set(groups)) > 6:
        groups = [""] * len(groups)
    labels = list(dict.fromkeys(groups))
    group_of = {r[0]: g for r, g in zip(rows, groups)}
    ok_rows = [r for r in rows if r[status] == "ok"]
    cols = 3
    metrics = [m for m in metrics if m in header]
    hist_rows = math.ceil(len(metrics) / cols)
    fig = plt.figure(figsize=(11, 4.2 + 2.6 * hist_rows))
    grid = fig.add_gridspec(1 + hist_rows, cols, height_ratios=[1.6] + [1.0] * hist_rows)
    ax = fig.add_subplot(grid[0, :])
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    t_ref = ref_data = None
    for k, label in enumerate(labels):
        members = [r for r in ok_rows if group_of[r[0]] == label]
        curves, t_common = [], None
        for r in members:
            tr = _trajectory(runs_dir / r[0] / "results.csv", signal)
            if tr is None:
                continue
            t, y = tr
            if t_common is None:
                t_common = t
            curves.append(np.interp(t_common, t, y) * scale)
            if reference and t_ref is None:
                ref_data = _trajectory(runs_dir / r[0] / "results.csv", reference)
                t_ref = t if ref_data is not None else None
        if not curves:
            continue
        y = np.vstack(curves)
        c = colours[k % len(colours)]
        name = label or "all runs"
        lo, hi = np.percentile(y, percentiles, axis=0)
        ax.fill_between(t_common, y.min(axis=0), y.max(axis=0), color=c, alpha=0.15, lw=0)
        ax.fill_between(
            t_common,
            lo,
            hi,
            color=c,
            alpha=0.35,
            lw=0,
            label=f"{name}: {percentiles[0]:g}-{percentiles[1]:g} % ({len(curves)} runs)",
        )
        ax.plot(t_common, np.median(y, axis=0), color=c, lw=1.2, label=f"{name}: median")
    if ref_data is not None:
        ax.plot(ref_data[0], ref_data[1] * scale, "k--", lw=1.0, label=reference)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(f"{signal}: min/max (light), percentile band, median", fontsize=10)
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, loc="best")
    for i, metric in enumerate(metrics):
        hax = fig.add_subplot(grid[1 + i // cols, i % cols])
        column = header.index(metric)
        values = {
            lab: np.array([_number(r[column]) for r in ok_rows if group_of[r[0]] == lab])
            for lab in labels
        }
        finite = [v[np.isfinite(v)] for v in values.values()]
        every = np.concatenate(finite) if finite else np.zeros(0)
        hidden = sum(int(np.count_nonzero(~np.isfinite(v))) for v in values.values())
        if every.size:
            bins = np.histogram_bin_edges(every, bins=min(30, max(5, every.size // 4)))
            for k, (lab, v) in enumerate(values.items()):
                v = v[np.isfinite(v)]
                if v.size:
                    c = colours[k % len(colours)]
                    hax.hist(v, bins=bins, color=c, alpha=0.55, label=lab or None)
            if i == 0 and len(labels) > 1:
                hax.legend(fontsize=7)
        else:
            hax.text(0.5, 0.5, "no finite value", ha="center", va="center", transform=hax.transAxes)
        hax.set_title(metric + (f" ({hidden} not finite)" if hidden else ""), fontsize=9)
        hax.tick_params(labelsize=8)
        hax.grid(True, alpha=0.3)
    failed = sum(r[status] == "failed" for r in rows)
    fig.suptitle(f"{title} ({len(ok_rows)} ok, {failed} failed)", fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    os.replace(tmp, path)
    return path


if __name__ == "__main__":  # one case in a fresh interpreter (isolation = "process")
    sys.exit(_child_main(sys.argv[1:]))
