"""Learners on an equal budget: every learner spends exactly its budget, is reproducible per seed,
and recommends what issue 9 says (best seen, CMA-ES's mean, TD3's deterministic actor)."""

import numpy as np
import pytest

from pogo_cli.config.schema import AGENT_NAMES
from pogo_cli.experiments.launchers import train_seed
from pogo_cli.experiments.spec import build_run_spec
from pogo_cli.learners import AGENTS, learner
from pogo_cli.learners.samplers import cmaes_mean, grid_counts, grid_designs, run_study
from pogo_cli.tasks.design.env import make_env

from clihelp import assert_usage_error

#: Small budgets keep each seed well under a second (TD3: 10 random designs, then 14 updates).
BUDGET = 24


def _spec(agent, *extra, episodes=BUDGET):
    overrides = [f"agent={agent}", f"episodes={episodes}", *extra]
    if agent == "td3":
        overrides.append("agent.learning_starts=10")
    return build_run_spec(overrides)


def test_every_agent_of_the_schema_has_a_learner():
    assert set(AGENT_NAMES) == set(AGENTS) == {"td3", "random", "sobol", "grid", "cmaes", "tpe", "gp", "nsga2",
                                               "motpe", "sac", "ppo"}


@pytest.mark.parametrize("budget, dim, counts", [
    (1000, 2, (32, 31)), (1000, 5, (5, 4, 4, 4, 3)), (30, 2, (6, 5)), (7, 2, (3, 2)),
    (8, 3, (2, 2, 2)), (1, 3, (1, 1, 1)), (2, 3, (2, 1, 1)), (100, 1, (100,)), (999, 3, (11, 10, 9)),
])
def test_grid_counts_are_balanced_and_fit_the_budget(budget, dim, counts):
    assert grid_counts(budget, dim) == counts


def test_grid_visits_every_grid_point_once_in_a_seeded_order_then_random_designs():
    space = build_run_spec().space  # narrow: k in [0, 11520] N/m, zeta in [0, 0.02]
    designs = grid_designs(space, 32, seed=5)  # 6 x 5 grid + 2 random designs
    grid = {(k, z) for k in np.linspace(0, 11520, 6) for z in np.linspace(0, 0.02, 5)}
    assert {tuple(d) for d in designs[:30]} == grid
    assert np.all((designs[30:] >= space.lows) & (designs[30:] <= space.highs))
    assert not {tuple(d) for d in designs[30:]} & grid
    np.testing.assert_array_equal(designs, grid_designs(space, 32, seed=5))
    assert not np.array_equal(designs[:30], grid_designs(space, 32, seed=6)[:30])


#: The learners of the design task (the controllers: tests/test_controllers.py).
DESIGN_LEARNERS = [name for name in AGENT_NAMES if "design" in learner(name).tasks]


@pytest.mark.parametrize("agent", DESIGN_LEARNERS)
def test_each_learner_spends_exactly_its_budget_and_is_reproducible_per_seed(agent):
    spec = _spec(agent)
    first, again, other = train_seed(spec, 11), train_seed(spec, 11), train_seed(spec, 12)
    assert first.episodes == BUDGET and first.design.shape == (BUDGET, 2)
    for name in ("design", "height", "reward", "sums"):
        np.testing.assert_array_equal(getattr(first, name), getattr(again, name), err_msg=name)
    np.testing.assert_array_equal(first.recommendation.design, again.recommendation.design)
    assert not np.array_equal(first.design, other.design)
    lows, highs = spec.space.lows, spec.space.highs
    assert np.all((first.design >= lows) & (first.design <= highs))
    # The recommendation is a design of the space, simulated after the budget.
    rec = first.recommendation
    assert np.all((rec.design >= lows) & (rec.design <= highs))
    info = make_env(spec).evaluate(rec.design)
    assert (info["height"], info["reward"]) == (rec.height, rec.reward)


@pytest.mark.parametrize("agent", ["random", "sobol", "grid", "tpe", "gp"])
def test_samplers_recommend_the_best_design_they_saw(agent):
    result = train_seed(_spec(agent), 3)
    best = int(np.argmax(result.reward))
    np.testing.assert_array_equal(result.recommendation.design, result.design[best])
    assert result.recommendation.reward == result.reward.max()


def test_gp_runs_its_stated_smaller_budget():
    assert build_run_spec(["agent=gp", "episodes=1000"]).episodes == 100  # conf/agent/gp.yaml
    assert build_run_spec(["agent=gp", "episodes=40"]).episodes == 40
    assert build_run_spec(["agent=gp", "agent.max_evaluations=null"]).episodes == 1000
    assert train_seed(_spec("gp", "agent.max_evaluations=15"), 1).episodes == 15


def test_cmaes_recommends_the_mean_of_its_last_generation_in_every_dimension():
    # Five variables, whose names Optuna sorts into another order than the space's.
    spec = _spec("cmaes", "space=codesign", episodes=44)  # 1 random, 5 generations of 8, 3 more
    log, study, sampler = run_study(spec, 4, make_env(spec))
    optimizer = sampler._restore_optimizer(sampler._get_trials(study))
    # A generation is told when the next one's first design is asked.
    assert optimizer.population_size == 8 and optimizer.generation == 5
    told = [t for t in study.trials if t.system_attrs.get("cma:generation") == 4]
    assert len(told) == 8
    samples = np.array([[t.params[n] for n in spec.space.names] for t in told])
    mean = cmaes_mean(sampler, study, spec.space)
    # The weighted recombination of the generation's best half: inside their bounding box.
    span = spec.space.highs - spec.space.lows
    assert np.all(mean >= samples.min(axis=0) - 1e-12 * span)
    assert np.all(mean <= samples.max(axis=0) + 1e-12 * span)
    result = train_seed(spec, 4)
    np.testing.assert_array_equal(result.recommendation.design, mean)


def test_td3_recommends_its_deterministic_actor_and_counts_learning_starts():
    from pogo_cli.learners.td3 import build_model, recommended_action

    spec = _spec("td3")
    result = train_seed(spec, 8)
    assert result.episodes == BUDGET  # 10 random learning_starts designs are part of the 24
    # Rebuilding and retraining the same seed gives the same actor, whose
    # noise-free action for the reset observation is the recommendation.
    env = make_env(spec)
    model = build_model(spec.agent, env, 8, spec.episodes)
    model.learn(total_timesteps=spec.episodes)
    design = spec.space.to_design(recommended_action(model, env))
    np.testing.assert_array_equal(result.recommendation.design, design)


def test_unscrambled_sobol_is_refused(capsys):
    assert_usage_error(capsys, "run", "agent=sobol", "agent.scramble=false",
                       contains="agent.scramble")


def test_agent_settings_of_another_learner_are_refused(capsys):
    assert_usage_error(capsys, "run", "agent=tpe", "+agent.learning_rate=0.1",
                       contains="agent.learning_rate")


def test_cmaes_restarts_ipop_when_a_run_converges_and_spends_exactly_its_budget():
    from pogo_cli.learners.samplers import cmaes_recommendation, run_cmaes

    spec = _spec("cmaes", "reward=target", episodes=1000)
    log, runs = run_cmaes(spec, 906, make_env(spec))
    assert log.n == 1000
    assert runs[0].ended == "converged" and runs[-1].ended == "budget"
    assert [r.popsize for r in runs] == [6 * 2**i for i in range(len(runs))]
    assert [r.start for r in runs] == sorted(r.start for r in runs) and runs[0].start == 0
    best_run = max(runs, key=lambda r: r.best)
    np.testing.assert_array_equal(cmaes_recommendation(runs), best_run.mean)
    assert train_seed(spec, 906).recommendation.design.tolist() == best_run.mean.tolist()


@pytest.fixture
def cma_overflows_after_two_generations(monkeypatch):
    """CMA-ES's covariance becomes infinite once a run has told two generations.

    A real overflow (the target reward's ridge of optima degenerates the
    covariance) comes after a count of evaluations that depends on the last
    bits of BLAS: seed 906 overflowed after 937 on one CPU and never on an AMD
    EPYC. Injected, it comes at the same evaluation on every CPU.
    """
    import cmaes

    tell = cmaes.CMA.tell

    def overflowing_tell(self, solutions):
        tell(self, solutions)
        if self.generation >= 2:
            self._C = np.full_like(self._C, np.inf)
            self._B = self._D = None  # the eigendecomposition is redone from the infinite C

    monkeypatch.setattr(cmaes.CMA, "tell", overflowing_tell)


def test_cmaes_without_restarts_fails_the_seed_when_its_state_overflows(cma_overflows_after_two_generations):
    # 1 random design, then two generations of 6: the 14th design is asked of a non-finite state.
    spec = _spec("cmaes", "agent.restart_strategy=none")
    with pytest.raises(RuntimeError) as info:
        train_seed(spec, 3)
    assert str(info.value) == ("CMA-ES's state became non-finite after 13 evaluations; "
                               "use agent.restart_strategy=ipop")


def test_cmaes_restarts_ipop_when_its_state_overflows_and_spends_exactly_its_budget(
        cma_overflows_after_two_generations):
    from pogo_cli.learners.samplers import run_cmaes

    spec = _spec("cmaes", episodes=60)
    log, runs = run_cmaes(spec, 3, make_env(spec))
    assert log.n == 60
    # Each run: 1 random design and two generations, then its state overflows; the last one
    # (24 designs a generation) meets the end of the budget first.
    assert [(r.start, r.popsize, r.ended) for r in runs] == [(0, 6, "non-finite"), (13, 12, "non-finite"),
                                                            (38, 24, "budget")]


def test_every_learner_is_registered_once_and_the_schema_names_the_same():
    from pogo_cli.learners import LEARNERS, learner, learns_last_episode

    assert tuple(LEARNERS) == AGENT_NAMES
    assert [name for name in LEARNERS if learns_last_episode(name)] == ["td3"]
    assert not learns_last_episode("no-such-learner")
    with pytest.raises(KeyError, match="unknown learner 'dqn'"):
        learner("dqn")


def test_no_learner_name_appears_outside_the_learners_package():
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent / "pogo_cli"
    names = "|".join(AGENT_NAMES)
    # The same words meaning something else: scipy's Sobol initialisation, the cmaes package's version.
    other_meaning = ('init="sobol"', '"cmaes")')
    offenders = []
    for path in root.rglob("*.py"):
        if "learners" in path.relative_to(root).parts:
            continue  # the registry, and the config models it registers (learners/config.py)
        for number, line in enumerate(path.read_text().splitlines(), 1):
            if re.search(rf"""["']({names})["']""", line) and not any(o in line for o in other_meaning):
                offenders.append(f"{path.relative_to(root)}:{number}: {line.strip()}")
    assert offenders == []
