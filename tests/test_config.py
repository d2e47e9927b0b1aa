import os

import pytest

from pogo_cli.config.loader import expand_multirun
from pogo_cli.experiments.spec import build_run_spec, trial_seeds

from clihelp import assert_usage_error


def test_defaults_compose_to_the_paper_settings():
    spec = build_run_spec([])
    assert spec.name == "narrow-height-td3"
    assert (spec.space.variable("model.spring_k").low, spec.space.variable("model.spring_k").high) == (0.0, 11520.0)
    assert (spec.space.variable("model.zeta").low, spec.space.variable("model.zeta").high) == (0.0, 0.02)
    assert spec.episodes == 1000 and spec.n_jobs == 2 and spec.seed_count == 100
    a = spec.agent
    assert (a.learning_rate, a.learning_starts, a.batch_size, a.tau, a.gamma) == (1e-3, 100, 100, 0.005, 0.99)
    assert a.train_freq == (1, "episode") and a.gradient_steps == -1 and a.action_noise is None
    assert (a.policy_delay, a.target_policy_noise, a.target_noise_clip) == (2, 0.2, 0.5)
    assert a.net_arch == (400, 300) and a.init_obs_dim == 4004
    assert spec.observation == "sums"
    assert spec.model.gravity == pytest.approx(0.276 * 9.81)


def test_broad_target_preset():
    spec = build_run_spec(["space=broad", "reward=target"])
    assert spec.name == "broad-target-td3"
    assert (spec.space.variable("model.spring_k").low, spec.space.variable("model.spring_k").high) == (576.0, 10944.0)
    assert (spec.space.variable("model.zeta").low, spec.space.variable("model.zeta").high) == (0.0075, 0.1425)
    assert spec.reward.target_height == 0.1
    assert spec.reward(0.1) == 1.0 and spec.reward(0.05) == pytest.approx(1 / 1.5)


def test_seed_list_is_the_original_studys():
    assert trial_seeds(70504, 5) == (1042, 7671, 163, 9474, 8787)
    assert build_run_spec(["seeds.count=3"]).seeds == (1042, 7671, 163)
    assert len(set(trial_seeds(70504, 400))) == 400  # duplicates past 100 are skipped


def test_identity_ignores_n_jobs_and_seed_count_but_not_results_settings():
    base = build_run_spec([]).config_hash
    assert build_run_spec(["n_jobs=1", "seeds.count=7"]).config_hash == base
    assert build_run_spec(["episodes=999"]).config_hash != base
    assert build_run_spec(["agent.init_obs_dim=null"]).config_hash != base
    assert build_run_spec(["seeds.base=1"]).config_hash != base


def test_multirun_expands_the_cartesian_product():
    assert expand_multirun(["space=narrow,broad", "reward=height,target", "episodes=5"]) == [
        ["space=narrow", "reward=height", "episodes=5"],
        ["space=narrow", "reward=target", "episodes=5"],
        ["space=broad", "reward=height", "episodes=5"],
        ["space=broad", "reward=target", "episodes=5"],
    ]


@pytest.mark.parametrize("overrides,contains", [
    (["space=wide"], "space=wide: unknown space (valid: broad, codesign, crawlab, narrow, spring)"),
    (["reward=speed"], "reward=speed: unknown reward (valid: efficiency, height, height-energy, power, target)"),
    (["agent=dqn"], "agent=dqn: unknown agent (valid: cmaes, gp, grid, motpe, nsga2, ppo, random, sac, sobol, "
                    "td3, tpe)"),
    # An optional default of config.yaml: Hydra would skip a preset it does not find (a typo ran the defaults).
    (["task=control", "agent=ppo", "agent_task=ppo-contrl-tuned"],
     "agent_task=ppo-contrl-tuned: unknown agent_task (valid: "),
    (["foo=1"], "foo: unknown config key"),
    (["+foo=1"], "foo: unknown config key"),
    (["agent.lr=1"], "agent.lr: unknown config key"),
    (["+agent.lr=1"], "agent.lr: unknown config key"),
    (["episodes=abc"], "episodes: expected an integer, got 'abc'"),
    (["episodes=1.5"], "episodes: expected an integer"),
    (["episodes=0"], "episodes: must be >= 1"),
    (["episodes=-3"], "episodes: must be >= 1"),
    (["seeds.count=0"], "seeds.count: must be >= 1"),
    (["n_jobs=0"], "n_jobs: must be >= 1"),
    (["seeds.base=-1"], "seeds.base: must be >= 0"),
    (["seeds=3"], "seeds: expected a mapping of keys, got 3"),
    (["reward=target", "reward.target_height=nan"], "reward.target_height: must be finite, got nan"),
    (["reward=target", "reward.target_height=0"], "reward.target_height: must be > 0.0, got 0"),
    (["space.spring_k.high=inf"], "space.spring_k.high: must be finite"),
    (["space.zeta.low=nan"], "space.zeta.low: must be finite"),
    (["space.zeta.low=0.5"], "space.zeta: low (0.5) is greater than high (0.02)"),
    (["space.spring_k.low=-1"], "space.spring_k.low: must be >= 0"),
    (["space.spring_k.low=abc"], "space.spring_k.low: expected a number"),
    (["agent.batch_size=0"], "agent.batch_size: must be >= 1"),
    (["agent.tau=2"], "agent.tau: must be <= 1.0"),
    (["agent.learning_rate=nan"], "agent.learning_rate: must be finite"),
    (["agent.net_arch=[]"], "agent.net_arch: must have at least 1 item(s), got []"),
    (["agent.buffer_size=10"], "agent.buffer_size: must hold every episode (>= 1000)"),
    (["agent.train_freq=[1,epoch]"], "agent.train_freq"),
    (["agent.gradient_steps=0"], "agent.gradient_steps"),
    (["agent.init_obs_dim=0"], "agent.init_obs_dim: must be >= 1"),
    (["env.observation=pixels"], "env.observation: must be one of 'sums' or 'series', got 'pixels'"),
    (["model.rod_mass=-1"], "model.rod_mass: must be >= 0.001, got -1"),
    (["command.pause=-0.1"], "command.pause: must be >= 0.0, got -0.1"),
    (["episodes=[1,"], "cannot parse override"),
    (["space=narrow,broad"], "a comma list is a sweep; use -m/--multirun"),
    (["name="], "name: expected a non-empty string"),
])
def test_bad_config_exits_2_and_creates_nothing(capsys, tmp_path, monkeypatch, overrides, contains):
    monkeypatch.chdir(tmp_path)
    db = tmp_path / "sub" / "x.db"
    assert_usage_error(capsys, "run", *overrides, "--db", str(db), contains=contains)
    assert os.listdir(tmp_path) == []


def test_bad_multirun_value_is_reported_before_any_work(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert_usage_error(capsys, "run", "-m", "space=narrow,wide", "--db", str(tmp_path / "x.db"),
                       contains="space=wide: unknown space")
    assert os.listdir(tmp_path) == []
