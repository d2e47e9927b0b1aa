"""TD3 settings, initial scale, determinism, and small end-to-end runs into a temp database."""

import json
import math
import sqlite3

import numpy as np
import pytest

from pogo_cli.experiments.launchers import train_seed
from pogo_cli.experiments.spec import build_run_spec
from pogo_cli.learners.td3 import build_model
from pogo_cli.physics.params import Design
from pogo_cli.physics.simulator import Simulator
from pogo_cli.tasks.design.env import make_env

from clihelp import run_cli
from presets import COMMAND, MODEL

SMALL = ["seeds.count=2", "episodes=150"]


def _rows(path, sql, *args):
    conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        return conn.execute(sql, args).fetchall()
    finally:
        conn.close()


def _episode_rows(path):
    return _rows(path, "SELECT r.seed, e.* FROM episodes e JOIN runs r ON r.id = e.run_id "
                       "ORDER BY r.seed, e.episode")


def _strip_run_id(rows):
    return [row[:1] + row[2:] for row in rows]


def test_td3_model_has_the_papers_settings():
    spec = build_run_spec(["episodes=1000"])
    model = build_model(spec.agent, make_env(spec), seed=1042, episodes=1000)
    assert model.learning_rate == 1e-3 and model.learning_starts == 100 and model.batch_size == 100
    assert model.tau == 0.005 and model.gamma == 0.99 and model.gradient_steps == -1
    assert model.train_freq.frequency == 1 and model.train_freq.unit.value == "episode"
    assert model.policy_delay == 2 and model.target_policy_noise == 0.2 and model.target_noise_clip == 0.5
    assert model.action_noise is None and model.buffer_size == 1000 and model.seed == 1042
    linears = [m for m in model.actor.mu if m.__class__.__name__ == "Linear"]
    assert [(m.in_features, m.out_features) for m in linears] == [(4, 400), (400, 300), (300, 2)]
    for q in model.critic.q_networks:
        q_lin = [m for m in q if m.__class__.__name__ == "Linear"]
        assert [(m.in_features, m.out_features) for m in q_lin] == [(6, 400), (400, 300), (300, 1)]


def _first(module):
    return next(m for m in module.modules() if m.__class__.__name__ == "Linear")


def test_first_layers_are_initialised_as_for_4004_inputs():
    import torch

    spec = build_run_spec([])
    model = build_model(spec.agent, make_env(spec), seed=7, episodes=1000)
    actor = _first(model.actor.mu)
    bound = 1 / math.sqrt(4004)
    for tensor in (actor.weight, actor.bias):
        assert tensor.abs().max().item() <= bound
        assert tensor.abs().max().item() > 0.9 * bound  # filled, not zeroed
    for q in model.critic.q_networks:
        layer = _first(q)
        assert layer.weight.abs().max().item() <= 1 / math.sqrt(4006)
        assert layer.weight.abs().max().item() > 0.9 / math.sqrt(4006)
    for online, target in ((model.actor, model.actor_target), (model.critic, model.critic_target)):
        for a, b in zip(online.state_dict().values(), target.state_dict().values()):
            assert torch.equal(a, b)
    # The second layers keep PyTorch's default scale for their real fan-in (400).
    assert _first(model.actor.mu[2:]).weight.abs().max().item() > 0.9 / math.sqrt(400)


def test_pytorch_default_scale_when_init_obs_dim_is_null():
    spec = build_run_spec(["agent.init_obs_dim=null"])
    model = build_model(spec.agent, make_env(spec), seed=7, episodes=1000)
    assert _first(model.actor.mu).weight.abs().max().item() > 0.9 / math.sqrt(4)


def test_same_seed_gives_identical_episodes():
    spec = build_run_spec(["episodes=130"])
    a = train_seed(spec, 163)
    b = train_seed(spec, 163)
    for field in ("design", "height", "reward", "sums"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    assert a.episodes == 130
    # Learning starts after 100 uniform random designs: those spread over the space.
    assert a.design[:100, 0].std() > 2000


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """2 seeds x 150 episodes of broad/target on 2 workers into a fresh database."""
    from pogo_cli.cli.main import main

    path = tmp_path_factory.mktemp("run") / "small.db"
    with pytest.raises(SystemExit) as info:
        main(["run", "space=broad", "reward=target", *SMALL, "n_jobs=2", "--quiet", "--db", str(path)])
    assert info.value.code in (0, None)
    return path


def test_small_run_stores_every_episode(small_run):
    assert _rows(small_run, "SELECT count(*) FROM experiments") == [(1,)]
    assert _rows(small_run, "SELECT seed, status FROM runs ORDER BY seed") == [(1042, "finished"), (7671, "finished")]
    assert _rows(small_run, "SELECT count(*), min(episode), max(episode) FROM episodes") == [(300, 0, 149)]
    assert _rows(small_run, "SELECT count(*) FROM v_episodes") == [(300,)]
    learned = _rows(small_run, "SELECT seed, episode, experiment, space, reward_name, agent "
                               "FROM v_learned_designs ORDER BY seed")
    assert learned == [(1042, 149, "broad-target-td3", "broad", "target", "td3"),
                       (7671, 149, "broad-target-td3", "broad", "target", "td3")]
    wall = _rows(small_run, "SELECT wall_s, started_at < finished_at FROM runs")
    assert all(w > 0 and ordered == 1 for w, ordered in wall)


def test_experiment_row_has_config_and_versions(small_run):
    name, space, reward, agent, config, version, versions, digest = _rows(
        small_run, "SELECT name, space, reward, agent, config, pogo_version, versions, config_hash "
                   "FROM experiments")[0]
    config, versions = json.loads(config), json.loads(versions)
    assert (name, space, reward, agent) == ("broad-target-td3", "broad", "target", "td3")
    assert config["space"]["zeta"] == {"target": "model.zeta", "low": 0.0075, "high": 0.1425, "unit": "-"}
    assert config["agent"]["batch_size"] == 100 and config["reward"]["target_height"] == 0.1
    assert "n_jobs" not in config and "count" not in config["seeds"]
    from pogo_cli import __version__
    assert version == __version__
    assert versions["torch"].startswith("2.13.0") and versions["stable-baselines3"] == "2.9.2"
    assert set(versions) >= {"torch", "stable-baselines3", "gymnasium", "numpy"}
    assert digest == build_run_spec(["space=broad", "reward=target", *SMALL]).config_hash


def test_stored_rewards_and_heights_recompute(small_run, capsys):
    rows = _rows(small_run, "SELECT spring_k, zeta, height, reward, sum_x, sum_xdot, sum_xa, sum_xadot "
                            "FROM episodes")
    sim = Simulator(MODEL, COMMAND)
    for k, z, h, _r, *sums in rows[::10]:
        jump = sim.simulate(Design(k, z))
        assert h == jump.max_height
        assert sums == [float(s) for s in jump.sums]
    for _k, _z, h, r, *_ in rows:
        assert r == 1.0 / (abs(h - 0.1) / 0.1 + 1.0)
    k, z, h = rows[-1][:3]
    code, out, _ = run_cli(capsys, "simulate", "--spring-k", repr(k), "--zeta", repr(z), "--format", "json")
    assert json.loads(out)["max_height"] == h


def test_n_jobs_does_not_change_results(small_run, tmp_path, capsys):
    path = tmp_path / "serial.db"
    code, out, _ = run_cli(capsys, "run", "space=broad", "reward=target", *SMALL, "n_jobs=1",
                           "--quiet", "--db", str(path))
    assert code == 0
    assert _strip_run_id(_episode_rows(path)) == _strip_run_id(_episode_rows(small_run))
    alone = train_seed(build_run_spec(["space=broad", "reward=target", *SMALL]), 7671)
    stored = [row for row in _episode_rows(path) if row[0] == 7671]
    assert [row[3] for row in stored] == alone.design[:, 0].tolist()
    assert [row[5] for row in stored] == alone.height.tolist()


def test_summary_output_is_the_hand_computed_mean_and_std(small_run, capsys, tmp_path):
    # Rerunning a finished experiment trains nothing and prints the same summary.
    code, out, err = run_cli(capsys, "run", "space=broad", "reward=target", *SMALL, "--quiet",
                             "--db", str(small_run))
    assert code == 0 and err == ""
    rows = _rows(small_run, "SELECT spring_k, zeta, height FROM v_learned_designs")
    k, z, h = (np.array(c) for c in zip(*rows))
    header, line = out.splitlines()
    assert header.split() == ["experiment", "seeds", "spring_k_mean", "spring_k_std", "zeta_mean",
                              "zeta_std", "height_mean", "height_std"]
    fields = line.split()
    assert fields[:2] == ["broad-target-td3", "2"]
    expected = [k.mean(), k.std(), z.mean(), z.std(), h.mean(), h.std()]
    assert [float(f) for f in fields[2:]] == pytest.approx(expected, rel=1e-5)
    assert _rows(small_run, "SELECT count(*) FROM runs") == [(2,)]


def test_resume_trains_only_missing_seeds(tmp_path, capsys):
    path = tmp_path / "resume.db"
    args = ["run", "episodes=110", "--quiet", "--db", str(path)]
    assert run_cli(capsys, *args, "seeds.count=1")[0] == 0
    first = _rows(path, "SELECT id, seed, started_at FROM runs")
    assert run_cli(capsys, *args, "seeds.count=2", "n_jobs=1")[0] == 0
    both = _rows(path, "SELECT id, seed, started_at FROM runs ORDER BY id")
    assert both[0] == first[0] and [r[1] for r in both] == [1042, 7671]
    assert _rows(path, "SELECT count(*) FROM experiments") == [(1,)]


def test_multirun_runs_each_combination(tmp_path, capsys):
    path = tmp_path / "multi.db"
    code, out, _ = run_cli(capsys, "run", "-m", "reward=height,target", "seeds.count=1", "episodes=105",
                           "--quiet", "--db", str(path))
    assert code == 0
    assert [line.split()[0] for line in out.splitlines()[1:]] == ["narrow-height-td3", "narrow-target-td3"]
    assert _rows(path, "SELECT name FROM experiments ORDER BY id") == [("narrow-height-td3",), ("narrow-target-td3",)]


@pytest.mark.slow
def test_one_full_seed_reaches_the_originals_design():
    """Seed 1042, narrow space, max height, 1000 episodes: the original's learned design."""
    result = train_seed(build_run_spec([]), 1042)
    # Original 100 seeds: k 3617 +- 38 N/m, height 0.11645 +- 0.00082 m (docs/study.md).
    assert result.design[-1, 0] == pytest.approx(3617, rel=0.03)
    assert result.height[-1] > 0.1155
    assert result.design[-1, 1] < 0.002


@pytest.mark.slow
def test_series_observation_trains_with_the_originals_input_size():
    spec = build_run_spec(["env.observation=series", "agent.init_obs_dim=null", "episodes=120"])
    model = build_model(spec.agent, make_env(spec), seed=5, episodes=120)
    layer = _first(model.actor.mu)
    assert layer.in_features == 4004
    assert layer.weight.abs().max().item() <= 1 / math.sqrt(4004)
    result = train_seed(spec, 163)
    assert result.episodes == 120 and np.isfinite(result.height).all()


def test_a_failing_worker_keeps_what_was_committed(tmp_path):
    from datetime import datetime, timezone

    from pogo_cli.core.results import SeedResult
    from pogo_cli.errors import RuntimeFault
    from pogo_cli.experiments.orchestrate import run_experiment
    from pogo_cli.store import Store

    spec = build_run_spec(["seeds.count=2", "episodes=3"])
    now = datetime.now(timezone.utc)

    def runner(spec, seeds):
        arrays = np.zeros(3)
        yield SeedResult(seeds[0], ("spring_k", "zeta"), np.column_stack([arrays, arrays]),
                         arrays, arrays, np.zeros((3, 4)), now, now, 0.1)
        raise RuntimeError("A worker process managed by the executor was unexpectedly terminated.")

    store = Store.open(str(tmp_path / "w.db"))
    with pytest.raises(RuntimeFault) as info:
        run_experiment(spec, store, progress=False, runner=runner)
    assert str(info.value) == (
        "narrow-height-td3: training failed after 1 of 2 seeds were stored (RuntimeError: A worker "
        "process managed by the executor was unexpectedly terminated.); rerun the same command to resume")
    assert store.open_experiment(spec).finished_seeds == {1042}
    store.close()


def test_progress_bar_goes_to_stderr(tmp_path, capsys):
    code, out, err = run_cli(capsys, "run", "seeds.count=1", "episodes=101", "--db", str(tmp_path / "p.db"))
    assert code == 0
    assert "1/1 seeds" in err and "episodes/s" in err and "narrow-height-td3" in err
    assert "━" not in out and out.splitlines()[0].startswith("experiment")
