"""The design problem: one object, one identity, one evaluation path; rewards from outcomes."""

import json
import pickle

import numpy as np
import pytest

from pogo_cli.config import stored_configs
from pogo_cli.config.loader import load_problem
from pogo_cli.core.rewards import Reward
from pogo_cli.experiments.spec import build_run_spec
from pogo_cli.physics.outcomes import NAMES, Outcomes
from pogo_cli.tasks.design.truth import truth_hash, truth_identity

from clihelp import run_cli


def test_the_problem_is_built_once_from_the_config_and_keyed_as_optima_are():
    problem = load_problem(["space=codesign", "reward=target"])
    assert problem.names == ("spring_k", "zeta", "pause", "stroke_down", "stroke_up")
    assert set(problem.identity) == {"space", "model", "command", "reward"}
    identity = problem.identity
    # The hash optima have been stored under since 0.3.0: stored ground truths stay found.
    assert problem.config_hash == truth_hash(truth_identity(identity["space"], identity["model"],
                                                            identity["command"], identity["reward"]))
    assert build_run_spec(["space=codesign", "reward=target"]).task == problem


def test_one_design_and_a_batch_give_the_same_outcomes_bit_for_bit():
    for overrides in ([], ["space=codesign"]):
        problem = load_problem(overrides)
        rng = np.random.default_rng(3)
        designs = problem.space.to_designs(rng.uniform(-1, 1, size=(6, problem.space.dim)))
        batch = problem.evaluate(designs)
        assert isinstance(batch, Outcomes) and batch.values.shape == (6, len(NAMES))
        for i, design in enumerate(designs):
            np.testing.assert_array_equal(problem.evaluate(design).values[0], batch.values[i])
            jump = problem.simulate(design)
            assert [jump.outcomes[n] for n in NAMES] == batch.values[i].tolist()


def test_rewards_are_functions_of_the_outcomes():
    outcomes = {"max_height": np.array([0.1, 0.12, 0.05]), "energy": np.array([0.4, 0.5, 0.0])}
    np.testing.assert_array_equal(Reward("height").of(outcomes), [0.1, 0.12, 0.05])
    np.testing.assert_allclose(Reward("target", 0.1).of(outcomes), [1.0, 1 / 1.2, 1 / 1.5], rtol=1e-15)
    # Height per joule; a design that spends nothing scores 0, not 0/0.
    np.testing.assert_array_equal(Reward("efficiency").of(outcomes), [0.1 / 0.4, 0.12 / 0.5, 0.0])
    assert Reward("height")(0.1) == 0.1
    with pytest.raises(ValueError, match="efficiency needs max_height, energy"):
        Reward("efficiency")(0.1)


def test_the_efficiency_reward_trains_and_stores_height_per_joule(capsys, tmp_path):
    db = tmp_path / "eff.db"
    code, out, err = run_cli(capsys, "run", "reward=efficiency", "agent=random", "seeds.count=1",
                             "episodes=5", "n_jobs=1", "--quiet", "--db", str(db))
    assert code == 0, err
    code, out, _ = run_cli(capsys, "sql", "SELECT spring_k, zeta, height, reward FROM v_episodes "
                           "ORDER BY episode", "--format", "json", "--db", str(db))
    rows = json.loads(out)
    problem = load_problem(["reward=efficiency"])
    found = problem.evaluate([[r["spring_k"], r["zeta"]] for r in rows])
    assert [r["height"] for r in rows] == found.heights.tolist()
    assert [r["reward"] for r in rows] == (found["max_height"] / found["energy"]).tolist()


def test_the_ground_truth_of_the_efficiency_reward_is_its_best_design(capsys, tmp_path):
    code, out, err = run_cli(capsys, "optimum", "reward=efficiency", "--format", "json",
                             "--db", str(tmp_path / "o.db"))
    assert code == 0, err
    found = json.loads(out)
    problem = load_problem(["reward=efficiency"])
    design = [found["design"][n] for n in problem.names]
    assert problem.rewards(problem.evaluate(design))[0] == found["reward_value"]
    # No design of a coarse grid over the space does better.
    grid = problem.space.to_designs(np.stack(np.meshgrid(np.linspace(-1, 1, 41),
                                                         np.linspace(-1, 1, 41)), -1).reshape(-1, 2))
    assert problem.rewards(problem.evaluate(grid)).max() <= found["reward_value"] + 1e-12


def test_a_problem_crosses_to_a_worker_without_its_simulators():
    problem = load_problem([])
    problem.evaluate([3600.0, 0.0])  # builds and caches a simulator
    clone = pickle.loads(pickle.dumps(problem))
    assert "_simulators" not in clone.__dict__
    np.testing.assert_array_equal(clone.evaluate([3600.0, 0.0]).values, problem.evaluate([3600.0, 0.0]).values)


def test_a_stored_config_gives_back_its_problem():
    spec = build_run_spec(["space=broad", "reward=target"])
    assert stored_configs.design_problem(spec.identity) == spec.task


def test_a_problem_whose_optimum_is_zero_is_reported_without_relative_regret(capsys, tmp_path):
    # Both strokes 0: the command moves nothing, every design's efficiency (and the optimum) is 0.
    db = str(tmp_path / "zero.db")
    still = ["reward=efficiency", "command.stroke_down=0", "command.stroke_up=0"]
    assert run_cli(capsys, "run", *still, "agent=random", "seeds.count=2", "episodes=4", "n_jobs=1",
                   "--quiet", "--db", db)[0] == 0
    assert run_cli(capsys, "optimum", *still, "--db", db)[0] == 0
    code, out, err = run_cli(capsys, "report", "--table", "learners", "--format", "json", "--db", db)
    assert (code, err) == (0, "")
    row, = json.loads(out)
    assert row["optimum"] == 0.0 and row["inference_regret_median"] == 0.0
    code, out, err = run_cli(capsys, "report", "--figure", "learner-regret", "--out", str(tmp_path / "f"),
                             "--db", db)
    assert (code, out) == (0, "")
    assert err == ("skipped figure learner-regret-narrow-efficiency: the optimum of this problem is 0, "
                   "so relative regret is undefined\n")
