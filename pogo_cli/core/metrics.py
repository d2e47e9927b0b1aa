"""Learner metrics against a ground truth: pure numpy, no I/O (issue 9's definitions).

Conventions (Ax's benchmark traces, COCO's runtimes), for a reward to maximise:

* best-so-far after n evaluations: the best value among the first n;
* simple regret after n: optimum - best-so-far (the "oracle trace");
* inference regret: optimum - the value of the design the learner recommends;
* relative regret: regret / |optimum|;
* evaluations to a target: the first n whose simple regret is <= tol * |optimum|
  (None if the budget ends first);
* aRT (COCO's average runtime): evaluations spent by all seeds (a seed that
  never reaches the target spends its whole budget) / seeds that reached it.

Negative regret means a design beat the stored optimum: the ground truth is
wrong, and :class:`GroundTruthError` says so rather than reporting it.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from pogo_cli.errors import RuntimeFault

#: Regret below -this * |optimum| is a wrong ground truth, not round-off.
NEGATIVE_TOLERANCE = 1e-9


class GroundTruthError(RuntimeFault):
    """A learner beat the stored optimum: the ground truth is wrong."""


def best_so_far(values: Sequence[float]) -> np.ndarray:
    """Cumulative maximum of a seed's evaluation values, in evaluation order."""
    values = np.asarray(values, dtype=float)
    if values.ndim != 1 or values.size == 0:
        raise ValueError("values: one value per evaluation, at least one")
    return np.maximum.accumulate(values)


def _checked(regret: np.ndarray, optimum: float) -> np.ndarray:
    floor = -NEGATIVE_TOLERANCE * max(abs(optimum), 1e-300)
    if np.any(regret < floor):
        worst = float(regret.min())
        raise GroundTruthError(f"a design scored {optimum - worst!r}, above the stored optimum "
                               f"{optimum!r}: the ground truth is wrong (recompute it: `pogo optimum --refresh` "
                               "with the experiment's space and reward)")
    return np.maximum(regret, 0.0)


def simple_regret(values: Sequence[float], optimum: float) -> np.ndarray:
    """optimum - best-so-far after each evaluation (reward units); never negative."""
    return _checked(optimum - best_so_far(values), optimum)


def inference_regret(recommended_value: float, optimum: float) -> float:
    """optimum - the value of the recommended design (reward units); never negative."""
    return float(_checked(np.array([optimum - float(recommended_value)]), optimum)[0])


def relative(regret, optimum: float):
    """Regret relative to the optimum's magnitude; NaN (undefined) where the optimum is 0."""
    regret = np.asarray(regret, dtype=float)
    if optimum == 0.0:  # e.g. the efficiency of a command that moves nothing
        return np.full_like(regret, np.nan)
    return regret / abs(optimum)


def regret_at(values: Sequence[float], optimum: float, evaluations: Sequence[int]) -> list[float | None]:
    """Simple regret after each of these evaluation counts (None past the seed's budget)."""
    trace = simple_regret(values, optimum)
    return [float(trace[n - 1]) if 1 <= n <= trace.size else None for n in evaluations]


def evaluations_to_target(values: Sequence[float], optimum: float, tolerance: float) -> int | None:
    """First evaluation count whose simple regret is <= tolerance * |optimum|; None if never."""
    trace = simple_regret(values, optimum)
    reached = np.flatnonzero(trace <= tolerance * abs(optimum))
    return int(reached[0]) + 1 if reached.size else None


def average_runtime(runtimes: Sequence[int | None], budgets: Sequence[int]) -> float:
    """COCO's aRT: (sum of runtimes of successes + budgets of failures) / successes; inf if none."""
    if len(runtimes) != len(budgets):
        raise ValueError("one budget per seed")
    spent = sum(b if r is None else r for r, b in zip(runtimes, budgets))
    successes = sum(r is not None for r in runtimes)
    return float(spent) / successes if successes else float("inf")


def runtime_ecdf(runtimes: Sequence[int | None], grid: Sequence[int]) -> np.ndarray:
    """Fraction of (seed, target) runs that reached their target within each evaluation count."""
    reached = np.array([r for r in runtimes if r is not None], dtype=float)
    total = len(runtimes)
    return np.array([(reached <= n).sum() / total if total else 0.0 for n in grid])
