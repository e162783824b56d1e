"""The wheel's acceptance on a clean venv: every dependency from PyPI, nothing from the system.

    python bench/wheel_acceptance.py [--keep DIR]

1. ``pip wheel`` the repository; 2. a new venv WITHOUT system site-packages; 3. ``pip install
dist/kneecosim-*.whl`` (every dependency resolved from PyPI); 4. from an empty folder:
``kneecosim run fes_step --out x``, ``kneecosim report --out r`` (every experiment) and
``python -c "import kneecosim; print(kneecosim.run('fes_step', stop_time=3).to_pandas().shape)"``.
Prints each step's wall time and exit status; exits 1 if one fails. Downloads a few hundred MB
(numpy, scipy, matplotlib, pandas, dask, ...) and takes several minutes: not part of the tests
(``tests/test_wheel.py`` is the quick version).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from wheel_install import build_wheel, clean_env, make_venv, run  # noqa: E402

API = "import kneecosim; print(kneecosim.run('fes_step', stop_time=3).to_pandas().shape)"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keep", type=Path, help="work in DIR and keep it (default: a temp dir)")
    args = parser.parse_args()
    root = args.keep or Path(tempfile.mkdtemp(prefix="kneecosim_wheel_"))
    root.mkdir(parents=True, exist_ok=True)
    failed = False
    try:
        wheel = build_wheel(root / "dist")
        print(f"wheel: {wheel.name} ({wheel.stat().st_size / 1e3:.0f} kB)")
        bin_dir = make_venv(root / "venv", system_site_packages=False)
        env = clean_env(bin_dir, root / "fmus")
        empty = root / "empty"
        empty.mkdir(exist_ok=True)
        steps = [
            ([str(bin_dir / "python"), "-m", "pip", "install", "-q", str(wheel)], root),
            ([str(bin_dir / "kneecosim"), "run", "fes_step", "--out", "x"], empty),
            ([str(bin_dir / "kneecosim"), "report", "--out", "r", "--quiet"], empty),
            ([str(bin_dir / "python"), "-c", API], empty),
        ]
        for command, cwd in steps:
            step = run(command, cwd, env, timeout=3600)
            shown = " ".join(Path(c).name if i == 0 else c for i, c in enumerate(command))
            last = (step.stdout.strip().splitlines() or [""])[-1]
            print(f"{step.seconds:8.1f} s  exit {step.returncode}  {shown}  -> {last[:100]}")
            if step.returncode != 0:
                print(step.stderr[-2000:], file=sys.stderr)
                failed = True
                break
        print(f"files left in the empty folder: {sorted(p.name for p in empty.iterdir())}")
    finally:
        if args.keep is None:
            shutil.rmtree(root, ignore_errors=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
