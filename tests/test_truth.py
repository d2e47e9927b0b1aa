"""Ground truth in any dimension, stored with its method, evaluations and time."""

import json
import sqlite3

import numpy as np
import pytest

from pogo_cli.config.loader import load_problem as load_problem
from pogo_cli.physics.params import Design
from pogo_cli.physics.simulator import Simulator
from pogo_cli.tasks.design.truth import find_optimum

from clihelp import assert_usage_error, run_cli

FIXED_COMMAND_OPTIMUM = 0.116829  # docs/study.md: narrow, reference model, the paper's command


def test_narrow_and_broad_match_the_known_ground_truth():
    narrow = find_optimum(load_problem(["space=narrow"]))
    assert narrow.height == pytest.approx(FIXED_COMMAND_OPTIMUM, abs=1e-6)
    assert narrow.design["spring_k"] == pytest.approx(3605.3, abs=2.0)
    assert narrow.design["zeta"] == pytest.approx(0.0, abs=1e-6)
    broad = find_optimum(load_problem(["space=broad"]))
    # 0.9 meets the stop where the broad optimum's rod grazes it: 0.8 gave 0.11383875 m there.
    assert broad.height == pytest.approx(0.1138381, abs=1e-7)
    assert broad.design["zeta"] == pytest.approx(0.0075, abs=1e-9)


def test_the_one_variable_space_agrees_with_a_dense_scan():
    spec = load_problem(["space=spring"])
    found = find_optimum(spec)
    sim = Simulator(spec.model, spec.command)
    ks = np.linspace(0.0, 11520.0, 20001)
    heights, _ = sim.evaluate(ks, np.full(ks.size, spec.model.zeta))
    assert found.height >= heights.max() - 1e-9
    assert found.design["spring_k"] == pytest.approx(ks[np.argmax(heights)], abs=1.0)
    assert found.height == pytest.approx(sim.simulate(Design(found.design["spring_k"], 0.01)).max_height,
                                         abs=1e-12)


def test_the_target_reward_reaches_one():
    found = find_optimum(load_problem(["space=narrow", "reward=target"]))
    assert found.value == pytest.approx(1.0, abs=1e-7)
    assert found.height == pytest.approx(0.1, abs=1e-8)


def test_codesign_beats_the_fixed_command_and_random_search():
    spec = load_problem(["space=codesign"])
    found = find_optimum(spec)
    assert found.height > FIXED_COMMAND_OPTIMUM + 0.01
    rng = np.random.default_rng(0)
    designs = spec.space.to_designs(rng.uniform(-1, 1, (3000, 5)))
    from pogo_cli.physics.simulator import simulate_designs
    pairs = [spec.space.apply(spec.model, spec.command, d) for d in designs]
    heights, _ = simulate_designs([m for m, _ in pairs], [c for _, c in pairs])
    assert found.height >= heights.max()
    lows, highs = spec.space.lows, spec.space.highs
    values = np.array(list(found.design.values()))
    assert np.all(values >= lows) and np.all(values <= highs)


def test_optimum_is_stored_keyed_by_the_full_config_and_reused(capsys, tmp_path):
    db = tmp_path / "t.db"
    code, out, err = run_cli(capsys, "optimum", "space=spring", "--format", "json", "--db", str(db))
    assert code == 0, err
    first = json.loads(out)
    assert first["method"] == "differential_evolution+nelder-mead x4" and first["reused"] is False
    assert first["evaluations"] > 100 and first["wall_s"] > 0
    code, out, _ = run_cli(capsys, "optimum", "space=spring", "--format", "json", "--db", str(db))
    assert json.loads(out) == dict(first, reused=True, status="reused")
    code, out, _ = run_cli(capsys, "optimum", "space=spring", "model=paper_table", "--format", "json",
                           "--db", str(db))
    assert json.loads(out)["reused"] is False
    conn = sqlite3.connect(db)
    rows = conn.execute("SELECT space, reward, method, evaluations > 0, height FROM optima").fetchall()
    conn.close()
    assert len(rows) == 2 and rows[0][:4] == ("spring", "height", "differential_evolution+nelder-mead x4", 1)
    assert rows[1][4] < 0.05  # the paper_table preset jumps far lower


def test_optimum_text_output(capsys, tmp_path):
    code, out, err = run_cli(capsys, "optimum", "space=spring", "--db", str(tmp_path / "t.db"))
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].startswith("optimum of spring, reward height: differential_evolution+nelder-mead x4, ")
    assert lines[1].startswith("spring_k    ") and lines[1].endswith(" N/m")
    assert lines[2].startswith("max_height  0.1") and lines[2].endswith(" m")


def test_sweep_refuses_spaces_that_are_not_the_rod_pair(capsys, tmp_path):
    assert_usage_error(capsys, "sweep", "space=codesign", "--db", str(tmp_path / "x.db"),
                       contains="space=codesign: pogo sweep draws a 2-D grid over the spring constant and "
                                "the damping ratio; this space has 5 variable(s)")


def test_refresh_replaces_a_worse_stored_optimum_and_keeps_a_better_one(capsys, tmp_path):
    import sqlite3

    db = str(tmp_path / "o.db")
    assert run_cli(capsys, "optimum", "space=spring", "--db", db)[0] == 0
    # A worse design with its own true height (a corrupted value would be stale, not worse).
    worse = load_problem(["space=spring"]).evaluate(np.array([[3000.0]])).heights[0]
    with sqlite3.connect(db) as conn:
        true_value = conn.execute("SELECT value FROM optima").fetchone()[0]
        conn.execute("UPDATE optima SET design = ?, value = ?, height = ?",
                     (json.dumps({"spring_k": 3000.0}), worse, worse))
    assert worse < true_value - 0.001
    code, out, _ = run_cli(capsys, "optimum", "space=spring", "--refresh", "--db", db)
    assert code == 0 and "(replaced the stored optimum)" in out.splitlines()[0]
    with sqlite3.connect(db) as conn:
        assert conn.execute("SELECT count(*), max(value) FROM optima").fetchone() == (1, true_value)
    code, out, _ = run_cli(capsys, "optimum", "space=spring", "--refresh", "--db", db)
    assert code == 0 and "(the stored optimum is as good or better; kept)" in out.splitlines()[0]


def _shift_stored_optimum(db: str, delta: float) -> float:
    """Move the stored optimum's value and height by ``delta`` m (as older physics left them);
    returns its true value."""
    with sqlite3.connect(db) as conn:
        true_value = conn.execute("SELECT value FROM optima").fetchone()[0]
        conn.execute("UPDATE optima SET value = value + ?, height = height + ?", (delta, delta))
    return true_value


def test_a_stored_optimum_that_todays_physics_does_not_reproduce_is_searched_again(capsys, tmp_path):
    # As an optimum stored before 0.9 at a design that grazes the stop: its stored height is what an
    # older simulator gave. Reusing it would judge every learner against a wrong value.
    db = str(tmp_path / "stale.db")
    assert run_cli(capsys, "optimum", "space=spring", "--db", db)[0] == 0
    true_value = _shift_stored_optimum(db, 1.6e-7)
    code, out, _ = run_cli(capsys, "optimum", "space=spring", "--db", db)
    assert code == 0
    assert "(the stored optimum was stale under today's physics; searched again and replaced)" in \
        out.splitlines()[0]
    with sqlite3.connect(db) as conn:
        assert conn.execute("SELECT count(*), max(value) FROM optima").fetchone() == (1, true_value)
    code, out, _ = run_cli(capsys, "optimum", "space=spring", "--db", db)
    assert code == 0 and "(reused stored optimum)" in out.splitlines()[0]


def test_refresh_and_a_sweep_replace_a_stale_optimum_even_when_it_is_higher(capsys, tmp_path):
    db = str(tmp_path / "stale-refresh.db")
    assert run_cli(capsys, "optimum", "space=narrow", "--db", db)[0] == 0
    true_value = _shift_stored_optimum(db, 1e-7)
    code, out, _ = run_cli(capsys, "optimum", "space=narrow", "--refresh", "--db", db)
    assert code == 0 and "(the stored optimum was stale" in out.splitlines()[0]
    with sqlite3.connect(db) as conn:
        assert conn.execute("SELECT value FROM optima").fetchone()[0] == pytest.approx(true_value, abs=1e-12)
        conn.execute("UPDATE optima SET value = value + 1e-7, height = height + 1e-7")
    code, out, _ = run_cli(capsys, "sweep", "space=narrow", "--resolution", "3", "--db", db)
    assert code == 0 and out.splitlines()[-1] == \
        "ground truth: replaced the stored optimum of this problem, stale under today's physics"
    with sqlite3.connect(db) as conn:
        assert conn.execute("SELECT value FROM optima").fetchone()[0] == pytest.approx(true_value, abs=1e-12)


def test_a_report_against_a_stale_optimum_says_so_and_names_the_refresh(capsys, tmp_path):
    db = str(tmp_path / "stale-report.db")
    assert run_cli(capsys, "run", "agent=random", "episodes=5", "seeds.count=1", "n_jobs=1", "--quiet",
                   "--db", db)[0] == 0
    assert run_cli(capsys, "optimum", "--db", db)[0] == 0
    code, _, err = run_cli(capsys, "report", "--table", "learners", "--db", db)
    assert code == 0 and "older physics" not in err
    with sqlite3.connect(db) as conn:
        conn.execute("UPDATE optima SET value = value + 1e-7, height = height + 1e-7")
        stale = conn.execute("SELECT height FROM optima").fetchone()[0]
    code, _, err = run_cli(capsys, "report", "--table", "learners", "--db", db)
    assert code == 0
    assert (f"the stored optimum of space=narrow (max height {stale:.9g} m) was found with older physics: "
            "its design gives ") in err and "run `pogo optimum space=narrow --refresh`" in err
