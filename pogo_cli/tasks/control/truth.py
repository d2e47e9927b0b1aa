"""Ground truth of the control task: the best open-loop command sequence from the evaluation start.

The env is deterministic and its evaluation start fixed, so no closed-loop
policy at the same control period can beat the best open-loop sequence of
commands: that sequence is the ground truth of every learned controller.

The search runs ``restarts`` independent restarts, each of them:

1. scipy's differential evolution over a bang-bang parametrisation: the first
   sign and ``switches`` switching instants (fractions of the horizon) of a
   command that alternates between -A and +A (a period holding a switch
   commands the time-weighted mean of its levels). Restarts differ in their
   seed and cycle through SWITCH_COUNTS, so they search different families;
2. a compass search on the best candidate's switching times (every switch
   moved earlier and later at once, one batch; the step halves when no move
   gains);
3. a coordinate polish of the commands themselves, period by period: every
   single-period change to a grid of levels in [-A, A], and to the current
   level plus and minus a shrinking step, evaluated as one batch; the best
   change is taken until none gains (this is what finds, say, 0.94 A in one
   period of an otherwise bang-bang command).

The best restart is the optimum; the spread of the AGREEING best restarts'
values (the best minus the third best) is its own uncertainty: a learner whose
regret is below it is "at the optimum" as far as this search can tell. At
least RESTARTS run, and more (up to MAX_RESTARTS) while those best ones do not
agree to AGREEMENT. CMA-ES with IPOP restarts
over the sequence itself (the ``cmaes`` package) can be added by its budget.

Every batch is one parallel kernel call (control.rollouts), and every
rollout of the search is counted: ``evaluations`` is what it spent (the
replay of the winner, and the heights of the restarts' bests, are not). No torch, SQL or
Hydra here.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from pogo_cli.core import truth as ground
from pogo_cli.core.truth import AGREEING, GroundTruth, spread
from pogo_cli.errors import RuntimeFault
from pogo_cli.physics.command import CommandParams
from pogo_cli.physics.params import ROD_DESIGN
from pogo_cli.tasks.control.rollouts import evaluate_sequences
from pogo_cli.tasks.control.task import ControlTask

#: Stored with every optimum this search finds; an optimum stored by an older search (another
#: method) is searched again rather than reused.
METHOD = ground.METHODS["trajectory"]

#: Default search budgets (rollouts) per restart: DE's across its generations, the switching times'
#: compass search, the per-period polish; CMA-ES (off by default) across its restarts, once.
RESTARTS = 4
#: More restarts run (up to MAX_RESTARTS) until the AGREEING best ones agree to AGREEMENT
#: (relative to the best return); their spread is the optimum's uncertainty.
MAX_RESTARTS = 8
AGREEMENT = 1e-6  # AGREEING (core.truth): how many best restarts must agree
DE_EVALUATIONS = 48_000
SWITCH_EVALUATIONS = 4_000
PERIOD_EVALUATIONS = 30_000
CMA_EVALUATIONS = 0
#: Switch counts of the bang-bang families, cycled over the restarts.
SWITCH_COUNTS = (16, 8, 24, 12)
#: DE's population per parameter (scipy's popsize); its Latin hypercube start is exactly
#: popsize x parameters, so the budget stated is the budget spent.
DE_POPSIZE = 10
#: Levels (fractions of A) every period is tried at by the polish, beside its local steps.
POLISH_LEVELS = np.linspace(-1.0, 1.0, 21)
#: The polish's local step, first and last (fractions of A).
POLISH_STEP = 0.05
POLISH_MIN_STEP = 1e-4


def trajectory(task, commands: np.ndarray, value: float, height: float, method: str, evaluations: int,
               wall_s: float, restart_values: tuple[float, ...] = (),
               restart_heights: tuple[float, ...] = ()) -> GroundTruth:
    """The trajectory optimum of a control ``task`` (a core.truth.GroundTruth of kind ``trajectory``):
    the best command sequence found (m/s^2 per period), its return (the control reward's unit), its
    max height (m), how it was found and what the search cost (rollouts, s). Its design is the
    task's model's (physics.params.ROD_DESIGN).

    ``restart_values`` are the best returns of the independent restarts (the reward's unit), and
    ``restart_heights`` their max heights (m); empty for a candidate that no search produced (a
    stored rollout). Its ``uncertainty`` is their spread (core.truth.spread)."""
    settings = task.settings
    return GroundTruth("trajectory", task.config_hash, task.truth_identity, f"control-{settings.name}",
                       settings.reward, value, height, method, evaluations, wall_s,
                       design=dict(zip(ROD_DESIGN, task.model.rod_design())),
                       commands=np.asarray(commands), restart_values=tuple(restart_values),
                       restart_heights=tuple(restart_heights))


class _Counter:
    """A batch objective over normalised sequences ([-1, 1] per period), counted, best kept.

    ``objective`` maps (n, steps) normalised sequences to n returns (the task's, by default);
    tests give it a function whose optimum is known.
    """

    def __init__(self, task=None, objective=None, steps: int | None = None):
        self.task = task
        self.steps = task.steps if task is not None else int(steps)
        self._objective = objective
        self.evaluations = 0
        self.best_value = -math.inf
        self.best_commands = None  # normalised
        self.search = ""  # the search now running
        self.best_by = ""  # the search that found the best
        # The best of the restart now running (normalised), beside the overall best.
        self.restart_value = -math.inf
        self.restart_commands = None

    def new_restart(self) -> None:
        self.restart_value, self.restart_commands = -math.inf, None

    def __call__(self, unit: np.ndarray) -> np.ndarray:
        unit = np.clip(np.atleast_2d(unit), -1.0, 1.0)
        if self._objective is not None:
            returns = np.asarray(self._objective(unit), dtype=float)
        else:
            returns, _ = evaluate_sequences(self.task, unit * self.task.accel_max)
        self.evaluations += unit.shape[0]
        returns = np.where(np.isfinite(returns), returns, -math.inf)
        i = int(np.argmax(returns))
        if returns[i] > self.restart_value:
            self.restart_value = float(returns[i])
            self.restart_commands = unit[i].copy()
        if returns[i] > self.best_value:
            self.best_value = float(returns[i])
            self.best_commands = unit[i].copy()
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
    # cmaes (0.45 s: it imports scipy.stats) only when the CMA-ES restart runs (cma_evaluations > 0):
    # a stored trajectory optimum, and a search with that restart off, never need it.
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


def _de_bang_bang(evaluate: _Counter, steps: int, seed: int, budget: int, switches: int) -> np.ndarray:
    """DE over the bang-bang parameters within ``budget`` rollouts; returns the best parameters."""
    # scipy.optimize (0.5 s) only when the bang-bang search runs: a stored optimum never needs it.
    from scipy.optimize import differential_evolution

    dim = 1 + switches
    population = DE_POPSIZE * dim
    best = {"value": -math.inf, "params": None}

    def objective(params):  # vectorised: params is (dim, n)
        unit = bang_bang_commands(params.T, steps, 1.0)
        returns = evaluate(unit)
        i = int(np.argmax(returns))
        if returns[i] > best["value"]:
            best["value"], best["params"] = float(returns[i]), params[:, i].copy()
        return -returns

    generations = budget // population - 1  # the initial population, then whole generations
    if generations < 1:  # too small a budget for DE: that many random candidates
        if budget < 1:
            return None
        rng = np.random.default_rng(seed)
        objective(np.vstack([rng.uniform(-1.0, 1.0, (1, budget)), rng.uniform(0.0, 1.0, (switches, budget))]))
        return best["params"]
    differential_evolution(objective, [(-1.0, 1.0)] + [(0.0, 1.0)] * switches, popsize=DE_POPSIZE,
                           maxiter=generations, tol=0.0, atol=0.0, seed=seed, vectorized=True,
                           updating="deferred", polish=False, init="latinhypercube")
    return best["params"]


def _compass(evaluate: _Counter, params: np.ndarray, steps: int, budget: int) -> tuple[np.ndarray, float, int]:
    """Compass search on the switching times of bang-bang ``params`` within ``budget`` rollouts;
    returns the parameters, their return and the rollouts spent."""
    params = params.copy()
    params[1:] = np.sort(np.clip(params[1:], 0.0, 1.0))
    value = float(evaluate(bang_bang_commands(params, steps, 1.0))[0])
    n = params.shape[0] - 1
    step = 0.5 / steps  # half a period
    spent = 1
    while step > 1e-7 / steps and spent + 2 * n <= budget and n > 0:
        trials = np.repeat(params[None, :], 2 * n, axis=0)
        index = np.arange(n)
        trials[index, 1 + index] += step
        trials[n + index, 1 + index] -= step
        returns = evaluate(bang_bang_commands(trials, steps, 1.0))
        spent += 2 * n
        i = int(np.argmax(returns))
        if returns[i] > value:
            value, params = float(returns[i]), trials[i].copy()
            params[1:] = np.sort(np.clip(params[1:], 0.0, 1.0))
        else:
            step *= 0.5
    return params, value, spent


def _polish_switches(evaluate: _Counter, params: np.ndarray, steps: int, budget: int) -> np.ndarray:
    """The switching times of bang-bang ``params`` polished by a compass search within ``budget``
    rollouts; returns the normalised sequence. (An iterated local search around it, kicking one
    to three switches by about 1.5 periods, found nothing more on the nominal and the stiffest
    designs in 0.9's trials: the restarts' DE budget buys more.)"""
    params, _, _ = _compass(evaluate, params, steps, budget)
    return bang_bang_commands(params, steps, 1.0)[0]


def _polish_periods(evaluate: _Counter, unit: np.ndarray, budget: int) -> np.ndarray:
    """Coordinate polish of a normalised sequence within ``budget`` rollouts (see the module)."""
    unit = np.clip(unit.copy(), -1.0, 1.0)
    steps = unit.shape[0]
    value = float(evaluate(unit)[0])
    spent = 1
    step = POLISH_STEP
    grid = True  # whether the next batch tries every period at every level too
    while True:
        # Every period at its own level plus and minus the step (and at every level of the grid).
        columns = [(unit + step)[:, None], (unit - step)[:, None]]
        if grid:
            columns.insert(0, np.repeat(POLISH_LEVELS[None, :], steps, axis=0))
        candidates = np.clip(np.concatenate(columns, axis=1), -1.0, 1.0)
        k_index, level_index = np.nonzero(candidates != unit[:, None])
        if k_index.size == 0 or spent + k_index.size > budget:
            break
        trials = np.repeat(unit[None, :], k_index.size, axis=0)
        trials[np.arange(k_index.size), k_index] = candidates[k_index, level_index]
        returns = evaluate(trials)
        spent += k_index.size
        i = int(np.argmax(returns))
        if returns[i] > value:
            value, unit = float(returns[i]), trials[i].copy()
            if step < POLISH_MIN_STEP:  # the last look found more: local steps again from there
                step, grid = POLISH_STEP, False
            continue
        if step >= POLISH_MIN_STEP:
            step *= 0.5
            grid = False  # the grid failed from here: local steps, until they are spent
        elif not grid:
            grid = True  # a last look at the whole grid from where the local steps ended
        else:
            break  # no single-period change on the grid, nor a step, gains: done
    return unit


def restarts_agree(values) -> bool:
    """Whether the AGREEING best restarts' values agree to AGREEMENT (relative to the best)."""
    if len(values) < AGREEING:
        return False
    return spread(values) <= AGREEMENT * max(abs(max(values)), 1e-300)


def _search(evaluate: _Counter, steps: int, *, restarts: int, seed: int, de_evaluations: int,
            switch_evaluations: int, period_evaluations: int, cma_evaluations: int,
            switch_counts, max_restarts: int = 0) -> tuple[np.ndarray, list[float], list[np.ndarray]]:
    """The restarts (see the module) on a counted objective; returns the best normalised sequence,
    each restart's best value and its sequence."""
    values, sequences = [], []
    r = 0
    while r < max(1, restarts) or (r < max(restarts, max_restarts) and not restarts_agree(values)):
        evaluate.new_restart()
        switches = int(switch_counts[r % len(switch_counts)])
        evaluate.search = f"restart {r + 1}: de bang-bang ({switches} switches)"
        params = _de_bang_bang(evaluate, steps, seed + r, de_evaluations, switches)
        if r == 0 and cma_evaluations > 0:
            evaluate.search = f"restart {r + 1}: cma-es ipop"
            _cma_ipop(evaluate, steps, seed, evaluate.evaluations + cma_evaluations)
        if switch_evaluations > 0 and params is not None:
            evaluate.search = f"restart {r + 1}: switching times"
            _polish_switches(evaluate, params, steps, switch_evaluations)
        if period_evaluations > 0:
            evaluate.search = f"restart {r + 1}: per-period polish"
            _polish_periods(evaluate, evaluate.restart_commands, period_evaluations)
        if evaluate.restart_commands is None:
            raise RuntimeFault("the trajectory search found no command sequence with a finite return "
                               f"(restart {r + 1}); please report it")
        values.append(evaluate.restart_value)
        sequences.append(evaluate.restart_commands.copy())
        r += 1
    best = int(np.argmax(values))
    return sequences[best], values, sequences


def find_trajectory_optimum(task, seed: int = 0, cma_evaluations: int | None = None,
                            de_evaluations: int | None = None, switches: int | None = None, *,
                            restarts: int | None = None, switch_evaluations: int | None = None,
                            period_evaluations: int | None = None,
                            max_restarts: int | None = None) -> GroundTruth:
    """The best open-loop command sequence of ``task`` (see the module); budgets in rollouts per
    restart (None: the module's defaults). ``switches`` fixes every restart's switch count;
    ``restarts`` run at least, ``max_restarts`` at most while the best do not agree."""
    restarts = RESTARTS if restarts is None else restarts
    max_restarts = MAX_RESTARTS if max_restarts is None else max_restarts
    de_evaluations = DE_EVALUATIONS if de_evaluations is None else de_evaluations
    cma_evaluations = CMA_EVALUATIONS if cma_evaluations is None else cma_evaluations
    switch_evaluations = SWITCH_EVALUATIONS if switch_evaluations is None else switch_evaluations
    period_evaluations = PERIOD_EVALUATIONS if period_evaluations is None else period_evaluations
    counts = SWITCH_COUNTS if switches is None else (int(switches),)
    start = time.perf_counter()
    evaluate = _Counter(task)
    best_unit, values, sequences = _search(
        evaluate, task.steps, restarts=restarts, seed=seed, de_evaluations=de_evaluations,
        switch_evaluations=switch_evaluations, period_evaluations=period_evaluations,
        cma_evaluations=cma_evaluations, switch_counts=counts, max_restarts=max_restarts)
    wall = time.perf_counter() - start
    commands = np.clip(best_unit, -1.0, 1.0) * task.accel_max
    rollout = task.rollout(commands)
    if rollout.episode_return != max(values):  # the batch kernel and the rollout disagree
        raise RuntimeError(f"the trajectory optimum's return {max(values)!r} does not "
                           f"replay ({rollout.episode_return!r}); please report it")
    heights = evaluate_sequences(task, np.array(sequences) * task.accel_max)[1][:, 0]
    return trajectory(task, commands, float(max(values)), rollout.outcomes["max_height"],
                      f"{METHOD} ({len(values)}; best: {evaluate.best_by})", evaluate.evaluations,
                      wall, tuple(float(v) for v in values), tuple(float(h) for h in heights))


def best_stored_rollout(task, store) -> GroundTruth | None:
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
    return trajectory(task, commands, float(returns[best]), float(rows[best][0]),
                      f"stored rollout of {name} seed {seed}", len(full), 0.0)


# -- core.truth.stored_or_found's hooks (core.truth.Searches) ------------------------------------

def lookup(task) -> dict:
    return dict(kind="trajectory", config_hash=task.config_hash, steps=task.steps)


def reusable(task, stored: GroundTruth) -> bool:
    """A stored optimum is reused if this search found it."""
    return stored.current


def search(task, **search) -> GroundTruth:
    return find_trajectory_optimum(task, **search)


def settle(task, store, stored: GroundTruth | None, fresh: GroundTruth) -> tuple[GroundTruth, str]:
    """Offer a search's trajectory optimum against the stored one: "stored" (none was), "replaced"
    (the search, or a stored controller's rollout, beat the stored one, or an older search found
    it) or "kept" (neither beat it, another pogo stored one meanwhile, or an older search's
    commands judged again today beat this search: stored again under its name). A search also
    weighs every stored controller rollout of the task, and keeps the best."""
    rollout = best_stored_rollout(task, store)
    if rollout is not None and rollout.value > fresh.value:
        fresh = trajectory(task, rollout.commands, rollout.value, rollout.height, f"{METHOD} (best: {rollout.method})",
                           fresh.evaluations + rollout.evaluations, fresh.wall_s, fresh.restart_values,
                           fresh.restart_heights)

    def rejudged(stored: GroundTruth) -> GroundTruth | None:
        # Found by an older search, and perhaps simulated with older physics (0.9 meets grazing
        # contacts): its commands judged again today, under this search's name, so that the
        # next `pogo optimum` reuses whichever of them and this search is better.
        returns, rows = evaluate_sequences(task, stored.commands[None, :])
        if not math.isfinite(returns[0]):
            return None
        return trajectory(task, stored.commands, float(returns[0]), float(rows[0][0]),
                          f"{METHOD} (best: the stored {stored.method})"[:100], fresh.evaluations,
                          fresh.wall_s, fresh.restart_values, fresh.restart_heights)

    return ground.offer(store, stored, fresh, lookup(task), rejudged=rejudged)


@dataclass(frozen=True)
class ControlGroundTruth:
    """A control task's trajectory optimum beside the paper's stutter command on the same task."""

    optimum: GroundTruth
    status: str
    stutter_value: float  # the stutter's return under the task's reward
    stutter_height: float  # m
    end_velocity: float = math.nan  # m/s: the optimum's rod at the horizon's end
    ballistic_apex: float = math.nan  # m: the apex of the flight it ends in (its max height if none)
    rising_at_end: bool = False

    @property
    def gain(self) -> float:
        """How much higher the free trajectory jumps than the stutter (a fraction: 1.0 is +100 %)."""
        return self.optimum.height / self.stutter_height - 1.0 if self.stutter_height > 0.0 else math.nan


def ground_truth(cfg, store, *, refresh: bool = False) -> ControlGroundTruth:
    """`pogo optimum task=control`: the stored or found trajectory optimum of a validated config's
    control task, with the stutter command (the config's ``command``) on the same task."""
    task = ControlTask.from_config(cfg)
    found, status = ground.stored_or_found(task, store, refresh=refresh)
    stutter = task.stutter_rollout(CommandParams(**cfg.command.model_dump()))
    end = task.rollout(found.commands)
    return ControlGroundTruth(found, status, stutter.episode_return, stutter.outcomes["max_height"],
                              end.end_velocity, end.apex(task.model.gravity), end.rising_at_end)
