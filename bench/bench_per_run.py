"""The time and memory of one native case, whole process, this tree against a baseline commit
side by side in one sitting; where the time of a case goes; long runs.

    python bench/bench_per_run.py [--baseline REV] [--repeat 3] [--long 10,100,1000]


1. ``kneecosim run CASE --native`` (fes_step's MPC case, and aan_assist's assist case, written
   as one-case scenarios): CPU time of the whole process (best of ``--repeat``), and the real-time
   factor summary.json gives (simulated time / the run's wall time, best).
2. Where the time of the fes_step case goes (this tree, in-process, CPU, best of ``--repeat``):
   the whole ``run_single`` with results.csv streamed at 1 kHz, without a results file, and on
   reused instances; loading and instantiating (``System``); the FMUs' own doStep time
   (summary.json's fmu_step_wall_time).
3. Long runs (fes_step MPC, native, every 1 ms row recorded), ``--long`` seconds each: wall time
   and peak memory of the whole process with ``--format csv`` (each row streamed, as the crash
   guarantee needs) and ``--format parquet`` (written at the end), baseline and this tree.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

from benchlib import ROOT, environments, header, kneecosim, measure
from record import recorded

DEFAULT_BASELINE = "011a0a5"  # main before the per-run and sweep work


def write_case(scenario: str, case: str, folder: Path, stop: float | None = None) -> Path:
    """A one-case scenario file: the shipped scenario's text with its [[cases]], [report],
    [[report.*]] and [[criteria]] tables left out and the case's set as parameters."""
    from kneecosim.orchestration.scenario.schema import apply_overrides, load_scenario

    source = ROOT / "scenarios" / f"{scenario}.toml"
    sc = load_scenario(source)
    chosen = next(c for c in sc.cases if c.name == case)
    sc = apply_overrides(sc, chosen.set)
    lines, skip = [], False
    for line in source.read_text(encoding="utf-8").splitlines():
        stripped = line.strip()
        if stripped.startswith("["):
            skip = stripped.startswith(("[[cases]]", "[report", "[[report", "[[criteria]]"))
            if stripped.startswith("[components."):
                inst = stripped[len("[components.") : -1]
                params = sc.components[inst].parameters
                lines.append(line)
                lines.append(f"parameters = {_inline(params)}")
                skip = "params"
                continue
        if skip == "params" and stripped.startswith("parameters"):
            continue
        if skip is True:
            continue
        if stop is not None and stripped.startswith("stop_time"):
            line = f"stop_time = {stop!r}"
        lines.append(line)
    path = folder / f"{scenario}_{case}.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _inline(params: dict) -> str:
    def value(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        return json.dumps(v) if isinstance(v, str) else repr(v)

    return "{ " + ", ".join(f"{k} = {value(v)}" for k, v in params.items()) + " }"


def split(path: Path, repeat: int) -> dict[str, float]:
    """Where the case's time goes, in this process (CPU seconds, best of ``repeat``)."""
    from kneecosim.app.native import native_scenario
    from kneecosim.app.resolve import fmu_resolver
    from kneecosim.orchestration.master.instances import reusing_instances
    from kneecosim.orchestration.master.system import System
    from kneecosim.orchestration.runner import run_single
    from kneecosim.orchestration.scenario.schema import load_scenario

    sc, _ = native_scenario(load_scenario(path))
    resolve = fmu_resolver(None)
    tmp = Path(tempfile.mkdtemp(prefix="kneecosim-split-"))
    run_single(sc, tmp / "warm", resolve)

    def cpu(fn) -> float:
        best = float("inf")
        for _ in range(repeat):
            t0 = time.process_time()
            fn()
            best = min(best, time.process_time() - t0)
        return best

    out: dict[str, float] = {}
    out["run_single, results.csv streamed (1 kHz)"] = cpu(
        lambda: run_single(sc, tmp / "r", resolve)
    )
    out["run_single, no results file"] = cpu(lambda: run_single(sc, None, resolve))
    with reusing_instances():
        run_single(sc, None, resolve)
        out["run_single, no results file, reused instances"] = cpu(
            lambda: run_single(sc, None, resolve)
        )

    def load() -> None:
        System(sc, resolve).free()

    out["load and instantiate (System), then free"] = cpu(load)
    summary, _ = run_single(sc, None, resolve)
    out["the FMUs' doStep (wall, summary.json)"] = sum(summary["fmu_step_wall_time"].values())
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", default=DEFAULT_BASELINE)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--long", default="10,100,1000", help="simulated seconds, comma-separated")
    args = parser.parse_args()
    load0 = os.getloadavg()
    lines: list[str] = []
    with tempfile.TemporaryDirectory(prefix="kneecosim-per-run-") as tmp:
        tmp = Path(tmp)
        envs = environments(args.baseline, tmp)
        cases = {
            "fes_step (mpc)": write_case("fes_step", "mpc", tmp),
            "aan_assist (realistic)": write_case("aan_assist", "realistic", tmp),
        }
        lines += [
            "## One native case, whole process",
            "",
            "`kneecosim run CASE --native --out DIR` (results.csv at 1 kHz as the scenario "
            f"records it); CPU s of the whole process, best of {args.repeat}; real-time factor "
            "as summary.json gives it (simulated s / the run's wall s), best.",
            "",
            "| case | baseline CPU s | this tree CPU s | baseline x real time | "
            "this tree x real time |",
            "|---|---|---|---|---|",
        ]
        for label, path in cases.items():
            cells = {}
            for tree, env in envs.items():
                build = tmp / f"build-{tree.replace(' ', '-')}"
                runs = []
                for r in range(args.repeat + 1):  # the first also builds the twins
                    out = tmp / f"out-{tree.replace(' ', '-')}-{r}"
                    argv = [str(path), "--native", "--out", str(out), "--build-dir", str(build)]
                    m = measure(kneecosim("run", *argv, "--quiet"), env)
                    rtf = json.loads((out / "summary.json").read_text())["real_time_factor"]
                    if r:
                        runs.append((m["cpu"], rtf))
                cells[tree] = (min(c for c, _ in runs), max(f for _, f in runs))
            (bc, bf), (oc, of) = cells["baseline"], cells["this tree"]
            lines.append(f"| {label} | {bc:.3f} | {oc:.3f} | {bf:.0f} | {of:.0f} |")
        lines += [
            "",
            "## Where the time of the fes_step (mpc) native case goes (this tree)",
            "",
            f"In-process CPU s, best of {args.repeat} (10 000 steps of 1 ms).",
            "",
            "| part | CPU s |",
            "|---|---|",
        ]
        for part, seconds in split(cases["fes_step (mpc)"], args.repeat).items():
            lines.append(f"| {part} | {seconds:.4f} |")
        lines += [
            "",
            "## Long runs (fes_step mpc, native, every 1 ms row recorded)",
            "",
            "Whole process: wall s (under the load above) / peak resident memory MB.",
            "",
            "| simulated | format | baseline | this tree |",
            "|---|---|---|---|",
        ]
        for seconds in [float(s) for s in args.long.split(",") if s]:
            path = write_case("fes_step", "mpc", tmp / f"long{seconds:g}", stop=seconds)
            for fmt in ("csv", "parquet"):
                cells = []
                for tree, env in envs.items():
                    build = tmp / f"build-{tree.replace(' ', '-')}"
                    out = tmp / f"long-{tree.replace(' ', '-')}-{seconds:g}-{fmt}"
                    argv = [str(path), "--native", "--out", str(out), "--build-dir", str(build)]
                    m = measure(kneecosim("run", *argv, "--format", fmt, "--quiet"), env)
                    cells.append(f"{m['wall']:.2f} s / {m['rss_mb']:.0f} MB")
                lines.append(f"| {seconds:g} s | {fmt} | {cells[0]} | {cells[1]} |")
    load1 = os.getloadavg()
    text = "\n".join(header("Per-run time and memory", args.baseline, load0, load1) + lines)
    print(text)
    return 0


if __name__ == "__main__":
    with recorded(__file__):
        sys.exit(main())
