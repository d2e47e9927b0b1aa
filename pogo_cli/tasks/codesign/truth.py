"""Ground truth of concurrent design: the best design together with its best open-loop trajectory.

The control task is deterministic from its evaluation start, so on any one
design no controller can beat that design's best open-loop command sequence;
over a design space, no design-and-controller pair can beat the joint
optimum: the best design under its own best trajectory. It is found in
``outer_restarts`` independent restarts of an outer global search over the
normalised design (scipy's differential evolution, then Nelder-Mead and the
box's faces) around a small trajectory search per design (``control.truth``:
one DE restart over bang-bang switching instants). Every restart's best
design, and the ``finalists`` best designs seen overall, then get the full
trajectory search of ``pogo optimum task=control`` (its own restarts and
polish). The best of those is the optimum; the spread of the restarts' final
values is its uncertainty. A co-design space's bounds are not physical
limits: :meth:`GroundTruth.bounded_by` names the bounds the optimum sits on,
and reports say "bounded" there. No torch, SQL or Hydra here.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass

import numpy as np

from pogo_cli.core import truth as ground
from pogo_cli.core.truth import GroundTruth
from pogo_cli.physics.command import CommandParams
from pogo_cli.tasks.codesign.problem import CodesignProblem
from pogo_cli.tasks.control import truth as trajectory
from pogo_cli.tasks.control.rollouts import evaluate_sequences
from pogo_cli.tasks.control.task import ControlTask
from pogo_cli.tasks.control.truth import find_trajectory_optimum
from pogo_cli.tasks.design.problem import DesignProblem

METHOD = ground.METHODS["joint"]

#: Default budgets: the outer search's restarts, population per variable and generations, the
#: inner trajectory search's rollouts per design.
OUTER_RESTARTS = 2
OUTER_POPSIZE = 8
OUTER_GENERATIONS = 15
INNER_EVALUATIONS = 2000
#: Nelder-Mead's evaluations polishing each outer restart's best, and how many of the best designs
#: seen overall get the full trajectory search at the end (besides each restart's best).
POLISH_EVALUATIONS = 80
FINALISTS = 3
#: The screening between the two: each outer restart's SCREENED best designs and every bound move
#: get a medium trajectory search (one restart: DE with SCREEN_EVALUATIONS rollouts, its polish).
SCREEN_EVALUATIONS = 12_000
SCREENED = 5


def joint(problem, design, commands: np.ndarray, value: float, height: float, method: str, evaluations: int,
          wall_s: float, restart_values: tuple[float, ...] = (), restart_heights: tuple[float, ...] = (),
          trajectory_values: tuple[float, ...] = (), trajectory_heights: tuple[float, ...] = ()) -> GroundTruth:
    """The joint optimum of a co-design ``problem`` (a core.truth.GroundTruth of kind ``joint``): the
    best design found (d,) in the variables' units and in their order, its best command sequence
    (m/s^2 per period), its return (the control reward's unit) and max height (m), how it was found
    and what the search cost (rollouts, s). ``restart_values`` / ``restart_heights``: each outer
    restart's final return and max height; ``trajectory_values`` / ``trajectory_heights``: the
    winning design's own trajectory restarts (empty for a stored result). Its ``bounded_by``
    names the bounds it sits on."""
    names = problem.names
    return GroundTruth("joint", problem.config_hash, problem.truth_identity, problem.space.name,
                       problem.base.settings.reward, value, height, method, evaluations, wall_s,
                       design={name: float(v) for name, v in zip(names, np.asarray(design, dtype=float))},
                       commands=np.asarray(commands), restart_values=tuple(restart_values),
                       restart_heights=tuple(restart_heights), trajectory_values=tuple(trajectory_values),
                       trajectory_heights=tuple(trajectory_heights))


def _restart_results(restart_designs, full) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Each outer restart's final (return, max height m): the best full trajectory search among
    the designs that restart visited (a design two restarts both reached counts for both)."""
    values, heights = [], []
    for mine in restart_designs:
        searched = [full[k] for k in mine if k in full]
        top = max(searched, key=lambda found: found.value)
        values.append(float(top.value))
        heights.append(float(top.height))
    return tuple(values), tuple(heights)


def _bound_moves(unit: np.ndarray, max_dim: int = 4) -> list[np.ndarray]:
    """Normalised designs near ``unit`` on the box's boundary: every coordinate kept or set to -1 or
    +1 (all combinations but ``unit`` itself, for up to ``max_dim`` variables), else each face alone."""
    d = unit.shape[0]
    if d > max_dim:
        combos = [tuple(b if i == j else None for i in range(d)) for j in range(d) for b in (-1.0, 1.0)]
    else:
        combos = [c for c in itertools.product((None, -1.0, 1.0), repeat=d) if any(v is not None for v in c)]
    moves = []
    for combo in combos:
        moved = unit.copy()
        for i, bound in enumerate(combo):
            if bound is not None:
                moved[i] = bound
        moves.append(moved)
    return moves


def find_joint_optimum(problem, seed: int = 0, *, outer_popsize: int = OUTER_POPSIZE,
                       outer_generations: int = OUTER_GENERATIONS, inner_evaluations: int = INNER_EVALUATIONS,
                       polish_evaluations: int = POLISH_EVALUATIONS, finalists: int = FINALISTS,
                       outer_restarts: int = OUTER_RESTARTS, screen_evaluations: int = SCREEN_EVALUATIONS,
                       screened: int = SCREENED, **trajectory_budgets) -> GroundTruth:
    """The joint optimum of a ``codesign.problem.CodesignProblem`` (see the module).

    The small inner search makes the outer objective a little noisy, so each restart's best is
    polished by Nelder-Mead inside the box and moved onto the box's faces and corners; each
    restart's ``screened`` best designs and those bound moves are screened by a medium search,
    and the best of those (each restart's best among them, and the ``finalists`` best overall)
    get the full trajectory search (``trajectory_budgets``: find_trajectory_optimum's keywords,
    None or absent: its defaults).
    """
    # scipy.optimize (0.5 s) only when the joint search runs: a stored joint optimum never needs it.
    from scipy.optimize import differential_evolution, minimize

    start = time.perf_counter()
    count = {"rollouts": 0}
    cache: dict[tuple, float] = {}

    visited: list[tuple] = []  # every design the current restart asked for, cached ones included

    def inner(unit) -> float:
        design = problem.design(unit)
        key = tuple(design.tolist())
        visited.append(key)
        if key not in cache:
            found = find_trajectory_optimum(problem.task(design), seed=seed, cma_evaluations=0,
                                            de_evaluations=inner_evaluations, switches=8, restarts=1,
                                            max_restarts=1, switch_evaluations=0, period_evaluations=0)
            count["rollouts"] += found.evaluations
            cache[key] = found.value
        return -cache[key]

    restart_designs: list[list[tuple]] = []  # each restart's designs (its own and its bound moves)
    boundary: set[tuple] = set()
    for r in range(max(1, outer_restarts)):
        visited.clear()

        def restart_best() -> tuple:  # this restart's best design so far
            return max(visited, key=lambda k: cache[k])

        result = differential_evolution(inner, [(-1.0, 1.0)] * problem.dim, popsize=outer_popsize,
                                        maxiter=outer_generations, tol=0.0, atol=0.0, seed=seed + r,
                                        polish=False, init="latinhypercube", updating="deferred")
        if polish_evaluations > 0:
            minimize(inner, result.x, method="Nelder-Mead", bounds=[(-1.0, 1.0)] * problem.dim,
                     options={"maxfev": polish_evaluations, "xatol": 1e-6, "fatol": 0.0})
        # A box's optimum often lies on its faces or corners (the stiffest spring, no damping),
        # which the searches above approach but never reach: this restart's best is tried with
        # every combination of its coordinates kept or moved onto either bound (3^d - 1 points;
        # for many variables, each face alone).
        best_unit = problem.unit(np.array(restart_best()))
        for moved in _bound_moves(best_unit):
            inner(moved)
            boundary.add(tuple(problem.design(moved).tolist()))
        restart_designs.append(list(dict.fromkeys(visited)))
    # The small inner search misranks designs by a few per cent (at 11,520 N/m and no damping it gives
    # 0.291 m where the full search finds 0.318 m), so each restart's best few, and every bound
    # move, are screened by a medium trajectory search (one restart with its polish) first.
    medium_budgets = dict(restarts=1, max_restarts=1, de_evaluations=screen_evaluations, switches=16,
                          switch_evaluations=max(1, screen_evaluations // 6),
                          period_evaluations=max(1, screen_evaluations // 2))
    medium: dict[tuple, float] = {}
    for mine in restart_designs:
        ranked_mine = sorted(mine, key=lambda k: cache[k], reverse=True)[:max(1, screened)]
        for key in dict.fromkeys(ranked_mine + [k for k in mine if k in boundary]):
            if key not in medium:
                found = find_trajectory_optimum(problem.task(np.array(key)), seed=seed, **medium_budgets)
                count["rollouts"] += found.evaluations
                medium[key] = found.value
    restart_bests = [max((k for k in mine if k in medium), key=lambda k: medium[k]) for mine in restart_designs]
    ranked = sorted(medium, key=lambda k: medium[k], reverse=True)
    finalists_keys = list(dict.fromkeys(restart_bests + ranked[:max(1, finalists)]))
    full: dict[tuple, object] = {}
    budgets = {k: v for k, v in trajectory_budgets.items() if v is not None}
    # The finalists' searches run their least number of restarts; the winner's restarts then go on
    # until they agree (at most the trajectory search's MAX_RESTARTS).
    screening = {**budgets, "max_restarts": budgets.get("restarts", trajectory.RESTARTS)}
    for key in finalists_keys:
        found = find_trajectory_optimum(problem.task(np.array(key)), seed=seed, **screening)
        count["rollouts"] += found.evaluations
        full[key] = found
    best_key = max(full, key=lambda k: full[k].value)
    best = full[best_key]
    if not trajectory.restarts_agree(best.restart_values):
        best = find_trajectory_optimum(problem.task(np.array(best_key)), seed=seed, **budgets)
        count["rollouts"] += best.evaluations
        if best.value < full[best_key].value:  # the same seeds: never worse, but keep the better
            best = full[best_key]
        full[best_key] = best
    return joint(problem, np.array(best_key), best.commands, best.value, best.height,
                 f"{METHOD} ({len(cache)} designs, {len(best.restart_values)} final restarts)"[:100],
                 count["rollouts"],
                 time.perf_counter() - start,
                 *_restart_results(restart_designs, full),
                 tuple(best.restart_values), tuple(best.restart_heights))


def best_stored_result(problem, store) -> GroundTruth | None:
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
            best = joint(problem, np.asarray(design, dtype=float), padded, value, float(rows[0][0]),
                         f"stored result of {name} seed {seed}", 1, 0.0)
    return best


# -- core.truth.stored_or_found's hooks (core.truth.Searches) ------------------------------------

def lookup(problem) -> dict:
    return dict(kind="joint", config_hash=problem.config_hash, names=problem.names, steps=problem.episode_steps)


def reusable(problem, stored: GroundTruth) -> bool:
    """A stored optimum is reused if this search found it."""
    return stored.current


def search(problem, **budgets) -> GroundTruth:
    return find_joint_optimum(problem, **budgets)


def settle(problem, store, stored: GroundTruth | None, fresh: GroundTruth) -> tuple[GroundTruth, str]:
    """Offer a search's joint optimum against the stored one, as ``control.truth.settle``: a search
    also weighs every stored co-design result."""
    result = best_stored_result(problem, store)
    if result is not None and result.value > fresh.value:
        fresh = joint(problem, result.vector, result.commands, result.value, result.height,
                      f"{METHOD} (best: {result.method})"[:100], fresh.evaluations + 1, fresh.wall_s,
                      fresh.restart_values, fresh.restart_heights, fresh.trajectory_values,
                      fresh.trajectory_heights)

    def rejudged(stored: GroundTruth) -> GroundTruth | None:
        # Found by an older search (and perhaps older physics): its design and commands judged
        # again today, under this search's name, as control.truth.settle does.
        returns, rows = evaluate_sequences(problem.task(stored.vector), stored.commands[None, :])
        if not math.isfinite(returns[0]):
            return None
        return joint(problem, stored.vector, stored.commands, float(returns[0]), float(rows[0][0]),
                     f"{METHOD} (best: the stored {stored.method})"[:100], fresh.evaluations,
                     fresh.wall_s, fresh.restart_values, fresh.restart_heights,
                     fresh.trajectory_values, fresh.trajectory_heights)

    return ground.offer(store, stored, fresh, lookup(problem), rejudged=rejudged)


@dataclass(frozen=True)
class CodesignGroundTruth:
    """The joint optimum beside the references without learning: the stutter command's design
    optimum over the same space (its height on the control task), and the stutter on the
    model's nominal design."""

    optimum: GroundTruth
    status: str
    bounded_by: list
    stutter_height: float  # m: the fixed stutter command on the space's best design for it
    stutter_design: np.ndarray
    end_velocity: float = math.nan  # m/s: the optimum's rod at the horizon's end
    ballistic_apex: float = math.nan  # m: the apex of the flight it ends in (its max height if none)
    rising_at_end: bool = False

    @property
    def gain(self) -> float:
        return self.optimum.height / self.stutter_height - 1.0 if self.stutter_height > 0.0 else math.nan


def ground_truth(cfg, store, *, refresh: bool = False, **budgets) -> CodesignGroundTruth:
    """`pogo optimum task=control codesign=...`: the stored or found joint optimum of a validated
    config's co-design problem, with the stutter command's best design on the same space."""
    problem = CodesignProblem.from_config(cfg)
    found, status = ground.stored_or_found(problem, store, refresh=refresh, **budgets)
    design, height = stutter_reference(cfg, store)
    task = problem.task(found.vector)
    end = task.rollout(found.commands)
    return CodesignGroundTruth(found, status, found.bounded_by(problem), height, design, end.end_velocity,
                               end.apex(task.model.gravity), end.rising_at_end)


def stutter_reference(cfg, store) -> tuple[np.ndarray, float]:
    """The fixed stutter command's optimum over the config's space (the design task's ground
    truth, stored or found: ``pogo optimum space=...``), and its max height (m) as an episode of
    the control task (the same number with control=pogo)."""
    optimum, _ = ground.stored_or_found(DesignProblem.from_config(cfg), store)
    values = np.array([optimum.design[name] for name in cfg.space.variables], dtype=float)
    model = {v.target.partition(".")[2]: float(x) for v, x in zip(cfg.space.variables.values(), values)}
    task = ControlTask.from_config(cfg).with_model(**model)
    height = task.stutter_rollout(CommandParams(**cfg.command.model_dump())).outcomes["max_height"]
    return values, float(height)
