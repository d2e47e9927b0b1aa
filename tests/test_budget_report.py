"""Regret against budget (issue 28): `pogo report --table budget` against hand computations on a
database of real runs at two budgets and two series, and `--figure regret-vs-budget` drawn."""

import shutil
import sqlite3
from datetime import datetime, timedelta, timezone
from pathlib import Path

import numpy as np
import pytest

from pogo_cli.reports import budget

from clihelp import run_cli

PPO = ["task=control", "agent=ppo", "agent.n_steps=200", "agent.batch_size=50", "agent.n_epochs=2", "n_jobs=1",
       "seeds.count=3"]
#: (overrides, name) of the four experiments: ppo at 2 and 4 episodes, another learning rate at 2 and 4.
FAST = "agent.learning_rate=0.001"
RUNS = ((["episodes=2"], "ppo-2"), (["episodes=4"], "ppo-4"), (["episodes=2", FAST], "fast-2"),
        (["episodes=4", FAST], "fast-4"))
#: The relative regrets each experiment's seeds are given (a few hundred PPO steps learn no jump:
#: every final rollout would be at rest), so that medians, quartiles and counts differ.
RELATIVE = {"ppo-2": (0.5, 0.3, 0.04), "ppo-4": (0.04, 0.008, 0.002), "fast-2": (0.03, 0.02, 0.6),
            "fast-4": (0.2, 0.1, 0.3)}


@pytest.fixture(scope="module")
def budget_db(tmp_path_factory):
    """Four PPO experiments (two series, budgets of 200 and 400 env steps, 3 seeds each) and the
    task's (small-budget) trajectory optimum."""
    from clihelp import main
    from truth_budgets import small_budgets

    db = str(tmp_path_factory.mktemp("budget-report") / "budget.db")
    commands = [["run", *PPO, *extra, f"name={name}", "--quiet", "--db", db] for extra, name in RUNS]
    with small_budgets():
        for args in (*commands, ["optimum", "task=control", "--db", db]):
            with pytest.raises(SystemExit) as done:
                main(args)
            assert done.value.code in (0, None)
    with sqlite3.connect(db) as conn:
        (optimum,), = conn.execute("SELECT value FROM optima").fetchall()
        for exp_id, name in conn.execute("SELECT id, name FROM experiments").fetchall():
            runs = [r for (r,) in conn.execute("SELECT id FROM runs WHERE experiment_id = ? ORDER BY seed", (exp_id,))]
            for run_id, relative in zip(runs, RELATIVE[name]):
                conn.execute("UPDATE recommendation_values SET value = ? WHERE run_id = ? AND kind = 'objective'",
                             (optimum * (1 - relative), run_id))
    return db


def _csv(out: str) -> list[dict]:
    import csv
    import io

    return list(csv.DictReader(io.StringIO(out)))


def _stored(db):
    """Per experiment name: its returns and heights (seed order), its runs' walls and episodes."""
    with sqlite3.connect(db) as conn:
        (optimum, height), = conn.execute("SELECT value, height FROM optima").fetchall()
        out = {}
        for exp_id, name in conn.execute("SELECT id, name FROM experiments ORDER BY id"):
            runs = conn.execute("SELECT r.id, c.reward, c.height, r.wall_s, r.started_at, r.finished_at FROM runs r "
                                "JOIN recommendations c ON c.run_id = r.id WHERE r.experiment_id = ? "
                                "ORDER BY r.seed", (exp_id,)).fetchall()
            episodes = {}
            for run_id, value, name_ in conn.execute(
                    "SELECT run_id, value, name FROM v_episode_values WHERE experiment_id = ? AND "
                    "((kind = 'outcome' AND name = 'max_height') OR (kind = 'episode' AND name = 'steps')) "
                    "ORDER BY run_id, episode", (exp_id,)):
                episodes.setdefault(run_id, {}).setdefault(name_, []).append(value)
            out[name] = dict(id=exp_id, returns=np.array([r[1] for r in runs]), heights=np.array([r[2] for r in runs]),
                             walls=[r[3] for r in runs], spans=[(r[4], r[5]) for r in runs],
                             episodes=[episodes[r[0]] for r in runs])
    return optimum, height, out


def test_the_budget_table_is_the_hand_computation(budget_db, capsys):
    code, out, err = run_cli(capsys, "report", "--table", "budget", "--format", "csv", "--db", budget_db)
    assert code == 0, err
    rows = _csv(out)
    optimum, optimum_height, stored = _stored(budget_db)
    # Two series, each by budget: the default PPO first (stored first), then the other learning rate.
    assert [(r["series"], r["budget_steps"]) for r in rows] == [
        ("ppo", "200"), ("ppo", "400"), (f"ppo, {FAST}", "200"), (f"ppo, {FAST}", "400")]
    for row, (_, name) in zip(rows, RUNS):
        s = stored[name]
        regret = optimum - s["returns"]
        relative = regret / optimum
        assert row["experiment_id"] == str(s["id"]) and row["seeds"] == "3" and row["kind"] == "control"
        assert row["learner"] == "ppo" and row["backend"] == "sb3" and row["regret_unit"] == "m"
        assert float(row["steps_per_seed"]) == float(row["budget_steps"])  # 100-step episodes
        assert float(row["simulated_steps_per_seed"]) == float(row["budget_steps"])
        for column, q in (("median", 50), ("q25", 25), ("q75", 75)):
            assert float(row[f"regret_{column}"]) == pytest.approx(np.percentile(regret, q), rel=1e-12)
            assert float(row[f"relative_regret_{column}"]) == pytest.approx(np.percentile(relative, q), rel=1e-12)
        assert row["seeds_within_5pct"] == str(int(np.sum(relative <= 0.05)))
        assert row["seeds_within_1pct"] == str(int(np.sum(relative <= 0.01)))
        assert float(row["optimum_height"]) == optimum_height
        assert float(row["final_height_median"]) == pytest.approx(np.median(s["heights"]), rel=1e-12)
        assert float(row["s_per_seed"]) == pytest.approx(np.mean(s["walls"]), rel=1e-12)
        # One seed after another (n_jobs=1): the union of their intervals, within the sum of their
        # walls (which count each seed's set-up too).
        assert float(row["wall_s"]) == pytest.approx(budget.wall_seconds(*zip(*s["spans"])), rel=1e-9)
        assert 0 < float(row["wall_s"]) <= sum(s["walls"]) + 0.5
    assert [r["seeds_within_5pct"] for r in rows] == ["1", "3", "2", "0"]
    assert [r["seeds_within_1pct"] for r in rows] == ["0", "2", "0", "0"]
    # The smallest budget whose median seed is within: ppo's 400 (0.3, then 0.008); the other's 200
    # for 5 % (0.03, then 0.2), and none for 1 %.
    assert [(r["budget_to_5pct"], r["budget_to_1pct"]) for r in rows] == [("400", "400")] * 2 + [("200", "")] * 2
    assert rows[0]["problem"] == "control pogo, k 5760 N/m, zeta 0.01, reward max_height"


def test_the_steps_to_reach_are_the_hand_computation(budget_db, capsys, tmp_path):
    """The optimum's height lowered to the training heights (its value kept: no rollout beats it), so
    that some episodes come within 5 % and 1 % of it."""
    db = tmp_path / "reach.db"
    shutil.copy(budget_db, db)
    optimum, _, stored = _stored(db)
    all_heights = np.concatenate([h["max_height"] for s in stored.values() for h in s["episodes"]])
    lowered = float(np.percentile(all_heights, 80))
    with sqlite3.connect(db) as conn:
        conn.execute("UPDATE optima SET height = ?", (lowered,))
    code, out, err = run_cli(capsys, "report", "--table", "budget", "--format", "csv", "--db", str(db))
    assert code == 0, err
    rows = _csv(out)
    for row, (_, name) in zip(rows, RUNS):
        for fraction, tag in ((0.05, "5pct"), (0.01, "1pct")):
            reached = []
            for episodes in stored[name]["episodes"]:
                ends = np.cumsum(episodes["steps"])
                hit = np.flatnonzero(np.array(episodes["max_height"]) >= (1 - fraction) * lowered)
                if len(hit):
                    reached.append(ends[hit[0]])
            assert row[f"seeds_reached_{tag}"] == str(len(reached))
            if reached:
                assert float(row[f"steps_to_{tag}"]) == np.median(reached)
            else:
                assert row[f"steps_to_{tag}"] == ""
    assert sum(int(row["seeds_reached_5pct"]) for row in rows) > sum(int(row["seeds_reached_1pct"]) for row in rows)
    assert float(rows[0]["optimum_height"]) == lowered


def test_the_regret_against_budget_figure_is_drawn(budget_db, capsys, tmp_path):
    code, out, err = run_cli(capsys, "report", "--figure", "regret-vs-budget", "--out", str(tmp_path),
                             "--db", budget_db)
    assert code == 0, err
    stem = tmp_path / "regret-vs-budget-pogo-k5760-zeta0.01-max_height"
    assert out.splitlines() == [f"{stem}.png", f"{stem}.pdf"]
    assert Path(f"{stem}.png").stat().st_size > 10_000


def test_no_controller_or_codesign_run_names_the_commands(capsys, tmp_path):
    import fixture_db

    db = tmp_path / "design.db"
    fixture_db.build(db).close()
    code, out, err = run_cli(capsys, "report", "--table", "budget", "--db", str(db))
    assert code == 1 and out == ""
    assert err == ("pogo: error: budget: no finished controller or co-design runs in the database; run `pogo run "
                   "task=control agent=td3` or `pogo run task=control codesign=alternating`\n")


def test_wall_seconds_is_the_union_of_the_runs_intervals():
    t0 = datetime(2026, 12, 21, tzinfo=timezone.utc)
    s = [t0 + timedelta(seconds=x) for x in (0, 5, 30, 30)]
    f = [t0 + timedelta(seconds=x) for x in (10, 12, 40, 35)]
    assert budget.wall_seconds(s, f) == 12 + 10  # [0, 12] and [30, 40]
    assert budget.wall_seconds([t0], [t0 + timedelta(seconds=3)]) == 3
    assert budget.wall_seconds([], []) == 0


def test_a_series_is_its_config_without_its_budget_name_seeds_and_launcher():
    from pogo_cli.config.loader import load

    def key(*overrides, path=("episodes",)):
        return budget.series_key(load(["task=control", "agent=ppo", *overrides]).model_dump(mode="json"), path)

    assert key("episodes=10") == key("episodes=300", "name=x", "seeds.count=3", "n_jobs=1")
    assert key("episodes=10") != key("episodes=10", "agent.learning_rate=0.001")
    assert key("episodes=10") != key("episodes=10", "agent.backend=jax")
    assert key("codesign=nested", "codesign.steps=3000", path=("codesign", "steps")) == \
        key("codesign=nested", "codesign.steps=9000", path=("codesign", "steps"))


def test_the_figure_needs_a_series_at_two_budgets(budget_db, capsys, tmp_path):
    db = tmp_path / "one-budget.db"
    shutil.copy(budget_db, db)
    with sqlite3.connect(db) as conn:  # only the 2-episode experiments stay finished
        conn.execute("UPDATE runs SET status = 'failed' WHERE experiment_id IN (SELECT id FROM experiments "
                     "WHERE name LIKE '%-4')")
    code, out, err = run_cli(capsys, "report", "--figure", "regret-vs-budget", "--out", str(tmp_path), "--db", str(db))
    assert code == 1 and out == ""
    assert err == ("pogo: error: regret-vs-budget: no learner or co-design method was run at two budgets or more; "
                   "run e.g. `pogo run -m task=control agent=ppo episodes=100,1000`\n")
    code, out, err = run_cli(capsys, "report", "--table", "budget", "--format", "csv", "--db", str(db))
    assert code == 0, err
    assert [r["budget_steps"] for r in _csv(out)] == ["200", "200"]
