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
    find_scenario,
    load_any,
    make_output_folder,
    shipped_scenarios,
    with_run_options,
)
from kneecosim.app.resolve import fmu_resolver, known_fmus
from kneecosim.errors import UsageError
from kneecosim.orchestration.scenario.schema import Scenario, apply_overrides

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


def _scenario(scenario: str | Path | Scenario) -> Scenario:
    if isinstance(scenario, Scenario):
        return scenario  # frozen: every change below makes a new one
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
    realtime: float = 0.0,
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
    realtime : float
        Pace the run to the wall clock at this factor (simulated seconds per wall second, the
        CLI's ``--realtime-factor``); 0: as fast as it goes. The summary's ``realtime`` gives
        each step's lateness, the deadline misses and the overruns per instance.

    Returns
    -------
    Result
        A failed run is a Result too (``result.ok`` is False, ``result.summary["message"]``
        and ``["fmu_log"]`` say why); bad input raises.
    """
    from kneecosim.orchestration.master.pacing import Realtime
    from kneecosim.orchestration.outputs.metrics import criteria_for_case
    from kneecosim.orchestration.runner import run_scenario, run_single

    if not (realtime >= 0 and realtime != float("inf")):
        raise UsageError(f"realtime={realtime}: a factor >= 0 (0: not paced)")
    pace = Realtime(float(realtime)) if realtime > 0 else None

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
    if out is not None:
        folder = Path(out)
        make_output_folder(folder)
        summary = run_scenario(
            sc, folder, resolve, overrides, progress=progress, stepping=stepping, realtime=pace
        )
        return _read_back(sc, summary, folder)
    if not sc.cases:
        sc = apply_overrides(sc, overrides)
        summary, data = run_single(
            sc, None, resolve, progress=progress, stepping=stepping, realtime=pace
        )
        return Result(sc, summary, data)
    cases: dict[str, Result] = {}
    for case in sc.cases:  # as run_scenario: the case's set, then ``set``
        one = apply_overrides(sc, case.set, where=f"case '{case.name}'")
        one = apply_overrides(one, overrides).renamed(f"{sc.name}/{case.name}")
        # the case's own criteria, as run_scenario chooses them (``cases = [...]`` in a criterion)
        one = one.model_copy(update={"criteria": criteria_for_case(one.criteria, case.name)})
        summary, data = run_single(
            one, None, resolve, progress=progress, stepping=stepping, realtime=pace
        )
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
        Show a progress bar; draw the sweep figure.
    """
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
        path, resolve, out, scheduler=scheduler, workers=workers, progress=progress, figure=figure
    )


def scenarios() -> dict[str, Path]:
    """The shipped scenarios, name -> file (``kneecosim.run(name)`` runs one)."""
    return shipped_scenarios()


__all__ = ["Result", "build", "find_scenario", "run", "scenarios", "sweep"]
