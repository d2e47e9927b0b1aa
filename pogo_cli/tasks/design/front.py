"""Ground truth of a multi-objective problem: its reference Pareto front.

Two sources, both through ``problem.evaluate`` (the one evaluation path):

- **ε-constraint** (any number of variables): for each objective but the
  first, its extremes are found first (differential evolution on it alone);
  then, for ``points`` levels ε spread evenly between them, differential
  evolution maximises (or minimises) the first objective subject to the other
  being no worse than ε. An infeasible design scores worse than every
  feasible one, by how far it misses ε.
- **dense grid** (2-D spaces): every point of a ``resolution`` x
  ``resolution`` grid.

Every design either evaluates is kept, and the reference front is the
non-dominated set of all of them: each search's path fills the front between
its ε-levels. The method and the evaluations spent are stored with it.
"""

from __future__ import annotations

import time

import numpy as np

from pogo_cli.core import pareto
from pogo_cli.core import truth as ground
from pogo_cli.core.truth import Front, GroundTruth
from pogo_cli.errors import RuntimeFault
from pogo_cli.tasks.design.problem import DesignProblem

#: Resolution of the dense grid of a 2-D space (401 x 401 = 160,801 designs).
GRID_RESOLUTION = 401
#: ε-levels of the ε-constraint series.
EPSILON_POINTS = 12
#: Each differential-evolution run's population (per variable) and generations.
DE_POPSIZE, DE_MAXITER = 15, 150


def reference_front(problem: DesignProblem, designs: np.ndarray, objectives: np.ndarray, method: str,
                    evaluations: int, wall_s: float) -> GroundTruth:
    """The reference front of ``problem`` (a core.truth.GroundTruth of kind ``front``): ``designs``
    (n x d, the variables' units) and their ``objectives`` (n x m, the objectives' units), sorted by
    the first objective; its value is its hypervolume against the reward's reference point, its
    height its best first objective; how it was found and its cost."""
    reward = problem.reward
    points = Front(tuple(problem.names), reward.objective_names, reward.directions,
                   tuple(o.reference for o in reward.objectives), np.asarray(designs), np.asarray(objectives))
    best_first = (np.max if points.directions[0] == "maximize" else np.min)(points.objectives[:, 0])
    return GroundTruth("front", problem.config_hash, problem.identity, problem.space.name, reward.name,
                       float(points.hypervolume), float(best_first), method, int(evaluations), float(wall_s),
                       front=points)


class _Archive:
    """Every design evaluated, with its objectives: the candidates of the front."""

    def __init__(self, problem: DesignProblem):
        self.problem = problem
        self.designs: list[np.ndarray] = []
        self.objectives: list[np.ndarray] = []
        self.evaluations = 0

    def evaluate(self, designs: np.ndarray) -> np.ndarray:
        found = self.problem.reward.objective_values(self.problem.evaluate(designs))
        if not np.isfinite(found).all():
            raise RuntimeFault("reference front: a design gave a non-finite outcome (please report it)")
        self.designs.append(np.asarray(designs, dtype=float).reshape(-1, self.problem.space.dim))
        self.objectives.append(found)
        self.evaluations += len(found)
        return found

    def front(self) -> tuple[np.ndarray, np.ndarray]:
        designs, objectives = np.vstack(self.designs), np.vstack(self.objectives)
        keep = pareto.non_dominated(objectives, self.problem.reward.directions)
        order = np.argsort(objectives[keep, 0], kind="stable")
        return designs[keep][order], objectives[keep][order]


def _sign(direction: str) -> float:
    """+1 for a minimised objective, -1 for a maximised one: the minimisation form."""
    return 1.0 if direction == "minimize" else -1.0


def _search(archive: _Archive, score, seed: int, popsize: int, maxiter: int) -> None:
    """Differential evolution of ``score`` (objectives (n, m) -> values to minimise) over the
    normalised box; every evaluation lands in the archive."""
    # scipy.optimize (0.5 s) only when a front is searched: tasks.design.truth imports this
    # module for every design ground truth, most of them stored or single-objective.
    from scipy.optimize import differential_evolution

    space = archive.problem.space

    def objective(x: np.ndarray) -> np.ndarray:
        actions = np.atleast_2d(np.asarray(x).T)  # vectorized: (d, S)
        return score(archive.evaluate(space.to_designs(actions)))

    differential_evolution(objective, [(-1.0, 1.0)] * space.dim, popsize=popsize, maxiter=maxiter,
                           tol=1e-10, atol=0.0, seed=seed, vectorized=True, updating="deferred",
                           polish=False, init="sobol")


def find_reference_front(problem: DesignProblem, points: int | None = None, seed: int = 0,
                         popsize: int | None = None, maxiter: int | None = None,
                         grid: int | None = -1) -> GroundTruth:
    """The reference front of a multi-objective ``problem`` (module docstring).

    ``points``: ε-levels per objective after the first (default EPSILON_POINTS); ``popsize``,
    ``maxiter``: each differential-evolution run's (DE_POPSIZE, DE_MAXITER); ``grid``:
    resolution of the dense grid in 2-D spaces (default GRID_RESOLUTION; None: no grid).
    Deterministic for a given ``seed``.
    """
    points = EPSILON_POINTS if points is None else points
    popsize = DE_POPSIZE if popsize is None else popsize
    maxiter = DE_MAXITER if maxiter is None else maxiter
    grid = GRID_RESOLUTION if grid == -1 else grid
    reward = problem.reward
    if not reward.multi_objective:
        raise ValueError(f"reward {reward.name} has one objective: its ground truth is `pogo optimum`'s design")
    start = time.perf_counter()
    archive = _Archive(problem)
    signs = np.array([_sign(d) for d in reward.directions])
    methods = []
    if grid is not None and problem.space.dim == 2:
        axes = [np.linspace(v.low, v.high, grid) for v in problem.space.variables]
        mesh = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 2)
        for chunk in np.array_split(mesh, max(1, len(mesh) // 50_000)):
            archive.evaluate(chunk)
        methods.append(f"grid {grid}x{grid}")
    run = 0
    for j in range(1, len(reward.objectives)):
        # The extremes of objective j: its best alone, and its value at the first objective's best.
        for target in (j, 0):
            _search(archive, lambda f, t=target: signs[t] * f[:, t], seed + run, popsize, maxiter)
            run += 1
        values = np.vstack(archive.objectives)
        best_first = values[np.argmin(signs[0] * values[:, 0]), j]
        best_j = values[np.argmin(signs[j] * values[:, j]), j]
        for epsilon in np.linspace(best_j, best_first, points + 2)[1:-1]:
            # Objective j no worse than epsilon; among those, the best first objective.
            def score(f, eps=epsilon, j=j):
                miss = np.maximum(signs[j] * (f[:, j] - eps), 0.0)
                return np.where(miss > 0.0, 1e6 * (1.0 + miss), signs[0] * f[:, 0])

            _search(archive, score, seed + run, popsize, maxiter)
            run += 1
    methods.append(f"epsilon-constraint x{points} (differential_evolution, popsize {popsize}, "
                   f"maxiter {maxiter})")
    designs, objectives = archive.front()
    return reference_front(problem, designs, objectives, " + ".join(methods), archive.evaluations,
                           time.perf_counter() - start)


def settle(problem: DesignProblem, store, stored: GroundTruth | None, fresh: GroundTruth) -> tuple[GroundTruth, str]:
    """Offer a new search's front against the stored one (core.truth.stored_or_found): "stored"
    (none was), "replaced" (the new front has the larger hypervolume) or "kept" (the stored one
    is as good or better, or another pogo stored one meanwhile)."""
    return ground.offer(store, stored, fresh, _lookup(problem), score=lambda truth: truth.front.hypervolume)


def _lookup(problem: DesignProblem) -> dict:
    return dict(kind="front", config_hash=problem.config_hash, names=problem.names, reward=problem.reward)
