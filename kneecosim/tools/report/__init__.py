"""``kneecosim report --out DIR``: every paper experiment run, compared with the papers, one page.

The scenario files are the one experiment registry: each ``[report]`` table declares the runs
made of its scenario, the experiments (sections) showing them, and the cross-run comparisons
(MPC settles faster than pole placement, ...). Criteria and comparisons are evaluated with the
evaluator of ``kneecosim run``. Modules: :mod:`.registry` (reading the scenarios), :mod:`.run`
(running, checks, ``DIR/report.json``), :mod:`.analysis` with :mod:`.rows_fes` and
:mod:`.rows_aan` (the papers' statements beside ours), :mod:`.provenance` (parameters,
versions), :mod:`.render` (the Jinja2 template ``templates/report.html.j2``). ``DIR/index.html``
is self-contained (figures as base64 PNG data URIs); the runs' files stay in ``DIR/runs/``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from kneecosim.tools.report.run import run_report

__all__ = ["register", "run_report"]


def _cmd_report(args: argparse.Namespace) -> int:
    from kneecosim.app.options import claim_output_folder, make_output_folder
    from kneecosim.errors import UsageError
    from kneecosim.resources import scenarios_dir
    from kneecosim.tools.report.registry import load_registry
    from kneecosim.tools.report.render import shown

    only = [k.strip() for k in args.only.split(",") if k.strip()] if args.only else None
    try:
        load_registry(Path(args.scenarios or scenarios_dir())).select(only)
    except ValueError as exc:
        raise UsageError(f"--only: {exc}") from None
    out = Path(args.out)
    make_output_folder(out)
    claim_output_folder(out)  # one report (or run) at a time in this tree

    def log(text: str) -> None:
        if not args.quiet:
            print(f"report: {text}", file=sys.stderr, flush=True)

    summary = run_report(
        out, only, args.build_dir, args.scenarios, args.bench_repeat, log, args.sensitivity
    )
    print(f"report: {summary['headline']}, in {summary['time']:.1f} s; {summary['index']}")
    for c in summary["claims"]:
        if c["verdict"] != "reproduced":
            print(f"  {c['verdict']}: {c['name']} ({c['figure']}): {c['ours']}")
    for c in summary["failed"]:
        if c.kind == "invariant":
            print(f"  invariant FAILS {c.key}: {shown(c)} (bound {c.bound})")
    if summary["runs_failed"]:
        print(f"report: run(s) failed: {', '.join(summary['runs_failed'])}", file=sys.stderr)
        return 1
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="run every paper experiment and write DIR/index.html")
    p.add_argument("--out", required=True, help="output folder (index.html, report.json, runs/)")
    p.add_argument(
        "--only",
        help="comma-separated experiments (default all: the [[report.experiments]] keys of the "
        "scenario files)",
    )
    p.add_argument("--build-dir", type=Path, default=None, help="where the FMUs are built")
    p.add_argument(
        "--scenarios",
        type=Path,
        default=None,
        help="folder of the scenario files (default: the scenarios shipped with kneecosim)",
    )
    p.add_argument(
        "--bench-repeat",
        type=int,
        default=3,
        help="best of N for the master-overhead measurement (default 3)",
    )
    p.add_argument(
        "--sensitivity",
        type=Path,
        action="append",
        default=[],
        metavar="DIR",
        help="a sensitivity sweep's output folder (its sensitivity.json): a section of indices "
        "(repeatable)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=_cmd_report)
