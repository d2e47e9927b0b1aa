"""PPO on JAX (agent=ppo agent.backend=jax, issue 27): seeds vmapped in one process, each stored on
its own, the same bits alone or in any batch, and the reference physics' figures judged.

Every test here trains the same small shapes (100 steps per update, minibatches of 50), so XLA
compiles them once per process and pogo's compilation cache serves later runs."""

from __future__ import annotations

import sqlite3
import subprocess
import sys

import numpy as np
import pytest

from pogo_cli.experiments.spec import build_run_spec
from pogo_cli.learners import jax_ppo
from pogo_cli.learners.controllers import seed_batches, train_seeds

from clihelp import run_cli

SMALL = ["task=control", "agent=ppo", "agent.backend=jax", "episodes=12", "agent.n_steps=100",
         "agent.batch_size=50", "agent.n_epochs=2"]


@pytest.fixture(scope="module")
def three():
    spec = build_run_spec([*SMALL, "seeds.count=3"])
    return spec, train_seeds(spec, spec.seeds)


def test_a_seed_alone_gives_the_bits_it_gives_in_a_batch(three):
    spec, batch = three
    alone = train_seeds(spec, [spec.seeds[1]])[0]
    for a, b in zip(alone.stored_values(), batch[1].stored_values()):
        assert a[:2] == b[:2]
        np.testing.assert_array_equal(a[2], b[2], err_msg=str(a[:2]))
    assert alone.recommendation.stored_values(alone) == batch[1].recommendation.stored_values(batch[1])
    np.testing.assert_array_equal(alone.rollout[1][2], batch[1].rollout[1][2])


def test_each_seed_records_its_budget_and_the_reference_physics_judges_its_rollout(three):
    spec, batch = three
    assert [r.seed for r in batch] == list(spec.seeds)
    assert len({tuple(r.height) for r in batch}) == 3  # three seeds, three runs
    for result in batch:
        assert result.episodes == 12
        steps = dict((name, values) for _, name, values in result.extra_values)["steps"]
        assert steps.tolist() == [100.0] * 12
        rec = result.recommendation
        # The stored outcomes are the numba core's replay; the env stepped that core (agent.physics=numba),
        # so there are no other figures to store beside them.
        commands = dict((name, values) for kind, name, values in result.rollout if kind == "period")["command"]
        replay = spec.task.rollout(commands)
        assert rec.outcomes == replay.outcomes and rec.reward == replay.episode_return
        assert rec.backend_outcomes is None


def test_jax_trains_every_seed_of_a_call_in_one_batch():
    spec = build_run_spec([*SMALL, "seeds.count=4"])
    assert seed_batches(spec, spec.seeds) == [tuple(spec.seeds)]
    sb3 = build_run_spec([*SMALL[:2], "seeds.count=2"])
    assert seed_batches(sb3, sb3.seeds) == [(s,) for s in sb3.seeds]


def test_the_cli_stores_each_seed_of_a_batch_and_resumes_the_missing_ones(capsys, tmp_path, three):
    spec, batch = three
    db = tmp_path / "jax.db"
    assert run_cli(capsys, "run", *SMALL, "seeds.count=2", "n_jobs=1", "--quiet", "--db", str(db))[0] == 0
    assert run_cli(capsys, "run", *SMALL, "seeds.count=3", "n_jobs=1", "--quiet", "--db", str(db))[0] == 0
    conn = sqlite3.connect(db)
    try:
        heights = {seed: [h for (h,) in conn.execute(
            "SELECT height FROM v_episodes WHERE seed = ? ORDER BY episode", (seed,))] for seed in spec.seeds}
        kinds = {k for (k,) in conn.execute("SELECT DISTINCT kind FROM recommendation_values")}
        hashes = {h for (h,) in conn.execute("SELECT config_hash FROM experiments")}
    finally:
        conn.close()
    # Seeds 1-2 trained together, seed 3 alone on the rerun: each as in the batch of three.
    for seed, result in zip(spec.seeds, batch):
        assert heights[seed] == result.height.tolist()
    assert "backend_outcome" not in kinds and hashes == {spec.config_hash}


def test_ppo_backend_is_part_of_the_identity_and_sb3_keeps_its_hash():
    sb3 = build_run_spec(["task=control", "agent=ppo"])
    explicit = build_run_spec(["task=control", "agent=ppo", "agent.backend=sb3"])
    jax = build_run_spec(["task=control", "agent=ppo", "agent.backend=jax"])
    assert sb3.config_hash == explicit.config_hash != jax.config_hash
    assert "backend" not in sb3.identity["agent"] or sb3.identity["agent"]["backend"] == "sb3"


def test_physics_is_in_the_identity_only_where_it_is_not_what_its_backend_stepped_before_the_key():
    from pogo_cli.experiments.spec import experiment_hash

    def without_physics(spec):
        return experiment_hash({**spec.identity, "agent": {k: v for k, v in spec.identity["agent"].items()
                                                           if k != "physics"}})

    sb3 = build_run_spec(["task=control", "agent=ppo"])
    mirror = build_run_spec(["task=control", "agent=ppo", "agent.backend=jax", "agent.physics=jax"])
    core = build_run_spec(["task=control", "agent=ppo", "agent.backend=jax"])
    assert sb3.agent.physics == core.agent.physics == "numba"
    # SB3 stepped the numba core and the JAX backend its mirror before 0.10: those hashes stay.
    assert sb3.config_hash == without_physics(sb3) and mirror.config_hash == without_physics(mirror)
    assert len({sb3.config_hash, mirror.config_hash, core.config_hash}) == 3


def test_sb3_on_the_mirror_is_refused(capsys):
    code, out, err = run_cli(capsys, "run", "task=control", "agent=ppo", "agent.physics=jax")
    assert (code, out) == (2, "")
    assert err == ("pogo: error: agent.physics: SB3's PPO steps the numba core; jax (the XLA mirror) needs "
                   "agent.backend=jax\n")


def test_an_old_jax_command_rerun_names_the_experiment_on_the_mirror(capsys, tmp_path):
    from pogo_cli.store import Store

    old = build_run_spec([*SMALL, "agent.physics=jax", "seeds.count=1"])
    for db, explicit in ((tmp_path / "old.db", []), (tmp_path / "set.db", ["agent.physics=numba"])):
        store = Store.open(str(db))
        try:
            store.open_experiment(old)  # as 0.9 stored it: agent.backend=jax then stepped the mirror
        finally:
            store.close()
        code, _, err = run_cli(capsys, "run", *SMALL, *explicit, "seeds.count=1", "--quiet", "--db", str(db))
        assert code == 0
        if explicit:  # the user chose the core: nothing to say
            assert "note" not in err
            continue
        assert err.splitlines()[0] == (
            f"pogo: note: starting a new experiment {old.name}; the stored experiment 1 ({old.name}, 0 finished "
            "seeds) is the same but for agent.physics, jax by default before 0.10: add agent.physics=jax to resume "
            "it")


def test_the_gae_of_a_hand_made_rollout():
    # Two envs, three steps; env 0 ends its episode at step 1 (no bootstrap past it).
    import jax.numpy as jnp

    hyper = jax_ppo.PPOHyper(3e-4, 3, 3, 1, 0.9, 0.5, 0.2, 0.0, 0.5, 0.5, (4,), n_envs=2)
    values = np.array([[1.0, 2.0], [0.5, 1.0], [0.0, 3.0]])
    rewards = np.array([[1.0, 0.0], [2.0, 1.0], [0.0, 1.0]])
    dones = np.array([[False, False], [True, False], [False, False]])
    last = np.array([4.0, 2.0])
    expected = np.zeros((3, 2))
    for e in range(2):
        gae, next_value = 0.0, last[e]
        for t in (2, 1, 0):
            not_done = 0.0 if dones[t, e] else 1.0
            delta = rewards[t, e] + 0.9 * next_value * not_done - values[t, e]
            gae = delta + 0.9 * 0.5 * not_done * gae
            expected[t, e] = gae
            next_value = values[t, e]
    advantages, returns = jax_ppo.gae(hyper, jnp.asarray(values), jnp.asarray(rewards), jnp.asarray(dones),
                                      jnp.asarray(last))
    np.testing.assert_allclose(np.asarray(advantages), expected, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(returns), expected + values, rtol=1e-12)


def test_initialising_a_batch_of_seeds_never_deadlocks():
    # Vmapped, the networks' orthogonal initialisation deadlocked XLA's CPU thread pool within a few
    # calls on a two-core machine (jax_control.init_seeds), which hung CI. A child process, so that
    # a deadlock fails this test instead of hanging the suite.
    script = (
        "from pogo_cli.experiments.spec import build_run_spec\n"
        "from pogo_cli.learners import jax_ppo\n"
        "from pogo_cli.learners.jax_control import init_seeds\n"
        "from pogo_cli.tasks.control.jax_env import ControlJaxEnv\n"
        "import jax\n"
        f"spec = build_run_spec({SMALL!r})\n"
        "env = ControlJaxEnv(spec.task, training=True, design_obs=None, physics='numba')\n"
        "init = jax_ppo.make(env, jax_ppo.PPOHyper.from_config(spec.agent, spec.task.settings.n_envs))[0]\n"
        "for i in range(300):\n"
        "    jax.block_until_ready(init_seeds(init, [i, i + 1, i + 2][:2 + i % 2]))\n"
        "print('initialised', i + 1)\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout == "initialised 300\n", done.stderr[-2000:]


def test_on_the_mirror_its_figures_are_stored_beside_and_a_disagreement_warns(monkeypatch):
    from pogo_cli.learners import jax_control

    spec = build_run_spec([*SMALL, "agent.physics=jax", "seeds.count=1"])
    found = []
    real = jax_control.disagreements

    def disagreeing(rollout, mirror, ret):
        found.append(real(rollout, mirror, ret))
        return ["the JAX physics gives x"]

    monkeypatch.setattr(jax_control, "disagreements", disagreeing)
    with pytest.warns(RuntimeWarning, match=r"^seed \d+: the JAX physics gives x \(the numba figure is the one "
                                            r"stored and judged; please report it\)$"):
        (result,) = train_seeds(spec, spec.seeds)
    rec = result.recommendation
    assert result.episodes == 12 and found and all(f == [] for f in found)  # the mirror agrees with the replay
    for name, value in rec.outcomes.items():
        assert rec.backend_outcomes[name] == pytest.approx(value, rel=1e-9, abs=1e-9), name


def test_disagreements_name_each_outcome_beyond_the_agreement():
    from pogo_cli.learners.jax_control import AGREEMENT, disagreements

    spec = build_run_spec(SMALL)
    rollout = spec.task.rollout(np.full(spec.task.steps, spec.task.accel_max))
    exact = dict(rollout.outcomes)
    assert disagreements(rollout, exact, rollout.episode_return) == []
    off = dict(exact, energy=exact["energy"] + 2 * AGREEMENT, peak_power=exact["peak_power"] * (1 + 0.5 * AGREEMENT))
    assert disagreements(rollout, off, rollout.episode_return + 1.0) == [
        f"the JAX physics gives energy {off['energy']!r} where the numba core gives {exact['energy']!r}",
        f"the JAX return {rollout.episode_return + 1.0!r} is not the numba core's {rollout.episode_return!r}"]


def test_a_stored_ppo_config_from_before_the_key_reads_as_what_its_backend_stepped():
    from pogo_cli.config.stored_configs import upgrade_stored_config

    def physics(agent):
        return upgrade_stored_config({"task": "control", "agent": agent})["agent"].get("physics")

    assert physics({"name": "ppo", "backend": "jax"}) == "jax"
    assert physics({"name": "ppo", "backend": "sb3"}) == "numba"
    assert physics({"name": "ppo"}) == "numba"  # before 0.6: SB3's
    assert physics({"name": "ppo", "backend": "jax", "physics": "numba"}) == "numba"
    assert physics({"name": "td3", "backend": "fused"}) is None
