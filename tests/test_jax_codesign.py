"""Co-design methods on the JAX path (codesign=... agent=ppo agent.backend=jax, issue 27 part 3):
the budget ledger's rules exactly as on the SB3 path, the same bits alone or in a batch, the numba
core judging every evaluation and the final rollout, and resume per seed from the CLI.

The shapes are small and the same in every test (rollouts of 200 steps, minibatches of 50), so
XLA compiles them once per process."""

from __future__ import annotations

import sqlite3

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pogo_cli.codesign import CODESIGN_METHODS, jax_methods
from pogo_cli.codesign.methods import distribution_step
from pogo_cli.codesign.trainer import seed_batches, train_seeds
from pogo_cli.experiments.launchers import train_seed
from pogo_cli.experiments.spec import build_run_spec
from pogo_cli.tasks.codesign.jax_design import DesignParams

from clihelp import assert_usage_error, run_cli

#: codesign=nested on 1,200 steps: 3 candidates of 300 training + 100 evaluation steps, no steps left.
NESTED = ["task=control", "codesign=nested", "codesign.steps=1200", "codesign.inner_steps=300", "agent.n_steps=200",
          "agent.batch_size=50", "agent.n_epochs=2", "agent.net_arch=[16,16]"]
#: codesign=alternating with PPO on 1,200 steps: 300 training, 3 evaluations, 300 training, 300 more.
ALTERNATING = ["task=control", "codesign=alternating", "agent=ppo", "codesign.steps=1200", "codesign.design_every=300",
               "codesign.designer_evaluations=3", "agent.n_steps=200", "agent.batch_size=50", "agent.n_epochs=2",
               "agent.net_arch=[16,16]"]
#: codesign=distribution on 1,200 steps: 12 episodes, the distribution updated every 3.
DISTRIBUTION = ["task=control", "codesign=distribution", "codesign.steps=1200", "codesign.update_episodes=3",
                "agent.n_steps=200", "agent.batch_size=50", "agent.n_epochs=2", "agent.net_arch=[16,16]"]
#: codesign=as-action on 1,200 steps: 11 episodes of 101 steps (the design step first), 89 steps cut.
AS_ACTION = ["task=control", "codesign=as-action", "codesign.steps=1200", "agent.n_steps=200", "agent.batch_size=50",
             "agent.n_epochs=2", "agent.net_arch=[16,16]"]
JAX = ["agent.backend=jax"]
LEDGER = ("budget_spent", "steps", "phase")


def _extra(result):
    return {name: values for kind, name, values in result.extra_values if kind == "episode"}


@pytest.fixture(scope="module")
def nested_pair():
    spec = build_run_spec([*NESTED, *JAX, "seeds.count=2"])
    return spec, train_seeds(spec, spec.seeds)


def test_the_jax_methods_are_registered_once_and_batch_their_seeds():
    assert all(method.jax for method in CODESIGN_METHODS.values())
    spec = build_run_spec([*NESTED, *JAX, "seeds.count=3"])
    assert seed_batches(spec, spec.seeds) == [tuple(spec.seeds)]
    sb3 = build_run_spec([*NESTED, "seeds.count=3"])
    assert seed_batches(sb3, sb3.seeds) == [(seed,) for seed in sb3.seeds]
    assert spec.config_hash != sb3.config_hash  # the backend is part of the experiment


def test_nested_on_jax_spends_its_budget_as_the_sb3_path_does(nested_pair):
    spec, (first, _) = nested_pair
    extra = _extra(first)
    assert extra["budget_spent"][-1] == 1200.0 and extra["steps"].sum() == 1200.0
    # The ledger of the SB3 path, episode for episode: 3 training episodes of 100 steps, then the
    # candidate's 100-step evaluation, for each of the 3 candidates.
    sb3 = _extra(train_seed(build_run_spec(NESTED), spec.seeds[0]))
    for name in ("budget_spent", "steps", "phase"):
        np.testing.assert_array_equal(extra[name], sb3[name], err_msg=name)
    assert extra["phase"].tolist() == [0, 0, 0, 1] * 3
    # Each candidate's training episodes and its evaluation ran on its design.
    designs = first.design.reshape(3, 4, 2)
    assert all((designs[c] == designs[c, 0]).all() for c in range(3))
    assert len({tuple(d) for d in designs[:, 0]}) == 3


def test_the_evaluations_and_the_final_rollout_are_the_numba_cores(nested_pair):
    spec, (first, _) = nested_pair
    problem = spec.task
    # The best candidate (the highest evaluation return) is the final design.
    extra = _extra(first)
    evaluations = np.flatnonzero(extra["phase"] == 1.0)
    best = evaluations[np.argmax(first.reward[evaluations])]
    np.testing.assert_array_equal(first.recommendation.design, first.design[best])
    # The final rollout is stored as the numba core simulates its commands on that design.
    series = {name: values for _, name, values in first.rollout}
    replay = problem.task(first.recommendation.design).rollout(series["command"])
    np.testing.assert_array_equal(replay.x, series["x"])
    assert first.recommendation.reward == replay.episode_return
    space = problem.space
    assert np.all(first.recommendation.design >= space.lows) and np.all(first.recommendation.design <= space.highs)


def test_a_seed_gives_the_same_bits_alone_and_in_a_batch(nested_pair):
    spec, pair = nested_pair
    alone = train_seeds(spec, [spec.seeds[1]])[0]
    for a, b in zip(alone.stored_values(), pair[1].stored_values()):
        assert a[:2] == b[:2]
        np.testing.assert_array_equal(a[2], b[2], err_msg=str(a[:2]))
    assert alone.recommendation.stored_values(alone) == pair[1].recommendation.stored_values(pair[1])
    assert not np.array_equal(pair[0].design, pair[1].design)  # two seeds, two searches


@pytest.mark.slow
def test_nested_on_jax_gives_the_steps_too_few_for_a_candidate_to_the_best_controller():
    # 1,350 steps: 3 candidates of 400, then 150 more steps on the best candidate's controller.
    spec = build_run_spec([*NESTED, *JAX, "codesign.steps=1350"])
    result = train_seeds(spec, [spec.seeds[0]])[0]
    extra = _extra(result)
    assert extra["budget_spent"][-1] == 1350.0 and extra["steps"].sum() == 1350.0
    # After the 3 candidates: one whole episode and a cut one of 50 steps, on the final design.
    assert extra["steps"][-2:].tolist() == [100.0, 50.0] and extra["phase"][-2:].tolist() == [0.0, 0.0]
    np.testing.assert_array_equal(result.design[-1], result.recommendation.design)


@pytest.mark.slow
def test_nested_on_jax_spends_exactly_its_budget_on_two_envs():
    spec = build_run_spec([*NESTED, *JAX, "control.n_envs=2", "agent.n_steps=100"])
    result = train_seeds(spec, [spec.seeds[0]])[0]
    extra = _extra(result)
    assert extra["budget_spent"][-1] == 1200.0 and extra["steps"].sum() == 1200.0
    assert np.all(np.diff(extra["budget_spent"]) >= 0)
    sb3 = _extra(train_seed(build_run_spec([*NESTED, "control.n_envs=2", "agent.n_steps=100"]), spec.seeds[0]))
    for name in ("budget_spent", "steps", "phase"):
        np.testing.assert_array_equal(extra[name], sb3[name], err_msg=name)


@pytest.mark.parametrize("settings", [
    [],  # the steps too few for a third design update train on from where the envs were
    pytest.param(["codesign.steps=1450", "codesign.design_every=250"], marks=pytest.mark.slow),  # cut episodes
    pytest.param(["control.n_envs=2", "agent.n_steps=100"], marks=pytest.mark.slow),
    pytest.param(["codesign.designer_budget=apart"], marks=pytest.mark.slow),  # its rollouts beside the budget
], ids=["shared", "cut-episodes", "two-envs", "apart"])
def test_alternating_on_jax_spends_its_budget_as_the_sb3_path_does(settings):
    spec = build_run_spec([*ALTERNATING, *JAX, *settings])
    result = train_seeds(spec, [spec.seeds[0]])[0]
    extra = _extra(result)
    sb3 = _extra(train_seed(build_run_spec([*ALTERNATING, *settings]), spec.seeds[0]))
    for name in LEDGER:
        np.testing.assert_array_equal(extra[name], sb3[name], err_msg=name)
    assert extra["budget_spent"][-1] == spec.task.budget  # every env step of the budget spent once
    # Every spent step belongs to a recorded episode: all of them, or (apart) the controller's.
    spent = extra["phase"] == 0.0 if "codesign.designer_budget=apart" in settings else slice(None)
    assert extra["steps"][spent].sum() == spec.task.budget
    # The final rollout is the numba core's on the final design.
    series = {name: values for _, name, values in result.rollout}
    replay = spec.task.task(result.recommendation.design).rollout(series["command"])
    np.testing.assert_array_equal(replay.x, series["x"])


@pytest.mark.slow
def test_alternating_on_jax_gives_a_seed_the_same_bits_alone_and_in_a_batch():
    spec = build_run_spec([*ALTERNATING, *JAX, "codesign.steps=1450", "codesign.design_every=250", "seeds.count=2"])
    pair = train_seeds(spec, spec.seeds)
    alone = train_seeds(spec, [spec.seeds[1]])[0]
    for a, b in zip(alone.stored_values(), pair[1].stored_values()):
        assert a[:2] == b[:2]
        np.testing.assert_array_equal(a[2], b[2], err_msg=str(a[:2]))
    assert alone.recommendation.stored_values(alone) == pair[1].recommendation.stored_values(pair[1])


@pytest.mark.parametrize("settings", [
    ["space=narrow"], ["space=broad"], ["space=spring"], ["space=narrow", "control=crawlab"]])
def test_a_designs_rollout_parameters_in_jax_are_the_hosts_bit_for_bit(settings):
    problem = build_run_spec([*DISTRIBUTION, *settings]).task
    units = np.random.default_rng(1).uniform(-1.3, 1.3, (2000, problem.dim))  # outside the box too
    units[:3] = np.array([-1.0, 0.0, 1.0])[:, None]  # the corners and the centre
    designs, params = (np.asarray(x) for x in jax.jit(jax.vmap(DesignParams(problem)))(units))
    np.testing.assert_array_equal(designs, [problem.design(unit) for unit in units])
    np.testing.assert_array_equal(params, [problem.task(problem.design(unit)).rollout_params for unit in units])


def test_the_jax_distribution_step_is_the_numpy_one():
    rng = np.random.default_rng(2)
    for _ in range(50):
        mean, log_std = rng.uniform(-1, 1, 2), rng.uniform(-3, 0, 2)
        samples, returns = rng.normal(mean, np.exp(log_std), (5, 2)), rng.normal(0, 1, 5)
        if rng.random() < 0.2:
            returns[:] = 0.3  # equal returns: no step
        ours = jax_methods.distribution_step(jnp.asarray(mean), jnp.asarray(log_std), jnp.asarray(samples),
                                             jnp.asarray(returns), 0.1, 0.05)
        for a, b in zip(ours, distribution_step(mean, log_std, samples, returns, 0.1, 0.05)):
            np.testing.assert_allclose(np.asarray(a), b, rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize("n_envs", [1, 3])
def test_the_distribution_env_learns_from_its_episodes_in_the_order_they_finish(n_envs):
    """Step the vector env with random actions and replay its records on the host: every
    update_episodes finished episodes (env by env within a step) move the distribution by the
    numpy distribution_step, and each record's estimate is the distribution before its episode."""
    spec = build_run_spec([*DISTRIBUTION, f"control.n_envs={n_envs}", "control.landings=2"])
    problem, s = spec.task, spec.task.settings
    env = jax_methods.DistributionVecEnv(problem, n_envs, "numba")
    state, _ = jax.jit(env.reset)(jax.random.PRNGKey(0))
    step = jax.jit(env.step)
    keys = jax.random.split(jax.random.PRNGKey(1), 1200 // n_envs)
    actions = jax.random.uniform(jax.random.PRNGKey(2), (len(keys), n_envs, 1), minval=-1.0, maxval=1.0)
    mean, log_std = np.zeros(2), np.full(2, np.log(s.init_std))
    batch_z, batch_r, finished = [], [], 0
    for key, action in zip(keys, actions):
        state, obs, _, done, record = step(key, state, action)
        assert obs.shape == (n_envs, 7)
        for e in np.flatnonzero(np.asarray(done)):
            np.testing.assert_allclose(np.asarray(record.current[e]), mean, rtol=1e-13, atol=1e-15)
            batch_z.append(np.asarray(record.z[e]))
            batch_r.append(float(record.episode_return[e]))
            finished += 1
            if len(batch_r) == s.update_episodes:
                mean, log_std = distribution_step(mean, log_std, batch_z, batch_r, s.learning_rate, s.min_std)
                batch_z, batch_r = [], []
        np.testing.assert_allclose(np.asarray(state.mean), mean, rtol=1e-13, atol=1e-15)
    assert finished > 12 and not np.allclose(mean, 0.0)  # landings end episodes early; it moved


@pytest.mark.parametrize("settings", [[],
                                      pytest.param(["control.n_envs=2", "agent.n_steps=100"], marks=pytest.mark.slow),
                                      ["codesign.steps=1250", "codesign.update_episodes=4"]],
                         ids=["one-env", "two-envs", "cut-episode"])
def test_distribution_on_jax_spends_its_budget_as_the_sb3_path_does(settings):
    spec = build_run_spec([*DISTRIBUTION, *JAX, *settings])
    result = train_seeds(spec, [spec.seeds[0]])[0]
    extra = _extra(result)
    sb3 = _extra(train_seed(build_run_spec([*DISTRIBUTION, *settings]), spec.seeds[0]))
    for name in LEDGER:
        np.testing.assert_array_equal(extra[name], sb3[name], err_msg=name)
    assert extra["budget_spent"][-1] == spec.task.budget and extra["steps"].sum() == spec.task.budget
    assert len({tuple(d) for d in result.design}) == len(result.design)  # a design drawn per episode
    # The estimate moves every update_episodes episodes, and the final design is its last value.
    current = np.stack([values for kind, _, values in result.extra_values if kind == "current"], axis=1)
    assert len({tuple(c) for c in current}) > 2
    series = {name: values for _, name, values in result.rollout}
    replay = spec.task.task(result.recommendation.design).rollout(series["command"])
    np.testing.assert_array_equal(replay.x, series["x"])


def test_the_as_action_env_in_jax_steps_as_the_numba_one():
    """The same actions through DesignAsActionEnv (numba) and AsActionEnv (JAX): the same
    observations, rewards and ends, the design step's included, over three episodes."""
    from pogo_cli.codesign.methods import DesignAsActionEnv

    problem = build_run_spec(AS_ACTION).task
    reference = DesignAsActionEnv(problem, training=True)
    env = jax_methods.AsActionEnv(problem, "numba")
    obs, _ = reference.reset(seed=0)
    state, ours = env.reset(jax.random.PRNGKey(0))
    np.testing.assert_array_equal(np.asarray(ours), obs)
    np.testing.assert_array_equal(np.asarray(env.first_observation()), obs)
    step = jax.jit(env.step)
    actions = np.random.default_rng(3).uniform(-1, 1, (300, 3)).astype(np.float32)  # into a third episode
    for t, action in enumerate(actions):
        obs, reward, terminated, _, _ = reference.step(action)
        state, ours, our_reward, done, _ = step(jax.random.PRNGKey(t), state, jnp.asarray(action))
        if terminated:
            obs, _ = reference.reset()
        assert bool(done) == terminated
        np.testing.assert_allclose(np.asarray(ours), obs, rtol=0, atol=1e-6, err_msg=str(t))
        assert float(our_reward) == pytest.approx(reward, rel=1e-9, abs=1e-12)
    assert reference.current_design.tolist() == problem.design(np.asarray(state.point, np.float64)).tolist()


@pytest.mark.parametrize("settings", [[], pytest.param(["codesign.steps=1213"], marks=pytest.mark.slow)],
                         ids=["cut-episode", "cut-after-the-design-step"])
def test_as_action_on_jax_spends_its_budget_as_the_sb3_path_does(settings):
    spec = build_run_spec([*AS_ACTION, *JAX, *settings])
    result = train_seeds(spec, [spec.seeds[0]])[0]
    extra = _extra(result)
    sb3 = _extra(train_seed(build_run_spec([*AS_ACTION, *settings]), spec.seeds[0]))
    for name in LEDGER:
        np.testing.assert_array_equal(extra[name], sb3[name], err_msg=name)
    assert extra["budget_spent"][-1] == spec.task.budget and extra["steps"].sum() == spec.task.budget
    # The final design is the final policy's own first action, the last estimate recorded.
    current = np.stack([values for kind, _, values in result.extra_values if kind == "current"], axis=1)
    np.testing.assert_array_equal(current[-1], result.recommendation.design)
    series = {name: values for _, name, values in result.rollout}
    replay = spec.task.task(result.recommendation.design).rollout(series["command"])
    np.testing.assert_array_equal(replay.x, series["x"])


@pytest.mark.slow
@pytest.mark.parametrize("method", ["distribution", "as-action"])
def test_a_seed_of_a_one_loop_method_gives_the_same_bits_alone_and_in_a_batch(method):
    spec = build_run_spec([*(DISTRIBUTION if method == "distribution" else AS_ACTION), *JAX, "seeds.count=2"])
    pair = train_seeds(spec, spec.seeds)
    alone = train_seeds(spec, [spec.seeds[1]])[0]
    for a, b in zip(alone.stored_values(), pair[1].stored_values()):
        assert a[:2] == b[:2]
        np.testing.assert_array_equal(a[2], b[2], err_msg=str(a[:2]))
    assert alone.recommendation.stored_values(alone) == pair[1].recommendation.stored_values(pair[1])


def test_a_method_without_a_jax_path_is_refused_before_anything_is_made(capsys, tmp_path, monkeypatch):
    import dataclasses

    # Every method has one today: a method registered without one is refused in one line.
    monkeypatch.setitem(CODESIGN_METHODS, "as-action", dataclasses.replace(CODESIGN_METHODS["as-action"], jax=None))
    err = assert_usage_error(capsys, "run", "task=control", "codesign=as-action", "agent.backend=jax", "--db",
                             str(tmp_path / "refused.db"))
    assert not (tmp_path / "refused.db").exists()
    assert err == ("pogo: error: agent.backend: codesign=as-action trains its controller with stable-baselines3; "
                   "set agent.backend=sb3 (the JAX path is for task=control and codesign=alternating, distribution, "
                   "nested)\n")


def test_a_space_beyond_the_rod_is_refused_on_the_jax_path(capsys, tmp_path):
    mass = "+space.mass={target:model.actuator_mass,low:0.1,high:0.3,unit:kg}"
    err = assert_usage_error(capsys, "run", "task=control", "codesign=nested", "agent.backend=jax", mass, "--db",
                             str(tmp_path / "refused.db"))
    assert err == ("pogo: error: space.mass: sets model.actuator_mass, and the JAX path designs the rod only "
                   "(spring_k, zeta); set agent.backend=sb3 or use a space of those keys\n")
    assert not (tmp_path / "refused.db").exists()
    build_run_spec(["task=control", "codesign=nested", mass])  # the SB3 path takes it


def test_the_cli_stores_each_seed_of_a_jax_batch_and_resumes_the_missing_ones(tmp_path, capsys):
    db = str(tmp_path / "r.db")
    args = ["run", *NESTED, *JAX, "n_jobs=1", "--quiet", "--db", db]
    code, _, err = run_cli(capsys, *args, "seeds.count=2")
    assert code == 0, err
    with sqlite3.connect(db) as conn:
        before = conn.execute("SELECT * FROM episode_values ORDER BY run_id, kind, name, first_episode").fetchall()
    code, _, err = run_cli(capsys, *args, "seeds.count=3")
    assert code == 0, err
    with sqlite3.connect(db) as conn:
        after = conn.execute("SELECT * FROM episode_values ORDER BY run_id, kind, name, first_episode").fetchall()
        spent = conn.execute("SELECT run_id, MAX(value), SUM(CASE WHEN name = 'steps' THEN value END) FROM "
                             "v_episode_values WHERE kind = 'episode' AND name IN ('budget_spent', 'steps') "
                             "GROUP BY run_id").fetchall()
        seeds = [row[0] for row in conn.execute("SELECT seed FROM runs ORDER BY id")]
    assert set(before) <= set(after)  # the first two seeds untouched: only the third trained
    assert [row[1:] for row in spent] == [(1200.0, 1200.0)] * 3
    spec = build_run_spec([*NESTED, *JAX, "seeds.count=3"])
    assert seeds == list(spec.seeds)


def test_the_reports_name_the_jax_backend(tmp_path, capsys):
    import json

    from pogo_cli.store import Store
    from pogo_cli.tasks.codesign.truth import joint

    db = str(tmp_path / "r.db")
    for backend in ([], JAX):
        code, _, err = run_cli(capsys, "run", *NESTED, *backend, "seeds.count=2", "n_jobs=1", "--quiet", "--db", db)
        assert code == 0, err
    problem = build_run_spec(NESTED).task
    store = Store.open(db)
    try:
        top = float(store.episode_values(kinds=["outcome"], names=["max_height"]).value.max()) * 1.01
        assert store.write_truth(joint(problem, np.array([5760.0, 0.01]), np.zeros(100), top, top, "test", 1, 0.0,
                                       (top, top), (top, top)))
    finally:
        store.close()
    code, out, err = run_cli(capsys, "report", "--table", "codesign", "--format", "json", "--db", db)
    assert code == 0, err
    assert [(row["method"], row["learner"]) for row in json.loads(out)][:2] == [("nested", "ppo"),
                                                                              ("nested", "ppo (jax+numba)")]
    code, out, err = run_cli(capsys, "report", "--table", "budget", "--format", "json", "--db", db)
    assert code == 0, err
    assert sorted({row["series"] for row in json.loads(out)}) == ["nested, ppo", "nested, ppo (jax+numba)"]


def test_a_learner_is_named_with_its_backend_and_on_jax_its_physics():
    from pogo_cli.reports.control import learner_label

    assert learner_label({"name": "ppo", "backend": "sb3", "physics": "numba"}) == "ppo"
    assert learner_label({"name": "td3", "backend": "fused"}) == "td3"
    assert learner_label({"name": "ppo", "backend": "jax", "physics": "numba"}) == "ppo (jax+numba)"
    assert learner_label({"name": "ppo", "backend": "jax", "physics": "jax"}) == "ppo (jax)"
    assert learner_label({"name": "ppo", "backend": "jax"}) == "ppo (jax)"  # stored before agent.physics
