"""[FES] Fig. 14 through the Python API: MPC against pole placement on the same knee.

    python examples/mpc_vs_pole_placement.py [--out DIR] [--stop-time T]

Runs the shipped scenario ``fes_step``, whose cases are the paper's IOFL + MPC, IOFL + pole
placement (and a faster-tuned MPC), prints each case's acceptance criteria, and draws the cases'
knee angles with the set point in one figure (``DIR/mpc_vs_pole_placement.png``). Everything
goes through ``kneecosim.run`` and its :class:`kneecosim.Result`; nothing here knows where the
FMUs or the scenario files are.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import kneecosim  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/example"), help="output folder")
    parser.add_argument("--stop-time", type=float, default=10.0, help="simulated time, s")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)

    result = kneecosim.run("fes_step", stop_time=args.stop_time, progress=False)
    cases = result.cases or {"fes_step": result}

    fig, ax = plt.subplots(figsize=(7.0, 3.2))
    for name, case in cases.items():
        frame = case.to_pandas()
        ax.plot(frame["time"], frame["knee.phi"] * 180 / math.pi, label=name.replace("_", " "))
        print(f"{name}: {case.status}")
        for criterion in case.criteria:
            mark = "PASS" if criterion["passed"] else "FAIL"
            print(f"  {mark} {criterion['label']}: {criterion['value']:.4g}")
    first = next(iter(cases.values())).to_pandas()
    ax.plot(first["time"], first["reference.phi_ref"] * 180 / math.pi, "k--", lw=1.0,
            label="set point")  # fmt: skip
    ax.set_xlabel("time (s)")
    ax.set_ylabel("knee flexion (deg)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8)
    figure = args.out / "mpc_vs_pole_placement.png"
    fig.savefig(figure, dpi=150, bbox_inches="tight")
    plt.close(fig)
    print(f"figure: {figure}")
    return 0 if result.ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
