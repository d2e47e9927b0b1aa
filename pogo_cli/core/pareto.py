"""Pareto fronts and their quality indicators: pure numpy, no I/O.

Conventions shared by every function:

* ``points`` is an (n, m) array of objective values, each in its objective's
  own units (metres, joules, ...), one row per evaluated design;
* ``directions`` is a sequence of m strings, "maximize" or "minimize";
* a reference point (for hypervolume) is in the same units: for a maximised
  objective it is a LOWER bound (e.g. a height of 0 m), for a minimised one
  an UPPER bound (e.g. an energy budget in J);
* a row with a NaN is a failed evaluation: it is never on a front and adds
  no volume.

Internally everything is turned into minimisation by negating the maximised
columns, so the algorithms need only one sense of "better".

Definitions: a dominates b if a is no worse in every objective and strictly
better in at least one. Hypervolume is the Lebesgue measure of the region
dominated by the points and bounded by the reference point (Zitzler & Thiele
1998). IGD+ is Ishibuchi et al. (2015)'s inverted generational distance
plus, which unlike IGD is weakly Pareto compliant.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

MAXIMIZE = "maximize"
MINIMIZE = "minimize"

# Bounds the (reference points x approximation points x objectives) array IGD+
# builds at once, so a 50,000-point front costs tens of MB, not gigabytes.
_IGD_CHUNK_ELEMENTS = 4_000_000


def _minimisation_signs(directions: Sequence[str]) -> np.ndarray:
    if isinstance(directions, str):
        # A bare string would otherwise be read as one direction per letter.
        raise ValueError(f"directions: a sequence of {MAXIMIZE!r}/{MINIMIZE!r}, got the string {directions!r}")
    signs = []
    for direction in directions:
        if direction == MAXIMIZE:
            signs.append(-1.0)
        elif direction == MINIMIZE:
            signs.append(1.0)
        else:
            raise ValueError(f"directions: each {MAXIMIZE!r} or {MINIMIZE!r}, got {direction!r}")
    if not signs:
        raise ValueError("directions: at least one objective")
    return np.asarray(signs)


def _as_minimisation(points, signs: np.ndarray, name: str = "points") -> np.ndarray:
    """(n, m) float copy of ``points`` with the maximised columns negated."""
    array = np.asarray(points, dtype=float)
    objectives = signs.size
    if array.size == 0:
        # An empty list has shape (0,); give it the objectives' width.
        array = array.reshape(0, objectives)
    if array.ndim != 2 or array.shape[1] != objectives:
        raise ValueError(f"{name}: an (n, {objectives}) array, one column per direction; got shape {array.shape}")
    return array * signs


def _reference_as_minimisation(reference, signs: np.ndarray) -> np.ndarray:
    array = np.asarray(reference, dtype=float)
    if array.shape != signs.shape:
        raise ValueError(f"reference: {signs.size} values, one per objective; got shape {array.shape}")
    if np.isnan(array).any():
        raise ValueError("reference: no NaN")
    return array * signs


def _non_dominated_minimisation(losses: np.ndarray) -> np.ndarray:
    """Mask of the rows of ``losses`` (all minimised) that no other row dominates."""
    count, objectives = losses.shape
    mask = np.zeros(count, dtype=bool)
    valid = np.flatnonzero(~np.isnan(losses).any(axis=1))
    if valid.size == 0:
        return mask
    candidates = losses[valid]
    # Lexicographic order with the row index as the last key: any row that
    # weakly dominates another (or duplicates it and comes first in the
    # input) is then placed before it, so each row need only be compared with
    # the rows already kept.
    keys = [valid] + [candidates[:, column] for column in range(objectives - 1, -1, -1)]
    order = np.lexsort(keys)
    ordered = candidates[order]
    if objectives == 1:
        keep = np.zeros(order.size, dtype=bool)
        keep[0] = True
    elif objectives == 2:
        # Sorted by the first objective, a row is on the front exactly when
        # its second objective beats every row before it; ties (equal second
        # objective) lose, which also drops later duplicates.
        second = ordered[:, 1]
        best_before = np.empty_like(second)
        best_before[0] = np.inf
        np.minimum.accumulate(second[:-1], out=best_before[1:])
        keep = second < best_before
        # The first row is never beaten, even if its value is +inf.
        keep[0] = True
    else:
        keep = np.zeros(order.size, dtype=bool)
        front = np.empty_like(ordered)
        front_size = 0
        for position, row in enumerate(ordered):
            # The kept rows all come earlier, so "<= in every objective" means
            # dominates or duplicates; comparing with the kept rows only is
            # enough because domination is transitive.
            if front_size and (front[:front_size] <= row).all(axis=1).any():
                continue
            front[front_size] = row
            front_size += 1
            keep[position] = True
    mask[valid[order[keep]]] = True
    return mask


def non_dominated(points, directions: Sequence[str]) -> np.ndarray:
    """Mask (n,) of the points no other point dominates: the Pareto front.

    ``points`` is (n, m), in the objectives' units. Of exact duplicates only
    the first occurrence is marked, so the front has no repeated points; rows
    with a NaN are never marked. O(n log n) for two objectives; for more, a
    sort plus a comparison of each point with the front found so far.
    """
    signs = _minimisation_signs(directions)
    return _non_dominated_minimisation(_as_minimisation(points, signs))


def _hypervolume_minimisation(losses: np.ndarray, reference: np.ndarray) -> float:
    """Hypervolume of ``losses`` (all minimised, NaN rows allowed) up to ``reference``."""
    # Only a point strictly better than the reference in every objective
    # spans a box of non-zero volume; the rest (NaN rows included, as NaN
    # comparisons are False) add nothing.
    inside = losses[(losses < reference).all(axis=1)]
    if inside.shape[0] == 0:
        return 0.0
    front = inside[_non_dominated_minimisation(inside)]
    if not np.isfinite(front).all() or not np.isfinite(reference).all():
        # An unbounded box (an infinite reference bound or a point at -inf in
        # some objective) has infinite volume.
        return float("inf")
    objectives = front.shape[1]
    if objectives == 1:
        return float(reference[0] - front[:, 0].min())
    if objectives == 2:
        # The front sorted by the first objective has a strictly decreasing
        # second objective: its region is a staircase of vertical slabs,
        # each from one point's first objective to the next one's (the last
        # to the reference), with the height of that point's box.
        order = np.argsort(front[:, 0])
        first, second = front[order, 0], front[order, 1]
        widths = np.append(first[1:], reference[0]) - first
        heights = reference[1] - second
        return float(widths @ heights)
    # optuna (0.15 s) only for three or more objectives: reports and `pogo run` import this module.
    from optuna._hypervolume import compute_hypervolume

    return float(compute_hypervolume(front, reference, assume_pareto=False))


def hypervolume(points, reference, directions: Sequence[str]) -> float:
    """Volume dominated by ``points`` and bounded by ``reference``.

    ``points`` is (n, m) and ``reference`` has m values, both in the
    objectives' units; the result is in the product of those units (m * J for
    a height and an energy). For a maximised objective the reference is a
    lower bound, for a minimised one an upper bound. Points that do not
    strictly dominate the reference contribute nothing; no points give 0.0.
    Exact: an O(n log n) sweep for two objectives, Optuna's WFG / 3-D
    algorithms for more.
    """
    signs = _minimisation_signs(directions)
    return _hypervolume_minimisation(_as_minimisation(points, signs), _reference_as_minimisation(reference, signs))


def hypervolume_history(points, reference, directions: Sequence[str], checkpoints) -> np.ndarray:
    """Hypervolume of the first c points for each checkpoint count c.

    ``points`` is (n, m) in evaluation order and ``reference`` has m values,
    both in the objectives' units; ``checkpoints`` is a non-decreasing array
    of integer counts in 1..n. Returns one hypervolume per checkpoint, in the
    product of the objectives' units, equal to :func:`hypervolume` of the
    prefix. Only the front of the points seen so far is carried from one
    checkpoint to the next, so the cost grows with the front, not with n.
    """
    signs = _minimisation_signs(directions)
    losses = _as_minimisation(points, signs)
    bound = _reference_as_minimisation(reference, signs)
    counts = np.asarray(checkpoints)
    if counts.ndim != 1 or (counts.size and not np.issubdtype(counts.dtype, np.integer)):
        raise ValueError("checkpoints: a 1-D array of integer evaluation counts")
    if counts.size and (counts[0] < 1 or counts[-1] > losses.shape[0] or (np.diff(counts) < 0).any()):
        raise ValueError(f"checkpoints: non-decreasing counts in 1..{losses.shape[0]}")
    history = np.empty(counts.size, dtype=float)
    front = losses[:0]
    seen = 0
    for index, count in enumerate(counts):
        arrivals = losses[seen:count]
        # Points outside the reference box never add volume, so they need
        # not join the carried front.
        arrivals = arrivals[(arrivals < bound).all(axis=1)]
        if arrivals.shape[0]:
            merged = np.concatenate([front, arrivals])
            front = merged[_non_dominated_minimisation(merged)]
        seen = count
        history[index] = _hypervolume_minimisation(front, bound)
    return history


def _igd_plus_minimisation(approximation: np.ndarray, reference_front: np.ndarray) -> float:
    approximation = approximation[~np.isnan(approximation).any(axis=1)]
    if approximation.shape[0] == 0:
        return float("inf")
    nearest = np.empty(reference_front.shape[0])
    chunk = max(1, _IGD_CHUNK_ELEMENTS // approximation.size)
    for start in range(0, reference_front.shape[0], chunk):
        targets = reference_front[start:start + chunk]
        # Only the objectives in which an approximation point is worse than
        # the target count: being better is not a distance (that is the "+").
        shortfall = np.maximum(approximation[np.newaxis, :, :] - targets[:, np.newaxis, :], 0.0)
        nearest[start:start + chunk] = np.sqrt((shortfall**2).sum(axis=2)).min(axis=1)
    return float(nearest.mean())


def igd_plus(points, reference_front, directions: Sequence[str], scale=None) -> float:
    """IGD+ of ``points`` against ``reference_front`` (Ishibuchi et al. 2015).

    The mean, over the reference-front points z, of the distance from z to
    the nearest point a, where only the objectives in which a is worse than z
    count: sqrt(sum_i max(a_i - z_i, 0)^2) in minimisation form. ``points``
    and ``reference_front`` are (n, m) and (k, m) in the objectives' units;
    ``scale`` (m positive values in the same units, e.g. the reference
    front's range) divides each objective first so that metres and joules are
    comparable; without it the result is in the objectives' units. Rows of
    ``points`` with a NaN are ignored; no points give inf. 0 means every
    reference point is matched or beaten.
    """
    signs = _minimisation_signs(directions)
    approximation = _as_minimisation(points, signs)
    targets = _as_minimisation(reference_front, signs, name="reference_front")
    if targets.shape[0] == 0 or not np.isfinite(targets).all():
        raise ValueError("reference_front: at least one point, all values finite")
    if scale is not None:
        divisor = np.asarray(scale, dtype=float)
        if divisor.shape != signs.shape or not (np.isfinite(divisor) & (divisor > 0)).all():
            raise ValueError(f"scale: {signs.size} positive finite values, one per objective")
        approximation = approximation / divisor
        targets = targets / divisor
    return _igd_plus_minimisation(approximation, targets)


@dataclass(frozen=True)
class FrontMetrics:
    """How close a run's front comes to a reference front.

    ``hypervolume`` is in the product of the objectives' units;
    ``hypervolume_regret`` = HV(reference front) - ``hypervolume``, same
    units, negative when the run beat the reference front (not clipped);
    ``relative_hypervolume_regret`` is that over HV(reference front), NaN
    when the latter is 0; ``igd_plus`` is dimensionless (each objective
    divided by the reference front's range); ``points`` counts the run's
    non-dominated points.
    """

    hypervolume: float
    hypervolume_regret: float
    relative_hypervolume_regret: float
    igd_plus: float
    points: int


def front_metrics(points, reference_front, reference, directions: Sequence[str]) -> FrontMetrics:
    """Hypervolume, its regret and IGD+ of ``points`` against ``reference_front``.

    ``points`` (n, m), ``reference_front`` (k, m) and ``reference`` (m,) are
    in the objectives' units; see :class:`FrontMetrics` for the fields. IGD+
    divides each objective by the reference front's range (max - min over its
    points; 1 where that range is 0, so a degenerate objective is left
    unscaled rather than divided by zero).
    """
    signs = _minimisation_signs(directions)
    losses = _as_minimisation(points, signs)
    targets = _as_minimisation(reference_front, signs, name="reference_front")
    bound = _reference_as_minimisation(reference, signs)
    if targets.shape[0] == 0 or not np.isfinite(targets).all():
        raise ValueError("reference_front: at least one point, all values finite")
    front = losses[_non_dominated_minimisation(losses)]
    achieved = _hypervolume_minimisation(front, bound)
    attainable = _hypervolume_minimisation(targets, bound)
    regret = attainable - achieved
    relative = regret / attainable if attainable != 0 else float("nan")
    spread = np.ptp(targets, axis=0)
    spread = np.where(spread > 0, spread, 1.0)
    return FrontMetrics(
        hypervolume=achieved,
        hypervolume_regret=regret,
        relative_hypervolume_regret=relative,
        igd_plus=_igd_plus_minimisation(front / spread, targets / spread),
        points=int(front.shape[0]),
    )
