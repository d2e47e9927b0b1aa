"""Ground truth of concurrent design: the best design together with its best open-loop trajectory.

The control task is deterministic from its evaluation start, so on any one
design no controller can beat that design's best open-loop command sequence;
over a design space, no design-and-controller pair can beat the joint
optimum: the best design under its own best trajectory. It is found by an
outer global search over the normalised design (scipy's differential
evolution) around the trajectory search of the control task
(``control.truth``: DE over bang-bang switching instants, with a small budget
per design), then the winner's trajectory is searched again with the full
budgets of ``pogo optimum task=control`` (both searches). A co-design space's
bounds are not physical limits: :meth:`JointOptimum.bounded_by` names the
bounds the optimum sits on, and reports say "bounded" there. No torch, SQL or
Hydra here.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from pogo_cli.control.rollouts import evaluate_sequences
from pogo_cli.control.truth import find_trajectory_optimum

METHOD = "de design x de bang-bang"

#: Default budgets: the outer search's population per variable and generations, the inner
#: trajectory search's rollouts per design.
OUTER_POPSIZE = 8
OUTER_GENERATIONS = 15
INNER_EVALUATIONS = 2000
#: Nelder-Mead's evaluations polishing the outer search's best, and how many of the best designs
#: get the full trajectory search at the end.
POLISH_EVALUATIONS = 80
FINALISTS = 3


@dataclass(frozen=True)
class JointOptimum:
    """The best design found (d,) in the variables' units, its best command sequence (m/s^2 per
    period), its return (the control reward's unit) and max height (m), how it was found and what
    the search cost (rollouts, s)."""

    design: np.ndarray
    commands: np.ndarray
    value: float
    height: float
    method: str
    evaluations: int
    wall_s: float

    def bounded_by(self, problem) -> list[str]:
        """The space bounds the optimum sits on (empty: an interior optimum)."""
        return problem.bounds_hit(self.design)


def find_joint_optimum(problem, seed: int = 0, *, outer_popsize: int = OUTER_POPSIZE,
                       outer_generations: int = OUTER_GENERATIONS, inner_evaluations: int = INNER_EVALUATIONS,
                       polish_evaluations: int = POLISH_EVALUATIONS, finalists: int = FINALISTS,
                       cma_evaluations: int | None = None, de_evaluations: int | None = None) -> JointOptimum:
    """The joint optimum of a ``codesign.problem.CodesignProblem`` (see the module).

    The small inner search makes the outer objective a little noisy, so the outer search's best is
    polished by Nelder-Mead inside the box, and the ``finalists`` best designs it saw each get the
    full trajectory search; the best of those is the optimum.
    """
    from scipy.optimize import differential_evolution, minimize

    start = time.perf_counter()
    count = {"rollouts": 0}
    cache: dict[tuple, float] = {}

    def inner(unit) -> float:
        design = problem.design(unit)
        key = tuple(design.tolist())
        if key not in cache:
            found = find_trajectory_optimum(problem.task(design), seed=seed, cma_evaluations=0,
                                            de_evaluations=inner_evaluations)
            count["rollouts"] += found.evaluations
            cache[key] = found.value
        return -cache[key]

    result = differential_evolution(inner, [(-1.0, 1.0)] * problem.dim, popsize=outer_popsize,
                                    maxiter=outer_generations, tol=0.0, atol=0.0, seed=seed, polish=False,
                                    init="sobol", updating="deferred")
    if polish_evaluations > 0:
        minimize(inner, result.x, method="Nelder-Mead", bounds=[(-1.0, 1.0)] * problem.dim,
                 options={"maxfev": polish_evaluations, "xatol": 1e-6, "fatol": 0.0})
    # A box's optimum often lies on its faces (the stiffest spring, no damping), which the searches
    # above approach but never reach: the best design so far moved onto each face is tried too.
    best_unit = problem.unit(np.array(max(cache.items(), key=lambda item: item[1])[0]))
    for j in range(problem.dim):
        for bound in (-1.0, 1.0):
            face = best_unit.copy()
            face[j] = bound
            inner(face)
    ranked = sorted(cache.items(), key=lambda item: item[1], reverse=True)[:max(1, finalists)]
    best, design = None, None
    for key, _ in ranked:
        found = find_trajectory_optimum(problem.task(np.array(key)), seed=seed, cma_evaluations=cma_evaluations,
                                        de_evaluations=de_evaluations)
        count["rollouts"] += found.evaluations
        if best is None or found.value > best.value:
            best, design = found, np.array(key)
    return JointOptimum(design, best.commands, best.value, best.height,
                        f"{METHOD} ({len(cache)} designs; final: {best.method})", count["rollouts"],
                        time.perf_counter() - start)


def best_stored_result(problem, store) -> JointOptimum | None:
    """The best final design-and-controller any stored co-design run of this problem reached, as a
    candidate optimum (its design and its final rollout's commands, evaluated again here)."""
    best = None
    for name, seed, design, commands in store.codesign_results(problem):
        task = problem.task(design)
        if commands.shape[0] > task.steps:
            continue
        # An episode ended early by its landings: the commands after its end change nothing.
        padded = np.concatenate([commands, np.zeros(task.steps - commands.shape[0])])
        returns, rows = evaluate_sequences(task, padded[None, :])
        value = float(returns[0])
        if math.isfinite(value) and (best is None or value > best.value):
            best = JointOptimum(np.asarray(design, dtype=float), padded, value, float(rows[0][0]),
                                f"stored result of {name} seed {seed}", 1, 0.0)
    return best


def stored_or_found(problem, store, *, refresh: bool = False, **budgets) -> tuple[JointOptimum, str]:
    """The joint optimum of ``problem`` and what happened ("reused", "stored", "replaced", "kept"),
    as ``control.truth.stored_or_found``: a search also weighs every stored co-design result."""
    stored = store.find_joint_optimum(problem)
    if stored is not None and not refresh and stored.method.startswith(METHOD):
        return stored, "reused"
    fresh = find_joint_optimum(problem, **budgets)
    result = best_stored_result(problem, store)
    if result is not None and result.value > fresh.value:
        fresh = JointOptimum(result.design, result.commands, result.value, result.height,
                             f"{METHOD} (best: {result.method})", fresh.evaluations + 1, fresh.wall_s)
    if stored is None:
        return (fresh, "stored") if store.write_joint_optimum(problem, fresh) else \
            (store.find_joint_optimum(problem), "kept")
    if fresh.value > stored.value:
        store.write_joint_optimum(problem, fresh, replace=True)
        return fresh, "replaced"
    return stored, "kept"


@dataclass(frozen=True)
class CodesignGroundTruth:
    """The joint optimum beside the references without learning: the stutter command's design
    optimum over the same space (its height on the control task), and the stutter on the
    model's nominal design."""

    optimum: JointOptimum
    status: str
    bounded_by: list
    stutter_height: float  # m: the fixed stutter command on the space's best design for it
    stutter_design: np.ndarray

    @property
    def gain(self) -> float:
        return self.optimum.height / self.stutter_height - 1.0 if self.stutter_height > 0.0 else math.nan


def ground_truth(cfg, store, *, refresh: bool = False, **budgets) -> CodesignGroundTruth:
    """`pogo optimum task=control codesign=...`: the stored or found joint optimum of a validated
    config's co-design problem, with the stutter command's best design on the same space."""
    from pogo_cli.codesign.problem import CodesignProblem

    problem = CodesignProblem.from_config(cfg)
    found, status = stored_or_found(problem, store, refresh=refresh, **budgets)
    design, height = stutter_reference(cfg, store)
    return CodesignGroundTruth(found, status, found.bounded_by(problem), height, design)


def stutter_reference(cfg, store) -> tuple[np.ndarray, float]:
    """The fixed stutter command's optimum over the config's space (the design task's ground
    truth, stored or found: ``pogo optimum space=...``), and its max height (m) as an episode of
    the control task (the same number with control=pogo)."""
    from pogo_cli.control.task import ControlTask
    from pogo_cli.physics.command import CommandParams
    from pogo_cli.problem import DesignProblem
    from pogo_cli.truth import stored_or_found as design_optimum

    optimum, _, _ = design_optimum(DesignProblem.from_config(cfg), store)
    values = np.array([optimum.design[name] for name in cfg.space.variables], dtype=float)
    model = {v.target.partition(".")[2]: float(x) for v, x in zip(cfg.space.variables.values(), values)}
    task = ControlTask.from_config(cfg).with_model(**model)
    height = task.stutter_rollout(CommandParams(**cfg.command.model_dump())).outcomes["max_height"]
    return values, float(height)
