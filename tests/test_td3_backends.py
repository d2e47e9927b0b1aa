"""TD3 backends: the fused update against autograd and SB3's TD3, identity, migration 0008.

The 100-seed statistical equivalence of the two backends on the paper's four
cases is a result run (docs/results/td3.md, "TD3 backends"); these tests check the
mathematics update by update.
"""

import json
import shutil
import sqlite3
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from pogo_cli.config.stored_configs import CONTROL_BEFORE_0_7
from pogo_cli.experiments.spec import build_run_spec
from pogo_cli.learners.fused_td3 import FusedTD3, _FlatMLP, _FusedAdam
from pogo_cli.learners.td3 import build_model, denormals_flushed, train_seed
from pogo_cli.tasks.design.env import make_env

from clihelp import assert_usage_error, run_cli

ASSET = Path(__file__).parent / "assets" / "pogo-0.5.0.db"


def _sequential(sizes, squash):
    layers = []
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(torch.nn.Linear(n_in, n_out))
        if i < len(sizes) - 2:
            layers.append(torch.nn.ReLU())
    if squash:
        layers.append(torch.nn.Tanh())
    return torch.nn.Sequential(*layers)


def test_flat_mlp_gradients_are_autograds():
    torch.manual_seed(0)
    critic = _sequential([6, 40, 30, 1], squash=False)
    reference = [p.detach().clone() for p in critic.parameters()]
    x, y = torch.randn(17, 6), torch.randn(17, 1)
    loss = torch.nn.functional.mse_loss(critic(x), y)
    expected = torch.autograd.grad(loss, list(critic.parameters()))

    flat = _FlatMLP(critic, squash=False)
    assert all(torch.equal(a, b) for a, b in zip(critic.parameters(), reference))  # values kept
    assert flat.params.numel() == sum(p.numel() for p in critic.parameters())
    with torch.no_grad():
        hidden = []
        q = flat.forward(x, hidden)
        assert torch.allclose(q, critic(x), rtol=0, atol=1e-6)
        flat.backward(x, hidden, (q - y) * (2.0 / q.numel()))
    for param, grad in zip(critic.parameters(), expected):
        assert torch.allclose(param.grad, grad, rtol=1e-5, atol=1e-7)  # .grad is a view of flat.grad


def test_actor_gradient_through_the_critic_is_autograds():
    torch.manual_seed(1)
    actor = _sequential([4, 32, 24, 2], squash=True)
    critic = _sequential([6, 40, 30, 1], squash=False)
    obs = torch.randn(11, 4)
    loss = -critic(torch.cat([obs, actor(obs)], 1)).mean()
    expected = torch.autograd.grad(loss, list(actor.parameters()))
    critic_weights = [p.detach().clone() for p in critic.parameters()]

    flat_actor, flat_critic = _FlatMLP(actor, squash=True), _FlatMLP(critic, squash=False)
    flat_critic.grad.fill_(7.0)
    with torch.no_grad():
        hidden_a, hidden_c = [], []
        actions = torch.tanh(flat_actor.forward(obs, hidden_a))
        inputs = torch.cat([obs, actions], 1)
        q = flat_critic.forward(inputs, hidden_c)
        grad_actions = flat_critic.backward(inputs, hidden_c, torch.full_like(q, -1.0 / q.numel()),
                                            weight_grads=False, input_columns=slice(4, None))
        flat_actor.backward(obs, hidden_a, grad_actions * (1 - actions * actions))
    for param, grad in zip(actor.parameters(), expected):
        assert torch.allclose(param.grad, grad, rtol=1e-5, atol=1e-7)
    assert torch.all(flat_critic.grad == 7.0)  # the actor's step leaves the critic's gradients alone
    assert all(torch.equal(a, b) for a, b in zip(critic.parameters(), critic_weights))


def test_fused_adam_kernel_call_is_the_optimizers_step_bit_for_bit():
    torch.manual_seed(2)
    params = [torch.nn.Parameter(torch.randn(1000)) for _ in range(2)]
    twins = [torch.nn.Parameter(p.detach().clone()) for p in params]
    ours = _FusedAdam(torch.optim.Adam(params, lr=1e-3, fused=True))
    theirs = torch.optim.Adam(twins, lr=1e-3, fused=True)
    for step in range(25):
        grads = [torch.randn(1000) for _ in params]
        for p, q, g in zip(params, twins, grads):
            p.grad, q.grad = g.clone(), g.clone()
        ours.step()
        theirs.step()
        assert all(torch.equal(p, q) for p, q in zip(params, twins)), step
    assert float(ours.optimizer.state[params[0]]["step"]) == 25.0


def test_the_fused_module_refuses_what_it_does_not_compute():
    with pytest.raises(ValueError, match="ReLU MLPs"):
        _FlatMLP(torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.Tanh(), torch.nn.Linear(4, 1)), squash=False)
    with pytest.raises(ValueError, match="_FusedAdam"):
        _FusedAdam(torch.optim.Adam([torch.nn.Parameter(torch.zeros(2))], amsgrad=True, fused=True))


def _trained(agent, env, seed, episodes, steps):
    """A model of these settings after ``steps`` env steps, and its initial parameters.

    Built and trained one after the other: SB3 seeds numpy's global generator (its
    replay draws) at construction, so two models built first would share one stream.
    """
    model = build_model(agent, env, seed, episodes)
    initial = [p.clone() for p in _all_parameters(model)]
    model.learn(total_timesteps=steps)
    return model, initial


def _all_parameters(model):
    return [p.detach() for net in (model.actor, model.critic, model.actor_target, model.critic_target)
            for p in net.parameters()]


def test_fused_td3_follows_sb3s_td3_update_by_update():
    """Same seed, same episodes, same replay draws: after 200 updates every network (targets
    included) is SB3's to float rounding, and so are the designs it chose."""
    spec = build_run_spec(["episodes=300"])
    sb3, start_sb3 = _trained(spec.agent.model_copy(update={"backend": "sb3"}), make_env(spec), 3, 300, 300)
    fused, start_fused = _trained(spec.agent.model_copy(update={"backend": "fused"}), make_env(spec), 3, 300, 300)
    assert isinstance(fused, FusedTD3) and not isinstance(sb3, FusedTD3)
    assert all(torch.equal(a, b) for a, b in zip(start_sb3, start_fused))  # one initialisation rule for both
    assert sb3._n_updates == fused._n_updates == 200
    worst = max(float((a - b).abs().max()) for a, b in zip(_all_parameters(sb3), _all_parameters(fused)))
    assert worst < 2e-5
    actions_sb3 = sb3.replay_buffer.actions[:300, 0]
    actions_fused = fused.replay_buffer.actions[:300, 0]
    assert np.array_equal(actions_sb3[:100], actions_fused[:100])  # the uniform start designs
    assert np.abs(actions_sb3 - actions_fused).max() < 1e-4


class ThreeStepEnv(gym.Env):
    """Episodes of three steps with state-dependent rewards: batches mix terminal and
    non-terminal transitions, so the fused update's bootstrapped target path is used."""

    def __init__(self):
        self.observation_space = gym.spaces.Box(-10, 10, shape=(3,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.t = 0
        self.state = np.zeros(3, dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        self.state = np.array([0.5, -0.25, 0.0], dtype=np.float32)
        return self.state.copy(), {}

    def step(self, action):
        self.t += 1
        self.state = (0.9 * self.state + np.array([action[0], action[1], 0.1 * self.t])).astype(np.float32)
        reward = float(-np.sum((self.state[:2] - 0.3) ** 2))
        return self.state.copy(), reward, self.t == 3, False, {}


def test_fused_td3_follows_sb3s_td3_with_bootstrapped_targets():
    spec = build_run_spec(["episodes=10"])
    settings = dict(learning_starts=30, buffer_size=300, net_arch=(64, 48), train_freq=(1, "step"),
                    gradient_steps=1)
    models = {}
    for backend in ("sb3", "fused"):
        agent = spec.agent.model_copy(update={"backend": backend, **settings})
        models[backend] = _trained(agent, ThreeStepEnv(), 11, 300, 150)[0]
    dones = models["fused"].replay_buffer.dones[:150, 0]
    assert 0 < dones.sum() < len(dones)  # terminal and non-terminal transitions
    worst = max(float((a - b).abs().max())
                for a, b in zip(_all_parameters(models["sb3"]), _all_parameters(models["fused"])))
    assert worst < 2e-5


def test_a_fused_seed_is_deterministic_and_leaves_denormals_as_they_were():
    spec = build_run_spec(["episodes=130", "agent.backend=fused"])
    first, second = train_seed(spec, 1042), train_seed(spec, 1042)
    assert np.array_equal(first.design, second.design)
    assert np.array_equal(first.outcomes, second.outcomes)
    assert np.array_equal(first.recommendation.design, second.recommendation.design)
    tiny = torch.tensor([1e-39])
    assert float(tiny * 1.0) != 0.0  # flushing was switched off again for later SB3 seeds
    with denormals_flushed(True):
        assert float(tiny * 1.0) == 0.0
    assert float(tiny * 1.0) != 0.0


# -- config, identity, migration -----------------------------------------------------------

def test_the_backend_is_validated(capsys):
    err = assert_usage_error(capsys, "config", "show", "agent.backend=jax", contains="agent.backend")
    assert "'sb3' or 'fused'" in err


def test_the_backend_is_part_of_the_identity_and_sb3_keeps_its_old_hash():
    sb3 = build_run_spec(["agent.backend=sb3"])
    fused = build_run_spec(["agent.backend=fused"])
    assert sb3.config_hash != fused.config_hash
    assert sb3.identity["agent"]["backend"] == "sb3"  # stored with the config
    with sqlite3.connect(ASSET) as conn:  # pogo 0.5.0 stored the same experiment under this hash
        (stored,) = conn.execute("SELECT config_hash FROM experiments WHERE name = 'narrow-height-td3'").fetchone()
    assert build_run_spec(["agent.backend=sb3", "seeds.count=2", "episodes=4"]).config_hash == stored


def test_0_5_databases_upgrade_with_the_sb3_backend_and_resume_bit_for_bit(tmp_path, capsys):
    db = tmp_path / "old.db"
    shutil.copy(ASSET, db)
    with sqlite3.connect(db) as conn:
        before = conn.execute("SELECT id, config, config_hash FROM experiments ORDER BY id").fetchall()
        old_values = conn.execute("SELECT * FROM episode_values ORDER BY run_id, kind, name, "
                                  "first_episode").fetchall()
    code, out, err = run_cli(capsys, "db", "upgrade", "--db", str(db))
    assert (code, out, err) == (0, "upgraded 0007_episode_values -> 0010_view_decoding (head)\n", "")
    with sqlite3.connect(db) as conn:
        after = conn.execute("SELECT id, config, config_hash FROM experiments ORDER BY id").fetchall()
    for (i, old, old_hash), (j, new, new_hash) in zip(before, after):
        old, new = json.loads(old), json.loads(new)
        assert (i, old_hash) == (j, new_hash)  # hashes kept
        # 0009_control_task gives every experiment its task (test_control_task.py).
        assert (new.pop("task"), new.pop("control")) == ("design", CONTROL_BEFORE_0_7)
        if old["agent"]["name"] == "td3":
            assert new["agent"] == {**old["agent"], "backend": "sb3"}
            assert {k: v for k, v in new.items() if k != "agent"} == {k: v for k, v in old.items() if k != "agent"}
        else:
            assert new == old
    # The same command, one more seed: experiment 1 resumes; its two stored seeds are untouched.
    code, out, err = run_cli(capsys, "run", "seeds.count=3", "episodes=4", "n_jobs=1", "agent.backend=sb3",
                             "--quiet", "--db", str(db))
    assert code == 0, err
    with sqlite3.connect(db) as conn:
        assert conn.execute("SELECT COUNT(*) FROM experiments").fetchone() == (len(before),)
        assert conn.execute("SELECT COUNT(*) FROM runs WHERE experiment_id = 1").fetchone() == (3,)
        values = conn.execute("SELECT * FROM episode_values").fetchall()
    assert set(old_values) <= set(values)  # every stored chunk kept, byte for byte

# -- the backends table ----------------------------------------------------------------------

def _experiment(exp_id, backend, seeds, name):
    config = {"name": name, "space": {"name": "narrow"}, "reward": {"name": "height"},
              "agent": {"name": "td3", "backend": backend, "learning_rate": 0.001}, "episodes": 1000}
    return {"id": exp_id, "name": name, "space": "narrow", "reward": "height", "agent": "td3",
            "seeds": seeds, "config": json.dumps(config)}


def test_backends_table_pairs_twins_and_applies_the_three_criteria_by_hand():
    import pandas as pd

    from pogo_cli.reports.backends import backends_table

    experiments = pd.DataFrame([_experiment(1, "sb3", 4, "ref"), _experiment(2, "fused", 4, "fast"),
                                {**_experiment(3, "fused", 4, "other"),
                                 "config": json.dumps({"name": "other", "agent": {"name": "td3", "backend": "fused",
                                                                                  "learning_rate": 0.01}})}])
    ref_k, fast_k = [3600.0, 3600.0, 3700.0, 3700.0], [3600.0, 3700.0, 3700.0, 3800.0]
    learned = pd.DataFrame(
        [{"experiment_id": 1, "seed": s, "spring_k": k, "zeta": 0.0, "height": 0.1160} for s, k in enumerate(ref_k)]
        + [{"experiment_id": 2, "seed": s, "spring_k": k, "zeta": 0.001, "height": 0.1161}
           for s, k in enumerate(fast_k)])
    runs = pd.DataFrame({"experiment_id": [1] * 4 + [2] * 4, "wall_s": [8, 9, 10, 11, 3, 3, 4, 4]})
    (row,) = backends_table(experiments, learned, runs).to_dict("records")  # experiment 3 has no twin
    assert (row["backend"], row["seeds"], row["reference_seeds"]) == ("fused", 4, 4)
    assert (row["spring_k_mean"], row["reference_spring_k_mean"]) == (3700.0, 3650.0)
    assert row["spring_k_mean_rel_diff"] == pytest.approx(50 / 3650, rel=1e-12)
    # ECDFs: at 3600 ref 2/4, fast 1/4; at 3700 ref 4/4, fast 3/4: D = 1/4.
    assert row["ks_statistic"] == 0.25
    assert row["ks_p"] == 1.0  # exact two-sided p for n = m = 4 and D = 1/4
    assert row["height_mean_rel_diff"] == pytest.approx(0.1161 / 0.1160 - 1, rel=1e-12)
    assert (row["s_per_seed"], row["reference_s_per_seed"]) == (3.5, 9.5)
    assert row["equivalent"] is False  # the mean is 1.37 % off, the heights 0.086 %: the mean fails
    learned.loc[learned.experiment_id == 2, "spring_k"] = [3600.0, 3600.0, 3700.0, 3710.0]
    (row,) = backends_table(experiments, learned, runs).to_dict("records")
    assert row["spring_k_mean_rel_diff"] == pytest.approx(10 / 4 / 3650, rel=1e-12) and row["equivalent"] is True


def test_backends_table_from_the_cli(tmp_path, capsys):
    from scipy.stats import ks_2samp

    db = str(tmp_path / "b.db")
    for backend in ("sb3", "fused"):
        code, _, err = run_cli(capsys, "run", "seeds.count=3", "episodes=5", "n_jobs=1", f"agent.backend={backend}",
                               f"name=narrow-height-td3-{backend}", "--quiet", "--db", db)
        assert code == 0, err
    code, out, err = run_cli(capsys, "report", "--table", "backends", "--format", "json", "--db", db)
    assert (code, err) == (0, "")
    (row,) = json.loads(out)
    with sqlite3.connect(db) as conn:
        k = {b: [r[0] for r in conn.execute("SELECT spring_k FROM v_learned_designs WHERE experiment = ? "
                                             "ORDER BY seed", (f"narrow-height-td3-{b}",))] for b in ("sb3", "fused")}
    assert row["backend"] == "fused" and (row["seeds"], row["reference_seeds"]) == (3, 3)
    assert row["spring_k_mean"] == pytest.approx(np.mean(k["fused"]), rel=1e-12)
    assert row["reference_spring_k_mean"] == pytest.approx(np.mean(k["sb3"]), rel=1e-12)
    assert row["ks_p"] == pytest.approx(ks_2samp(k["fused"], k["sb3"]).pvalue, rel=1e-12)
    # 5 episodes are all uniform start designs, drawn alike by both backends: the same designs.
    assert k["fused"] == k["sb3"] and row["equivalent"] is True


def test_fused_td3_with_the_originals_series_observation():
    """The original's 4 x 1001 observation (flattened by SB3's extractor) through the fused update."""
    spec = build_run_spec(["episodes=110", "env.observation=series", "agent.init_obs_dim=null"])
    models = [_trained(spec.agent.model_copy(update={"backend": b}), make_env(spec), 5, 110, 110)[0]
              for b in ("sb3", "fused")]
    assert models[1]._actor.weights[0].shape == (400, 4004)
    worst = max(float((a - b).abs().max()) for a, b in zip(*map(_all_parameters, models)))
    assert worst < 1e-5
