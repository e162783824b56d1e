"""Sweep files (TOML) -> a validated, frozen :class:`SweepSpec`; the cases they expand to.

Format: see :mod:`kneecosim.orchestration.sweep.run` and docs/scenario_format.md. Draws are made up
front, one random stream per parameter (seeded by the sweep seed and the parameter name), so the
same seed gives the same cases whatever runs them.
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, PrivateAttr, model_validator

from kneecosim.orchestration.scenario.base import (
    FileModel,
    PlainName,
    Positive,
    Real,
    ScenarioError,
    Value,
    VariableRef,
    fail,
    read_toml,
    validate,
)
from kneecosim.orchestration.scenario.metric_tables import Metric

#: most runs one sweep file may expand to (a bound, so a typo cannot ask for 1e9 runs)
MAX_RUNS = 100_000


class Grid(FileModel):
    """``grid = { start, stop, num }``: num evenly spaced values (both ends included)."""

    start: Real
    stop: Real
    num: int = Field(ge=1, le=MAX_RUNS)


class Normal(FileModel):
    """``normal = { mean?, sd | relative_sd }`` (mean: the base value when omitted)."""

    mean: Real | None = None
    sd: Annotated[float, Field(ge=0, allow_inf_nan=False)] | None = None
    relative_sd: Annotated[float, Field(ge=0, allow_inf_nan=False)] | None = None

    @model_validator(mode="after")
    def _one_sd(self) -> Normal:
        if (self.sd is None) == (self.relative_sd is None):
            raise fail("normal needs one of sd or relative_sd")
        return self


class Uniform(FileModel):
    """``uniform = { low, high }`` or ``{ relative, mean? }`` (mean x [1 - r, 1 + r])."""

    low: Real | None = None
    high: Real | None = None
    relative: Annotated[float, Field(ge=0, allow_inf_nan=False)] | None = None
    mean: Real | None = None

    @model_validator(mode="after")
    def _bounds(self) -> Uniform:
        bounds = (self.low is not None) + (self.high is not None)
        if (self.relative is None) == (bounds == 0) or bounds == 1:
            raise fail("uniform needs low and high, or relative")
        if self.mean is not None and self.relative is None:
            raise fail("uniform mean goes with relative only")
        if bounds == 2 and self.high < self.low:
            raise fail("uniform high is below low")
        return self


class SweepParameter(FileModel):
    """``[[parameters]]``: one varied ``instance.variable``."""

    name: VariableRef
    values: list[Value] | None = Field(None, min_length=1, description="a grid axis of values")
    grid: Grid | None = None
    normal: Normal | None = None
    uniform: Uniform | None = None
    source: str | None = Field(None, description="where the spread comes from")

    @model_validator(mode="after")
    def _one_way(self) -> SweepParameter:
        given = [k for k in ("values", "grid", "normal", "uniform") if getattr(self, k) is not None]
        if len(given) != 1:
            raise fail(f"parameter {self.name}: give exactly one of values, grid, normal, uniform")
        return self

    @property
    def kind(self) -> str:
        """How the parameter varies: ``"normal"``, ``"uniform"`` or ``"values"`` (list or grid)."""
        return "normal" if self.normal else "uniform" if self.uniform else "values"

    @property
    def random(self) -> bool:
        """Whether the parameter is drawn at random (normal or uniform)."""
        return self.kind != "values"

    @property
    def points(self) -> tuple[Any, ...]:
        """The grid axis (``values`` or ``grid``); empty for a random parameter."""
        if self.values is not None:
            return tuple(self.values)
        if self.grid is not None:
            return tuple(np.linspace(self.grid.start, self.grid.stop, self.grid.num).tolist())
        return ()

    @property
    def options(self) -> dict[str, float]:
        """The distribution's options (mean, std, low, high, ...) as given."""
        table = self.normal or self.uniform
        return {} if table is None else table.model_dump(exclude_none=True)


class SweepTable(FileModel):
    """``[sweep]``."""

    name: PlainName | None = Field(None, description="default output folder (default: stem)")
    description: str = ""
    base: str = Field(min_length=1, description="the base scenario, relative to this file")
    samples: int | None = Field(None, ge=1, le=MAX_RUNS, description="random draws")
    seed: int | None = Field(None, ge=0, description="needed with random parameters")
    stop_time: Positive | None = None
    output_interval: Positive | None = None
    set: dict[VariableRef, Value] = Field(default_factory=dict, description="fixed overrides")
    cases: list[str] | None = Field(
        None, min_length=1, description="the base scenario's cases to run (default: every one)"
    )
    isolation: Literal["worker", "process"] = "worker"
    method: Literal["random", "sobol", "morris"] = Field(
        "random",
        description="random: independent draws; sobol: Saltelli sampling and Sobol' indices; "
        "morris: Morris trajectories and elementary effects (SALib)",
    )
    native: bool = Field(False, description="run every block that has one as its native C twin")
    reuse: bool = Field(
        True,
        description="a worker resets its FMU instances (fmi2Reset / fmi3Reset) and reuses them "
        "for its next run instead of loading and instantiating them again",
    )
    results: bool | None = Field(
        None,
        description="keep each run's results file (default: yes for random, no for sobol and "
        "morris, whose thousands of runs need only their metrics)",
    )


class SensitivityTable(FileModel):
    """``[sensitivity]``: the settings of a ``method = "sobol"`` or ``"morris"`` sweep."""

    outputs: list[str] | None = Field(
        None, min_length=1, description="metrics analysed (default: all the sweep's metrics)"
    )
    second_order: bool = Field(True, description="sobol: the second-order indices S2 too")
    levels: int = Field(4, ge=2, le=100, description="morris: grid levels of each trajectory")
    resamples: int = Field(100, ge=10, le=100_000, description="bootstrap resamples (conf)")
    confidence: float = Field(0.95, gt=0, lt=1, description="level of the confidence intervals")


class SweepFigure(FileModel):
    """``[figure]``: envelope of one recorded signal + histograms of the metrics."""

    signal: VariableRef | None = None
    scale: Real = 1.0
    ylabel: str | None = Field(None, description="y axis label with its unit")
    reference: VariableRef | None = None
    percentiles: Annotated[list[Real], Field(min_length=2, max_length=2)] = [5.0, 95.0]
    metrics: list[str] | None = Field(None, description="metrics shown (default: all)")
    label: str | None = Field(None, description="readable name of the signal, e.g. knee angle")
    labels: dict[str, str] = Field(
        default_factory=dict,
        description="readable name with its unit of each metric shown, e.g. "
        '`settling_time = "settling time after the step (s)"`',
    )

    @model_validator(mode="after")
    def _ordered(self) -> SweepFigure:
        low, high = self.percentiles
        if not 0 <= low < high <= 100:
            raise fail("percentiles must be [low, high] with 0 <= low < high <= 100")
        return self


class SweepSpec(FileModel):
    """A whole sweep file, validated."""

    sweep: SweepTable
    parameters: list[SweepParameter] = Field(default_factory=list)
    metrics: list[Metric] = Field(default_factory=list)
    figure: SweepFigure = Field(default_factory=SweepFigure)
    sensitivity: SensitivityTable = Field(default_factory=SensitivityTable)

    _path: Path = PrivateAttr(Path("sweep.toml"))

    @model_validator(mode="after")
    def _consistent(self) -> SweepSpec:
        names = [p.name for p in self.parameters]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise fail(f"parameters: {', '.join(twice)} given twice")
        clash = sorted(set(self.sweep.set) & set(names))
        if clash:
            raise fail(f"sweep.set: {', '.join(clash)} is both set and varied")
        if any(p.random for p in self.parameters):
            if self.sweep.samples is None:
                raise fail("sweep.samples: samples = N is needed with random parameters")
            if self.sweep.seed is None:
                raise fail("sweep.seed: seed = N (an integer >= 0) is needed")
        if self.method != "random":
            from kneecosim.orchestration.sweep.sensitivity import check_design

            check_design(self)
        runs = self.design_rows
        for p in self.parameters:
            runs *= max(1, len(p.points))
        if runs > MAX_RUNS:
            raise fail(f"the sweep expands to {runs} runs (at most {MAX_RUNS})")
        return self

    def model_post_init(self, context: Any) -> None:
        """Keep the file the sweep was read from (pydantic's hook; ``context["path"]``)."""
        if isinstance(context, dict) and context.get("path") is not None:
            self._path = Path(context["path"])

    @property
    def path(self) -> Path:
        """The sweep file."""
        return self._path

    @property
    def name(self) -> str:
        """``[sweep] name``, else the file's stem."""
        return self.sweep.name or self._path.stem

    @property
    def description(self) -> str:
        """``[sweep] description``."""
        return self.sweep.description

    @property
    def base(self) -> Path:
        """The base scenario, resolved against the sweep file's folder."""
        return (self._path.parent / self.sweep.base).resolve()

    @property
    def samples(self) -> int:
        """``[sweep] samples``: draws per grid point (1 without random parameters)."""
        return 1 if self.sweep.samples is None else self.sweep.samples

    @property
    def seed(self) -> int:
        """``[sweep] seed`` (0 if not given)."""
        return 0 if self.sweep.seed is None else self.sweep.seed

    @property
    def sampled(self) -> list[str]:
        """The random parameters, in the file's order (the columns of a sample design)."""
        return [p.name for p in self.parameters if p.random]

    @property
    def fixed(self) -> dict[str, Any]:
        """``[sweep] set``: parameter values every run shares."""
        return dict(self.sweep.set)

    @property
    def stop_time(self) -> float | None:
        """``[sweep] stop_time``, overriding the scenario's; None keeps it."""
        return self.sweep.stop_time

    @property
    def output_interval(self) -> float | None:
        """``[sweep] output_interval``, overriding the scenario's; None keeps it."""
        return self.sweep.output_interval

    @property
    def isolation(self) -> str:
        """``[sweep] isolation``: ``"worker"`` (runs share a Dask worker) or ``"process"``."""
        return self.sweep.isolation

    @property
    def method(self) -> str:
        """``[sweep] method``: ``"random"`` or a sensitivity design (``"sobol"``, ``"morris"``)."""
        return self.sweep.method

    @property
    def keep_results(self) -> bool:
        """Whether each run keeps its results (``[sweep] results``; by default random sweeps)."""
        return self.method == "random" if self.sweep.results is None else self.sweep.results

    @property
    def design_rows(self) -> int:
        """Points of the sample design: ``samples`` draws, or the rows of a Saltelli or Morris
        design of ``samples`` base samples (each run with every grid point)."""
        if self.method == "random":
            return self.samples
        from kneecosim.orchestration.sweep.sensitivity import design_size

        return design_size(self)


def load_sweep(path: str | Path, samples: int | None = None) -> SweepSpec:
    """Read and check a sweep file (its parameters are checked against the FMUs later);
    ``samples`` replaces the file's ``[sweep] samples`` (``--samples N``)."""
    path = Path(path).resolve()
    data = read_toml(path, "sweep")
    if samples is not None:
        table = data.get("sweep")
        if isinstance(table, dict):
            if table.get("samples") is None:
                raise ScenarioError(f"{path}: --samples {samples}: this sweep draws no samples")
            data = {**data, "sweep": {**table, "samples": samples}}
    return validate(SweepSpec, data, str(path), path=path)


@dataclass(frozen=True)
class SweepCase:
    """One run of a sweep.

    Attributes
    ----------
    run_id : str
        Its folder name under ``runs/`` and its row in runs.csv.
    sample : int
        The draw's number at its grid point.
    values : dict
        Varied parameter to value, in the sweep file's order.
    group : str
        The grid point, e.g. ``"controller.mode=mpc"`` (``""`` without a grid).
    """

    run_id: str
    sample: int
    values: dict[str, Any]  # varied parameter -> value, in the sweep file's order
    group: str  # the grid point, e.g. "case=mpc, knee.phi0=0.4" ("" without a grid)
    case: str | None = None  # the base scenario's case this run is (None: a base without cases)


def _parameter_stream(seed: int, name: str) -> np.random.Generator:
    """One independent stream per parameter: adding a parameter leaves the others' draws."""
    return np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(name.encode())]))


def draw(spec: SweepParameter, center: float | None, samples: int, seed: int) -> list[float]:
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


def cell(value: Any) -> str:
    """A CSV cell: floats with repr (exact, the same for every run of the same seed)."""
    if value is None:
        return ""
    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    if isinstance(value, float | np.floating):
        return repr(float(value))
    return str(value)


def expand_cases(
    spec: SweepSpec,
    centers: dict[str, float | None],
    case_names: Sequence[str | None] = (None,),
) -> list[SweepCase]:
    """Every sample x every grid point, with run ids that sort in that order.

    ``case_names``: the base scenario's cases to run (the first axis of the grid, so that every
    case runs on the same draws); ``(None,)`` for a base without cases. The samples are random
    draws, or the points of a Sobol / Morris design (``method``).
    """
    if spec.method == "random":
        drawn = {
            p.name: draw(p, centers.get(p.name), spec.samples, spec.seed)
            for p in spec.parameters
            if p.random
        }
    else:
        from kneecosim.orchestration.sweep.sensitivity import design

        matrix = design(spec, centers)
        drawn = {name: matrix[:, j].tolist() for j, name in enumerate(spec.sampled)}
    rows = spec.design_rows
    grid: list[dict[str, Any]] = [{"case": name} for name in case_names]
    for axis in (p for p in spec.parameters if not p.random):
        grid = [{**point, axis.name: v} for point in grid for v in axis.points]
    width = max(4, len(str(rows - 1)))
    gwidth = len(str(len(grid) - 1))
    cases = []
    for s in range(rows):
        for g, point in enumerate(grid):
            run_id = f"{s:0{width}d}" + (f"-{g:0{gwidth}d}" if len(grid) > 1 else "")
            values = {
                p.name: drawn[p.name][s] if p.random else point[p.name] for p in spec.parameters
            }
            group = ", ".join(f"{k}={cell(v)}" for k, v in point.items() if v is not None)
            cases.append(SweepCase(run_id, s, values, group, point["case"]))
    return cases
