"""`pogo report --table learners` and its figures: hand-computed cases, then the CLI end to end."""

import json
import sqlite3

import numpy as np
import pytest

from pogo_cli.core.metrics import GroundTruthError
from pogo_cli.reports.learners import (
    LEARNER_COLUMNS,
    LearnerExperiment,
    SeedTrace,
    learner_row,
    regret_bands,
    runtime_ecdf,
)

from clihelp import run_cli
from presets import STORED_TD3


def _experiment(*seeds, optimum=1.0):
    return LearnerExperiment(1, "narrow-height-x", "x", "narrow", "height", optimum, tuple(seeds))


def test_learner_row_by_hand():
    # Optimum 1. Seed A reaches 0.9995 (within 0.1 %) at evaluation 3 and 0.99995 (0.01 %)
    # at 4; seed B reaches 0.995 (1 %) at 2 and nothing better; seed C reaches nothing.
    a = SeedTrace(1, np.array([0.5, 0.9, 0.9995, 0.99995] + [0.2] * 6), recommended=0.99995, wall_s=2.0)
    b = SeedTrace(2, np.array([0.8, 0.995] + [0.3] * 8), recommended=0.95, wall_s=4.0)
    c = SeedTrace(3, np.array([0.6] * 10), recommended=0.6, wall_s=3.0)
    row = learner_row(_experiment(a, b, c))
    assert set(row) == set(LEARNER_COLUMNS)
    assert (row["seeds"], row["budget"], row["optimum"]) == (3, 10, 1.0)
    # Inference regrets 5e-5, 0.05, 0.4: median 0.05; IQR = q75 - q25 = 0.225 - 0.025025.
    assert row["inference_regret_median"] == pytest.approx(0.05)
    assert row["inference_regret_iqr"] == pytest.approx(0.225 - 0.025025)
    assert row["inference_rel_median"] == pytest.approx(0.05)
    # At 10 evaluations the simple regrets are 5e-5, 0.005, 0.4 (median 0.005); 30+ is past the budget.
    assert row["simple_regret_at_10"] == pytest.approx(0.005)
    assert row["simple_rel_at_10"] == pytest.approx(0.005)
    assert row["simple_regret_at_30"] is None and row["simple_regret_at_1000"] is None
    # 1 %: A at 3, B at 2; C never. aRT = (3 + 2 + 10) / 2.
    assert row["within_1pct"] == pytest.approx(2 / 3)
    assert row["evaluations_1pct"] == 2.5
    assert row["aRT_1pct"] == 7.5
    # 0.1 %: only A, at 3: aRT = (3 + 10 + 10) / 1.
    assert (row["within_0.1pct"], row["evaluations_0.1pct"], row["aRT_0.1pct"]) == (pytest.approx(1 / 3), 3, 23)
    # 0.01 %: only A, at 4.
    assert (row["evaluations_0.01pct"], row["aRT_0.01pct"]) == (4, 24)
    assert row["s_per_seed"] == 3.0  # the median of 2, 4 and 3 s


def test_a_target_nobody_reaches_has_no_runtime():
    row = learner_row(_experiment(SeedTrace(1, np.array([0.1, 0.2]), None, None)))
    assert row["within_1pct"] == 0.0
    assert row["evaluations_1pct"] is None and row["aRT_1pct"] is None
    # No recommendation (a run stored before 0.4.0): no inference regret, no time.
    assert row["inference_regret_median"] is None and row["s_per_seed"] is None


def test_negative_regret_fails_loudly():
    with pytest.raises(GroundTruthError, match="ground truth is wrong"):
        learner_row(_experiment(SeedTrace(1, np.array([0.5, 1.01]), 0.5, 1.0)))
    with pytest.raises(GroundTruthError):
        learner_row(_experiment(SeedTrace(1, np.array([0.5]), 1.02, 1.0)))


def test_regret_bands_and_runtime_ecdf_by_hand():
    a = SeedTrace(1, np.array([0.5, 0.995, 1.0]), 1.0, 1.0)
    b = SeedTrace(2, np.array([0.9, 0.9, 0.9]), 0.9, 1.0)
    bands = regret_bands(_experiment(a, b))
    assert bands.evaluations.tolist() == [1, 2, 3]
    # Relative regrets: a 0.5, 0.005, 0 (drawn at the 1e-9 floor); b 0.1 throughout.
    np.testing.assert_allclose(bands["median"], [0.3, 0.0525, (0.1 + 1e-9) / 2])
    np.testing.assert_allclose(bands.q25, [0.2, 0.02875, 1e-9 + 0.25 * (0.1 - 1e-9)])
    # (seed, target) pairs: a reaches 1 % at 2, 0.1 % and 0.01 % at 3; b none: 6 pairs.
    np.testing.assert_allclose(runtime_ecdf(_experiment(a, b), np.array([1, 2, 3])), [0, 1 / 6, 3 / 6])


@pytest.fixture
def learners_db(tmp_path, capsys):
    db = str(tmp_path / "l.db")
    for agent in ("random", "cmaes"):
        code, _, err = run_cli(capsys, "run", f"agent={agent}", "seeds.count=3", "episodes=12",
                               "n_jobs=1", "--quiet", "--db", db)
        assert code == 0, err
    return db


def test_learners_table_needs_a_stored_optimum(learners_db, capsys):
    code, out, err = run_cli(capsys, "report", "--table", "learners", "--db", learners_db)
    assert (code, out) == (1, "")
    assert err == ("pogo: error: learners: no stored optimum for narrow-height-random; run `pogo optimum "
                   "space=narrow reward=height` with its model and command overrides\n")


def test_learners_table_end_to_end_matches_the_stored_episodes(learners_db, capsys):
    assert run_cli(capsys, "optimum", "--db", learners_db)[0] == 0
    code, out, err = run_cli(capsys, "report", "--table", "learners", "--format", "json", "--db", learners_db)
    assert code == 0, err
    rows = json.loads(out)
    assert [(r["experiment"], r["agent"], r["seeds"], r["budget"]) for r in rows] == [
        ("narrow-height-random", "random", 3, 12), ("narrow-height-cmaes", "cmaes", 3, 12)]
    with sqlite3.connect(learners_db) as conn:
        optimum = conn.execute("SELECT value FROM optima").fetchone()[0]
        for row, experiment_id in zip(rows, (1, 2)):
            best10 = conn.execute(
                "SELECT r.id, MAX(e.reward) FROM episodes e JOIN runs r ON r.id = e.run_id "
                "WHERE r.experiment_id = ? AND e.episode < 10 GROUP BY r.id", (experiment_id,)).fetchall()
            recommended = conn.execute("SELECT reward FROM v_recommendations WHERE experiment_id = ?",
                                       (experiment_id,)).fetchall()
            assert row["optimum"] == optimum
            assert row["simple_regret_at_10"] == pytest.approx(float(np.median([optimum - b for _, b in best10])))
            assert row["inference_regret_median"] == pytest.approx(
                float(np.median([optimum - r for (r,) in recommended])))
    code, out, _ = run_cli(capsys, "report", "--table", "learners", "--db", learners_db)
    assert code == 0 and out.splitlines()[0].split()[:7] == LEARNER_COLUMNS[:7]


def test_a_wrong_ground_truth_is_a_runtime_fault(learners_db, capsys):
    assert run_cli(capsys, "optimum", "--db", learners_db)[0] == 0
    with sqlite3.connect(learners_db) as conn:
        conn.execute("UPDATE optima SET value = value - 0.05")
    code, out, err = run_cli(capsys, "report", "--table", "learners", "--db", learners_db)
    assert (code, out) == (1, "")
    assert err.count("\n") == 1 and "above the stored optimum" in err and "ground truth is wrong" in err


def test_learner_figures_one_file_per_case(learners_db, capsys, tmp_path):
    assert run_cli(capsys, "optimum", "--db", learners_db)[0] == 0
    for name in ("learner-regret", "learner-ecdf"):
        code, out, err = run_cli(capsys, "report", "--figure", name, "--db", learners_db,
                                 "--out", str(tmp_path / "figs"))
        assert code == 0, err
        assert sorted(p.name for p in (tmp_path / "figs").glob(f"{name}-*")) == [
            f"{name}-narrow-height.pdf", f"{name}-narrow-height.png"]


def test_release_0_3_0_database_upgrades_keeps_rows_resumes_and_reports_learners(capsys, tmp_path):
    import shutil
    from pathlib import Path

    db = tmp_path / "old.db"
    shutil.copy(Path(__file__).parent / "assets" / "pogo-0.3.0.db", db)
    tables = ("experiments", "runs", "episodes", "episode_designs", "experiment_variables", "sweeps",
              "sweep_points", "optima")

    def counts():
        with sqlite3.connect(db) as conn:
            return {t: conn.execute(f"SELECT count(*) FROM {t}").fetchone()[0] for t in tables}

    before = counts()
    assert before["runs"] == 3 and before["optima"] == 2
    code, out, _ = run_cli(capsys, "db", "upgrade", "--db", str(db))
    assert (code, out) == (0, "upgraded 0004_design_variables -> 0010_view_decoding (head)\n")
    assert counts() == before
    # The same commands train nothing; one more seed trains one, now with its recommendation.
    for args in (["seeds.count=2", "episodes=4"], ["space=codesign", "seeds.count=1", "episodes=4"]):
        code, _, err = run_cli(capsys, "run", *args, STORED_TD3, "n_jobs=1", "--quiet", "--db", str(db))
        assert code == 0, err
    assert counts() == before
    code, _, err = run_cli(capsys, "run", "seeds.count=3", "episodes=4", STORED_TD3, "n_jobs=1", "--quiet",
                           "--db", str(db))
    assert code == 0, err
    with sqlite3.connect(db) as conn:
        assert conn.execute("SELECT count(*) FROM runs").fetchone() == (4,)
        assert conn.execute("SELECT experiment, seed FROM v_recommendations").fetchall() == [
            ("narrow-height-td3", 163)]  # the third of the trial seeds
        assert conn.execute("SELECT count(*) FROM recommendation_designs").fetchone() == (2,)
    # Runs from 0.3.0 made no recommendation: their inference regret is left out, not invented.
    code, out, err = run_cli(capsys, "report", "--table", "learners", "--format", "json", "--db", str(db))
    assert code == 0, err
    rows = {r["experiment"]: r for r in json.loads(out)}
    assert rows["codesign-height-td3"]["inference_regret_median"] is None
    assert rows["narrow-height-td3"]["seeds"] == 3
    assert rows["narrow-height-td3"]["inference_regret_median"] is not None


def test_release_0_4_0_database_resumes_every_experiment(capsys, tmp_path):
    import shutil
    from pathlib import Path

    db = tmp_path / "old.db"
    shutil.copy(Path(__file__).parent / "assets" / "pogo-0.4.0.db", db)
    tables = ("experiments", "runs", "episodes", "episode_designs", "recommendations",
              "recommendation_designs", "sweeps", "sweep_points", "optima")

    def counts():
        with sqlite3.connect(db) as conn:
            return {t: conn.execute(f"SELECT count(*) FROM {t}").fetchone()[0] for t in tables}

    before = counts()
    assert before == {"experiments": 3, "runs": 5, "episodes": 26, "episode_designs": 18,
                      "recommendations": 5, "recommendation_designs": 13, "sweeps": 1,
                      "sweep_points": 25, "optima": 1}
    code, _, err = run_cli(capsys, "db", "upgrade", "--db", str(db))
    assert code == 0, err
    for args in (["seeds.count=2", "episodes=4", STORED_TD3], ["agent=random", "seeds.count=2", "episodes=6"],
                 ["space=codesign", "agent=cmaes", "seeds.count=1", "episodes=6"]):
        code, _, err = run_cli(capsys, "run", *args, "n_jobs=1", "--quiet", "--db", str(db))
        assert code == 0, err
    assert counts() == before  # every experiment resumed: nothing was trained again
    # 0.4.0's narrow optimum (3605.29 N/m, zeta 0) grazes the stop, a contact 0.4-0.8 missed: its
    # stored 0.11682895 m is 4.2e-7 m above what its design gives today, so the first `pogo optimum`
    # after the upgrade searches again and replaces it (the new optimum, elsewhere on the ridge, is
    # between the two); the next one reuses the new one.
    code, out, err = run_cli(capsys, "optimum", "space=narrow", "--format", "json", "--db", str(db))
    first = json.loads(out)
    assert (code, first["reused"], first["status"]) == (0, False, "refreshed"), err
    assert 0.11682853406914993 <= first["max_height"] < 0.11682895036833298
    code, out, err = run_cli(capsys, "optimum", "space=narrow", "--format", "json", "--db", str(db))
    assert (code, json.loads(out)["reused"]) == (0, True), err
    code, out, err = run_cli(capsys, "report", "--table", "learners", "--format", "json", "--db", str(db))
    assert code == 0, err
    assert {r["experiment"] for r in json.loads(out)} == {"narrow-height-td3", "narrow-height-random"}
