"""Run options shared by the command line and the Python API: which scenario, what to change.

- :func:`find_scenario`: a scenario by path, or a shipped one by name (``fes_step``);
- :func:`load_any`: a scenario file (.toml, or an SSP package .ssp);
- :class:`RunOptions` / :func:`with_run_options`: fmpy-style options (start and stop time, base
  step, per-instance steps, algorithm, output interval and variables, swapped FMUs) applied to a
  copy of the scenario, checked, each error naming its option;
- :func:`parse_overrides`, :func:`load_params_file`, :func:`make_output_folder`.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from kneecosim.errors import UsageError

if TYPE_CHECKING:  # the schema (pydantic) is imported when a scenario is read, not for --help
    from kneecosim.orchestration.scenario.schema import Scenario

ALGORITHMS = ("gauss-seidel", "jacobi")


def _load_ssp(path: Path) -> Scenario:
    from kneecosim.orchestration.ssp.read import load_ssp

    return load_ssp(path)


def _load_toml(path: Path) -> Scenario:
    from kneecosim.orchestration.scenario.schema import load_scenario

    return load_scenario(path)


SCENARIO_LOADERS: dict[str, Any] = {".toml": _load_toml, ".ssp": _load_ssp}


def shipped_scenarios() -> dict[str, Path]:
    """The scenarios shipped as package data, by name (empty if there are none)."""
    try:
        from kneecosim.resources import shipped_scenarios as shipped
    except ImportError:  # deliberate: an older layout without kneecosim.resources
        return {}
    return shipped()


def find_scenario(reference: str | Path) -> Path:
    """The scenario file ``reference`` names: a path (anything existing, with a suffix or a
    folder), else a shipped scenario's name.

    Raises
    ------
    UsageError
        Neither a file nor a shipped scenario (the message lists the shipped ones).
    """
    path = Path(reference)
    text = str(reference)
    if path.exists() or path.suffix or "/" in text or "\\" in text:
        return path  # a file (its loader reports what is wrong with it)
    shipped = shipped_scenarios()
    if text in shipped:
        return shipped[text]
    names = ", ".join(shipped) or "none shipped"
    raise UsageError(f"{text}: neither a scenario file nor a shipped scenario ({names})")


def load_any(reference: str | Path) -> Scenario:
    """A scenario from a file (TOML or SSP by extension) or a shipped scenario's name."""
    path = find_scenario(reference)
    loader = SCENARIO_LOADERS.get(path.suffix.lower())
    if loader is None:
        raise UsageError(
            f"{path}: unsupported scenario format '{path.suffix}' "
            f"(supported: {', '.join(sorted(SCENARIO_LOADERS))})"
        )
    return loader(path)


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """``--set`` items ``instance.variable=value`` -> {"instance.variable": value}."""
    from kneecosim.orchestration.scenario.schema import parse_override

    overrides: dict[str, Any] = {}
    for item in items:
        instance, variable, value = parse_override(item)
        overrides[f"{instance}.{variable}"] = value
    return overrides


def _pairs(items: dict[str, Any] | list[str] | None, option: str) -> dict[str, str]:
    """``INST=VALUE`` items (or a dict) -> {inst: value}."""
    if items is None:
        return {}
    if isinstance(items, dict):
        return {str(k): v for k, v in items.items()}
    out: dict[str, str] = {}
    for item in items:
        if "=" not in item or not item.split("=", 1)[0].strip():
            raise UsageError(f"{option} '{item}': expected INSTANCE=VALUE")
        key, value = item.split("=", 1)
        out[key.strip()] = value.strip()
    return out


@dataclass(frozen=True)
class RunOptions:
    """What a run changes of its scenario (None / empty: keep the scenario's).

    Attributes
    ----------
    start_time, stop_time : float, optional
        Simulated start and stop time, s.
    step_size : float, optional
        The base communication step, s.
    steps : dict
        Instance -> its communication step, s (an integer multiple of the base step).
    algorithm : str, optional
        ``"gauss-seidel"`` or ``"jacobi"``.
    output_interval : float, optional
        Time between recorded rows, s (an integer multiple of the base step).
    output_variables : list of str, optional
        The recorded ``instance.variable`` names (``time`` always comes first).
    fmus : dict
        Instance -> an FMU file (or kneecosim FMU name) replacing the scenario's.
    """

    start_time: float | None = None
    stop_time: float | None = None
    step_size: float | None = None
    steps: dict[str, Any] = field(default_factory=dict)
    algorithm: str | None = None
    output_interval: float | None = None
    output_variables: list[str] | None = None
    fmus: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_arguments(cls, args: Any) -> RunOptions:
        """From parsed command-line arguments (see ``kneecosim.cli``)."""
        variables = None
        if getattr(args, "output_variables", None):
            variables = [v.strip() for v in ",".join(args.output_variables).split(",")]
            variables = [v for v in variables if v]
        steps = {k: _number(v, f"--step {k}") for k, v in _pairs(args.step, "--step").items()}
        return cls(
            start_time=args.start_time,
            stop_time=args.stop_time,
            step_size=args.step_size,
            steps=steps,
            algorithm=args.algorithm,
            output_interval=args.output_interval,
            output_variables=variables,
            fmus=_pairs(args.fmu, "--fmu"),
        )


def _number(text: Any, option: str) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        raise UsageError(f"{option}: '{text}' is not a number") from None


def _positive(value: float | None, option: str) -> None:
    if value is not None and (not math.isfinite(value) or value <= 0):
        raise UsageError(f"{option} {value}: must be a positive number of seconds")


def _instance(scenario: Scenario, name: str, option: str) -> None:
    if name not in scenario.components:
        raise UsageError(
            f"{option} {name}=...: no component '{name}' in {scenario.where} "
            f"(components: {', '.join(scenario.components)})"
        )


def with_run_options(scenario: Scenario, options: RunOptions) -> Scenario:
    """A new scenario with ``options`` applied, validated again (the original is unchanged)."""
    for option, value in (
        ("--step-size", options.step_size),
        ("--output-interval", options.output_interval),
    ):
        _positive(value, option)
    sim: dict[str, Any] = {}
    if options.start_time is not None:
        if not math.isfinite(options.start_time):
            raise UsageError(f"--start-time {options.start_time}: must be a finite time")
        sim["start_time"] = float(options.start_time)
        late = [e.time for e in scenario.events if e.time < options.start_time]
        if late:
            raise UsageError(
                f"--start-time {options.start_time}: {scenario.where} has events before it "
                f"(at t = {', '.join(f'{t:g}' for t in late)} s)"
            )
    start = sim.get("start_time", scenario.start_time)
    if options.stop_time is not None:
        if not math.isfinite(options.stop_time) or options.stop_time <= start:
            raise UsageError(
                f"--stop-time {options.stop_time}: must be a finite time after the start "
                f"time {start}"
            )
        sim["stop_time"] = float(options.stop_time)
    if options.step_size is not None:
        sim["step"] = float(options.step_size)
    if options.output_interval is not None:
        sim["output_interval"] = float(options.output_interval)
    if options.algorithm is not None:
        if options.algorithm not in ALGORITHMS:
            raise UsageError(f"--algorithm {options.algorithm}: not one of {', '.join(ALGORITHMS)}")
        sim["algorithm"] = options.algorithm
    changes: dict[str, Any] = {}
    if sim:
        changes["simulation"] = scenario.simulation.model_copy(update=sim)
    components = dict(scenario.components)
    for name, step in options.steps.items():
        _instance(scenario, name, "--step")
        _positive(float(step), f"--step {name}=")
        components[name] = components[name].model_copy(update={"step": float(step)})
    for name, fmu in options.fmus.items():
        _instance(scenario, name, "--fmu")
        components[name] = components[name].model_copy(update={"fmu": _fmu_reference(fmu)})
    if options.steps or options.fmus:
        changes["components"] = components
    if options.output_variables is not None:
        bad = [v for v in options.output_variables if "." not in v]
        if bad or not options.output_variables:
            raise UsageError(
                "--output-variables: expected instance.variable names, got "
                f"{', '.join(bad) or 'none'}"
            )
        changes.update(_keep_what_is_recorded(scenario, list(options.output_variables)))
    if not changes:
        return scenario
    from kneecosim.orchestration.scenario.schema import ScenarioError

    try:
        return scenario.replaced(**changes)
    except ScenarioError as exc:
        raise UsageError(f"{_given(options)}: {exc}") from None


def _given(options: RunOptions) -> str:
    """The options given, as typed on the command line (for an error message)."""
    words = [
        f"--{name.replace('_', '-')} {value}"
        for name in ("start_time", "stop_time", "step_size", "algorithm", "output_interval")
        if (value := getattr(options, name)) is not None
    ]
    words += [f"--step {k}={v}" for k, v in options.steps.items()]
    words += [f"--fmu {k}={v}" for k, v in options.fmus.items()]
    if options.output_variables is not None:
        words.append(f"--output-variables {','.join(options.output_variables)}")
    return ", ".join(words) or "run options"


def _keep_what_is_recorded(sc: Scenario, record: list[str]) -> dict[str, Any]:
    """``--output-variables``: the record, and the metrics (with their criteria) and figure
    panels that need only recorded signals; the others are left out, not failed (the user
    chose the columns)."""
    recorded = {"time", *record}
    kept, dropped = [], set()
    for metric in sc.metrics:
        parts = {metric.numerator, metric.denominator} - {None}  # a ratio of earlier metrics
        if set(metric.columns) <= recorded and not parts & dropped:
            kept.append(metric)
        else:
            dropped.add(metric.name)
    panels = [p for p in sc.plot.panels if {*p.signals, *p.shared} <= recorded]
    return {
        "record": record,
        "metrics": kept,
        "criteria": [c for c in sc.criteria if c.metric not in dropped],
        "plot": sc.plot.model_copy(update={"panels": panels}),
        "report": None,  # how `kneecosim report` shows the full run: not this one
    }


def _fmu_reference(fmu: Any) -> str:
    """A swapped FMU: a file (made absolute, so it does not depend on the scenario's folder)
    or a kneecosim FMU name."""
    text = str(fmu)
    if text.endswith(".fmu") or "/" in text or "\\" in text:
        path = Path(text).expanduser().resolve()
        if not path.is_file():
            raise UsageError(f"--fmu ...={text}: no such FMU file")
        return str(path)
    return text


def load_params_file(path: Path, scenario: Scenario) -> dict[str, Any]:
    """``--params FILE``: start values for components of ``scenario`` (see params_file)."""
    from kneecosim.orchestration.scenario.params_file import load_params_file as load

    return load(path, scenario)


def make_output_folder(out: Path) -> None:
    """Create the output folder now, so that a bad --out fails before the run, not after."""
    import tempfile

    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".kneecosim-write-test-", dir=out)  # O_EXCL: new
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        reason = exc.strerror or str(exc)
        where = f" ({exc.filename})" if exc.filename and str(exc.filename) != str(out) else ""
        raise UsageError(f"--out {out}: cannot write the output folder: {reason}{where}") from None


def claim_output_folder(out: Path) -> None:
    """Lock ``out`` for this run: a second run into it, or into a folder inside or around it,
    is exit 2. (The run itself checks the folder and removes the previous run's files once its
    input is checked: :func:`~kneecosim.orchestration.outputs.run_folder.prepare_output_folder`.)"""
    from kneecosim.orchestration.outputs.run_folder import lock_output_folder

    try:
        lock_output_folder(out)
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot use the output folder: {exc.strerror}") from None
