"""Several objectives: reward=height-energy, the learners that take it, and the reference front."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pogo_cli.config.loader import load_problem
from pogo_cli.core import pareto
from pogo_cli.core.rewards import Objective, Reward
from pogo_cli.experiments.spec import build_run_spec
from pogo_cli.store import Store
from pogo_cli.tasks.design import front

from clihelp import assert_usage_error, run_cli


def test_the_preset_lists_its_objectives_with_directions_and_reference_point():
    reward = load_problem(["reward=height-energy"]).reward
    assert reward == Reward("height-energy", None, (Objective("height", "max_height", "maximize", 0.0),
                                                     Objective("energy", "energy", "minimize", 0.6)))
    assert reward.directions == ("maximize", "minimize") and reward.objective_names == ("height", "energy")
    values = reward.objective_values({"max_height": np.array([0.1, 0.2]), "energy": np.array([0.3, 0.4])})
    np.testing.assert_array_equal(values, [[0.1, 0.3], [0.2, 0.4]])
    assert np.isnan(reward.value({"max_height": 0.1, "energy": 0.3}))
    with pytest.raises(ValueError, match="has 2 objectives"):
        reward.of({"max_height": np.array([0.1]), "energy": np.array([0.3])})


def test_a_learner_of_one_reward_is_refused_with_the_ones_that_take_several(capsys, tmp_path):
    db = tmp_path / "r.db"
    err = assert_usage_error(capsys, "run", "reward=height-energy", "--db", str(db))
    assert err == ("pogo: error: agent: td3 learns one reward, and reward=height-energy has 2 objectives "
                   "(height, energy); use agent=random, sobol, grid, nsga2, motpe\n")
    assert not db.exists()
    assert_usage_error(capsys, "config", "show", "reward=height-energy", "agent=cmaes", contains="cmaes learns one")
    # The commands that only evaluate designs take any reward.
    assert run_cli(capsys, "simulate", "reward=height-energy", "--spring-k", "5760", "--zeta", "0.01")[0] == 0


@pytest.mark.parametrize("override, message", [
    ("reward.objectives.1.name=height", "reward.objectives: each objective needs its own name; 'height' is repeated"),
    ("reward.objectives.1.outcome=max_height", "each objective needs its own outcome; 'max_height' is repeated"),
    ("reward.objectives.1.direction=up",
     "reward.objectives.1.direction: must be one of 'maximize' or 'minimize', got 'up'"),
    ("reward.objectives.0.outcome=lift", "reward.objectives.0.outcome: must be one of 'max_height'"),
])
def test_bad_objectives_are_one_line_usage_errors(capsys, override, message):
    assert_usage_error(capsys, "config", "show", "reward=height-energy", "agent=nsga2", override, contains=message)


@pytest.fixture(scope="module")
def mo_db(tmp_path_factory):
    db = str(tmp_path_factory.mktemp("mo") / "mo.db")
    from pogo_cli.cli.main import main

    for agent in ("nsga2", "motpe", "random"):
        with pytest.raises(SystemExit) as done:
            main(["run", "reward=height-energy", f"agent={agent}", "seeds.count=2", "episodes=24",
                  "agent.population_size=8" if agent == "nsga2" else "n_jobs=1", "n_jobs=1", "--quiet", "--db", db])
        assert done.value.code in (0, None)
    return db


def test_each_episode_stores_its_objectives_as_the_outcomes_they_name(mo_db):
    store = Store.open_existing(mo_db)
    try:
        long = store.episode_values()
        with store.engine.connect() as conn:
            from sqlalchemy import text

            recommendations = conn.execute(text("SELECT count(*) FROM recommendation_values")).scalar_one()
    finally:
        store.close()
    wide = long.pivot_table(index=["run_id", "episode"], columns=["kind", "name"], values="value")
    assert len(wide) == 3 * 2 * 24
    np.testing.assert_array_equal(wide[("objective", "height")], wide[("outcome", "max_height")])
    np.testing.assert_array_equal(wide[("objective", "energy")], wide[("outcome", "energy")])
    assert ("objective", "reward") not in wide.columns and recommendations == 0  # no one design learned


def test_a_seed_is_reproducible_and_nsga2_evolves_its_population():
    from pogo_cli.experiments.launchers import train_seed

    spec = build_run_spec(["reward=height-energy", "agent=nsga2", "agent.population_size=8", "seeds.count=1",
                           "episodes=40"])
    a, b = train_seed(spec, 7), train_seed(spec, 7)
    np.testing.assert_array_equal(a.design, b.design)
    assert dict(a.objectives).keys() == {"height", "energy"}
    other = train_seed(spec, 8)
    assert not np.array_equal(a.design, other.design)
    # Generation 1 (trials 0-7) is random; later generations are children of the best.
    first, later = a.objectives[0][1][:8], a.objectives[0][1][8:]
    assert later.max() >= first.max()


def test_the_run_summary_is_each_seeds_front(mo_db, capsys):
    code, out, err = run_cli(capsys, "run", "reward=height-energy", "agent=random", "seeds.count=2",
                             "episodes=24", "n_jobs=1", "--quiet", "--db", mo_db)
    assert code == 0, err
    header, row = out.splitlines()
    assert header.split() == ["experiment", "seeds", "front_points_median", "hypervolume_median", "hypervolume_std"]
    store = Store.open_existing(mo_db)
    try:
        exp = store.experiments().set_index("name").loc["narrow-height-energy-random"]
        long = store.episode_values([exp.id], kinds=["objective"])
    finally:
        store.close()
    volumes = []
    for _, run in long.groupby("run_id"):
        points = run.pivot(index="episode", columns="name", values="value")[["height", "energy"]].to_numpy()
        volumes.append(pareto.hypervolume(points, np.array([0.0, 0.6]), ("maximize", "minimize")))
    assert row.split()[:2] == ["narrow-height-energy-random", "2"]
    assert float(row.split()[3]) == pytest.approx(np.median(volumes), rel=1e-5)


def _best_heights(problem, objectives, caps):
    """The best height (m) among ``objectives`` rows spending at most each energy cap (J)."""
    return np.array([objectives[objectives[:, 1] <= cap, 0].max() for cap in caps])


def test_the_reference_front_is_non_dominated_and_beats_the_grid_at_every_energy():
    problem = load_problem(["reward=height-energy"])
    truth = front.find_reference_front(problem, points=4, popsize=6, maxiter=25, grid=41)
    found = truth.front
    directions = problem.reward.directions
    assert pareto.non_dominated(found.objectives, directions).all()
    # Each point's objectives are what the problem gives its design.
    again = problem.reward.objective_values(problem.evaluate(found.designs))
    np.testing.assert_array_equal(again, found.objectives)
    # The 21 x 21 grid (inside the 41 x 41 one): its best height under every energy cap is
    # never above the front's.
    axes = [np.linspace(v.low, v.high, 21) for v in problem.space.variables]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 2)
    values = problem.reward.objective_values(problem.evaluate(grid))
    caps = np.quantile(values[:, 1], [0.05, 0.1, 0.3, 0.5, 0.7, 0.9, 1.0])
    assert (_best_heights(problem, found.objectives, caps) >= _best_heights(problem, values, caps)).all()
    # Without the grid (as in N-D), the epsilon-constraint series alone comes within 0.5 mm of
    # the grid at each cap (measured: at worst 0.26 mm below, up to 2 mm above).
    alone = front.find_reference_front(problem, points=6, popsize=10, maxiter=60, grid=None)
    assert (_best_heights(problem, alone.front.objectives, caps) >= _best_heights(problem, values, caps) - 5e-4).all()
    assert alone.method == "epsilon-constraint x6 (differential_evolution, popsize 10, maxiter 60)"
    assert found.hypervolume == pareto.hypervolume(found.objectives, np.array([0.0, 0.6]), directions)
    assert truth.method.startswith("grid 41x41 + epsilon-constraint x4") and truth.value == found.hypervolume


def test_pogo_optimum_stores_the_front_once_and_reuses_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(front, "GRID_RESOLUTION", 31)
    monkeypatch.setattr(front, "EPSILON_POINTS", 3)
    monkeypatch.setattr(front, "DE_POPSIZE", 6)
    monkeypatch.setattr(front, "DE_MAXITER", 20)
    db = str(tmp_path / "f.db")
    code, out, err = run_cli(capsys, "optimum", "reward=height-energy", "--format", "json", "--db", db)
    assert code == 0, err
    first = json.loads(out)
    assert first["status"] == "stored" and first["reference_point"] == {"height": 0.0, "energy": 0.6}
    points = np.array([[p["objectives"]["height"], p["objectives"]["energy"]] for p in first["front"]])
    assert first["hypervolume"] == pareto.hypervolume(points, np.array([0.0, 0.6]), ("maximize", "minimize"))
    code, out, err = run_cli(capsys, "optimum", "reward=height-energy", "--db", db)
    lines = out.splitlines()
    assert lines[0].endswith("(reused stored front)") and lines[0].startswith(
        "reference front of narrow, reward height-energy: grid 31x31 + epsilon-constraint x3")
    assert lines[1] == (f"{len(points)} non-dominated points; hypervolume {first['hypervolume']:.6g} against "
                        "the reference point (height 0 m, energy 0.6 J)")
    assert lines[2].split() == ["height", "(m)", "energy", "(J)", "spring_k", "(N/m)", "zeta"]
    store = Store.open_existing(db)
    try:
        problem = load_problem(["reward=height-energy"])
        stored = store.find_truth("front", problem.config_hash, names=problem.names, reward=problem.reward).front
    finally:
        store.close()
    np.testing.assert_array_equal(stored.objectives, points)


def test_a_reward_of_one_outcome_is_only_a_preset(tmp_path, capsys):
    """conf/reward/power.yaml: peak power minimised; the stored reward is its negative."""
    reward = load_problem(["reward=power"]).reward
    assert (reward.outcome, reward.direction, reward.outcomes) == ("peak_power", "minimize", ("peak_power",))
    assert reward.value({"peak_power": 40.25}) == -40.25
    db = str(tmp_path / "p.db")
    code, _, err = run_cli(capsys, "run", "reward=power", "agent=random", "seeds.count=1", "episodes=5",
                           "n_jobs=1", "--quiet", "--db", db)
    assert code == 0, err
    store = Store.open_existing(db)
    try:
        frame = store.episodes()
    finally:
        store.close()
    np.testing.assert_array_equal(frame.reward, -frame.peak_power)
    assert (frame.reward_name == "power").all()


@pytest.mark.parametrize("overrides", [["reward=power", "reward.name=height"],
                                       ["reward=height-energy", "reward.name=efficiency"]])
def test_a_preset_reward_cannot_take_the_name_of_pogos_own(capsys, overrides):
    name = overrides[1].partition("=")[2]
    assert_usage_error(capsys, "config", "show", *overrides, "agent=random",
                       contains=f"reward.name: {name!r} is the name of pogo's own {name} reward")
