"""The public Python API: ``run``, ``build``, ``sweep``, ``scenarios`` and :class:`Result`.

Notebook-friendly: progress through tqdm.auto, nothing printed; bad input raises
:class:`~kneecosim.errors.UsageError` or ``ScenarioError`` (both ``Exception``s) with the same
one-line message the command line shows.

Examples
--------
>>> import kneecosim
>>> result = kneecosim.run("fes_step", stop_time=3)        # doctest: +SKIP
>>> result.to_pandas()[["time", "knee.phi"]].tail()        # doctest: +SKIP
>>> result.criteria                                        # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from kneecosim.app.options import (
    RunOptions,
    claim_output_folder,
    find_scenario,
    load_any,
    make_output_folder,
    shipped_scenarios,
    with_run_options,
)
from kneecosim.app.resolve import fmu_resolver, known_fmus
from kneecosim.errors import UsageError
from kneecosim.orchestration.guard import crash_guard
from kneecosim.orchestration.scenario.schema import Scenario

ENDED_NORMALLY = ("ok", "terminated")


@dataclass
class Result:
    """One run of a scenario (or, with ``cases``, of each of its cases).

    Attributes
    ----------
    scenario : Scenario
        The scenario as run (options and overrides applied).
    summary : dict
        What ``summary.json`` holds: status, message, timing, metrics, criteria, FMU log.
    data : dict of str to numpy.ndarray
        ``time`` and one array per recorded ``instance.variable`` (empty for a multi-case run:
        see ``cases``).
    cases : dict of str to Result
        Per case of a multi-case scenario, in order (empty otherwise).
    out : Path or None
        The output folder, if the run wrote one.
    """

    scenario: Scenario
    summary: dict[str, Any]
    data: dict[str, np.ndarray] = field(default_factory=dict)
    cases: dict[str, Result] = field(default_factory=dict)
    out: Path | None = None

    @property
    def status(self) -> str:
        """``"ok"``, ``"terminated"`` (an FMU ended the run), ``"failed"`` or ``"interrupted"``."""
        return str(self.summary.get("status"))

    @property
    def ok(self) -> bool:
        """The run (every case) ended normally."""
        return self.status in ENDED_NORMALLY

    @property
    def metrics(self) -> dict[str, Any]:
        """Metric name -> value (per case name for a multi-case run)."""
        if self.cases:
            return {name: case.metrics for name, case in self.cases.items()}
        return dict(self.summary.get("metrics", {}))

    @property
    def criteria(self) -> list[dict[str, Any]]:
        """Each criterion: label, value, bounds, ``passed`` (with ``case`` for multi-case)."""
        if self.cases:
            return [{**c, "case": name} for name, r in self.cases.items() for c in r.criteria]
        return list(self.summary.get("criteria", []))

    def to_pandas(self) -> Any:
        """The recorded rows as a ``pandas.DataFrame`` (a ``case`` column for multi-case)."""
        import pandas as pd

        if self.cases:
            frames = [r.to_pandas().assign(case=name) for name, r in self.cases.items()]
            return pd.concat(frames, ignore_index=True)
        return pd.DataFrame({name: np.asarray(values) for name, values in self.data.items()})

    def plot(self, path: str | Path | None = None) -> Any:
        """The scenario's figure (its ``[plot]`` layout) as a matplotlib Figure; also saved to
        ``path`` (PNG, or by its suffix) if given."""
        from kneecosim.orchestration.outputs.plotting import draw_runs, save_figure

        if not self.scenario.plot.panels:
            raise UsageError(f"{self.scenario.where}: the scenario has no [plot] panels")
        layout = self.scenario.plot.layout()
        runs = [(r.summary.get("label") or n, r.data) for n, r in self.cases.items()]
        fig = draw_runs(layout, runs or [(self.scenario.name, self.data)])
        if path is not None:
            path = Path(path)
            extra = () if path.suffix in ("", ".png") else (path.suffix[1:],)
            save_figure(fig, path.with_suffix(".png"), extra, dpi=int(layout.get("dpi", 150)))
        return fig


_NUMBERS = ("stop_time", "start_time", "step_size", "output_interval")
_MAPPINGS = ("set", "fmus", "steps")


def _check_arguments(**given: Any) -> None:
    """The documented types of :func:`run`'s arguments, or a one-line :class:`UsageError`."""
    for name, value in given.items():
        if value is None:
            continue
        if name in _NUMBERS and (isinstance(value, bool) or not isinstance(value, int | float)):
            raise UsageError(f"{name}: expected a number of seconds, got {value!r}")
        if name in _MAPPINGS and not (
            isinstance(value, Mapping) and all(isinstance(k, str) for k in value)
        ):
            raise UsageError(f'{name}: expected a mapping {{"name": value}}, got {value!r}')
        if name == "output_variables" and (
            isinstance(value, str)
            or not isinstance(value, Sequence)
            or not all(isinstance(v, str) for v in value)
        ):
            raise UsageError(
                f'output_variables: expected a list of "instance.variable" names, got {value!r}'
            )
        if name in ("progress", "isolate") and not isinstance(value, bool):
            raise UsageError(f"{name}: expected True or False, got {value!r}")
        if name == "algorithm" and not isinstance(value, str):
            raise UsageError(f"algorithm: expected a name, got {value!r}")
    if given.get("stepping") not in ("auto", "python", "compiled"):
        raise UsageError(
            f"stepping: expected 'auto', 'python' or 'compiled', got {given.get('stepping')!r}"
        )


def _scenario(scenario: str | Path | Scenario) -> Scenario:
    if isinstance(scenario, Scenario):
        return scenario  # frozen: every change below makes a new one
    if not isinstance(scenario, str | Path):
        raise UsageError(f"scenario: expected a name, a file or a Scenario, got {scenario!r}")
    return load_any(scenario)


def run(
    scenario: str | Path | Scenario,
    set: Mapping[str, Any] | None = None,  # noqa: A002 - the CLI's --set
    stop_time: float | None = None,
    fmus: Mapping[str, str | Path] | None = None,
    *,
    start_time: float | None = None,
    step_size: float | None = None,
    steps: Mapping[str, float] | None = None,
    algorithm: str | None = None,
    output_interval: float | None = None,
    output_variables: Sequence[str] | None = None,
    out: str | Path | None = None,
    build_dir: str | Path | None = None,
    progress: bool = True,
    stepping: str = "auto",
    isolate: bool = True,
) -> Result:
    """Run a scenario and return its :class:`Result`.

    Parameters
    ----------
    scenario : str, Path or Scenario
        A shipped scenario's name (``"fes_step"``, see :func:`scenarios`), a scenario file
        (.toml or .ssp), or a loaded Scenario (not changed).
    set : mapping, optional
        ``{"instance.variable": value}`` start values (the CLI's ``--set``).
    stop_time : float, optional
        Simulated stop time, s.
    fmus : mapping, optional
        ``{"instance": path}``: swap an instance's FMU for another FMU file (``--fmu``).
    start_time, step_size, steps, algorithm, output_interval, output_variables
        As the CLI's ``--start-time``, ``--step-size``, ``--step INST=H``, ``--algorithm``,
        ``--output-interval`` and ``--output-variables``.
    out : str or Path, optional
        Also write results.csv, summary.json and the figure into this folder.
    build_dir : str or Path, optional
        Where the kneecosim FMUs are built.
    progress : bool
        Show a progress bar (tqdm.auto: a widget in a notebook).
    stepping : str
        ``"auto"``: when every FMU is native, step in the compiled kernel
        (``kneecosim.orchestration.master.step_kernel``), else in the Python loop; ``"python"``: the
        Python loop (the reference); ``"compiled"``: the kernel (a failed run if it cannot).
        The summary's ``stepping`` says which ran, and why not the kernel.
    isolate : bool
        ``True`` (the default): the FMUs run in a supervised child process, as under
        ``kneecosim run``, so an FMU that crashes or calls ``exit()`` gives a failed Result
        (``summary["fault"] == "crash"``, the instance named) and this process goes on.
        ``False``: in this process (a debugger sees the FMUs; a crash ends the caller).
        ``KNEECOSIM_CRASH_GUARD=0`` and platforms without ``os.fork`` run in-process too.

    Returns
    -------
    Result
        A failed run is a Result too (``result.ok`` is False, ``result.summary["message"]``
        and ``["fmu_log"]`` say why); bad input raises.
    """
    _check_arguments(
        set=set,
        stop_time=stop_time,
        fmus=fmus,
        start_time=start_time,
        step_size=step_size,
        steps=steps,
        algorithm=algorithm,
        output_interval=output_interval,
        output_variables=output_variables,
        progress=progress,
        stepping=stepping,
        isolate=isolate,
    )
    options = RunOptions(
        start_time=start_time,
        stop_time=stop_time,
        step_size=step_size,
        steps=dict(steps or {}),
        algorithm=algorithm,
        output_interval=output_interval,
        output_variables=list(output_variables) if output_variables is not None else None,
        fmus={k: str(v) for k, v in (fmus or {}).items()},
    )
    sc = with_run_options(_scenario(scenario), options)
    overrides = dict(set or {})
    resolve = fmu_resolver(Path(build_dir) if build_dir is not None else None)
    if isolate and crash_guard.enabled():
        return _run_isolated(sc, overrides, resolve, out, progress, stepping)
    return _run_here(sc, overrides, resolve, out, progress, stepping)


def _run_isolated(
    sc: Scenario,
    overrides: dict[str, Any],
    resolve: Any,
    out: str | Path | None,
    progress: bool,
    stepping: str,
) -> Result:
    """:func:`_run_here` in a supervised child; without ``out`` into a temporary folder (read
    back, then removed)."""
    import json
    import shutil
    import tempfile

    tmp = Path(tempfile.mkdtemp(prefix="kneecosim_api_"))
    folder = Path(out) if out is not None else tmp / "run"
    try:
        try:
            result = crash_guard.call_supervised(
                lambda: _run_here(
                    sc, overrides, resolve, folder, progress, stepping, figure=out is not None
                )
            )
        except crash_guard.ChildEnded as ended:
            try:
                summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
            except (OSError, ValueError):
                summary = {"status": "failed", "fault": "crash", "message": str(ended)}
            result = _read_back(sc, summary, folder)
        if out is None:  # the folder was ours: gone with the call
            result.out = None
            for case in result.cases.values():
                case.out = None
        return result
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _run_here(
    sc: Scenario,
    overrides: dict[str, Any],
    resolve: Any,
    out: str | Path | None,
    progress: bool,
    stepping: str,
    figure: bool = True,
) -> Result:
    from kneecosim.orchestration.outputs.run_folder import release_output_folder
    from kneecosim.orchestration.runner import case_scenarios, run_scenario, run_single

    if out is not None:
        folder = Path(out)
        make_output_folder(folder)
        claim_output_folder(folder)  # the same lock as the command line's
        try:
            summary = run_scenario(
                sc, folder, resolve, overrides, progress=progress, figure=figure, stepping=stepping
            )
        finally:
            release_output_folder(folder)
        return _read_back(sc, summary, folder)
    planned = case_scenarios(sc, overrides)  # as run_scenario: the case's set, then ``set``
    if not sc.cases:
        sc = planned[None]
        summary, data = run_single(sc, None, resolve, progress=progress, stepping=stepping)
        return Result(sc, summary, data)
    cases: dict[str, Result] = {}
    for case in sc.cases:
        one = planned[case.name]
        summary, data = run_single(one, None, resolve, progress=progress, stepping=stepping)
        summary.update(case=case.name, label=case.display)
        if case.law is not None:
            summary.update(law=case.law, note=case.note)
        cases[case.name] = Result(one, summary, data)
        if summary["status"] == "interrupted":
            break
    failed = [r for r in cases.values() if not r.ok]
    summary = {
        "scenario": sc.name,
        "status": failed[0].status if failed else "ok",
        "message": failed[0].summary["message"] if failed else "completed",
        "cases": [r.summary for r in cases.values()],
    }
    return Result(sc, summary, cases=cases)


def _read_back(sc: Scenario, summary: dict[str, Any], folder: Path) -> Result:
    from kneecosim.orchestration.outputs.recorder import read_results

    def data(where: Path) -> dict[str, np.ndarray]:
        csv = where / "results.csv"
        return read_results(csv) if csv.is_file() else {}

    if not summary.get("cases"):
        return Result(sc, summary, data(folder), out=folder)
    cases = {
        c["case"]: Result(sc, c, data(folder / c["case"]), out=folder / c["case"])
        for c in summary["cases"]
    }
    return Result(sc, summary, cases=cases, out=folder)


def build(
    names: Sequence[str] | None = None, build_dir: str | Path | None = None, force: bool = False
) -> list[Path]:
    """Build kneecosim FMUs (only those out of date unless ``force``).

    Parameters
    ----------
    names : sequence of str, optional
        FMU names (default: all, see ``kneecosim list``).
    build_dir : str or Path, optional
        Where to put the .fmu files.
    force : bool
        Rebuild even if up to date.

    Returns
    -------
    list of Path
        The built (or already up-to-date) FMU files.
    """
    from kneecosim.fmus.build import build_all

    if isinstance(names, str) or not (names is None or isinstance(names, Sequence)):
        raise UsageError(f'names: expected a list of FMU names, e.g. ["KneeJoint"], got {names!r}')
    known = known_fmus()
    chosen = list(names) if names is not None else known
    unknown = [n for n in chosen if n not in known]
    if unknown:
        raise UsageError(f"unknown FMU(s) {', '.join(unknown)} (known: {', '.join(known)})")
    return build_all(chosen, Path(build_dir) if build_dir is not None else None, force)


def sweep(
    sweep: str | Path,
    out: str | Path | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    build_dir: str | Path | None = None,
    progress: bool = False,
    figure: bool = True,
    samples: int | None = None,
    native: bool | None = None,
) -> Any:
    """Run (or resume) a parameter sweep; returns its ``SweepReport``.

    Parameters
    ----------
    sweep : str or Path
        A sweep file, or a shipped sweep's name (``"fes_patients"``).
    out : str or Path, optional
        Output folder (default ``runs/<name>``); started again with the same folder, finished
        runs are kept.
    scheduler : str, optional
        Address of a running Dask scheduler (default: a local cluster).
    workers : int, optional
        Local worker processes (default: all cores; 0: one run after another, no Dask).
    build_dir : str or Path, optional
        Where the kneecosim FMUs are built.
    progress, figure : bool
        Show a progress bar; draw the sweep figure (sensitivity.png for a Sobol or Morris
        sweep).
    samples : int, optional
        Replace the file's ``samples`` (random draws, or a Sobol / Morris design's base samples).
    native : bool, optional
        Run every block that has a native C twin as that twin (default: the file's ``native``).
    """
    from kneecosim.app.native import native_scenario
    from kneecosim.orchestration.sweep.run import run_sweep

    path = Path(sweep)
    if not path.is_file() and path.suffix == "" and "/" not in str(sweep):
        try:
            from kneecosim.resources import shipped_sweeps
        except ImportError:  # deliberate: no shipped sweeps in this layout
            shipped_sweeps = dict
        path = shipped_sweeps().get(str(sweep), path)
    resolve = fmu_resolver(Path(build_dir) if build_dir is not None else None)
    return run_sweep(
        path,
        resolve,
        out,
        scheduler=scheduler,
        workers=workers,
        progress=progress,
        figure=figure,
        samples=samples,
        native=native,
        native_swap=lambda scenario: native_scenario(scenario)[0],
    )


def scenarios() -> dict[str, Path]:
    """The shipped scenarios, name -> file (``kneecosim.run(name)`` runs one)."""
    return shipped_scenarios()


__all__ = ["Result", "build", "find_scenario", "run", "scenarios", "sweep"]
