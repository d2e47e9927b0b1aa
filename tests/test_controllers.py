"""Controller learners on ControlEnv (task=control): SB3's TD3, SAC and PPO."""

import sqlite3

import numpy as np
import pytest

from pogo_cli.experiments.launchers import train_seed
from pogo_cli.experiments.spec import build_run_spec

from clihelp import run_cli

#: Small budgets: 6 episodes of 100 steps; learning starts after 200 steps.
EPISODES = 6
FAST = {"td3": ["agent.learning_starts=200", "agent.batch_size=32", "agent.net_arch=[32,32]"],
        "sac": ["agent.learning_starts=200", "agent.batch_size=32", "agent.net_arch=[32,32]"],
        "ppo": ["agent.n_steps=200", "agent.batch_size=50", "agent.n_epochs=2"]}


def _spec(agent, *extra, episodes=EPISODES):
    return build_run_spec(["task=control", f"agent={agent}", f"episodes={episodes}", *FAST[agent], *extra])


@pytest.mark.parametrize("agent", ["td3", pytest.param("sac", marks=pytest.mark.slow), "ppo"])
def test_each_controller_spends_exactly_its_budget_and_is_reproducible_per_seed(agent):
    spec = _spec(agent)
    first, again, other = train_seed(spec, 11), train_seed(spec, 11), train_seed(spec, 12)
    assert first.episodes == EPISODES
    steps = dict((name, values) for kind, name, values in first.extra_values)["steps"]
    assert steps.tolist() == [100.0] * EPISODES  # control=pogo: the whole horizon every episode
    for a, b in zip(first.stored_values(), again.stored_values()):
        assert a[:2] == b[:2]
        np.testing.assert_array_equal(a[2], b[2], err_msg=str(a[:2]))
    for a, b in zip(first.rollout, again.rollout):
        np.testing.assert_array_equal(a[2], b[2])
    assert not np.array_equal(first.reward, other.reward)
    # The design is the model's, in every episode.
    assert first.variables == ("spring_k", "zeta") and np.all(first.design == [5760.0, 0.01])


def test_the_stored_rollout_is_the_final_policy_replayed_from_the_evaluation_start():
    spec = _spec("td3")
    result = train_seed(spec, 3)
    series = {name: values for _, name, values in result.rollout}
    rollout = spec.task.rollout(series["command"])
    assert np.array_equal(rollout.x, series["x"]) and np.array_equal(rollout.xdot_a, series["xdot_a"])
    assert np.array_equal(rollout.rewards, series["reward"])
    assert series["t"].tolist() == (np.arange(1001) * 0.001).tolist()
    rec = result.recommendation
    assert rec.reward == rollout.episode_return and rec.height == rollout.outcomes["max_height"]


def test_control_runs_store_rollouts_resume_per_seed_and_read_back_in_sql(tmp_path, capsys):
    db = str(tmp_path / "control.db")
    args = ["run", "task=control", "agent=ppo", *FAST["ppo"], f"episodes={EPISODES}", "n_jobs=1", "--quiet",
            "--db", db]
    code, out, err = run_cli(capsys, *args, "seeds.count=1")
    assert code == 0, err
    header, row = out.splitlines()[:2]
    assert header.split() == ["experiment", "seeds", "final_height_mean", "final_height_std", "return_mean",
                              "return_std"]
    assert row.split()[:2] == ["control-pogo-max_height-ppo", "1"]
    with sqlite3.connect(db) as conn:
        before = conn.execute("SELECT * FROM rollout_values ORDER BY run_id, kind, name, first_index").fetchall()
        space, reward = conn.execute("SELECT space, reward FROM experiments").fetchone()
    assert (space, reward) == ("control-pogo", "max_height")
    code, _, err = run_cli(capsys, *args, "seeds.count=2")
    assert code == 0, err
    with sqlite3.connect(db) as conn:
        assert conn.execute("SELECT COUNT(*) FROM runs").fetchone() == (2,)
        after = conn.execute("SELECT * FROM rollout_values ORDER BY run_id, kind, name, first_index").fetchall()
        assert set(before) <= set(after)  # the first seed's rows untouched
        per_run = conn.execute("SELECT run_id, kind, name, COUNT(*), MIN(idx), MAX(idx) FROM v_rollout_values "
                               "GROUP BY run_id, kind, name ORDER BY run_id, kind, name").fetchall()
        steps = conn.execute("SELECT SUM(value) FROM v_episode_values WHERE kind = 'episode' "
                             "AND name = 'steps'").fetchone()
    assert steps == (2 * EPISODES * 100.0,)
    expected = [("period", "command", 100, 0, 99), ("period", "reward", 100, 0, 99)] + \
        [("sample", name, 1001, 0, 1000) for name in ("t", "x", "x_a", "xdot", "xdot_a")]
    assert [row[1:] for row in per_run] == expected * 2
    # The SQL view decodes what numpy decodes, bit for bit.
    from pogo_cli.store import Store

    store = Store.open(db)
    try:
        frame = store.rollout_values()
    finally:
        store.close()
    with sqlite3.connect(db) as conn:
        sql = conn.execute("SELECT run_id, kind, name, idx, value FROM v_rollout_values "
                           "ORDER BY run_id, kind, name, idx").fetchall()
    assert [tuple(r) for r in frame[["run_id", "kind", "name", "index", "value"]].itertuples(index=False)] == sql


def test_controller_settings_are_checked_in_one_line(capsys):
    from clihelp import assert_usage_error

    assert_usage_error(capsys, "run", "task=control", "agent=ppo", "agent.n_steps=1", "--db", "unused.db",
                       contains="agent.n_steps")
    assert_usage_error(capsys, "run", "task=control", "agent=sac", "agent.ent_coef=-1", "--db", "unused.db",
                       contains="agent.ent_coef: must be 'auto' or a number in (0, 100], got -1")
    assert_usage_error(capsys, "run", "task=control", "agent=sac", "agent.target_entropy=foo", "--db", "unused.db",
                       contains="agent.target_entropy: must be 'auto' or a number in [-1e+06, 1e+06], got 'foo'")
    assert_usage_error(capsys, "run", "task=control", "agent=ppo", "agent.batch_size=30", "--db", "unused.db",
                       contains="agent.batch_size: must divide n_steps (1000) into whole minibatches, got 30")
