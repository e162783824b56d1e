"""``kneecosim geometry --osim`` refits docs/physics.md §4a's table from OpenSim's gait2392."""

from __future__ import annotations

import pytest
from opensim_model import OSIM, require_opensim

from kneecosim.cli import main

# docs/physics.md §4a (seated, hip flexed 90 deg): c0 and c1 of each muscle's quartic l_mt(phi).
TABLE = {
    "RF": (0.334656, 0.0457067),
    "VL": (0.199902, 0.0444171),
    "VM": (0.17216, 0.045912),
    "VI": (0.182168, 0.0444796),
    "SM": (0.494475, -0.0323332),
    "ST": (0.562421, -0.0365308),
    "BL": (0.510986, -0.0268076),
    "BS": (0.246341, -0.0219616),
}


def test_refit_reproduces_the_models_table(tmp_path, capsys):
    require_opensim()
    out = tmp_path / "table.md"
    assert main(["geometry", "--osim", str(OSIM), "--out", str(out)]) == 0
    rows = {
        line.split("|")[1].split()[0]: line.split("|")[2:4]
        for line in out.read_text().splitlines()
        if line.startswith("| ") and "`" in line
    }
    assert set(rows) == set(TABLE)
    for name, (c0, c1) in TABLE.items():
        assert float(rows[name][0]) == pytest.approx(c0, abs=2e-4), name
        assert float(rows[name][1]) == pytest.approx(c1, abs=2e-3), name


def test_missing_model_file_is_a_one_line_error(capsys):
    assert main(["geometry", "--osim", "/nonexistent/model.osim"]) == 2
    err = capsys.readouterr().err.strip()
    assert "no such OpenSim model file" in err and "\n" not in err
