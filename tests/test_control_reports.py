"""Reports of the control task: the controllers table against hand computations, the figures,
and a learned rollout above the stored optimum failing loudly."""

import sqlite3

import numpy as np
import pytest

from pogo_cli.core.truth import stored_or_found
from pogo_cli.store import Store
from pogo_cli.tasks.control import truth

from clihelp import run_cli

EPISODES = 4
PPO = ["task=control", "agent=ppo", "agent.n_steps=200", "agent.batch_size=50", "agent.n_epochs=2",
       f"episodes={EPISODES}", "n_jobs=1"]


@pytest.fixture(scope="module")
def control_db(tmp_path_factory):
    """Two seeds of PPO on control=pogo and its (small-budget) trajectory optimum."""
    from clihelp import main

    db = str(tmp_path_factory.mktemp("control-reports") / "control.db")
    from truth_budgets import small_budgets

    with small_budgets():
        for args in (["run", *PPO, "seeds.count=2", "--quiet", "--db", db], ["optimum", "task=control", "--db", db]):
            with pytest.raises(SystemExit) as done:
                main(args)
            assert done.value.code in (0, None)
    return db


def test_the_controllers_table_is_the_hand_computation(control_db, capsys):
    code, out, err = run_cli(capsys, "report", "--table", "controllers", "--format", "csv", "--db", control_db)
    assert code == 0, err
    header, row = out.splitlines()[0].split(","), out.splitlines()[1].split(",")
    values = dict(zip(header, row))
    with sqlite3.connect(control_db) as conn:
        returns = [r for (r,) in conn.execute("SELECT value FROM recommendation_values WHERE kind = 'objective' "
                                              "ORDER BY run_id")]
        heights = [h for (h,) in conn.execute("SELECT value FROM recommendation_values WHERE kind = 'outcome' "
                                              "AND name = 'max_height' ORDER BY run_id")]
        (optimum, optimum_height), = conn.execute("SELECT value, height FROM optima").fetchall()
        walls = [w for (w,) in conn.execute("SELECT wall_s FROM runs ORDER BY id")]
    regret = [optimum - r for r in returns]
    assert values["learner"] == "ppo" and values["seeds"] == "2" and float(values["steps_per_seed"]) == 400.0
    assert float(values["final_height_mean"]) == pytest.approx(np.mean(heights), rel=1e-12)
    assert float(values["final_height_std"]) == pytest.approx(np.std(heights), rel=1e-9, abs=1e-15)
    assert float(values["regret_mean"]) == pytest.approx(np.mean(regret), rel=1e-12)
    assert float(values["relative_regret_median"]) == pytest.approx(np.median(regret) / optimum, rel=1e-12)
    assert float(values["optimum_height"]) == optimum_height
    # The optimum's uncertainty: the spread of its two restarts (small budgets), stored with it.
    with sqlite3.connect(control_db) as conn:
        restarts = [v for (v,) in conn.execute("SELECT value FROM optimum_points WHERE kind = 'restart' "
                                               "AND name = 'value' ORDER BY point")]
    assert len(restarts) == 2
    spread = max(restarts) - min(restarts)
    assert float(values["optimum_uncertainty"]) == pytest.approx(spread, rel=1e-12, abs=1e-15)
    assert values["seeds_at_optimum"] == str(sum(r <= spread for r in regret))
    assert float(values["stutter_height"]) == pytest.approx(0.10321464, abs=1e-8)
    assert float(values["s_per_seed"]) == pytest.approx(np.mean(walls), rel=1e-12)
    with sqlite3.connect(control_db) as conn:
        per_run = {}
        for run_id, value in conn.execute("SELECT run_id, value FROM v_episode_values WHERE kind = 'outcome' "
                                          "AND name = 'max_height' ORDER BY run_id, episode"):
            per_run.setdefault(run_id, []).append(value)
    assert float(values["training_height_mean"]) == pytest.approx(
        np.mean([np.mean(h[-10:]) for h in per_run.values()]), rel=1e-12)


def test_the_control_figures_are_drawn(control_db, capsys, tmp_path):
    for name in ("control-learning-curves", "control-trajectories"):
        code, out, err = run_cli(capsys, "report", "--figure", name, "--out", str(tmp_path), "--db", control_db)
        assert code == 0, err
        assert (tmp_path / f"{name}-pogo-k5760-zeta0.01-max_height.png").stat().st_size > 10_000


def test_a_rollout_above_the_stored_optimum_fails_loudly(control_db, capsys, tmp_path):
    import shutil

    db = tmp_path / "cheat.db"
    shutil.copy(control_db, db)
    with sqlite3.connect(db) as conn:
        conn.execute("UPDATE optima SET value = -1.0")
    code, out, err = run_cli(capsys, "report", "--table", "controllers", "--db", str(db))
    assert code == 1 and out == ""
    assert "beats the stored trajectory optimum -1: the ground truth is not optimal" in err


def test_design_reports_leave_controllers_out(control_db, capsys):
    code, out, err = run_cli(capsys, "report", "--table", "learned-params", "--db", control_db)
    assert code == 1 and "no finished design-task runs in the database, only 1 controller experiment" in err
    store = Store.open(control_db)
    try:
        assert store.rollout_values().run_id.nunique() == 2
    finally:
        store.close()


def test_a_search_weighs_the_stored_rollouts_and_keeps_a_better_one(capsys, tmp_path, monkeypatch):
    from pogo_cli.config.loader import load
    from pogo_cli.tasks.control.task import ControlTask

    import fixture_db

    db = tmp_path / "weak.db"
    fixture_store = fixture_db.build(db)
    fixture_db.add_controller(fixture_store)  # rollouts of 0.0073 and 0.0158 m
    fixture_store.close()
    task = ControlTask.from_config(load(["task=control"]))
    idle = truth.trajectory(task, np.zeros(100), 0.0, 0.0, truth.METHOD, 1, 0.0)  # a search that found nothing
    monkeypatch.setattr(truth, "find_trajectory_optimum", lambda task: idle)
    store = Store.open(str(db))
    try:
        with sqlite3.connect(db) as conn:
            # The stored optimum is below the rollouts: its value, and its commands (held still),
            # which an optimum of an older search is judged by again.
            conn.execute("UPDATE optima SET value = -1.0")
            conn.execute("UPDATE optimum_points SET value = 0.0 WHERE kind = 'command'")
        found, status = stored_or_found(task, store, refresh=True)
        rollouts = store.controller_commands(task)
    finally:
        store.close()
    best = max(rollouts, key=lambda r: task.rollout(r[2]).episode_return)
    assert status == "replaced" and len(rollouts) == 2
    assert found.method == f"{truth.METHOD} (best: stored rollout of {best[0]} seed {best[1]})"
    assert np.array_equal(found.commands, best[2]) and found.value == task.rollout(best[2]).episode_return
    code, out, err = run_cli(capsys, "report", "--table", "controllers", "--db", str(db))
    assert code == 0, err  # the report reads again: no rollout is above the new optimum
