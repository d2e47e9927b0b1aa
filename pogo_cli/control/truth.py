"""Ground truth of the control task: the best open-loop command sequence from the evaluation start.

The env is deterministic and its evaluation start fixed, so no closed-loop
policy at the same control period can beat the best open-loop sequence of
commands: that sequence is the ground truth of every learned controller.
Two searches, the better kept:

* CMA-ES with IPOP restarts (the ``cmaes`` package, Optuna's CMA-ES) over
  the piecewise-constant sequence itself, one variable per period, clipped
  to [-1, 1] (times A); each restart doubles the population;
* scipy's differential evolution over a bang-bang parametrisation: the first
  sign and ``switches`` switching instants (fractions of the horizon) of a
  command that alternates between -A and +A; a period holding a switch
  commands the time-weighted mean of its two levels.

Every generation is one parallel kernel call (control.rollouts). No torch,
SQL or Hydra here.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from pogo_cli.control.rollouts import evaluate_sequences

METHOD = "cma-es ipop + de bang-bang"

#: Default search budgets (rollouts): CMA-ES's across its restarts, DE's across its generations.
CMA_EVALUATIONS = 60_000
DE_EVALUATIONS = 40_000
SWITCHES = 8


@dataclass(frozen=True)
class TrajectoryOptimum:
    """The best command sequence found (m/s^2 per period), its return (the control reward's unit),
    its max height (m), how it was found and what the search cost."""

    commands: np.ndarray
    value: float
    height: float
    method: str
    evaluations: int
    wall_s: float


class _Counter:
    """The task's batch evaluation of normalised sequences ([-1, 1] per period), counted."""

    def __init__(self, task):
        self.task = task
        self.evaluations = 0
        self.best_value = -math.inf
        self.best_commands = None
        self.search = ""  # the search now running
        self.best_by = ""  # the search that found the best

    def __call__(self, unit: np.ndarray) -> np.ndarray:
        commands = np.clip(unit, -1.0, 1.0) * self.task.accel_max
        returns, _ = evaluate_sequences(self.task, commands)
        self.evaluations += commands.shape[0]
        returns = np.where(np.isfinite(returns), returns, -math.inf)
        i = int(np.argmax(returns))
        if returns[i] > self.best_value:
            self.best_value = float(returns[i])
            self.best_commands = commands[i].copy()
            self.best_by = self.search
        return returns


def bang_bang_commands(params: np.ndarray, steps: int, accel_max: float) -> np.ndarray:
    """Commands (m/s^2, (n, steps)) of bang-bang parameters (n, 1 + switches): the first entry's sign
    is the first level's; the others, in [0, 1], are the switching instants as fractions of the
    horizon (sorted here). A period holding switches commands the mean of its levels, weighted by time."""
    params = np.atleast_2d(params)
    first = np.where(params[:, :1] >= 0.0, 1.0, -1.0)
    switches = np.sort(np.clip(params[:, 1:], 0.0, 1.0), axis=1) * steps  # in periods
    edges = np.arange(steps + 1, dtype=float)
    # Time (in periods) each period spends at the first level's sign: level changes at each switch.
    # The level over [s_j, s_{j+1}) is first * (-1)^j, j = 0 before the first switch.
    bounds = np.concatenate([np.zeros((params.shape[0], 1)), switches,
                             np.full((params.shape[0], 1), float(steps))], axis=1)
    signs = first * (-1.0) ** np.arange(bounds.shape[1] - 1)[None, :]
    lo, hi = edges[:-1][None, None, :], edges[1:][None, None, :]
    overlap = np.clip(np.minimum(bounds[:, 1:, None], hi) - np.maximum(bounds[:, :-1, None], lo), 0.0, None)
    return accel_max * np.einsum("nj,njk->nk", signs, overlap)


def _cma_ipop(evaluate: _Counter, dim: int, seed: int, budget: int) -> None:
    from cmaes import CMA

    rng = np.random.default_rng(seed)
    popsize = 4 + int(3 * math.log(dim))
    while budget - evaluate.evaluations >= popsize:  # the last restart fits the budget whole
        # Unbounded, each variable clipped to [-1, 1] when evaluated: the optimum sits mostly on
        # the bounds (bang-bang), where cmaes' bounded sampling would resample most candidates.
        optimizer = CMA(mean=rng.uniform(-0.5, 0.5, dim), sigma=0.5, population_size=popsize,
                        seed=int(rng.integers(2**31 - 1)))
        while budget - evaluate.evaluations >= popsize:
            unit = np.array([optimizer.ask() for _ in range(optimizer.population_size)])
            returns = evaluate(unit)
            optimizer.tell([(x, -float(r)) for x, r in zip(unit, returns)])  # cmaes minimises
            if optimizer.should_stop():
                break
        popsize *= 2  # IPOP: a larger population each restart


def _de_bang_bang(evaluate: _Counter, steps: int, seed: int, budget: int, switches: int) -> None:
    from scipy.optimize import differential_evolution

    accel = evaluate.task.accel_max
    dim = 1 + switches
    popsize = 15

    def objective(params):  # vectorised: params is (dim, n)
        unit = bang_bang_commands(params.T, steps, accel) / accel
        return -evaluate(unit)

    differential_evolution(objective, [(-1.0, 1.0)] + [(0.0, 1.0)] * switches, popsize=popsize,
                           maxiter=max(1, budget // (popsize * dim) - 1), tol=0.0, atol=0.0, seed=seed,
                           vectorized=True, updating="deferred", polish=False, init="sobol")


def find_trajectory_optimum(task, seed: int = 0, cma_evaluations: int | None = None,
                            de_evaluations: int | None = None, switches: int = SWITCHES) -> TrajectoryOptimum:
    """The best open-loop command sequence of ``task`` found by both searches (see the module);
    budgets in rollouts (None: CMA_EVALUATIONS, DE_EVALUATIONS)."""
    cma_evaluations = CMA_EVALUATIONS if cma_evaluations is None else cma_evaluations
    de_evaluations = DE_EVALUATIONS if de_evaluations is None else de_evaluations
    start = time.perf_counter()
    evaluate = _Counter(task)
    if de_evaluations > 0:
        evaluate.search = "de bang-bang"
        _de_bang_bang(evaluate, task.steps, seed, de_evaluations, switches)
    if cma_evaluations > 0:
        evaluate.search = "cma-es ipop"
        _cma_ipop(evaluate, task.steps, seed, evaluate.evaluations + cma_evaluations)
    wall = time.perf_counter() - start
    rollout = task.rollout(evaluate.best_commands)
    if rollout.episode_return != evaluate.best_value:  # the batch kernel and the rollout disagree
        raise RuntimeError(f"the trajectory optimum's return {evaluate.best_value!r} does not "
                           f"replay ({rollout.episode_return!r}); please report it")
    return TrajectoryOptimum(evaluate.best_commands, evaluate.best_value, rollout.outcomes["max_height"],
                             f"{METHOD} (best: {evaluate.best_by})", evaluate.evaluations, wall)


def best_stored_rollout(task, store) -> TrajectoryOptimum | None:
    """The best evaluation rollout any stored controller of ``task`` made, as a candidate optimum
    (an open-loop sequence like any other: if a learner beat the search, its commands are the
    better ground truth)."""
    stored = store.controller_commands(task)
    full = [(name, seed, c) for name, seed, c in stored if c.shape[0] == task.steps]
    if not full:
        return None
    returns, rows = evaluate_sequences(task, np.array([c for _, _, c in full]))
    best = int(np.argmax(returns))
    name, seed, commands = full[best]
    return TrajectoryOptimum(commands, float(returns[best]), float(rows[best][0]),
                             f"stored rollout of {name} seed {seed}", len(full), 0.0)


def stored_or_found(task, store, *, refresh: bool = False) -> tuple[TrajectoryOptimum, str]:
    """The trajectory optimum of ``task`` and what happened: "reused" (stored by this search),
    "stored" (none was), "replaced" (the search, or a stored controller's rollout, beat the
    stored one) or "kept" (neither did). A search also weighs every stored controller rollout of
    the task, and keeps the best."""
    stored = store.find_trajectory_optimum(task)
    if stored is not None and not refresh and stored.method.startswith(METHOD):
        return stored, "reused"
    fresh = find_trajectory_optimum(task)
    rollout = best_stored_rollout(task, store)
    if rollout is not None and rollout.value > fresh.value:
        fresh = TrajectoryOptimum(rollout.commands, rollout.value, rollout.height,
                                  f"{METHOD} (best: {rollout.method})", fresh.evaluations + rollout.evaluations,
                                  fresh.wall_s)
    if stored is None:
        return (fresh, "stored") if store.write_trajectory_optimum(task, fresh) else \
            (store.find_trajectory_optimum(task), "kept")
    if fresh.value > stored.value:
        store.write_trajectory_optimum(task, fresh, replace=True)
        return fresh, "replaced"
    return stored, "kept"


@dataclass(frozen=True)
class ControlGroundTruth:
    """A control task's trajectory optimum beside the paper's stutter command on the same task."""

    optimum: TrajectoryOptimum
    status: str
    stutter_value: float  # the stutter's return under the task's reward
    stutter_height: float  # m

    @property
    def gain(self) -> float:
        """How much higher the free trajectory jumps than the stutter (a fraction: 1.0 is +100 %)."""
        return self.optimum.height / self.stutter_height - 1.0 if self.stutter_height > 0.0 else math.nan


def ground_truth(cfg, store, *, refresh: bool = False) -> ControlGroundTruth:
    """`pogo optimum task=control`: the stored or found trajectory optimum of a validated config's
    control task, with the stutter command (the config's ``command``) on the same task."""
    from pogo_cli.control.task import ControlTask
    from pogo_cli.physics.command import CommandParams

    task = ControlTask.from_config(cfg)
    found, status = stored_or_found(task, store, refresh=refresh)
    stutter = task.stutter_rollout(CommandParams(**cfg.command.model_dump()))
    return ControlGroundTruth(found, status, stutter.episode_return, stutter.outcomes["max_height"])
