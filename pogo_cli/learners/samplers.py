"""Optuna 5 samplers as design learners, through ask-and-tell with in-memory storage.

The grid is not Optuna's GridSampler: that one rescans every trial at each
ask (59 s for one 1000-point seed, measured here, against 0.5 s for this
one) and stops the study after its last point, which ask-and-tell turns into
an error.

Every learner here evaluates exactly its budget (``spec.episodes``) of designs
on the same :class:`~pogo_cli.tasks.design.env.DesignEnv` TD3 uses (same simulator, bounds
and reward), one trial per episode, and is seeded from the trial seed, so a
seed is reproducible. Designs are sampled in the variables' own units, each
variable a ``FloatDistribution(low, high)``.

Recommendation at the end of the budget: the best design seen, except
CMA-ES, which recommends the mean of its search distribution. Under a reward
of several objectives (random, Sobol, grid, NSGA-II, MOTPE) the study has one
direction per objective and a seed recommends nothing: what it learned is
the non-dominated set of its evaluations.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from functools import reduce
from operator import mul

import numpy as np

from pogo_cli.core.results import SeedResult
from pogo_cli.errors import UsageError
from pogo_cli.learners.recording import EpisodeLog, recommend


def grid_counts(budget: int, dim: int) -> tuple[int, ...]:
    """Values per variable of the budget-matched grid: as equal as possible, product <= ``budget``.

    Starts from floor(budget ** (1/d)) values on every axis, then adds one
    value at a time to the smallest axis whose growth keeps the product within
    the budget: 1000 designs in 2-D give 32 x 31 = 992, in 5-D 5 x 4 x 4 x 4 x 3 = 960.
    """
    if budget < 1 or dim < 1:
        raise ValueError("budget and dim must be >= 1")
    base = max(1, int(np.floor(budget ** (1.0 / dim))))
    while base ** dim > budget:  # floating-point root rounded up
        base -= 1
    while (base + 1) ** dim <= budget:  # ... or down
        base += 1
    counts = [base] * dim
    while True:
        # Grow the smallest count whose growth still fits (the first axis on a tie).
        for axis in sorted(range(dim), key=lambda a: counts[a]):
            grown = counts.copy()
            grown[axis] += 1
            if reduce(mul, grown, 1) <= budget:
                counts = grown
                break
        else:
            break
    return tuple(counts)


def make_sampler(settings, space, budget: int, seed: int, popsize: int | None = None):
    """The Optuna sampler of an agent config (``pogo_cli.learners.config``), seeded with ``seed``.

    ``popsize``: CMA-ES's population for this run (a restart's), else the config's.
    """
    # optuna (0.15 s) only when a sampler is built: the parent imports this module to check
    # settings, and `pogo config show agent=grid` never needs it.
    import optuna

    name = settings.name
    if name == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    if name == "sobol":
        return optuna.samplers.QMCSampler(qmc_type=settings.qmc_type, scramble=settings.scramble,
                                          seed=seed)
    if name == "cmaes":
        return optuna.samplers.CmaEsSampler(
            n_startup_trials=settings.n_startup_trials, popsize=popsize or settings.popsize,
            use_separable_cma=settings.use_separable_cma, with_margin=settings.with_margin,
            lr_adapt=settings.lr_adapt, seed=seed)
    if name == "tpe":
        return optuna.samplers.TPESampler(
            n_startup_trials=settings.n_startup_trials, n_ei_candidates=settings.n_ei_candidates,
            multivariate=settings.multivariate, group=settings.group,
            constant_liar=settings.constant_liar, seed=seed)
    if name == "nsga2":
        return optuna.samplers.NSGAIISampler(
            population_size=settings.population_size, mutation_prob=settings.mutation_prob,
            crossover_prob=settings.crossover_prob, swapping_prob=settings.swapping_prob, seed=seed)
    if name == "motpe":
        return optuna.samplers.TPESampler(
            n_startup_trials=settings.n_startup_trials, n_ei_candidates=settings.n_ei_candidates,
            multivariate=settings.multivariate, seed=seed)
    if name == "gp":
        return optuna.samplers.GPSampler(
            n_startup_trials=settings.n_startup_trials,
            deterministic_objective=settings.deterministic_objective, seed=seed)
    raise ValueError(f"no Optuna sampler for agent {name!r}")


def cmaes_mean(sampler, study, space) -> np.ndarray | None:
    """The mean of CMA-ES's distribution after its last full generation (variables' units).

    None before the first generation is told. Optuna keeps the CMA object
    pickled in the trials' system attributes, in the [0, 1]^d coordinates of
    its search-space transform; this reads it back (Optuna is pinned, and a
    test checks this against the designs CMA-ES sampled).
    """
    # optuna only when a sampler is built (see make_sampler).
    from optuna._transform import _SearchSpaceTransform

    optimizer = sampler._restore_optimizer(sampler._get_trials(study))
    if optimizer is None:
        return None
    # The sampler's search space is Optuna's intersection search space, whose
    # parameters are sorted by name: the same order here.
    search_space = dict(sorted(_distributions(space).items()))
    transform = _SearchSpaceTransform(search_space, transform_step=True, transform_0_1=True)
    mean = np.clip(optimizer.mean, transform.bounds[:, 0], transform.bounds[:, 1])
    params = transform.untransform(mean)
    return np.array([params[name] for name in space.names], dtype=float)


def _distributions(space) -> dict:
    # optuna only when a sampler is built (see make_sampler).
    from optuna.distributions import FloatDistribution

    return {v.name: FloatDistribution(v.low, v.high) for v in space.variables}


def grid_designs(space, budget: int, seed: int) -> np.ndarray:
    """The budget-matched grid (budget x d, variables' units), in the seed's random order.

    The grid's points come first, shuffled by ``numpy.random.default_rng(seed)``;
    the evaluations left over (budget minus the grid's size) are uniform
    random designs from the same generator.
    """
    rng = np.random.default_rng(seed)
    axes = [np.linspace(v.low, v.high, n) for v, n in zip(space.variables, grid_counts(budget, space.dim))]
    points = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, space.dim)
    points = points[rng.permutation(len(points))]
    rest = rng.uniform(space.lows, space.highs, size=(budget - len(points), space.dim))
    return np.vstack([points, rest])


def run_grid(spec, seed: int, env):
    """The grid learner: every budget-matched grid point once, then random designs to the budget."""
    log = EpisodeLog(spec.episodes, spec.space.dim, tuple(o.name for o in spec.reward.objectives))
    for design in grid_designs(spec.space, spec.episodes, seed):
        log.add(env.evaluate(design))
    return log


def _quiet_optuna():
    """Optuna says nothing on stderr: pogo reports what matters in its own words.

    Its log (e.g. "[W ...] sampled independently" while CMA-ES has no
    generation yet, which pogo's n_startup_trials=0 asks for) goes only to
    errors. Optuna marks GPSampler's deterministic_objective, QMCSampler and
    several CMA-ES and TPE options as experimental; pogo uses them on purpose
    and pins Optuna. Called where a study is made: in a loky or Dask worker too.
    """
    # optuna only when a sampler is built (see make_sampler).
    import optuna

    optuna.logging.set_verbosity(optuna.logging.ERROR)
    warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)


def check_settings(settings) -> None:
    """Construct the agent's sampler once, as every seed will: a setting Optuna refuses is a
    UsageError naming the agent, raised before anything is created or trained."""
    if settings.name == "grid":  # pogo's own grid: no Optuna sampler
        return
    with warnings.catch_warnings():
        _quiet_optuna()
        try:
            make_sampler(settings, None, 1, 0)
        except Exception as exc:
            raise UsageError(f"agent={settings.name}: Optuna refuses these settings "
                             f"({type(exc).__name__}: {' '.join(str(exc).split())[:300]})") from None


def _new_study(sampler, directions=("maximize",)):
    # optuna only when a sampler is built (see make_sampler).
    import optuna

    return optuna.create_study(directions=list(directions), sampler=sampler,
                               storage=optuna.storages.InMemoryStorage())


def run_study(spec, seed: int, env):
    """Ask-and-tell ``spec.episodes`` trials; returns (EpisodeLog, study, sampler)."""
    space, budget, reward = spec.space, spec.episodes, spec.reward
    distributions = _distributions(space)
    log = EpisodeLog(budget, space.dim, tuple(o.name for o in reward.objectives))
    with warnings.catch_warnings():
        _quiet_optuna()
        sampler = make_sampler(spec.agent, space, budget, seed)
        study = _new_study(sampler, reward.directions)
        for _ in range(budget):
            trial = study.ask(distributions)
            info = env.evaluate([trial.params[name] for name in space.names])
            log.add(info)
            study.tell(trial, info["objectives"] if reward.multi_objective else info["reward"])
    return log, study, sampler


@dataclass(frozen=True)
class CmaRun:
    """One CMA-ES run of a seed: its first evaluation (0-based), population size, sampler seed,
    final mean (variables' units; None before its first generation was told), best reward
    and why it ended: "budget", "converged" (cmaes's own stopping test) or "non-finite"
    (its state overflowed, which Optuna reports as a NaN design)."""

    start: int
    popsize: int
    seed: int
    mean: np.ndarray | None
    best: float
    ended: str


def default_popsize(dim: int) -> int:
    """CMA-ES's default population: 4 + floor(3 ln d)."""
    return 4 + int(np.floor(3 * np.log(dim)))


def run_cmaes(spec, seed: int, env) -> tuple[EpisodeLog, list[CmaRun]]:
    """CMA-ES through Optuna's CmaEsSampler, restarted IPOP-style when a run ends early.

    A run ends when cmaes's stopping test fires (its step size or spread has
    collapsed: it has converged and would waste the rest of the budget) or
    when its state stops being finite (after convergence on a ridge of equal
    optima, as the target reward has, its covariance degenerates). With
    ``restart_strategy: ipop`` the next run starts afresh with
    ``inc_popsize`` times the population and a seed derived from the trial
    seed; with ``none`` a non-finite state is an error and a converged run
    goes on to the end of the budget.
    """
    settings = spec.agent
    space, budget = spec.space, spec.episodes
    distributions = _distributions(space)
    log = EpisodeLog(budget, space.dim)
    popsize = settings.popsize or default_popsize(space.dim)
    runs: list[CmaRun] = []
    with warnings.catch_warnings():
        _quiet_optuna()
        # cmaes warns on the overflow that ends a run; the run's end is recorded instead.
        warnings.simplefilter("ignore", RuntimeWarning)
        while log.n < budget:
            restart = len(runs)
            run_seed = seed if restart == 0 else int(np.random.default_rng([seed, restart]).integers(2**31 - 1))
            sampler = make_sampler(settings, space, budget, run_seed, popsize=popsize)
            study = _new_study(sampler)
            start, ended = log.n, "budget"
            while log.n < budget:
                try:
                    trial = study.ask(distributions)
                except ValueError:  # Optuna refuses the NaN design of a non-finite CMA state
                    ended = "non-finite"
                    break
                info = env.evaluate([trial.params[name] for name in space.names])
                log.add(info)
                study.tell(trial, info["reward"])
                after_startup = log.n - start - settings.n_startup_trials
                if settings.restart_strategy == "ipop" and after_startup > 1 and \
                        (after_startup - 1) % popsize == 0:
                    # This trial's ask told CMA-ES a whole generation: test it.
                    optimizer = sampler._restore_optimizer(sampler._get_trials(study))
                    if optimizer is not None and optimizer.should_stop():
                        ended = "converged"
                        break
            best = float(log.reward[start:log.n].max()) if log.n > start else -np.inf
            runs.append(CmaRun(start, popsize, run_seed, cmaes_mean(sampler, study, space), best, ended))
            if ended == "non-finite" and settings.restart_strategy == "none":
                raise RuntimeError(f"CMA-ES's state became non-finite after {log.n} evaluations; "
                                   "use agent.restart_strategy=ipop")
            if settings.restart_strategy == "ipop":
                popsize *= settings.inc_popsize
    return log, runs


def cmaes_recommendation(runs: list[CmaRun]) -> np.ndarray | None:
    """The final mean of the run that found the best design (None if no run told a generation)."""
    told = [r for r in runs if r.mean is not None and np.isfinite(r.mean).all()]
    return max(told, key=lambda r: r.best).mean if told else None


def train_seed(spec, seed: int) -> SeedResult:
    """One seed of a sampler learner: exactly ``spec.episodes`` evaluations, then its recommendation.

    Grid, random, Sobol, TPE and GP recommend the best design seen; CMA-ES the
    mean of its distribution (of the run that found the best design), or its
    best design if it never completed a generation.
    """
    # torch and the env (gymnasium) only when a seed trains, in the worker: the parent imports
    # this module to check settings and never loads them.
    import torch

    torch.set_num_threads(1)  # GPSampler fits its GP with torch
    from pogo_cli.tasks.design.env import make_env  # the env (gymnasium): in the worker, as torch

    t0 = time.perf_counter()
    env = make_env(spec)
    design = None
    if spec.agent.name == "grid":
        log = run_grid(spec, seed, env)
    elif spec.agent.name == "cmaes":
        log, runs = run_cmaes(spec, seed, env)
        design = cmaes_recommendation(runs)
    else:
        log, _, _ = run_study(spec, seed, env)
    if spec.reward.multi_objective:  # what it learned is its front: no one design
        return log.result(seed, spec.space.names, time.perf_counter() - t0, None)
    if design is None:
        design = log.design[log.best()]
    return log.result(seed, spec.space.names, time.perf_counter() - t0, recommend(env, design))
