"""Run options shared by the command line and the Python API: which scenario, what to change.

- :func:`find_scenario`: a scenario by path, or a shipped one by name (``fes_step``);
- :func:`load_any`: a scenario file (.toml, or an SSP package .ssp);
- :class:`RunOptions` / :func:`with_run_options`: fmpy-style options (start and stop time, base
  step, per-instance steps, algorithm, output interval and variables, swapped FMUs) applied to a
  copy of the scenario, checked, each error naming its option;
- :func:`parse_overrides`, :func:`load_params_file`, :func:`make_output_folder`.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from kneecosim.errors import UsageError
from kneecosim.orchestration.scenario import (
    Scenario,
    ScenarioError,
    check_times,
    load_scenario,
    parse_override,
)

ALGORITHMS = ("gauss-seidel", "jacobi")


def _load_ssp(path: Path) -> Scenario:
    from kneecosim.orchestration.ssp import load_ssp

    return load_ssp(path)


SCENARIO_LOADERS: dict[str, Any] = {".toml": load_scenario, ".ssp": _load_ssp}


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
    """A copy of ``scenario`` with ``options`` applied and checked (the original is unchanged)."""
    sc = copy.deepcopy(scenario)
    for option, value in (
        ("--step-size", options.step_size),
        ("--output-interval", options.output_interval),
    ):
        _positive(value, option)
    if options.start_time is not None:
        if not math.isfinite(options.start_time):
            raise UsageError(f"--start-time {options.start_time}: must be a finite time")
        sc.start_time = float(options.start_time)
        late = [e.time for e in sc.events if e.time < sc.start_time]
        if late:
            raise UsageError(
                f"--start-time {options.start_time}: {sc.where} has events before it "
                f"(at t = {', '.join(f'{t:g}' for t in late)} s)"
            )
    if options.stop_time is not None:
        if not math.isfinite(options.stop_time) or options.stop_time <= sc.start_time:
            raise UsageError(
                f"--stop-time {options.stop_time} must be after the start time {sc.start_time}"
            )
        sc.stop_time = float(options.stop_time)
    if options.step_size is not None:
        sc.step = float(options.step_size)
    if options.output_interval is not None:
        sc.output_interval = float(options.output_interval)
    elif options.step_size is not None and sc.output_interval < sc.step:
        sc.output_interval = sc.step
    if options.algorithm is not None:
        if options.algorithm not in ALGORITHMS:
            raise UsageError(f"--algorithm {options.algorithm}: not one of {', '.join(ALGORITHMS)}")
        sc.algorithm = options.algorithm
    for name, step in options.steps.items():
        _instance(sc, name, "--step")
        _positive(float(step), f"--step {name}=")
        sc.components[name].step = float(step)
    for name, fmu in options.fmus.items():
        _instance(sc, name, "--fmu")
        sc.components[name].fmu = _fmu_reference(fmu)
    if options.output_variables is not None:
        bad = [v for v in options.output_variables if "." not in v]
        if bad or not options.output_variables:
            raise UsageError(
                f"--output-variables: expected instance.variable names, got "
                f"{', '.join(bad) or 'none'}"
            )
        sc.record = list(options.output_variables)
        _keep_what_is_recorded(sc)
    _check_steps(sc)
    try:
        check_times(sc)
    except ScenarioError as exc:
        raise UsageError(f"run options: {exc}") from None
    return sc


def _keep_what_is_recorded(sc: Scenario) -> None:
    """After ``--output-variables``: the metrics (and their criteria) and the figure panels
    that need a signal no longer recorded are left out, not failed (the user chose the
    columns). What is left out is listed in ``sc.raw["left_out"]``."""
    recorded = {"time", *(sc.record or [])}
    kept, dropped = [], []
    for spec in sc.metrics:
        needs = {spec.get("signal"), spec.get("reference")} - {None}
        parts = {spec.get("numerator"), spec.get("denominator")} - {None}  # ratios of metrics
        if needs <= recorded and not parts & set(dropped):
            kept.append(spec)
        else:
            dropped.append(spec.get("name"))
    sc.metrics = kept
    sc.criteria = [c for c in sc.criteria if c.get("metric") not in dropped]
    panels = [p for p in sc.plot.get("panels", []) if set(p.get("signals", [])) <= recorded]
    left_out = [f"metric {name}" for name in dropped]
    if len(panels) != len(sc.plot.get("panels", [])):
        left_out.append("figure panels of unrecorded signals")
        sc.plot = {**sc.plot, "panels": panels}
    sc.raw = {**sc.raw, "left_out": left_out}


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


def _check_steps(sc: Scenario) -> None:
    for comp in sc.components.values():
        if comp.step is None:
            continue
        ratio = comp.step / sc.step
        if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio):
            raise UsageError(
                f"{sc.where}: component '{comp.name}': step {comp.step} s is not an integer "
                f"multiple of the base step {sc.step} s"
            )


def load_params_file(path: Path, scenario: Scenario) -> dict[str, Any]:
    """``--params FILE``: TOML of ``"instance.variable" = value`` (or ``[instance]`` tables)
    start-value overrides for components of ``scenario``; one-line UsageError otherwise."""
    import tomllib

    from kneecosim.orchestration.scenario import toml_error_line

    if not path.is_file():
        raise UsageError(f"--params {path}: no such file")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise UsageError(f"--params {path}: not a UTF-8 text file") from None
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"--params {toml_error_line(path, exc)}") from None
    flat: dict[str, Any] = {}
    pending = list(data.items())
    while pending:
        key, value = pending.pop(0)
        if isinstance(value, dict):
            pending.extend((f"{key}.{k}", v) for k, v in value.items())
        elif isinstance(value, (bool, int, float, str)):
            flat[key] = value
        else:
            raise UsageError(
                f"--params {path}: {key}: a start value must be a number, boolean or string"
            )
    for key in flat:
        instance = key.split(".", 1)[0]
        if "." not in key or instance not in scenario.components:
            raise UsageError(
                f"--params {path}: {key}: not 'instance.variable' of a component of "
                f"{scenario.where} (components: {', '.join(scenario.components)})"
            )
    return flat


def make_output_folder(out: Path) -> None:
    """Create the output folder now, so that a bad --out fails before the run, not after."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".kneecosim-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        reason = exc.strerror or str(exc)
        where = f" ({exc.filename})" if exc.filename and str(exc.filename) != str(out) else ""
        raise UsageError(f"--out {out}: cannot write the output folder: {reason}{where}") from None
