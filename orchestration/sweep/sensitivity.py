"""Global sensitivity analysis of a sweep through SALib: the sample design and the indices.

``method = "sobol"`` draws a Saltelli design (Sobol' sequence, scrambled with the sweep seed) of
``samples`` base samples, ``N (2D + 2)`` points for D parameters (``N (D + 2)`` without the
second-order indices), and estimates each metric's first-order ``S1``, total ``ST`` and
second-order ``S2`` Sobol' indices with bootstrap confidence intervals (Saltelli 2002; Saltelli
et al. 2010). ``method = "morris"`` draws ``samples`` Morris trajectories of ``D + 1`` points on a
``levels`` grid and gives the elementary effects' ``mu``, ``mu_star`` (with its confidence
interval) and ``sigma`` (Morris 1991; Campolongo et al. 2007). Parameters take bounds
(``uniform``) or, for Sobol, a normal distribution (``normal``); ``values`` / ``grid``
parameters stay grid axes, and each grid point is analysed on its own.

The analysis reads the metrics of ``runs.csv`` (rows in design order), and writes
``sensitivity.json`` and ``sensitivity.png``; it needs every run of a grid point finished with a
finite value of the metric, and says so per output when that is not the case.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from kneecosim.orchestration.scenario.base import ScenarioError, fail

if TYPE_CHECKING:
    from kneecosim.orchestration.sweep.schema import SweepCase, SweepSpec


def check_design(spec: SweepSpec) -> None:
    """What a Sobol or Morris sweep file must give (raised as a schema error)."""
    sampled = [p for p in spec.parameters if p.random]
    if not sampled:
        raise fail(
            f"method = {spec.method!r} needs parameters with bounds (uniform) or a distribution "
            "(normal) to analyse"
        )
    n = spec.sweep.samples
    if spec.method == "sobol" and n is not None and n & (n - 1):
        raise fail(
            f"sweep.samples: method = 'sobol' needs a power of 2 base samples (the balance of "
            f"the Sobol' sequence), not {n}: e.g. {1 << max(0, n.bit_length() - 1)} or "
            f"{1 << n.bit_length()}"
        )
    if spec.method == "morris":
        normal = [p.name for p in sampled if p.kind == "normal"]
        if normal:
            raise fail(
                f"parameters {', '.join(normal)}: method = 'morris' needs bounds "
                "(uniform = { low, high } or { relative }), not a normal distribution"
            )


def design_size(spec: SweepSpec) -> int:
    """Points of the design (runs per grid point)."""
    n, d = spec.samples, len(spec.sampled)
    if spec.method == "sobol":
        return n * (2 * d + 2) if spec.sensitivity.second_order else n * (d + 2)
    return n * (d + 1)


def problem(spec: SweepSpec, centers: dict[str, float | None]) -> dict[str, Any]:
    """SALib's problem: names, and per parameter its distribution and (bounds | mean, sd)."""
    bounds, dists = [], []
    for p in (p for p in spec.parameters if p.random):
        o = p.options
        mean = o.get("mean", centers.get(p.name))
        needs_mean = p.kind == "normal" or "relative" in o
        if needs_mean and mean is None:
            raise ScenarioError(f"parameter {p.name}: no mean and no base value to centre on")
        if p.kind == "normal":
            sd = o["sd"] if "sd" in o else o["relative_sd"] * abs(mean)
            if sd <= 0:
                raise ScenarioError(f"parameter {p.name}: a normal spread needs sd > 0")
            dists.append("norm")
            bounds.append([float(mean), float(sd)])
            continue
        if "relative" in o:
            low, high = mean - o["relative"] * abs(mean), mean + o["relative"] * abs(mean)
        else:
            low, high = o["low"], o["high"]
        if not high > low:
            raise ScenarioError(f"parameter {p.name}: bounds [{low}, {high}] are empty")
        dists.append("unif")
        bounds.append([float(low), float(high)])
    return {"num_vars": len(bounds), "names": spec.sampled, "bounds": bounds, "dists": dists}


def design(spec: SweepSpec, centers: dict[str, float | None]) -> np.ndarray:
    """The design matrix (points x sampled parameters), the same for the same seed."""
    prob = problem(spec, centers)
    if spec.method == "sobol":
        from SALib.sample import sobol

        return sobol.sample(
            prob,
            spec.samples,
            calc_second_order=spec.sensitivity.second_order,
            scramble=True,
            seed=spec.seed,
        )
    from SALib.sample import morris

    return morris.sample(prob, spec.samples, num_levels=spec.sensitivity.levels, seed=spec.seed)


def _number(value: Any) -> float | None:
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _by_name(names: list[str], values: Any) -> dict[str, float | None]:
    return {n: _number(v) for n, v in zip(names, np.asarray(values, dtype=float).tolist())}


def _second_order(names: list[str], matrix: Any) -> dict[str, dict[str, float | None]]:
    """S2 as parameter -> parameter -> value, each pair once (the upper triangle)."""
    m = np.asarray(matrix, dtype=float)
    return {
        a: {b: _number(m[i, j]) for j, b in enumerate(names) if j > i}
        for i, a in enumerate(names[:-1])
    }


def _indices(spec: SweepSpec, prob: dict[str, Any], x: np.ndarray, y: np.ndarray) -> dict:
    names, s = prob["names"], spec.sensitivity
    if spec.method == "sobol":
        from SALib.analyze import sobol

        res = sobol.analyze(
            prob,
            y,
            calc_second_order=s.second_order,
            num_resamples=s.resamples,
            conf_level=s.confidence,
            seed=spec.seed,
        )
        out = {k: _by_name(names, res[k]) for k in ("S1", "S1_conf", "ST", "ST_conf")}
        if s.second_order:
            out["S2"] = _second_order(names, res["S2"])
            out["S2_conf"] = _second_order(names, res["S2_conf"])
        return out
    from SALib.analyze import morris

    res = morris.analyze(
        prob,
        x,
        y,
        num_resamples=s.resamples,
        conf_level=s.confidence,
        num_levels=s.levels,
        seed=spec.seed,
    )
    return {k: _by_name(names, res[k]) for k in ("mu", "mu_star", "mu_star_conf", "sigma")}


def analyse(
    spec: SweepSpec,
    centers: dict[str, float | None],
    cases: list[SweepCase],
    header: list[str],
    rows: list[list[str]],
    outputs: list[str],
) -> dict[str, Any]:
    """The content of sensitivity.json, from runs.csv's rows (one per case, in case order)."""
    prob = problem(spec, centers)
    groups = list(dict.fromkeys(c.group for c in cases))
    status = header.index("status")
    result: dict[str, Any] = {
        "method": spec.method,
        "sweep": spec.name,
        "base_samples": spec.samples,
        "runs_per_group": spec.design_rows,
        "seed": spec.seed,
        "confidence_level": spec.sensitivity.confidence,
        "parameters": [
            {"name": n, "distribution": d, ("mean_sd" if d == "norm" else "bounds"): b}
            for n, d, b in zip(prob["names"], prob["dists"], prob["bounds"])
        ],
        "groups": groups,
        "outputs": {},
    }
    if spec.method == "morris":
        result["levels"] = spec.sensitivity.levels
    for group in groups:
        picked = [(c, r) for c, r in zip(cases, rows) if c.group == group]
        x = np.array([[c.values[n] for n in prob["names"]] for c, _ in picked], dtype=float)
        for metric in outputs:
            column = header.index(metric)
            y = np.array([_number(r[column]) if r[status] == "ok" else None for _, r in picked])
            key = metric if len(groups) == 1 else f"{metric} ({group})"
            entry: dict[str, Any] = {"metric": metric, "group": group}
            missing = sum(v is None for v in y)
            if missing:
                entry["error"] = (
                    f"{missing} of {len(y)} runs have no finite {metric} (failed, not "
                    "finished, or undefined): the indices need every run"
                )
            elif np.ptp(y.astype(float)) == 0:
                entry["error"] = f"{metric} is {y[0]!r} in every run: no variance to apportion"
            else:
                y = y.astype(float)
                entry["mean"], entry["std"] = float(np.mean(y)), float(np.std(y))
                entry.update(_indices(spec, prob, x, y))
            result["outputs"][key] = entry
    return result


def write_sensitivity(path: Path, result: dict[str, Any]) -> None:
    """Write ``sensitivity.json`` (the indices, their intervals) atomically: whole or not at all."""
    from kneecosim.orchestration.sweep.tasks import _write_atomic

    _write_atomic(path, json.dumps(result, indent=2, allow_nan=False) + "\n")


def plot_sensitivity(path: Path, result: dict[str, Any], labels: dict[str, str]) -> Path:
    """sensitivity.png: per output, the indices of every parameter with their intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    outputs = list(result["outputs"].items())
    groups = result["groups"]
    metrics = list(dict.fromkeys(e["metric"] for _, e in outputs))
    names = [p["name"] for p in result["parameters"]]
    sobol = result["method"] == "sobol"
    first, total = ("S1", "ST") if sobol else ("mu_star", "sigma")
    fig, axes = plt.subplots(
        len(metrics),
        len(groups),
        figsize=(3.2 + 1.1 * len(names) * len(groups), 2.6 * len(metrics) + 0.6),
        squeeze=False,
        sharex=True,
    )
    where = np.arange(len(names))
    level = round(100 * result["confidence_level"])
    for _, entry in outputs:
        ax = axes[metrics.index(entry["metric"])][groups.index(entry["group"])]
        title = labels.get(entry["metric"], entry["metric"])
        ax.set_title(f"{title}\n{entry['group']}" if entry["group"] else title, fontsize=9)
        if "error" in entry:
            ax.text(
                0.5,
                0.5,
                entry["error"],
                ha="center",
                va="center",
                wrap=True,
                fontsize=8,
                transform=ax.transAxes,
            )
            continue
        for offset, key, colour in ((-0.2, first, "C0"), (0.2, total, "C1")):
            values = [entry[key][n] or 0.0 for n in names]
            conf = entry.get(f"{key}_conf")
            err = None if conf is None else [conf[n] or 0.0 for n in names]
            ax.bar(
                where + offset,
                values,
                0.4,
                yerr=err,
                capsize=2,
                color=colour,
                label=key if conf is None else f"{key} ({level} % CI)",
            )
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.set_ylabel("index (-)" if sobol else f"effect ({entry['metric']} units)", fontsize=8)
        ax.legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xticks(where, names, rotation=45, ha="right", fontsize=8)
    what = "Sobol' indices" if sobol else "Morris elementary effects"
    fig.suptitle(f"{result['sweep']}: {what}, {result['base_samples']} base samples", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
