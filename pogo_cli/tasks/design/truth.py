"""Ground truth in any dimension: a library global optimiser on the batch simulator, then local refinement.

scipy's ``differential_evolution`` (vectorised: each generation is one batch
of designs) searches the normalised box [-1, 1]^d, and Nelder-Mead refines the
best design inside the bounds. The result is keyed by everything that
determines the reward of a design: space, model, command and reward.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from pogo_cli.core import truth as ground
from pogo_cli.core.identity import identity_hash
from pogo_cli.core.truth import GroundTruth
from pogo_cli.errors import RuntimeFault
from pogo_cli.tasks.design import front
from pogo_cli.tasks.design.problem import DesignProblem

METHOD = ground.METHODS["optimum"]
#: A stored optimum whose design simulates today to a reward further than this (relative) from its
#: stored one is stale: it was found with other physics, and is searched again.
STALE_TOLERANCE = 1e-12


#: What an optimum depends on: the design problem (variables, model, command, reward).
TruthSpec = DesignProblem


def truth_hash(identity: dict) -> str:
    """The hash an optimum of a problem's identity is stored under."""
    return identity_hash(identity)


def truth_identity(space: dict, model: dict, command: dict, reward: dict) -> dict:
    return {"space": space, "model": model, "command": command, "reward": reward}


def optimum(problem: DesignProblem, design: dict[str, float], height: float, value: float, method: str,
            evaluations: int, wall_s: float) -> GroundTruth:
    """The design optimum of ``problem`` (a core.truth.GroundTruth of kind ``optimum``): the best
    design (in the variables' units), its height (m) and reward value, how it was found and its cost."""
    return GroundTruth("optimum", problem.config_hash, problem.identity, problem.space.name, problem.reward.name,
                       value, height, method, evaluations, wall_s, design=dict(design))


class _Objective:
    """Negative reward of normalised designs, batched, counting evaluations."""

    def __init__(self, problem: DesignProblem):
        self.problem = problem
        self.evaluations = 0

    def outcomes(self, actions: np.ndarray):
        found = self.problem.evaluate(self.problem.space.to_designs(actions))
        self.evaluations += len(found)
        if not np.isfinite(found.values).all():
            raise RuntimeFault("optimum: a design gave a non-finite outcome (please report it)")
        return found

    def __call__(self, x: np.ndarray) -> np.ndarray:
        # differential_evolution (vectorized) passes (d, S); Nelder-Mead passes (d,).
        actions = np.atleast_2d(np.asarray(x).T) if np.ndim(x) == 2 else np.asarray(x)[None, :]
        values = self.problem.rewards(self.outcomes(actions))
        return -values if np.ndim(x) == 2 else -float(values[0])


#: Independent differential-evolution runs (seeds 0, 1, ...): the co-design space has
#: several optima within 1e-6 of each other (the pause at 0.053, 0.229 or 0.405 s),
#: and one run found the second best (seed 0: 0.13959940 m against 0.13959949 m).
STARTS = 4


def find_optimum(spec: TruthSpec, seed: int = 0, popsize: int = 20, maxiter: int = 300,
                 tol: float = 1e-10, starts: int = STARTS) -> GroundTruth:
    """Global optimum of the reward over the space: ``starts`` differential-evolution runs
    (seeds ``seed``, ``seed + 1``, ...), each refined by Nelder-Mead; the best of them."""
    # scipy.optimize (0.5 s) only when a search runs: reports and `pogo run` (experiments.sweep)
    # import this module for the stored optimum's identity and value, and never search.
    from scipy.optimize import differential_evolution, minimize

    objective = _Objective(spec)
    d = spec.space.dim
    bounds = [(-1.0, 1.0)] * d
    start = time.perf_counter()
    best_x, best_f = None, np.inf
    for run in range(starts):
        result = differential_evolution(objective, bounds, popsize=popsize, maxiter=maxiter, tol=tol,
                                        atol=0.0, seed=seed + run, vectorized=True,
                                        updating="deferred", polish=False, init="sobol")
        x, f = np.asarray(result.x), float(result.fun)
        local = minimize(objective, x, method="Nelder-Mead", bounds=bounds,
                         options={"xatol": 1e-9, "fatol": 1e-13, "maxiter": 400 * d,
                                  "initial_simplex": _simplex(x, 1e-3)})
        if float(local.fun) < f:
            x, f = np.clip(local.x, -1.0, 1.0), float(local.fun)
        if f < best_f:
            best_x, best_f = x, f
    wall = time.perf_counter() - start
    design = spec.space.to_design(best_x)
    found = objective.outcomes(best_x[None, :])
    objective.evaluations -= 1  # the check above is not part of the search
    return optimum(spec, dict(zip(spec.space.names, map(float, design))), float(found.heights[0]),
                   float(spec.rewards(found)[0]), METHOD, objective.evaluations, wall)


# -- core.truth.stored_or_found's hooks (core.truth.Searches): a design task's ground truth is its
# optimum, or its reference front (tasks.design.front) where its reward has several objectives.

def lookup(problem: DesignProblem) -> dict:
    if problem.reward.multi_objective:
        return dict(kind="front", config_hash=problem.config_hash, names=problem.names, reward=problem.reward)
    return dict(kind="optimum", config_hash=problem.config_hash, names=problem.space.names)


def reusable(problem: DesignProblem, stored: GroundTruth) -> bool:
    """A stored front always; a stored optimum this search found that is not stale. A candidate
    another method offered (a sweep's refined grid design) is reused as is only once this search
    has run and not beaten it."""
    if stored.kind == "front":
        return True
    return stored.method == METHOD and not is_stale(problem, stored)


def search(problem: DesignProblem, **search) -> GroundTruth:
    if problem.reward.multi_objective:
        return front.find_reference_front(problem, **search)
    return find_optimum(problem, **search)


def settle(problem: DesignProblem, store, stored: GroundTruth | None, fresh: GroundTruth) -> tuple[GroundTruth, str]:
    """Offer a search's optimum (or front: front.settle) against the stored one."""
    if fresh.kind == "front":
        return front.settle(problem, store, stored, fresh)
    if stored is not None and is_stale(problem, stored):
        # Simulated again, the stored design no longer gives its stored value: the physics
        # changed since (0.9 meets grazing contacts with the stop). The stored optimum is
        # replaced by the better of a new search and its own design's value today, whatever
        # its stored value was (that is the stale one).
        current = current_value(problem, stored)
        if current.value > fresh.value:
            fresh = replace(current, method=METHOD)
        store.write_truth(fresh.ordered(problem.names), replace=True)
        return fresh, "refreshed"
    status = offer_optimum(problem, store, fresh)
    return (stored if status == "kept" else fresh), status


def is_stale(spec: TruthSpec, optimum: GroundTruth) -> bool:
    """Whether a stored optimum that a simulation found (this search, or a sweep's refined grid
    design) no longer simulates to its stored reward (relative STALE_TOLERANCE): it was found with
    other physics. Bit for bit in practice; the tolerance only spares a design read back through
    JSON its last bits (0.9's grazing contacts moved optima by 1e-7 m and more). An optimum put
    there by other means (a method pogo does not know) is taken as it is."""
    if not (optimum.method == METHOD or optimum.method.startswith("grid ")):
        return False
    current = current_value(spec, optimum)
    return abs(current.value - optimum.value) > STALE_TOLERANCE * max(1.0, abs(optimum.value))


def current_value(spec: TruthSpec, optimum: GroundTruth) -> GroundTruth:
    """``optimum`` with its design's height (m) and reward as today's simulator gives them."""
    design = np.array([optimum.values(spec.space.names)], dtype=float)
    found = spec.evaluate(design)
    return replace(optimum.ordered(spec.space.names), height=float(found.heights[0]),
                   value=float(spec.rewards(found)[0]))


def offer_optimum(problem: DesignProblem, store, candidate: GroundTruth) -> str:
    """Keep the better of ``candidate`` and the problem's stored optimum (one per problem).

    Returns "stored" (there was none), "replaced" (the candidate is better), "refreshed" (the
    stored one was stale) or "kept" (core.truth.STATUSES).
    """
    stored = store.find_truth("optimum", problem.config_hash, names=problem.names)
    candidate = candidate.ordered(problem.names)
    if stored is None:
        store.write_truth(candidate)
        return "stored"
    if is_stale(problem, stored):  # found with other physics: its stored value is not to be kept
        current = current_value(problem, stored)
        store.write_truth(candidate if candidate.value >= current.value else current, replace=True)
        return "refreshed"
    # Better by more than round-off: optima often sit on a kink of the reward (where the rod
    # begins to graze the stop), which two searches approach from either side to the last bits.
    if candidate.value > stored.value + STALE_TOLERANCE * max(1.0, abs(stored.value)):
        store.write_truth(candidate, replace=True)
        return "replaced"
    return "kept"


def _simplex(x: np.ndarray, step: float) -> np.ndarray:
    """A small simplex around x inside [-1, 1]^d (steps point inwards at a bound)."""
    points = [x.copy()]
    for i in range(x.size):
        p = x.copy()
        p[i] = p[i] + step if p[i] + step <= 1.0 else p[i] - step
        points.append(p)
    return np.array(points)
