"""The report's global-sensitivity sections: a sweep's ``sensitivity.json`` (and its
``sensitivity.png``) as tables of indices with their confidence intervals.

``kneecosim report --sensitivity DIR`` adds one section per sweep folder ``DIR`` (a
``method = "sobol"`` or ``"morris"`` sweep run by ``kneecosim sweep``); the report does not run
the sweep (thousands of runs: ``sweeps/fes_sensitivity.toml``).
"""

from __future__ import annotations

import base64
import json
from pathlib import Path
from typing import Any

from kneecosim.tools.report.checks import fmt

#: the columns of each output's table: (label, key of the index, key of its interval)
_SOBOL = (("S1", "S1", "S1_conf"), ("ST", "ST", "ST_conf"))
_MORRIS = (("mu*", "mu_star", "mu_star_conf"), ("sigma", "sigma", None), ("mu", "mu", None))


def _cell(entry: dict[str, Any], key: str, conf: str | None, name: str) -> str:
    value = entry[key].get(name)
    if value is None:
        return "-"
    if conf is None or entry[conf].get(name) is None:
        return fmt(value, digits=3)
    return f"{fmt(value, digits=3)} ± {fmt(entry[conf][name], digits=2)}"


def _table(entry: dict[str, Any], method: str, names: list[str]) -> dict[str, Any]:
    """One output: a row per parameter, most influential first (by ST, or by mu*)."""
    columns = _SOBOL if method == "sobol" else _MORRIS
    rank = "ST" if method == "sobol" else "mu_star"
    order = sorted(names, key=lambda n: -(entry[rank].get(n) or 0.0))
    rows = [[n, *(_cell(entry, key, conf, n) for _, key, conf in columns)] for n in order]
    pairs = []
    if method == "sobol" and "S2" in entry:
        pairs = sorted(
            (
                (a, b, v, entry["S2_conf"][a][b])
                for a, row in entry["S2"].items()
                for b, v in row.items()
                if v is not None
            ),
            key=lambda p: -abs(p[2]),
        )[:3]
    return {
        "header": ["parameter", *(label for label, _, _ in columns)],
        "rows": rows,
        "interactions": [
            f"{a} × {b}: {fmt(v, digits=3)} ± {fmt(c or 0.0, digits=2)}" for a, b, v, c in pairs
        ],
        "spread": f"mean {fmt(entry['mean'], digits=4)}, sd {fmt(entry['std'], digits=3)}",
    }


def sensitivity_section(folder: Path) -> dict[str, Any]:
    """The page's section for one sweep folder (an ``error`` key if it cannot be read)."""
    path = Path(folder) / "sensitivity.json"
    key = f"sensitivity-{Path(folder).name}"
    try:
        result = json.loads(path.read_text(encoding="utf-8"))
        method = result["method"]
        names = [p["name"] for p in result["parameters"]]
        outputs = result["outputs"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        return {"key": key, "title": f"Sensitivity: {folder}", "error": f"{path}: {exc}"}
    what = (
        "Sobol' indices (Saltelli's design): S1 is the share of the output's variance due to "
        "the parameter alone, ST with all its interactions; ± the bootstrap half-width"
        if method == "sobol"
        else "Morris elementary effects: mu* the mean absolute effect over the range, sigma "
        "their spread (interactions, non-linearity); ± the bootstrap half-width"
    )
    parameters = [
        f"{p['name']} {'uniform on ' if 'bounds' in p else 'normal (mean, sd) '}"
        f"[{', '.join(fmt(v, digits=4) for v in p.get('bounds', p.get('mean_sd', [])))}]"
        for p in result["parameters"]
    ]
    tables = []
    for name, entry in outputs.items():
        table = {"output": name, "error": entry.get("error")}
        if table["error"] is None:
            table.update(_table(entry, method, names))
        tables.append(table)
    figure = None
    png = Path(folder) / "sensitivity.png"
    if png.exists():
        figure = "data:image/png;base64," + base64.b64encode(png.read_bytes()).decode()
    level = round(100 * float(result.get("confidence_level", 0.95)))
    return {
        "key": key,
        "title": f"Global sensitivity: {result.get('sweep', Path(folder).name)}",
        "what": f"{what} ({level} % level). {result.get('base_samples')} base samples, "
        f"{result.get('runs_per_group')} runs per group; read from {path}.",
        "parameters": parameters,
        "tables": tables,
        "figure": figure,
        "error": None,
    }
