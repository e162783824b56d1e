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
    cases = ["mpc", "pole_placement"]     # the base's [[cases]] to run (default: every one)
    isolation = "worker"      # "worker" (default) or "process": each run in a fresh interpreter
    method = "random"         # or "sobol" / "morris": a SALib design and sensitivity.json
    native = false            # true: the native C twins (as --native)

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

A base scenario with ``[[cases]]`` runs each of them (or the ones ``cases`` names) on every
sample, with the case's own ``set`` and criteria; a case may not set a parameter the sweep
varies or sets (name the cases to run instead). Every random sample is combined with every
point of the grid (the selected cases, then the product of all ``values`` and ``grid``
parameters), so the cases (controller modes, say) are compared on the same virtual patients.
Draws are made up front in the client, one random stream per parameter (seeded by the sweep seed
and the parameter name), so the same seed gives the same cases whatever runs them.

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

import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from kneecosim.orchestration.outputs.metrics import criteria_for_case
from kneecosim.orchestration.outputs.run_folder import lock_output_folder, release_output_folder
from kneecosim.orchestration.scenario.schema import (
    Scenario,
    ScenarioError,
    apply_overrides,
    load_scenario,
)
from kneecosim.orchestration.scenario.tables import Case
from kneecosim.orchestration.sweep.cluster import dispatch, run_here, scheduler_address
from kneecosim.orchestration.sweep.figure import plot_sweep
from kneecosim.orchestration.sweep.files import fmu_variables, prepare_fmus, write_manifest
from kneecosim.orchestration.sweep.schema import SweepCase, SweepSpec, expand_cases, load_sweep
from kneecosim.orchestration.sweep.schema import cell as _cell
from kneecosim.orchestration.sweep.sensitivity import (
    analyse,
    plot_sensitivity,
    write_sensitivity,
)
from kneecosim.orchestration.sweep.tasks import (
    CaseTask,
    _csv_text,
    _finished,
    _write_atomic,
    fingerprint,
)

__all__ = ["SweepReport", "expand_cases", "load_sweep", "plot_sweep", "run_sweep"]


@dataclass
class SweepReport:
    """What a sweep did: its counts by status, its figure and every run's record.

    Attributes
    ----------
    name : str
        The sweep's name.
    out : Path
        Its output folder.
    runs, ok, failed : int
        Runs in the sweep, finished ok, failed.
    skipped : int
        Runs finished by an earlier invocation (resumed).
    pending : int
        Runs not finished (interrupted, or lost with a worker: retried next time).
    interrupted : bool
        Whether Ctrl-C or a stop signal ended the sweep.
    figure : Path or None
        The sweep's figure, if one was drawn.
    records : dict
        Run id to its row of runs.csv.
    """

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
    sensitivity: Path | None = None  # sensitivity.json of a sobol / morris sweep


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


def _selected_cases(spec: SweepSpec, base: Scenario) -> list[Case | None]:
    """The base cases the sweep runs (``[sweep] cases``, default every one; ``[None]`` for a
    base without cases), each checked against the parameters the sweep varies or sets."""
    names = [c.name for c in base.cases]
    wanted = spec.sweep.cases
    if wanted is None:
        if not base.cases:
            return [None]
        wanted = names
    elif not base.cases:
        raise ScenarioError(f"{spec.path}: sweep.cases: {base.where} has no [[cases]]")
    unknown = [n for n in wanted if n not in names]
    if unknown:
        raise ScenarioError(
            f"{spec.path}: sweep.cases: no case {', '.join(map(repr, unknown))} in {base.where} "
            f"(cases: {', '.join(names)})"
        )
    twice = sorted({n for n in wanted if wanted.count(n) > 1})
    if twice:
        raise ScenarioError(f"{spec.path}: sweep.cases: {', '.join(twice)} listed twice")
    chosen = [base.cases[names.index(n)] for n in wanted]
    ours = [p.name for p in spec.parameters] + list(spec.fixed)
    for case in chosen:
        clash = [n for n in ours if n in case.set]
        if clash:
            raise ScenarioError(
                f"{spec.path}: case '{case.name}' of {base.where} sets {', '.join(clash)}, which "
                "the sweep also varies or sets; name the cases to run with [sweep] cases = [...]"
            )
    return list(chosen)


def _row_prefix(case: SweepCase, with_case: bool) -> list[str]:
    """The first cells of a run's row: run id, sample, case (when the base has cases), values."""
    head = [case.run_id, str(case.sample), *([case.case or ""] if with_case else [])]
    return head + [_cell(v) for v in case.values.values()]


def _metric_columns(spec: SweepSpec, base: Scenario) -> list[str]:
    names = [m.name for m in base.metrics] + [m.name for m in spec.metrics]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ScenarioError(f"{spec.path}: metric(s) {', '.join(duplicates)} defined twice")
    return names


def _figure_signal(spec: SweepSpec, base: Scenario) -> tuple[str | None, float, str, str | None]:
    """The figure's signal, its scale, its y label (with the unit) and the reference drawn."""
    fig = spec.figure
    signal, scale, ylabel = fig.signal, fig.scale, fig.ylabel
    if signal is None:  # the base figure's first own signal, else the first recorded variable
        for panel in base.plot.panels:
            own = [(i, s) for i, s in enumerate(panel.signals) if s not in panel.shared]
            if own:
                i, signal = own[0]
                scale = panel.scale[i] if isinstance(panel.scale, list) else panel.scale
                ylabel = ylabel or panel.ylabel
                break
        if signal is None and base.record:
            signal = base.record[0]
    if signal is not None and base.record is not None and signal not in base.record:
        raise ScenarioError(f"{spec.path}: figure.signal: {signal} is not recorded by the base")
    return signal, scale, ylabel or signal or "", fig.reference


def run_sweep(
    sweep_file: str | Path,
    resolve_fmu: Callable[[str], Path],
    out: str | Path | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = False,
    figure: bool = True,
    samples: int | None = None,
    native: bool | None = None,
    native_swap: Callable[[Scenario], Scenario] | None = None,
) -> SweepReport:
    """Run (or resume) a sweep into ``out``; see the module docstring for the files written.

    ``resolve_fmu`` turns an FMU name of the base scenario into a file (the app layer's
    resolver builds kneecosim FMUs; see :func:`kneecosim.sweep`). ``samples`` replaces the
    file's sample count; ``native`` (default: the file's ``native``) runs the base through
    ``native_swap``, which puts each block's native twin in place of its FMU.
    """
    if scheduler:
        scheduler_address(scheduler)  # a malformed address: exit 2 before anything is written
    spec = load_sweep(sweep_file, samples)
    base = load_scenario(spec.base)
    native = spec.sweep.native if native is None else native
    if native:
        if native_swap is None:
            raise ScenarioError(f"{spec.path}: native = true needs the twins' resolver")
        base = native_swap(base)
    timing = {
        key: value
        for key, value in (("stop_time", spec.stop_time), ("output_interval", spec.output_interval))
        if value is not None
    }
    if timing:
        simulation = base.simulation.model_copy(update=timing)
        try:
            base = base.replaced(simulation=simulation)
        except ScenarioError as exc:
            raise ScenarioError(f"{spec.path}: [sweep] {', '.join(timing)}: {exc}") from None
    selected = _selected_cases(spec, base)
    criteria = base.criteria
    has_criteria = any(criteria_for_case(criteria, c.name if c else None) for c in selected)
    # Each run is one of the selected cases (its set applied below), not the whole [[cases]] list.
    base = base.model_copy(update={"cases": [], "report": None})
    out = Path(out) if out is not None else Path("runs") / spec.name
    runs_dir = out / "runs"
    try:
        runs_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # --out is a file, or under one, or unwritable
        raise ScenarioError(
            f"--out {out}: cannot write the output folder: {exc.strerror or exc}"
        ) from None
    lock_output_folder(out)  # one sweep or run at a time in this tree
    try:
        return _run_locked(
            spec, base, selected, criteria, has_criteria, out, resolve_fmu,
            (scheduler, workers, progress, figure, native),
        )  # fmt: skip
    finally:
        release_output_folder(out)


def _run_locked(
    spec: SweepSpec,
    base: Scenario,
    selected: list[Case | None],
    criteria: list[Any],
    has_criteria: bool,
    out: Path,
    resolve_fmu: Callable[[str], Path],
    options: tuple[str | None, int | None, bool, bool, bool],
) -> SweepReport:
    scheduler, workers, progress, figure, native = options
    runs_dir = out / "runs"
    for stale in runs_dir.glob(".*.tmp-*"):  # left by an interrupted sweep
        shutil.rmtree(stale, ignore_errors=True)

    paths = prepare_fmus(base, out, resolve_fmu)
    base = base.model_copy(
        update={
            "components": {
                name: comp.model_copy(update={"fmu": paths.get(name, comp.fmu)})
                for name, comp in base.components.items()
            }
        }
    )
    variables = fmu_variables(paths)
    centers = _centers(spec, base, variables)
    cases = expand_cases(spec, centers, [c.name if c else None for c in selected])
    by_name = {c.name: c for c in selected if c is not None}
    metric_columns = _metric_columns(spec, base)
    for key in ("metrics", "labels"):
        unknown = [m for m in getattr(spec.figure, key) or [] if m not in metric_columns]
        if unknown:
            raise ScenarioError(
                f"{spec.path}: figure.{key}: no metric {', '.join(unknown)} "
                f"(metrics: {', '.join(metric_columns)})"
            )
    outputs = list(spec.sensitivity.outputs or metric_columns)
    unknown = [m for m in outputs if m not in metric_columns]
    if unknown:
        raise ScenarioError(
            f"{spec.path}: sensitivity.outputs: no metric {', '.join(unknown)} "
            f"(metrics: {', '.join(metric_columns)})"
        )
    signal, scale, ylabel, reference = _figure_signal(spec, base)
    for name in (signal, reference):
        instance, _, var = (name or "").partition(".")
        if name and var not in variables.get(instance, {}):
            raise ScenarioError(f"{spec.path}: [figure] {name} is not a variable of the base")
    base_text = spec.base.read_text(encoding="utf-8")
    with_case = selected != [None]
    header = ["run_id", "sample", *(["case"] if with_case else [])]
    header += [*[p.name for p in spec.parameters], "status", "reason"]
    if has_criteria:
        header.append("criteria_passed")
    header += metric_columns

    records: dict[str, dict[str, Any]] = {}
    tasks: list[CaseTask] = []
    skipped = 0
    for case in cases:
        sc = base
        if case.case is not None:
            sc = apply_overrides(sc, by_name[case.case].set, where=f"case '{case.case}'")
        sc = apply_overrides(sc, spec.fixed, where=f"{spec.path}: set")
        sc = apply_overrides(sc, case.values, where=f"{spec.path}: run {case.run_id}")
        sc = sc.model_copy(update={"criteria": criteria_for_case(criteria, case.case)})
        sc = sc.renamed(f"{spec.name}/{case.run_id}")
        print_ = fingerprint(base_text, sc, spec, native)
        run_dir = runs_dir / case.run_id
        done = _finished(run_dir, print_)
        if done is not None:
            records[case.run_id] = done
            skipped += 1
            continue
        prefix = _row_prefix(case, with_case)
        tasks.append(
            CaseTask(
                case.run_id,
                sc,
                str(run_dir.resolve()),
                print_,
                prefix,
                metric_columns,
                spec.metrics,
                has_criteria,
                spec.isolation,
                spec.keep_results,
                spec.sweep.reuse,
            )
        )
    write_manifest(out, spec, cases, paths)
    completed = True
    if tasks:
        if workers == 0 and not scheduler:
            completed = run_here(tasks, progress, records)
        else:
            completed = dispatch(tasks, scheduler, workers, progress, records)

    rows, timing = [], []
    for case in cases:
        rec = records.get(case.run_id)
        if rec is None:
            prefix = _row_prefix(case, with_case)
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
    figure_path = sensitivity_path = None
    if spec.method != "random" and "pending" not in status:
        sensitivity_path = out / "sensitivity.json"
        result = analyse(spec, centers, cases, header, rows, outputs)
        write_sensitivity(sensitivity_path, result)
        if figure:
            figure_path = plot_sensitivity(out / "sensitivity.png", result, spec.figure.labels)
    if figure and signal is not None and spec.keep_results:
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
            percentiles=tuple(spec.figure.percentiles),
            metrics=list(spec.figure.metrics or metric_columns),
            metric_labels=spec.figure.labels,
            signal_label=spec.figure.label,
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
        sensitivity=sensitivity_path,
    )
