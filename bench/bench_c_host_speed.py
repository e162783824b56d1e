"""CPU time of Python FMUs in the plain C host: another build (e.g. pythonfmu-wrapper FMUs of an
older kneecosim, run with the LD_PRELOAD / PYTHONHOME / PYTHONPATH its doctor printed) against
this build's loader FMUs (empty environment). Side by side, best of ``--runs``.

    python bench/bench_c_host_speed.py --before OLD_FMU_DIR [--after DIR] [--runs 5]
        [--stop 10] [--names KneeJoint FesController] [--before-env empty]

For each block: CPU time (user + system, the whole process) of a run of 0 s (load, instantiate,
initialise, free, exit) and of ``--stop`` s at the FMU's step, the exit statuses, and the cost
per step ((stop run - 0 s run) / steps, from the best of each). ``--before-env empty`` runs the
other build with an empty environment too (for two builds of kneecosim's own loader).
"""

from __future__ import annotations

import argparse
import resource
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import fmpy
from record import recorded

from kneecosim.fmus.build import build_fmu, default_build_dir
from kneecosim.fmus.host_check import host_executable, runtime_settings


def run(exe: Path, fmu: Path, env: dict[str, str], stop: float) -> tuple[int, float]:
    md = fmpy.read_model_description(str(fmu))
    folder = tempfile.mkdtemp(prefix="kneecosim_speed_")
    try:
        fmpy.extract(str(fmu), folder)
        step = float(md.defaultExperiment.stepSize)
        args = [str(exe), folder, md.coSimulation.modelIdentifier, md.guid, str(stop), str(step)]
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        rc = subprocess.run(args, env=env, capture_output=True, timeout=600).returncode
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return rc, (r1.ru_utime + r1.ru_stime) - (r0.ru_utime + r0.ru_stime)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", type=Path, required=True, help="folder of the other FMUs")
    parser.add_argument("--after", type=Path, default=None, help="this build's FMUs")
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--names", nargs="*", default=["KneeJoint", "FesController"])
    parser.add_argument("--stop", type=float, default=10.0, help="simulated seconds of a run")
    parser.add_argument("--before-env", choices=("doctor", "empty"), default="doctor")
    args = parser.parse_args()
    after = args.after or default_build_dir()
    exe = host_executable(after, "2.0")
    s = runtime_settings()
    old_env = {"LD_PRELOAD": s.libpython or "", "PYTHONHOME": s.pythonhome}
    old_env["PYTHONPATH"] = ":".join(s.pythonpath)
    if args.before_env == "empty":
        old_env = {}
    print(
        f"{'block':15s} {'stop':>5s}  {'before CPU':>10s} {'after CPU':>10s}  exit before / after"
    )
    for name in args.names:
        new = build_fmu(name, after)
        step = float(fmpy.read_model_description(str(new)).defaultExperiment.stepSize)
        best = {}
        for stop in (0.0, args.stop):
            old, cur = [], []
            for _ in range(args.runs):  # alternating: the machine's load hits both alike
                old.append(run(exe, args.before / f"{name}.fmu", old_env, stop))
                cur.append(run(exe, new, {}, stop))
            t_old, t_cur = min(t for _, t in old), min(t for _, t in cur)
            best[stop] = (t_old, t_cur)
            codes = f"{[rc for rc, _ in old]} / {[rc for rc, _ in cur]}"
            print(f"{name:15s} {stop:5.1f}  {t_old:9.3f}s {t_cur:9.3f}s  {codes}")
        steps = round(args.stop / step)
        per = [(best[args.stop][i] - best[0.0][i]) / steps * 1e6 for i in (0, 1)]
        print(f"{name:15s} per step ({steps} steps): {per[0]:.2f} us -> {per[1]:.2f} us")


if __name__ == "__main__":
    with recorded(__file__):
        sys.exit(main())
