"""Design spaces as data: any number of variables, command parameters included."""

import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from pogo_cli.experiments.spec import build_run_spec
from pogo_cli.learners.td3 import build_model
from pogo_cli.physics.params import Design
from pogo_cli.physics.scipy_reference import simulate_converged
from pogo_cli.physics.simulator import simulate_designs
from pogo_cli.tasks.design.env import make_env

from clihelp import assert_usage_error, run_cli
from presets import STORED_TD3

ASSET = Path(__file__).parent / "assets" / "pogo-0.2.0.db"


def test_presets_have_their_variables_in_action_order():
    assert build_run_spec([]).space.names == ("spring_k", "zeta")
    assert build_run_spec(["space=spring"]).space.names == ("spring_k",)
    codesign = build_run_spec(["space=codesign"]).space
    assert codesign.names == ("spring_k", "zeta", "pause", "stroke_down", "stroke_up")
    assert [v.target for v in codesign.variables] == [
        "model.spring_k", "model.zeta", "command.pause", "command.stroke_down", "command.stroke_up"]
    assert (codesign.variable("command.stroke_up").low, codesign.variable("command.stroke_up").high) == (0.0, 0.008)


def test_a_variable_can_be_added_and_bounds_changed_from_the_command_line():
    spec = build_run_spec(["space.spring_k.high=9000", "+space.pause={target:command.pause,low:0.05,"
                           "high:0.2,unit:s}"])
    assert spec.space.names == ("spring_k", "zeta", "pause")
    assert spec.space.variable("model.spring_k").high == 9000.0
    assert tuple(spec.space.to_design([1.0, -1.0, 0.0])) == pytest.approx((9000.0, 0.0, 0.125))


@pytest.mark.parametrize("overrides,message", [
    (["+space.mass={target:model.nope,low:0,high:1,unit:kg}"], "space.mass.target: unknown target 'model.nope'"),
    (["+space.g={target:gravity,low:0,high:1,unit:x}"], "space.g.target: "),
    (["+space.t={target:model.duration,low:0.5,high:1,unit:s}"],
     "space.t.target: model.duration sets the simulation grid, not the design"),
    (["space.zeta.low=0.02"], "space.zeta: low and high are both 0.02: an empty range"),
    (["space.zeta.low=0.03"], "space.zeta: low (0.03) is greater than high (0.02)"),
    (["space.spring_k.high=2e6"],
     "space.spring_k.high: must be <= 1000000.0, got 2000000.0 (the range of model.spring_k)"),
    (["space=spring", "~space.spring_k"], "space: no design variables"),
    (["+space.k2={target:model.spring_k,low:0,high:1,unit:N/m}"],
     "space.k2: sets model.spring_k like space.spring_k"),
    (["+space.pause={target:command.pause,low:a,high:1,unit:s}"], "space.pause.low: expected a number"),
])
def test_bad_variables_exit_2(capsys, tmp_path, overrides, message):
    assert_usage_error(capsys, "run", *overrides, "--db", str(tmp_path / "x.db"), contains=message)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("space", ["codesign", "spring", "narrow", "broad"])
def test_batch_matches_scipy_on_random_designs_of_every_preset(space):
    spec = build_run_spec([f"space={space}"])
    rng = np.random.default_rng(len(space))
    designs = spec.space.to_designs(rng.uniform(-1, 1, (6, spec.space.dim)))
    pairs = [spec.space.apply(spec.model, spec.command, d) for d in designs]
    heights, sums = simulate_designs([m for m, _ in pairs], [c for _, c in pairs])
    for (model, command), height in zip(pairs, heights):
        x_ref, _ = simulate_converged(Design(model.spring_k, model.zeta), model, command)
        assert height == pytest.approx(x_ref.max(), abs=1e-8)
    assert np.isfinite(sums).all()


def test_env_and_td3_take_the_spaces_dimension():
    import torch.nn as nn

    spec = build_run_spec(["space=codesign"])
    env = make_env(spec)
    assert env.action_space.shape == (5,)
    _, reward, *_, info = env.step(np.zeros(5, dtype=np.float32))
    assert info["design"].shape == (5,) and np.isfinite(reward)
    model = build_model(spec.agent, env, seed=3, episodes=10)
    first = next(m for m in model.critic.q_networks[0].modules() if isinstance(m, nn.Linear))
    assert first.in_features == 4 + 5
    bound = 1 / np.sqrt(4004 + 5)
    largest = float(first.weight.detach().abs().max())
    assert 0.9 * bound < largest <= bound


def _episodes(db, experiment_name):
    conn = sqlite3.connect(db)
    try:
        return conn.execute(
            "SELECT r.seed, e.episode, e.spring_k, e.zeta, e.height, e.reward, e.sum_x, e.sum_xdot, e.sum_xa, "
            "e.sum_xadot "
            "FROM episodes e JOIN runs r ON r.id = e.run_id JOIN experiments x ON x.id = r.experiment_id "
            "WHERE x.name = ? ORDER BY seed, episode", (experiment_name,)).fetchall()
    finally:
        conn.close()


def test_the_papers_spaces_give_release_0_2_0s_episodes(capsys, tmp_path):
    for args, name in ((["seeds.count=2", "episodes=4"], "narrow-height-td3"),
                       (["space=broad", "reward=target", "seeds.count=1", "episodes=4"], "broad-target-td3")):
        db = tmp_path / f"{name}.db"
        code, _, err = run_cli(capsys, "run", *args, "n_jobs=1", "--quiet", "--db", str(db))
        assert code == 0, err
        assert _episodes(db, name) == _episodes(ASSET, name)


def test_a_codesign_run_stores_every_variable(capsys, tmp_path):
    db = tmp_path / "c.db"
    code, out, err = run_cli(capsys, "run", "space=codesign", "seeds.count=1", "episodes=3", "n_jobs=1",
                             "--quiet", "--db", str(db))
    assert code == 0, err
    code, out, err = run_cli(capsys, "sql", "SELECT variable, count(*) AS n, min(value) >= 0 AS ok "
                             "FROM v_design_values GROUP BY variable, position ORDER BY position",
                             "--db", str(db))
    assert out == ("variable     n  ok\nspring_k     3   1\nzeta         3   1\npause        3   1\n"
                   "stroke_down  3   1\nstroke_up    3   1\n")
    code, out, _ = run_cli(capsys, "sql", "SELECT name, target, low, high, unit FROM experiment_variables "
                           "ORDER BY position", "--db", str(db))
    assert out.splitlines()[3].split() == ["pause", "command.pause", "0", "0.5", "s"]


def test_release_0_2_0_databases_upgrade_keep_rows_and_resume(capsys, tmp_path):
    db = tmp_path / "old.db"
    shutil.copy(ASSET, db)
    before = _episodes(db, "narrow-height-td3") + _episodes(db, "broad-target-td3")
    code, out, _ = run_cli(capsys, "db", "upgrade", "--db", str(db))
    assert (code, out) == (0, "upgraded 0003_identity -> 0010_view_decoding (head)\n")
    assert _episodes(db, "narrow-height-td3") + _episodes(db, "broad-target-td3") == before
    code, out, err = run_cli(capsys, "run", "seeds.count=3", "episodes=4", STORED_TD3, "n_jobs=1", "--quiet",
                             "--db", str(db))
    assert code == 0, err
    conn = sqlite3.connect(db)
    assert conn.execute("SELECT count(*) FROM runs").fetchone() == (4,)  # 3 stored + 1 trained now
    assert conn.execute("SELECT count(*) FROM v_design_values").fetchone() == (2 * 4 * 4,)
    conn.close()
    code, out, _ = run_cli(capsys, "sweep", "space=narrow", "--resolution", "5", "--db", str(db))
    assert "reused stored sweep 1" in out


@pytest.mark.parametrize("space", ["narrow", "broad"])
@pytest.mark.parametrize("reward", ["height", "target"])
def test_the_papers_four_experiments_give_release_0_2_0s_episodes(capsys, tmp_path, space, reward):
    # 120 episodes: the 100 random designs and 20 from TD3's trained actor, so the
    # action dimension, the critics' first-layer init and the recording are all as before.
    reference = Path(__file__).parent / "assets" / "pogo-0.2.0-four.db"
    db = tmp_path / "now.db"
    code, _, err = run_cli(capsys, "run", f"space={space}", f"reward={reward}", "seeds.count=1",
                           "episodes=120", "n_jobs=1", "--quiet", "--db", str(db))
    assert code == 0, err
    name = f"{space}-{reward}-td3"
    now, before = _episodes(db, name), _episodes(reference, name)
    assert len(now) == len(before) == 120
    assert now[:100] == before[:100]  # the random designs: bit-identical on any machine
    # The trained ones: bit-identical on one machine; torch kernels may differ in the last
    # bits on another CPU (docs/study.md, "Hardware facts"), far below this tolerance after 20 updates.
    np.testing.assert_allclose(np.array(now[100:]), np.array(before[100:]), rtol=1e-6, atol=1e-12)
