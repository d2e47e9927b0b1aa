import json
import sqlite3

import numpy as np
import pytest

from presets import COMMAND, MODEL
from pogo_cli.physics.params import Design
from pogo_cli.physics.simulator import Simulator

from clihelp import assert_usage_error, run_cli


@pytest.mark.parametrize("space,k_range,z_range", [
    ("narrow", (0.0, 11520.0), (0.0, 0.02)),
    ("broad", (576.0, 10944.0), (0.0075, 0.1425)),
])
def test_best_design_matches_a_direct_search(capsys, tmp_path, space, k_range, z_range):
    db = tmp_path / "s.db"
    code, out, _ = run_cli(capsys, "sweep", f"space={space}", "--format", "json", "--db", str(db))
    assert code == 0
    result = json.loads(out)
    assert result["resolution"] == 201 and result["reused"] is False
    sim = Simulator(MODEL, COMMAND)
    best = (-1.0, None)
    for z in np.linspace(*z_range, 201):
        for k in np.linspace(*k_range, 201):
            h = sim.simulate(Design(float(k), float(z))).max_height
            if h > best[0]:
                best = (h, (float(k), float(z)))
    grid = result["best_on_grid"]
    assert (grid["spring_k"], grid["zeta"]) == best[1] and grid["max_height"] == best[0]
    refined = result["refined"]
    assert refined["max_height"] >= grid["max_height"]
    assert k_range[0] <= refined["spring_k"] <= k_range[1] and z_range[0] <= refined["zeta"] <= z_range[1]
    # SPEC.md: best heights any original run saw, narrow 0.11683 m, broad 0.11382 m.
    assert refined["max_height"] == pytest.approx({"narrow": 0.11683, "broad": 0.11382}[space], abs=3e-5)
    conn = sqlite3.connect(db)
    assert conn.execute("SELECT count(*) FROM sweep_points").fetchone() == (201 * 201,)
    assert conn.execute("SELECT space, resolution FROM sweeps").fetchall() == [(space, 201)]


def test_identical_sweep_is_reused_and_a_different_one_is_not(capsys, tmp_path):
    db = tmp_path / "s.db"
    args = ("sweep", "space=narrow", "--resolution", "21", "--db", str(db))
    code, first, _ = run_cli(capsys, *args)
    assert first.splitlines()[0].endswith("(stored as sweep 1)")
    code, second, _ = run_cli(capsys, *args)
    assert second.splitlines()[0].endswith("(reused stored sweep 1)")
    assert first.splitlines()[1:] == second.splitlines()[1:]
    _, third, _ = run_cli(capsys, *args, "model=paper_table")
    assert third.splitlines()[0].endswith("(stored as sweep 2)")
    lines = second.splitlines()
    assert lines[0].startswith("sweep narrow: 21 x 21 = 441 designs in ")
    assert lines[1].startswith("best on grid: spring_k ") and lines[2].startswith("refined:      spring_k ")


@pytest.mark.parametrize("args,contains", [
    (("--resolution", "1"), "--resolution: must be an integer >= 2"),
    (("--resolution", "x"), "--resolution"),
    (("space=tiny",), "space=tiny: unknown space"),
    (("space.zeta.low=1",), "space.zeta: low (1.0) is greater than high"),
])
def test_sweep_usage_errors(capsys, tmp_path, args, contains):
    assert_usage_error(capsys, "sweep", *args, "--db", str(tmp_path / "x.db"), contains=contains)
    assert not (tmp_path / "x.db").exists()
