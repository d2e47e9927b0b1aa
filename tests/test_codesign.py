"""Concurrent design (task=control codesign=...): update rules, the equal budget, determinism, resume."""

import json
import math
import sqlite3

import numpy as np
import pytest

from pogo_cli.codesign.budget import BudgetedEnv, BudgetExceeded, StepLedger, rollout
from pogo_cli.codesign.methods import DesignAsActionEnv, choose_design, distribution_step
from pogo_cli.config.loader import load
from pogo_cli.errors import UsageError
from pogo_cli.experiments.launchers import train_seed
from pogo_cli.experiments.spec import build_run_spec
from pogo_cli.tasks.control.env import ControlEnv

from clihelp import assert_usage_error, run_cli

#: Small, fast settings per controller learner, and small budgets per method (env steps).
FAST = {"td3": ["agent.learning_starts=100", "agent.batch_size=32", "agent.net_arch=[32,32]"],
        "ppo": ["agent.n_steps=200", "agent.batch_size=50", "agent.n_epochs=2", "agent.net_arch=[16,16]"]}
METHODS = {
    "alternating": ["codesign.steps=1200", "codesign.design_every=300", "codesign.designer_evaluations=3"],
    "distribution": ["codesign.steps=1200", "codesign.update_episodes=3"],
    "nested": ["codesign.steps=1200", "codesign.inner_steps=300"],
    "as-action": ["codesign.steps=1200"],
}
AGENT = {"alternating": "td3", "distribution": "ppo", "nested": "ppo", "as-action": "ppo"}


def method_overrides(method, *extra):
    return ["task=control", f"codesign={method}", *FAST[AGENT[method]], *METHODS[method], *extra]


def _spec(method, *extra):
    return build_run_spec(method_overrides(method, *extra))


def _extra(result):
    return {name: values for kind, name, values in result.extra_values if kind == "episode"}


# -- the distribution's update rule, by hand ------------------------------------------

def test_distribution_step_is_the_natural_score_function_gradient_by_hand():
    # Three samples around mean 0 (sigma 0.5): returns 1, -1, 0 -> normalised advantages
    # +-sqrt(3/2), 0; eps = +-1, 0; mean(A eps) = 2 sqrt(3/2) / 3 = sqrt(2/3).
    mean, log_std = distribution_step([0.0], [math.log(0.5)], [[0.5], [-0.5], [0.0]], [1.0, -1.0, 0.0],
                                      learning_rate=0.1, min_std=0.01)
    assert mean[0] == pytest.approx(0.1 * 0.5 * math.sqrt(2.0 / 3.0), rel=1e-12)
    # eps^2 - 1 = 0, 0, -1 with advantage 0 on the last: the spread does not move.
    assert log_std[0] == pytest.approx(math.log(0.5), rel=1e-12)
    # Better returns far from the mean widen it: eps = +-2 (sigma 0.25), returns high at both.
    _, wider = distribution_step([0.0], [math.log(0.25)], [[0.5], [-0.5], [0.0], [0.0]], [1.0, 1.0, 0.0, 0.0],
                                 learning_rate=0.1, min_std=0.01)
    # A = +1, +1, -1, -1; eps^2 - 1 = 3, 3, -1, -1: mean(A (eps^2 - 1)) = (3 + 3 + 1 + 1) / 4 = 2.
    assert wider[0] == pytest.approx(math.log(0.25) + 0.1 * 2.0 / 2.0, rel=1e-12)


def test_distribution_step_keeps_equal_returns_the_box_and_the_minimum_spread():
    same = distribution_step([0.2, -0.1], [-1.0, -1.0], [[0.3, 0.0], [0.1, 0.2]], [2.0, 2.0], 0.1, 0.05)
    assert same[0].tolist() == [0.2, -0.1] and same[1].tolist() == [-1.0, -1.0]
    mean, log_std = distribution_step([0.99], [math.log(0.06)], [[1.5], [0.5]], [10.0, 0.0], 5.0, 0.05)
    assert mean[0] == 1.0  # held inside [-1, 1]
    assert log_std[0] >= math.log(0.05)


def test_the_distribution_converges_on_a_known_quadratic_return():
    rng = np.random.default_rng(0)
    mean, log_std = np.array([-0.6, 0.5]), np.log(np.array([0.5, 0.5]))
    target = np.array([0.3, -0.2])
    for _ in range(400):
        z = mean + np.exp(log_std) * rng.standard_normal((10, 2))
        returns = -((z - target) ** 2).sum(axis=1)
        mean, log_std = distribution_step(mean, log_std, z, returns, 0.1, 0.02)
    np.testing.assert_allclose(mean, target, atol=0.03)
    assert np.all(np.exp(log_std) < 0.1)


# -- the budget ---------------------------------------------------------------------------

def test_the_ledger_refuses_to_overspend_and_records_cut_episodes():
    ledger = StepLedger(150, 2)
    spec = _spec("nested")
    design = np.array([5760.0, 0.01])
    env = BudgetedEnv(ControlEnv(spec.task.task(design)), ledger, design)
    env.reset(seed=0)
    for _ in range(100):
        env.step(np.array([0.5]))
    assert ledger.spent == 100 and ledger.episodes == 1
    env.reset()
    for _ in range(50):
        env.step(np.array([-0.5]))
    with pytest.raises(BudgetExceeded):
        env.step(np.array([0.0]))
    env.flush()
    env.flush()  # once only
    arrays = ledger.arrays()
    assert arrays["steps"].tolist() == [100.0, 50.0] and arrays["ends"].tolist() == [100.0, 150.0]
    # The cut episode's outcomes are its first 50 periods' (a rollout of those commands).
    cut = spec.task.task(design).rollout(np.full(50, -0.5 * 63.2))
    np.testing.assert_array_equal(arrays["outcomes"][1], cut.outcome_values)
    with pytest.raises(BudgetExceeded):
        rollout(lambda obs: np.array([0.0]), ControlEnv(spec.task.task(design)), ledger, design)


@pytest.mark.parametrize("method", list(METHODS))
def test_every_method_spends_exactly_the_same_budget_and_is_reproducible_per_seed(method):
    spec = _spec(method)
    first, again = train_seed(spec, 5), train_seed(spec, 5)
    extra = _extra(first)
    assert extra["budget_spent"][-1] == 1200.0  # every env step of the budget, no more
    assert extra["steps"].sum() == 1200.0  # and every one belongs to a recorded episode
    assert np.all(np.diff(extra["budget_spent"]) > 0)
    for a, b in zip(first.stored_values(), again.stored_values()):
        assert a[:2] == b[:2]
        np.testing.assert_array_equal(a[2], b[2], err_msg=str(a[:2]))
    for a, b in zip(first.rollout, again.rollout):
        np.testing.assert_array_equal(a[2], b[2])
    np.testing.assert_array_equal(first.recommendation.design, again.recommendation.design)
    # The final design is inside the space and its stored rollout replays on it.
    space = spec.task.space
    assert np.all(first.recommendation.design >= space.lows) and np.all(first.recommendation.design <= space.highs)
    series = {name: values for _, name, values in first.rollout}
    replay = spec.task.task(first.recommendation.design).rollout(series["command"])
    np.testing.assert_array_equal(replay.x, series["x"])
    assert first.recommendation.reward == replay.episode_return


# -- each method's rule --------------------------------------------------------------------

def test_alternating_design_update_evaluates_the_current_design_first_and_keeps_the_best():
    spec = _spec("alternating")
    problem = spec.task
    ledger = StepLedger(1000, 2)
    current = np.array([5760.0, 0.01])
    push = lambda observation: np.array([1.0]) if observation[4] < 0.1 else np.array([-1.0])  # noqa: E731
    chosen = choose_design(problem, spec.task.settings.designer, push, ledger, current, 4, seed=3)
    arrays = ledger.arrays()
    assert ledger.spent == 400 and arrays["phases"].tolist() == [1.0] * 4
    np.testing.assert_array_equal(arrays["designs"][0], current)
    # The returns are the frozen policy's rollouts, recomputed here from its commands.
    returns = []
    for design in arrays["designs"]:
        commands = [63.2 if k * 0.01 < 0.1 - 1e-12 else -63.2 for k in range(100)]
        returns.append(problem.task(design).rollout(np.array(commands)).episode_return)
    np.testing.assert_array_equal(arrays["returns"], returns)
    np.testing.assert_array_equal(chosen, arrays["designs"][int(np.argmax(returns))])


def test_alternating_switches_design_on_schedule():
    spec = _spec("alternating")
    result = train_seed(spec, 2)
    extra = _extra(result)
    evaluation = extra["phase"] == 1.0
    # Budget 1200, design_every 300, 3 evaluations of 100 steps: train 300, evaluate 3 designs,
    # train 300; the 300 left cannot hold another update with training after it: train them.
    assert extra["budget_spent"][evaluation].tolist() == [400.0, 500.0, 600.0]
    assert extra["budget_spent"][~evaluation].tolist() == [100.0, 200.0, 300.0, 700.0, 800.0, 900.0, 1000.0,
                                                          1100.0, 1200.0]
    designs = result.design
    assert np.all(designs[:3] == [5760.0, 0.01])  # the centre of the space first
    np.testing.assert_array_equal(designs[3], [5760.0, 0.01])  # the current design is evaluated first
    chosen = designs[3:6][int(np.argmax(result.reward[3:6]))]
    assert np.all(designs[6:] == chosen)  # then the controller goes on with the best one
    np.testing.assert_array_equal(result.recommendation.design, chosen)


def test_nested_tries_whole_candidates_and_keeps_the_best_one():
    spec = _spec("nested")
    result = train_seed(spec, 4)
    extra = _extra(result)
    evaluation = extra["phase"] == 1.0
    assert evaluation.sum() == 1200 // (300 + 100)  # each candidate: 300 training steps, one rollout
    returns = result.reward[evaluation]
    designs = result.design[evaluation]
    best = int(np.argmax(returns))
    np.testing.assert_array_equal(result.recommendation.design, designs[best])
    assert result.recommendation.reward == returns[best]  # its final rollout is that evaluation
    # Each candidate's training episodes ran on it.
    candidate = np.cumsum(evaluation[::-1])[::-1]
    for c in np.unique(candidate):
        mine = result.design[candidate == c]
        assert np.all(mine == mine[-1])


def test_nested_gives_the_steps_left_after_its_candidates_to_the_best_one():
    spec = _spec("nested", "codesign.steps=1350")  # 3 candidates of 400, then 150 steps more
    result = train_seed(spec, 4)
    extra = _extra(result)
    assert extra["budget_spent"][-1] == 1350.0 and extra["steps"].sum() == 1350.0
    evaluation = extra["phase"] == 1.0
    assert evaluation.sum() == 3 and extra["budget_spent"][evaluation][-1] == 1200.0
    best = result.design[evaluation][int(np.argmax(result.reward[evaluation]))]
    after = extra["budget_spent"] > 1200.0
    assert after.sum() == 2 and np.all(result.design[after] == best)  # 100 + a cut 50
    np.testing.assert_array_equal(result.recommendation.design, best)


def test_alternating_with_the_papers_one_step_td3_designer():
    spec = _spec("alternating", "agent@codesign.designer=td3", "codesign.designer.learning_starts=1",
                 "codesign.designer.batch_size=2", "codesign.designer.net_arch=[8,8]")
    result = train_seed(spec, 1)
    extra = _extra(result)
    assert extra["budget_spent"][-1] == 1200.0 and (extra["phase"] == 1.0).sum() == 3
    np.testing.assert_array_equal(result.design[3], [5760.0, 0.01])  # the current design first


def test_as_action_cut_right_after_its_design_step_records_the_step():
    # One episode of 101 steps, then a design step; a PPO rollout that fits (pogo refuses one
    # that never completes).
    spec = _spec("as-action", "codesign.steps=102", "agent.n_steps=100")
    result = train_seed(spec, 3)
    extra = _extra(result)
    assert extra["steps"].tolist() == [101.0, 1.0] and extra["budget_spent"].tolist() == [101.0, 102.0]
    assert result.height[1] == 0.0


def test_design_as_action_maps_the_first_action_to_the_design_and_counts_it():
    spec = _spec("as-action")
    env = DesignAsActionEnv(spec.task)
    observation, _ = env.reset(seed=0)
    assert observation[-1] == 1.0 and np.all(observation[-3:-1] == 0.0)
    observation, reward, terminated, _, info = env.step(np.array([0.3, 1.0, -1.0]))
    np.testing.assert_array_equal(info["design"], [11520.0, 0.0])
    assert reward == 0.0 and not terminated and observation[-1] == 0.0
    np.testing.assert_array_equal(observation[-3:-1], [1.0, -1.0])
    assert env.task.model.spring_k == 11520.0 and env.task.model.zeta == 0.0
    steps = 1
    while True:
        observation, reward, terminated, _, info = env.step(np.array([0.5, -1.0, 1.0]))  # design part ignored
        steps += 1
        if terminated:
            break
    assert steps == 101 and info["episode_steps"] == 101
    expected = spec.task.task([11520.0, 0.0]).rollout(np.full(100, 0.5 * 63.2))
    assert info["episode_return"] == expected.episode_return
    from gymnasium.utils.env_checker import check_env

    check_env(DesignAsActionEnv(spec.task), skip_render_check=True)


# -- config ---------------------------------------------------------------------------------

def test_codesign_config_rules(capsys):
    with pytest.raises(UsageError, match="codesign: alternating learns a controller with the design; add task=control"):
        load(["codesign=alternating"])
    with pytest.raises(UsageError,
                       match="codesign: distribution learns a controller with the design; add task=control"):
        load(["codesign=distribution"])  # said before its PPO is refused for the design task
    with pytest.raises(UsageError,
                       match=r"control.observe_design: codesign=distribution trains one design-conditioned"):
        load(["task=control", "codesign=distribution", "control.observe_design=false"])
    with pytest.raises(UsageError, match=r"codesign.design_every: 29500 training steps, then 10 rollouts"):
        load(["task=control", "codesign=alternating", "codesign.design_every=29500"])
    with pytest.raises(UsageError, match=r"codesign.designer.learning_starts: 100 random designs of the 9 TD3"):
        load(["task=control", "codesign=alternating", "agent@codesign.designer=td3"])
    with pytest.raises(UsageError, match=r"agent.train_freq: codesign counts its budget per env step"):
        load(["task=control", "codesign=as-action", "agent=td3", "agent.train_freq=[1,episode]"])
    with pytest.raises(UsageError, match=r"space.pause: sets command.pause, a command key"):
        load(["task=control", "codesign=nested", "space=codesign"])
    with pytest.raises(UsageError, match="episodes: not used by codesign"):
        load(["task=control", "codesign=nested", "episodes=10"])
    with pytest.raises(UsageError, match=r"codesign.steps: 50 env steps is less than one episode"):
        load(["task=control", "codesign=as-action", "codesign.steps=50"])
    with pytest.raises(UsageError, match=r"codesign.designer.name: ppo trains controllers"):
        load(["task=control", "codesign=alternating", "agent@codesign.designer=ppo"])
    with pytest.raises(UsageError,
                       match=r"^codesign.designer.name: sac trains controllers, not designs; use one of td3"):
        load(["task=control", "codesign=alternating", "codesign.designer.name=sac"])  # not its first missing key
    with pytest.raises(UsageError, match=r"codesign.designer.popsize"):
        load(["task=control", "codesign=alternating", "codesign.designer.popsize=-1"])
    cfg = load(["task=control", "codesign=distribution", "space=broad"])
    assert cfg.agent.name == "ppo" and cfg.space.name == "broad" and cfg.control.observe_design
    assert cfg.experiment_name == "codesign-distribution-broad-pogo-ppo"
    assert load(["task=control", "codesign=nested", "agent=td3"]).agent.name == "td3"  # the command line wins
    assert load(["task=control", "codesign=alternating", "agent@codesign.designer=td3",
                 "codesign.designer.learning_starts=5"]).codesign.designer.name == "td3"
    assert_usage_error(capsys, "run", "task=control", "codesign=nested", "codesign.inner_steps=29950",
                       "--db", "unused.db", contains="codesign.inner_steps: 29950 training steps")


def test_no_codesign_keeps_every_earlier_identity():
    from pogo_cli.experiments.spec import RunSpec

    spec = RunSpec.from_config(load(["task=control"]))
    assert "codesign" not in spec.identity
    with_method = RunSpec.from_config(load(["task=control", "codesign=nested"]))
    assert with_method.identity["codesign"]["name"] == "nested"


# -- storing and resuming ---------------------------------------------------------------------

def test_codesign_runs_store_every_episode_and_resume_per_seed(tmp_path, capsys):
    db = str(tmp_path / "codesign.db")
    args = ["run", *method_overrides("as-action"), "n_jobs=1", "--quiet", "--db", db]
    code, out, err = run_cli(capsys, *args, "seeds.count=1")
    assert code == 0, err
    header, row = out.splitlines()[:2]
    assert header.split() == ["experiment", "seeds", "spring_k_mean", "spring_k_std", "zeta_mean", "zeta_std",
                              "final_height_mean", "final_height_std"]
    assert row.split()[:2] == ["codesign-as-action-narrow-pogo-ppo", "1"]
    with sqlite3.connect(db) as conn:
        before = conn.execute("SELECT * FROM episode_values ORDER BY run_id, kind, name, first_episode").fetchall()
    code, _, err = run_cli(capsys, *args, "seeds.count=2")
    assert code == 0, err
    with sqlite3.connect(db) as conn:
        assert conn.execute("SELECT COUNT(*) FROM runs").fetchone() == (2,)
        after = conn.execute("SELECT * FROM episode_values ORDER BY run_id, kind, name, first_episode").fetchall()
        spent = conn.execute("SELECT run_id, MAX(value), SUM(CASE WHEN name = 'steps' THEN value END) FROM "
                             "v_episode_values WHERE kind = 'episode' AND name IN ('budget_spent', 'steps') "
                             "GROUP BY run_id").fetchall()
        variables = conn.execute("SELECT DISTINCT name FROM v_episode_values WHERE kind = 'variable'").fetchall()
    assert set(before) <= set(after)
    assert [row[1:] for row in spent] == [(1200.0, 1200.0)] * 2
    assert sorted(variables) == [("spring_k",), ("zeta",)]
    # The seed trained again in a fresh process gives the same stored episodes (determinism).
    spec = _spec("as-action")
    again = train_seed(spec, spec.seeds[0])
    stored = {(kind, name): values for kind, name, values in again.stored_values()}
    from pogo_cli.store import Store

    store = Store.open(db)
    try:
        long = store.episode_values(kinds=["outcome"], names=["max_height"])
    finally:
        store.close()
    first_run = long[long.seed == spec.seeds[0]].sort_values("episode").value.to_numpy()
    np.testing.assert_array_equal(first_run, stored[("outcome", "max_height")])


def test_0_7_databases_keep_their_hashes_resume_and_take_codesign_experiments(tmp_path, capsys):
    import shutil
    from pathlib import Path

    db = tmp_path / "old.db"
    shutil.copy(Path(__file__).parent / "assets" / "pogo-0.7.0.db", db)
    with sqlite3.connect(db) as conn:
        before = conn.execute("SELECT id, config, config_hash FROM experiments ORDER BY id").fetchall()
        old_values = conn.execute("SELECT * FROM episode_values").fetchall()
        old_rollouts = conn.execute("SELECT * FROM rollout_values").fetchall()
    assert len(before) == 2 and all("codesign" not in config for _, config, _ in before)
    from pogo_cli.experiments.spec import stored_identity_hash

    assert [stored_identity_hash(json.loads(c)) for _, c, _ in before] == [h for _, _, h in before]
    # 0.9's views (migration 0010_view_decoding) need the upgrade; it changes no row.
    code, _, err = run_cli(capsys, "db", "upgrade", "--db", str(db))
    assert code == 0, err
    code, _, err = run_cli(capsys, "run", "seeds.count=2", "episodes=4", "n_jobs=1", "--quiet", "--db", str(db))
    assert code == 0, err
    code, _, err = run_cli(capsys, "run", "task=control", "agent=ppo", "agent.n_steps=200", "agent.batch_size=50",
                           "agent.n_epochs=2", "episodes=4", "seeds.count=3", "n_jobs=1", "--quiet", "--db", str(db))
    assert code == 0, err
    code, _, err = run_cli(capsys, "run", *method_overrides("as-action"), "n_jobs=1", "seeds.count=1", "--quiet",
                           "--db", str(db))
    assert code == 0, err
    with sqlite3.connect(db) as conn:
        counts = conn.execute("SELECT experiment_id, COUNT(*) FROM runs GROUP BY experiment_id").fetchall()
        assert set(old_values) <= set(conn.execute("SELECT * FROM episode_values").fetchall())
        assert set(old_rollouts) <= set(conn.execute("SELECT * FROM rollout_values").fetchall())
        after = conn.execute("SELECT id, config_hash FROM experiments ORDER BY id").fetchall()
    assert counts == [(1, 2), (2, 3), (3, 1)]  # both resumed in place, one new experiment
    assert after[:2] == [(i, h) for i, _, h in before]


def test_alternating_with_its_designers_rollouts_apart_trains_the_controller_the_whole_budget():
    """codesign.designer_budget=apart (the authors' schedule): the controller trains codesign.steps
    env steps, a design update every design_every of them, and the designer's rollouts are recorded
    (phase evaluation) beside the budget, not spent from it."""
    spec = _spec("alternating", "codesign.designer_budget=apart")
    result = train_seed(spec, 2)
    extra = _extra(result)
    evaluation = extra["phase"] == 1.0
    # 1200 controller steps, an update after each 300 but the last: 3 updates of 3 rollouts.
    assert extra["steps"][~evaluation].sum() == 1200.0 and extra["budget_spent"][-1] == 1200.0
    assert extra["steps"][evaluation].tolist() == [100.0] * 9
    assert extra["budget_spent"][evaluation].tolist() == [300.0] * 3 + [600.0] * 3 + [900.0] * 3
    assert extra["budget_spent"][~evaluation].tolist() == [100.0 * k for k in range(1, 13)]
    designs = result.design
    np.testing.assert_array_equal(designs[3], [5760.0, 0.01])  # the current design is evaluated first
    # The shared default's identity is every earlier experiment's; apart is another experiment.
    shared = _spec("alternating")
    assert "designer_budget" not in json.dumps(shared.identity)
    assert spec.identity["codesign"]["designer_budget"] == "apart" and spec.config_hash != shared.config_hash


@pytest.mark.parametrize("method", ["alternating", "distribution", "nested"])
def test_every_vectorised_method_spends_exactly_its_budget_on_two_envs(method):
    """control.n_envs=2: one kernel call steps both envs; every env step is spent once, every episode
    (finished or cut) is recorded with its design, and the steps sum to the budget; per seed it is
    reproducible and its final rollout replays."""
    # nested's candidates train 300 steps: a PPO rollout of 2 envs must fit in them.
    spec = _spec(method, "control.n_envs=2", *(["agent.n_steps=100"] if method == "nested" else []))
    first, again = train_seed(spec, 5), train_seed(spec, 5)
    extra = _extra(first)
    assert extra["budget_spent"][-1] == 1200.0 and extra["steps"].sum() == 1200.0
    assert np.all(np.diff(extra["budget_spent"]) >= 0)
    for a, b in zip(first.stored_values(), again.stored_values()):
        np.testing.assert_array_equal(a[2], b[2], err_msg=str(a[:2]))
    space = spec.task.space
    assert np.all(first.recommendation.design >= space.lows) and np.all(first.recommendation.design <= space.highs)
    series = {name: values for _, name, values in first.rollout}
    replay = spec.task.task(first.recommendation.design).rollout(series["command"])
    np.testing.assert_array_equal(replay.x, series["x"])
    # Each training episode ran on the design it is stored with: its stored outcomes are a
    # rollout of that design (the distribution draws one per episode and env).
    designs = first.design
    train = extra["phase"] == 0.0
    if method == "distribution":
        assert len({tuple(d) for d in designs[train]}) > 2  # a design per episode, not one per env
    one = _spec(method, *(["agent.n_steps=100"] if method == "nested" else []))
    assert one.config_hash != spec.config_hash  # two envs are another experiment


def test_vectorised_codesign_rules(capsys, tmp_path):
    for args, message in (
            (method_overrides("as-action", "control.n_envs=2"),
             "control.n_envs: codesign=as-action's design step is an env of its own; set control.n_envs=1"),
            (method_overrides("nested", "control.n_envs=7"),
             "control.n_envs: 7 envs spend 7 env steps at a time, and codesign.steps = 1200 is not a multiple of 7"),
            (method_overrides("alternating", "control.n_envs=8"),
             "control.n_envs: 8 envs spend 8 env steps at a time, and codesign.design_every = 300 is not a "
             "multiple of 8"),
            (method_overrides("nested", "control.n_envs=3", "codesign.steps=1800"),
             "control.n_envs: 3 envs spend 3 env steps at a time, and an episode's 100 steps (control.horizon) is "
             "not a multiple of 3"),
            (method_overrides("nested", "control.n_envs=2", "control.landings=2"),
             "control.n_envs: codesign=nested spends its design-evaluation rollouts from the budget, and "
             "control.landings=2 ends them at any step; set control.n_envs=1 or control.landings=null"),
            (method_overrides("nested", "control.n_envs=2", "agent.n_steps=150"),
             "agent.n_steps: a rollout of 150 steps x 2 envs does not fit in each candidate's codesign.inner_steps="
             "300 training steps, so ppo never updates; set it to at most 149")):
        err = assert_usage_error(capsys, "run", *args, "--db", str(tmp_path / "refused.db"))
        assert err.startswith(f"pogo: error: {message}"), err
    assert not (tmp_path / "refused.db").exists()  # refused before any database is made
    # The authors' schedule keeps its designer's rollouts apart: landings then do not matter.
    build_run_spec(method_overrides("alternating", "control.n_envs=2", "codesign.designer_budget=apart",
                                    "control.landings=2"))
