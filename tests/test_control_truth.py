"""The control task's ground truth: the best open-loop command sequence (pogo_cli.control.truth)."""

import json

import numpy as np
import pytest

from clihelp import run_cli
from presets import COMMAND
import truth_budgets
from pogo_cli.config import load
from pogo_cli.control import truth
from pogo_cli.control.rollouts import evaluate_sequences
from pogo_cli.control.task import ControlTask
from pogo_cli.physics.params import Design


def _task(*overrides, design=None):
    return ControlTask.from_config(load(["task=control", *overrides]), design)


@pytest.mark.parametrize("overrides", [(), ("control=crawlab",), ("control.reward=height",),
                                       ("control.reward=efficiency",)])
def test_the_batch_kernel_gives_each_rollouts_return_and_outcomes_bit_for_bit(overrides):
    task = _task(*overrides)
    commands = np.random.default_rng(8).uniform(-1.2, 1.2, (12, task.steps)) * task.accel_max
    returns, rows = evaluate_sequences(task, commands)
    for i in range(commands.shape[0]):
        rollout = task.rollout(commands[i])
        assert returns[i] == rollout.episode_return
        assert np.array_equal(rows[i], rollout.outcome_values)


def test_bang_bang_parameters_give_the_time_weighted_levels_by_hand():
    # First level -A; switches at 0.15 and 0.35 of a 10-period horizon (periods 1.5 and 3.5).
    commands = truth.bang_bang_commands(np.array([[-0.3, 0.35, 0.15]]), 10, 2.0)
    assert commands.tolist() == [[-2.0, 0.0, 2.0, 0.0, -2.0, -2.0, -2.0, -2.0, -2.0, -2.0]]
    # A switch at the horizon's end: the first level throughout.
    assert truth.bang_bang_commands(np.array([[0.5, 1.0]]), 4, 1.0).tolist() == [[1.0, 1.0, 1.0, 1.0]]


def test_a_small_search_beats_random_sequences_and_replays_exactly():
    task = _task()
    found = truth.find_trajectory_optimum(task, **truth_budgets.TRAJECTORY)
    random = np.random.default_rng(0).uniform(-1, 1, (500, task.steps)) * task.accel_max
    assert found.value > evaluate_sequences(task, random)[0].max()
    rollout = task.rollout(found.commands)
    assert rollout.episode_return == found.value and rollout.outcomes["max_height"] == found.height
    assert found.evaluations >= 2 * 600 and found.method.startswith(truth.METHOD)
    # Even this small search lifts the rod higher than the stutter (pumping over several hops).
    assert found.height > task.stutter_rollout(COMMAND).outcomes["max_height"]


def test_ipop_restarts_double_the_population(monkeypatch):
    import cmaes

    sizes = []

    class Recording(cmaes.CMA):
        def __init__(self, *args, **kwargs):
            sizes.append(kwargs["population_size"])
            super().__init__(*args, **kwargs)

        def should_stop(self):
            return True  # every run stops after one generation: a restart each time

    monkeypatch.setattr(cmaes, "CMA", Recording)
    counter = truth._Counter(_task())
    truth._cma_ipop(counter, 100, seed=0, budget=200)
    assert sizes == [17, 34, 68] and counter.evaluations == 17 + 34 + 68  # the next (136) would pass 200


def test_pogo_optimum_task_control_stores_reuses_and_replays(capsys, tmp_path, monkeypatch):
    truth_budgets.small(monkeypatch)
    db = str(tmp_path / "truth.db")
    code, out, err = run_cli(capsys, "optimum", "task=control", "--db", db, "--format", "json")
    assert (code, err) == (0, "")
    first = json.loads(out)
    assert first["status"] == "stored" and len(first["commands"]) == 100
    stutter = _task().stutter_rollout(COMMAND).outcomes["max_height"]
    assert first["stutter_max_height"] == stutter == pytest.approx(0.10321464, abs=1e-8)
    assert first["gain_over_stutter"] == first["max_height"] / stutter - 1.0
    code, out, _ = run_cli(capsys, "optimum", "task=control", "--db", db)
    assert code == 0 and "(reused stored optimum)" in out.splitlines()[0]
    assert f"max_height         {first['max_height']:.9g} m" in out
    # The stored commands replay through `pogo simulate --actions` to the stored height.
    actions = tmp_path / "best.csv"
    actions.write_text("accel\n" + "".join(f"{u!r}\n" for u in first["commands"]))
    code, out, _ = run_cli(capsys, "simulate", "--actions", str(actions), "--format", "json")
    assert code == 0 and json.loads(out)["max_height"] == first["max_height"]
    # Another design is another problem.
    code, out, _ = run_cli(capsys, "optimum", "task=control", "model.spring_k=3605", "model.zeta=0", "--db", db,
                           "--format", "json")
    assert code == 0 and json.loads(out)["status"] == "stored"


def test_the_truth_identity_ignores_training_only_settings():
    base = _task()
    assert _task("control.actuator_start_training=uniform", "control.observe_design=true",
                 "control.height_scale=0.2").config_hash == base.config_hash
    assert _task("control.reward=height").config_hash != base.config_hash
    assert _task(design=Design(3605.0, 0.0)).config_hash != base.config_hash
