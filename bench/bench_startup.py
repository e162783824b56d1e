"""Start-up of the command line: CPU time of whole ``kneecosim`` processes, this tree against a
baseline commit side by side in one sitting, and the ``python -X importtime`` table of each.

    python bench/bench_startup.py [--baseline REV] [--repeat 7]

The baseline is the tree of ``REV`` (``git archive``), laid out as the wheel lays it out
(``kneecosim.models`` = ``models/``, ...) in a temporary folder put first on ``PYTHONPATH``; this
tree is the installed (editable) kneecosim. Each command runs ``--repeat`` times, alternating
the two trees; the figure is the child's user + system CPU time (``os.wait4``), best and median.
``python -c pass`` is the floor. The importtime table lists, per command, the modules with the
largest cumulative import time (microseconds, one run, wall time: a profile, not a figure) and
whether pydantic, matplotlib and scipy were imported.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from benchlib import baseline_tree, header
from record import recorded

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_BASELINE = "7a09e88"  # the last commit whose commands imported everything up front
HEAVY = ("pydantic", "matplotlib", "scipy")


def commands(fmu: Path) -> list[list[str]]:
    return [
        ["--help"],
        ["list"],
        ["info", "fes_step"],
        ["info", str(fmu)],
        ["run", "--help"],
        ["sweep", "--help"],
    ]


def cpu_of(argv: list[str], env: dict[str, str]) -> float:
    """User + system CPU seconds of one whole process."""
    proc = subprocess.Popen(
        argv,
        env=env,
        cwd=env["KNEECOSIM_BENCH_CWD"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    _, status, usage = os.wait4(proc.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"{' '.join(argv)} failed")
    return usage.ru_utime + usage.ru_stime


def importtime(argv: list[str], env: dict[str, str]) -> tuple[list[tuple[int, str]], list[str]]:
    """(the 6 largest cumulative imports, heavy packages imported) of one run."""
    proc = subprocess.run(
        [sys.executable, "-X", "importtime", *argv],
        env=env,
        cwd=env["KNEECOSIM_BENCH_CWD"],
        capture_output=True,
        text=True,
    )
    rows = []
    for line in proc.stderr.splitlines():
        m = re.match(r"import time:\s+(\d+) \|\s+(\d+) \| (\s*)(\S+)", line)
        if m and len(m.group(3)) <= 2:  # imported by the command itself, or one level down
            rows.append((int(m.group(2)), m.group(4)))
    names = {name.split(".")[0] for _, name in rows} | {
        m.group(1).split(".")[0] for m in re.finditer(r"\| \s*(\S+)$", proc.stderr, re.M)
    }
    return sorted(rows, reverse=True)[:6], [h for h in HEAVY if h in names]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", default=DEFAULT_BASELINE)
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()

    from kneecosim.fmus.build import build_fmu

    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="kneecosim-startup-") as tmp:
        tmp = Path(tmp)
        fmu = build_fmu("KneeJointC", tmp / "build")
        # in an empty folder: `python -m` puts the working directory first on sys.path
        (tmp / "cwd").mkdir()
        ours_env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        ours_env["KNEECOSIM_BENCH_CWD"] = str(tmp / "cwd")
        base_env = {**ours_env, "PYTHONPATH": str(baseline_tree(args.baseline, tmp))}
        cli = [sys.executable, "-m", "kneecosim.cli"]
        rows = []
        floor = [cpu_of([sys.executable, "-c", "pass"], ours_env) for _ in range(args.repeat)]
        profiles = []
        for words in commands(fmu):
            base, ours = [], []
            for _ in range(args.repeat):
                base.append(cpu_of(cli + words, base_env))
                ours.append(cpu_of(cli + words, ours_env))
            rows.append((" ".join(words).replace(str(fmu), "KneeJointC.fmu"), base, ours))
            profiles.append(
                (
                    rows[-1][0],
                    importtime(["-m", "kneecosim.cli", *words], base_env),
                    importtime(["-m", "kneecosim.cli", *words], ours_env),
                )
            )
    load1 = os.getloadavg()

    def cell(values: list[float]) -> str:
        return f"{min(values):.3f} / {statistics.median(values):.3f}"

    lines = header("Start-up of the command line", args.baseline, load0, load1)
    lines += [
        "CPU time (user + system) of the whole process, seconds, best / median of "
        f"{args.repeat}; `python -c pass`: {cell(floor)}. Target: <= 0.3 s for `--help`, "
        "`list` and `info`.",
        "",
        f"| command | baseline {args.baseline} | this tree | ratio (best) |",
        "|---|---|---|---|",
    ]
    for name, base, ours in rows:
        ratio = min(ours) / min(base)
        lines.append(f"| `kneecosim {name}` | {cell(base)} | {cell(ours)} | {ratio:.2f} |")
    lines += [
        "",
        "`python -X importtime`: the largest cumulative imports (us, one run each, wall time "
        "under the load above) and the heavy packages imported.",
        "",
        "| command | baseline | this tree |",
        "|---|---|---|",
    ]
    for name, (brows, bheavy), (orows, oheavy) in profiles:

        def shown(rows: list[tuple[int, str]], heavy: list[str]) -> str:
            top = "<br>".join(f"{us} {mod}" for us, mod in rows[:4])
            return f"{top}<br>heavy: {', '.join(heavy) or 'none'}"

        lines.append(f"| `{name}` | {shown(brows, bheavy)} | {shown(orows, oheavy)} |")
    text = "\n".join(lines) + "\n"
    print(text)
    return 0


if __name__ == "__main__":
    with recorded(__file__):
        sys.exit(main())
