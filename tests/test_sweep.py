import json
import sqlite3

import numpy as np
import pytest

from pogo_cli.physics.params import Design
from pogo_cli.physics.simulator import Simulator

from clihelp import assert_usage_error, run_cli
from presets import COMMAND, MODEL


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
    # docs/study.md: best heights any original run saw, narrow 0.11683 m, broad 0.11382 m.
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
    assert first.splitlines()[1:3] == second.splitlines()[1:3]
    assert first.splitlines()[3] == "ground truth: stored as the optimum of this problem (reward height)"
    assert second.splitlines()[3] == "ground truth: the stored optimum of this problem is as good or better; kept"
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


def test_a_sweeps_refined_design_is_a_candidate_ground_truth(capsys, tmp_path):
    import json

    from pogo_cli.config.loader import load_problem as load_problem
    from pogo_cli.store import Store
    from pogo_cli.tasks.design.truth import offer_optimum, optimum

    db = str(tmp_path / "t.db")
    code, out, err = run_cli(capsys, "sweep", "space=narrow", "--resolution", "21", "--format", "json",
                             "--db", db)
    assert code == 0, err
    swept = json.loads(out)
    assert swept["ground_truth"] == "stored"
    # The learners table is judged against it without `pogo optimum`.
    assert run_cli(capsys, "run", "agent=random", "seeds.count=2", "episodes=5", "n_jobs=1", "--quiet",
                   "--db", db)[0] == 0
    code, out, err = run_cli(capsys, "report", "--table", "learners", "--format", "json", "--db", db)
    assert code == 0, err
    assert json.loads(out)[0]["optimum"] == swept["refined"]["max_height"]
    problem = load_problem(["space=narrow"])
    store = Store.open(db)
    try:
        stored = store.find_truth("optimum", problem.config_hash, names=problem.names)
        assert (stored.design, stored.method) == (
            {"spring_k": swept["refined"]["spring_k"], "zeta": swept["refined"]["zeta"]},
            "grid 21x21+nelder-mead")
        # One optimum per problem: a worse candidate is refused, a better one replaces it.
        worse = optimum(problem, {"zeta": 0.0, "spring_k": 5000.0}, 0.1, 0.1, "hand", 1, 0.0)
        assert offer_optimum(problem, store, worse) == "kept"
        better = optimum(problem, {"zeta": 0.0, "spring_k": 3605.0}, 0.2, 0.2, "hand", 1, 0.0)
        assert offer_optimum(problem, store, better) == "replaced"
        assert store.find_truth("optimum", problem.config_hash, names=problem.names).value == 0.2
    finally:
        store.close()
    # A sweep of a problem whose reward the grid does not rank by offers nothing.
    code, out, _ = run_cli(capsys, "sweep", "space=narrow", "reward=target", "--resolution", "5", "--db", db)
    assert code == 0 and out.splitlines()[-1] == (
        "ground truth: not stored (the grid ranks by height, not reward target; use `pogo optimum`)")


def test_pogo_optimum_searches_past_a_coarse_sweeps_candidate(capsys, tmp_path):
    import json

    db = str(tmp_path / "c.db")
    code, out, _ = run_cli(capsys, "sweep", "space=broad", "--resolution", "2", "--db", db)
    assert code == 0 and out.splitlines()[-1] == (
        "ground truth: stored as the optimum of this problem (reward height)")
    # A 2 x 2 grid's corner is no ground truth: the search runs and replaces it.
    code, out, err = run_cli(capsys, "optimum", "space=broad", "--format", "json", "--db", db)
    assert code == 0, err
    found = json.loads(out)
    assert (found["status"], found["reused"]) == ("replaced", False)
    assert found["max_height"] == pytest.approx(0.11383809, abs=1e-8)  # 0.8, missing a graze: 0.11383875
    # Now the search's own result is reused; a sweep offering a worse one keeps it.
    code, out, _ = run_cli(capsys, "optimum", "space=broad", "--db", db)
    assert out.splitlines()[0].endswith("(reused stored optimum)")
    code, out, _ = run_cli(capsys, "sweep", "space=broad", "--resolution", "3", "--db", db)
    assert out.splitlines()[-1] == "ground truth: the stored optimum of this problem is as good or better; kept"
