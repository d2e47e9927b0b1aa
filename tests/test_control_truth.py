"""The control task's ground truth: the best open-loop command sequence (pogo_cli.tasks.control.truth)."""

import json

import numpy as np
import pytest

from pogo_cli.config.loader import load
from pogo_cli.core.truth import stored_or_found
from pogo_cli.physics.params import Design
from pogo_cli.tasks.control import truth
from pogo_cli.tasks.control.rollouts import evaluate_sequences
from pogo_cli.tasks.control.task import ControlTask

import truth_budgets
from clihelp import run_cli
from presets import COMMAND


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


# -- the search converges (issue 25, item 1) ------------------------------------------------------

def _known_optimum(steps=40):
    """A bang-bang sequence with five switches and one period at 0.94 A, the unique maximiser of
    minus its squared distance (normalised units): what the trajectory optimum looks like."""
    target = truth.bang_bang_commands(np.array([[1.0, 0.11, 0.3, 0.52, 0.7, 0.86]]), steps, 1.0)[0]
    target[20] = 0.94 if target[20] > 0 else -0.94
    return target, lambda unit: -np.sum((unit - target) ** 2, axis=1)


def test_the_search_finds_a_constructed_optimum_and_its_restarts_agree():
    target, objective = _known_optimum()
    counter = truth._Counter(objective=objective, steps=target.size)
    best, values, _ = truth._search(counter, target.size, restarts=3, seed=0, de_evaluations=3000,
                                    switch_evaluations=600, period_evaluations=20_000, cma_evaluations=0,
                                    switch_counts=(5, 8, 12), max_restarts=3)
    # Within the polish's smallest step (1e-4 of A) of the optimum, in every restart.
    assert np.max(np.abs(best - target)) < 2e-4
    assert min(values) > -1e-7 and max(values) <= 0.0
    assert counter.evaluations <= 3 * (3000 + 600 + 20_000)


def test_de_and_the_switching_times_alone_find_a_bang_bang_optimum():
    # No per-period polish (which alone solves a separable objective): DE over 5 switches and the
    # compass search on their times must place every switch; a switch off by e periods leaves a
    # squared distance of about 4 e.
    steps = 40
    target = truth.bang_bang_commands(np.array([[1.0, 0.11, 0.3, 0.52, 0.7, 0.86]]), steps, 1.0)[0]
    counter = truth._Counter(objective=lambda unit: -np.sum((unit - target) ** 2, axis=1), steps=steps)
    best, values, _ = truth._search(counter, steps, restarts=2, seed=0, de_evaluations=4000,
                                    switch_evaluations=2000, period_evaluations=0, cma_evaluations=0,
                                    switch_counts=(5,), max_restarts=2)
    assert max(values) > -1e-9 and np.max(np.abs(best - target)) < 1e-4


def test_the_search_spends_what_it_states():
    target, objective = _known_optimum()
    counter = truth._Counter(objective=objective, steps=target.size)
    truth._de_bang_bang(counter, target.size, seed=1, budget=1000, switches=8)
    # A population of 10 x 9 parameters (no Sobol rounding up to a power of two), 10 generations.
    assert counter.evaluations == 90 * 11 <= 1000


def test_the_search_is_at_least_as_good_as_an_exhaustive_grid_on_a_short_horizon():
    task = _task("control.horizon=0.05")  # 5 periods
    assert task.steps == 5
    levels = np.linspace(-1.0, 1.0, 5)
    grid = np.array(np.meshgrid(*[levels] * 5, indexing="ij")).reshape(5, -1).T * task.accel_max
    grid_best = evaluate_sequences(task, grid)[0].max()
    found = truth.find_trajectory_optimum(task, restarts=3, max_restarts=3, de_evaluations=500,
                                          switch_evaluations=100, period_evaluations=3000)
    assert found.value >= grid_best
    assert len(found.restart_values) == 3 and np.isfinite(found.uncertainty)
    assert found.uncertainty == sorted(found.restart_values)[-1] - sorted(found.restart_values)[0]


def test_more_restarts_run_until_the_best_agree(monkeypatch):
    values = iter([1.0, 0.5, 0.9, 0.99999999, 1.0])
    counter = truth._Counter(objective=lambda unit: np.full(unit.shape[0], next(values, 0.0)), steps=4)
    # Each restart is one evaluation here (no DE generations, no polish): its value is the next one.
    monkeypatch.setattr(truth, "_de_bang_bang", lambda evaluate, steps, seed, budget, switches:
                        evaluate(np.zeros((1, steps))) and None)
    _, found, _ = truth._search(counter, 4, restarts=2, seed=0, de_evaluations=1, switch_evaluations=0,
                                period_evaluations=0, cma_evaluations=0, switch_counts=(1,), max_restarts=8)
    # 1.0, 0.5, 0.9 do not agree; with 0.99999999 the best three (1.0, 0.99999999, 0.9) still do
    # not; with the second 1.0 they do (relative spread 1e-8 <= 1e-6).
    assert found == [1.0, 0.5, 0.9, 0.99999999, 1.0]
    optimum = truth.trajectory(_task(), np.zeros(4), 1.0, 1.0, truth.METHOD, 5, 0.0, tuple(found), tuple(found))
    assert optimum.uncertainty == pytest.approx(1e-8, abs=1e-15) and optimum.agreeing == 3


def test_a_stored_optimum_keeps_its_restarts_and_an_older_one_is_flagged(tmp_path):
    from pogo_cli.store import Store

    task = _task()
    store = Store.open(str(tmp_path / "restarts.db"))
    try:
        optimum = truth.trajectory(task, np.full(task.steps, 1.5), 0.2, 0.2, truth.METHOD, 3, 1.0,
                                          (0.2, 0.19, 0.18), (0.2, 0.19, 0.17))
        assert store.write_truth(optimum)
        stored = store.find_truth("trajectory", task.config_hash, steps=task.steps)
        assert stored.restart_values == (0.2, 0.19, 0.18) and stored.restart_heights == (0.2, 0.19, 0.17)
        assert stored.uncertainty == pytest.approx(0.02) and stored.height_uncertainty == pytest.approx(0.03)
        assert stored.current
        older = truth.trajectory(task, np.zeros(task.steps), 0.1, 0.1, "cma-es ipop + de bang-bang (best: x)", 1, 0.0)
        assert not older.current and np.isnan(older.uncertainty)
    finally:
        store.close()


def test_apex_counts_the_flight_the_episode_ends_in():
    task = _task("control.reward=apex")
    commands = np.random.default_rng(3).uniform(-1, 1, task.steps) * task.accel_max
    rollout = task.rollout(commands)
    x_end, v_end, g = rollout.x[-1], rollout.xdot[-1], task.model.gravity
    expected = rollout.outcomes["max_height"]
    if x_end > 0.0 and v_end > 0.0:
        expected = max(expected, x_end + v_end ** 2 / (2 * g))
    assert rollout.episode_return == expected
    assert evaluate_sequences(task, commands[None, :])[0][0] == expected
    # By hand: a rod 0.3 m up, rising at 0.2 m/s, peaks 0.2^2 / (2 g) higher; a falling one does not.
    from pogo_cli.tasks.control.task import ballistic_apex

    assert ballistic_apex(0.3, 0.2, 9.8) == 0.3 + 0.04 / 19.6
    assert ballistic_apex(0.3, -0.2, 9.8) == 0.3 and ballistic_apex(-0.001, 0.2, 9.8) == -0.001


@pytest.mark.slow
def test_the_nominal_trajectory_optimum_converges_and_no_single_period_change_beats_it(tmp_path):
    from pogo_cli.store import Store

    task = _task()
    store = Store.open(str(tmp_path / "nominal.db"))
    try:  # the optimum as `pogo optimum task=control` stores it, read back
        found, status = stored_or_found(task, store)
        assert status == "stored"
        found = store.find_truth("trajectory", task.config_hash, steps=task.steps)
    finally:
        store.close()
    # The independent search of issue 25 reached 1.2 mm above 0.8.0's 0.23389 m.
    assert found.height > 0.2350
    # Its best restarts agree to within 0.01 % (0.9 measured 7e-6 m).
    assert found.agreeing >= truth.AGREEING and found.uncertainty <= 1e-4 * found.value
    levels = np.linspace(-1.0, 1.0, 41)
    unit = found.commands / task.accel_max
    trials = np.repeat(unit[None, :], task.steps * (levels.size + 2), axis=0)
    row = 0
    for k in range(task.steps):
        for level in [*levels, unit[k] + 1e-3, unit[k] - 1e-3]:
            trials[row, k] = np.clip(level, -1.0, 1.0)
            row += 1
    best_change = evaluate_sequences(task, trials * task.accel_max)[0].max()
    assert best_change - found.value <= max(found.uncertainty, 1e-12)
