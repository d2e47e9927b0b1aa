"""One ground truth: the record of what no learner can beat on a problem, and how it is kept.

Every task's ground truth is a :class:`GroundTruth` of one ``kind``:

- ``optimum``: the best design of the design task (one reward; tasks.design.truth);
- ``front``: the reference Pareto front of the design task (several objectives; tasks.design.front);
- ``trajectory``: the best open-loop command sequence of the control task (tasks.control.truth);
- ``joint``: the best design with its best open-loop trajectory (co-design; tasks.codesign.truth).

It is stored under its problem's identity hash (``config_hash``, core.identity), one per problem,
by ``Store.write_truth`` and read back by ``Store.find_truth``. :func:`stored_or_found` is the one
way to get it: the stored one, or the task's search run, offered against the stored one, kept if
better. Each task kind's truth module (``TaskKind.truth``) says how: :class:`Searches`.

The status words (:data:`STATUSES`) mean the same for every kind.
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any, Callable, Protocol, Sequence

import numpy as np

from pogo_cli.core import pareto
from pogo_cli.errors import RuntimeFault

KINDS = ("optimum", "front", "trajectory", "joint")

#: What :func:`stored_or_found` says happened; one meaning per word, whatever the kind.
STATUSES = {
    "reused": "the stored truth, as it is: no search ran",
    "stored": "none was stored: a search ran and its result is stored now",
    "replaced": "a search ran and its result (or a candidate it weighed: a stored controller's or "
                "co-design run's rollout) replaced the stored truth, which it beat or which an older "
                "search found",
    "kept": "a search ran (or a candidate was offered) and the stored truth stands: as good or better, "
            "judged again today where an older search found it, or stored by another pogo meanwhile",
    "refreshed": "the stored design optimum no longer simulates to its stored value (older physics): "
                 "replaced by the better of a new search and its own design's value today",
}

#: The method of this release's search of each kind (its truth module's ``METHOD``): a stored
#: truth another method found is not :attr:`GroundTruth.current` (None: any method is).
METHODS: dict[str, str | None] = {
    "optimum": "differential_evolution+nelder-mead x4",
    "front": None,
    "trajectory": "de bang-bang + polish, restarts",
    "joint": "de design x de bang-bang + polish, restarts",
}

#: The best restarts whose spread is a trajectory search's uncertainty (control.truth).
AGREEING = 3


def spread(values) -> float:
    """The spread of the AGREEING best of ``values`` (restarts' best returns): best minus the
    AGREEING-th best; NaN with fewer than two."""
    if len(values) < 2:
        return math.nan
    ranked = sorted(values, reverse=True)[:AGREEING]
    return float(ranked[0] - ranked[-1])


def _range(values) -> float:
    return float(max(values) - min(values)) if len(values) > 1 else math.nan


def _larger(a: float, b: float) -> float:
    """The larger of two spreads, either of which may be unknown (NaN)."""
    known = [v for v in (a, b) if math.isfinite(v)]
    return max(known) if known else math.nan


@dataclass(frozen=True)
class Front:
    """A reference front's points: ``designs`` (n x d, the variables' units, named ``names``) and
    their ``objectives`` (n x m, named ``objective_names``), sorted by the first objective; the
    objectives' ``directions`` and the ``reference`` point its hypervolume is measured against."""

    names: tuple[str, ...]
    objective_names: tuple[str, ...]
    directions: tuple[str, ...]
    reference: tuple[float, ...]
    designs: np.ndarray
    objectives: np.ndarray

    @cached_property
    def hypervolume(self) -> float:
        """Hypervolume against ``reference`` (the objectives' units multiplied); computed once
        (in 3-D and more it can take a minute for a large front)."""
        return pareto.hypervolume(self.objectives, np.asarray(self.reference), self.directions)

    @property
    def size(self) -> int:
        return int(self.objectives.shape[0])


@dataclass(frozen=True)
class GroundTruth:
    """A problem's ground truth (module docstring), one record for every kind.

    ``config_hash`` and ``identity``: what it is stored under and depends on; ``space`` and
    ``reward``: how the stored row names its problem. ``design``: the variables' values (their
    units, in the problem's order; for a trajectory the model's design; None for a front);
    ``commands``: m/s^2 per control period (trajectory, joint); ``front``: its points (front).
    ``value``: the reward's value (a front: its hypervolume); ``height``: max height (m; a front:
    its best first objective). ``method``, ``evaluations`` (designs or rollouts) and ``wall_s``:
    how it was found. ``restart_values``/``restart_heights``: the search's independent restarts'
    best returns and max heights (m) (a joint optimum's: its outer restarts'), and for a joint
    optimum ``trajectory_values``/``trajectory_heights``: its design's trajectory restarts'; empty
    for a candidate no search produced.
    """

    kind: str
    config_hash: str
    identity: dict[str, Any]
    space: str
    reward: str
    value: float
    height: float
    method: str
    evaluations: int
    wall_s: float
    design: dict[str, float] | None = None
    commands: np.ndarray | None = None
    front: Front | None = None
    restart_values: tuple[float, ...] = field(default=())
    restart_heights: tuple[float, ...] = field(default=())
    trajectory_values: tuple[float, ...] = field(default=())
    trajectory_heights: tuple[float, ...] = field(default=())

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"a ground truth's kind is one of {KINDS}, not {self.kind!r}")

    # -- the design -----------------------------------------------------------

    def ordered(self, names: Sequence[str]) -> "GroundTruth":
        """The same truth with its design in the order of ``names`` (the space's variables).

        A stored design lacking one of them is not this space's optimum: a RuntimeFault.
        """
        design = self.design or {}
        missing = [n for n in names if n not in design]
        if missing or len(names) != len(design):
            raise RuntimeFault(f"the stored optimum's design has variables {sorted(design)}, "
                               f"not the space's {list(names)}; run `pogo optimum --refresh`")
        return replace(self, design={n: float(design[n]) for n in names})

    def values(self, names: Sequence[str]) -> list[float]:
        """The design's values in the order of ``names`` (read by name, never by position)."""
        return list(self.ordered(names).design.values())

    @property
    def vector(self) -> np.ndarray:
        """The design's values (d,), in its order (the problem's variables')."""
        return np.array(list((self.design or {}).values()), dtype=float)

    def bounded_by(self, problem) -> list[str]:
        """The space bounds the design sits on (empty: an interior optimum); ``problem``: a
        co-design problem (``bounds_hit``)."""
        return problem.bounds_hit(self.values(problem.names))

    # -- how sure it is -------------------------------------------------------

    @property
    def uncertainty(self) -> float:
        """The spread (the reward's unit) its search cannot resolve; a regret below it is at the
        optimum as far as the search can tell. A trajectory: the AGREEING best restarts' spread.
        A joint optimum: the larger of the outer restarts' range and the spread of its design's
        best trajectory restarts. NaN where unknown (fewer than two restarts; other kinds)."""
        if self.kind == "joint":
            return _larger(_range(self.restart_values), spread(self.trajectory_values))
        return spread(self.restart_values) if self.kind == "trajectory" else math.nan

    @property
    def height_uncertainty(self) -> float:
        """The same spreads in max height (m)."""
        if self.kind == "joint":
            order = np.argsort(self.trajectory_values)[::-1][:AGREEING]
            heights = np.asarray(self.trajectory_heights)[order] if len(self.trajectory_heights) > 1 else ()
            inner = float(np.max(heights) - np.min(heights)) if len(heights) > 1 else math.nan
            return _larger(_range(self.restart_heights), inner)
        if self.kind != "trajectory" or len(self.restart_values) < 2:
            return math.nan
        order = np.argsort(self.restart_values)[::-1][:AGREEING]
        heights = np.asarray(self.restart_heights)[order]
        return float(heights.max() - heights.min())

    @property
    def agreeing(self) -> int:
        """How many restarts came within the uncertainty of the best."""
        if not self.restart_values:
            return 0
        best = max(self.restart_values)
        within = self.uncertainty if len(self.restart_values) > 1 else 0.0
        return int(sum(best - v <= within for v in self.restart_values))

    @property
    def current(self) -> bool:
        """Whether this release's search of its kind found it (:data:`METHODS`), not an older one."""
        method = METHODS[self.kind]
        return method is None or self.method.startswith(method)


class Searches(Protocol):
    """What a task kind's truth module (``TaskKind.truth``) offers :func:`stored_or_found`."""

    def lookup(self, task) -> dict[str, Any]:
        """``Store.find_truth``'s arguments for the task's stored truth (kind, config_hash, ...)."""

    def reusable(self, task, stored: GroundTruth) -> bool:
        """Whether a stored truth is reused as it is (no search)."""

    def search(self, task, **search) -> GroundTruth:
        """The task's search (``search``: its budgets)."""

    def settle(self, task, store, stored: GroundTruth | None, fresh: GroundTruth) -> tuple[GroundTruth, str]:
        """Offer a search's result against the stored truth (None: none), store the better; the
        truth that stands and its status (:data:`STATUSES`)."""


def offer(store, stored: GroundTruth | None, fresh: GroundTruth, lookup: dict[str, Any], *,
          rejudged: Callable[[GroundTruth], GroundTruth | None] = lambda stored: None,
          score: Callable[[GroundTruth], float] = lambda truth: truth.value) -> tuple[GroundTruth, str]:
    """Offer a search's truth ``fresh`` against the ``stored`` one (None: none), store the better;
    the truth that stands and its status (:data:`STATUSES`).

    None stored: "stored", or "kept" if another pogo stored one meanwhile (``lookup``: the
    ``Store.find_truth`` arguments that read it). One an older search found (not ``current``):
    ``rejudged(stored)`` is it judged again today under this search's name (None: it no longer
    simulates), kept if it beats ``fresh``, else ``fresh`` replaces it. Otherwise ``fresh``
    replaces it only if its ``score`` is higher (the value; a front's hypervolume).
    """
    if stored is None:
        return (fresh, "stored") if store.write_truth(fresh) else (store.find_truth(**lookup), "kept")
    if not stored.current:
        again = rejudged(stored)
        if again is not None and again.value > fresh.value:
            store.write_truth(again, replace=True)
            return again, "kept"
        store.write_truth(fresh, replace=True)
        return fresh, "replaced"
    if score(fresh) > score(stored):
        store.write_truth(fresh, replace=True)
        return fresh, "replaced"
    return stored, "kept"


def searches_of(task) -> Searches:
    """The truth module of a task's kind (``TaskKind.truth``), imported by name."""
    return importlib.import_module(task.kind.truth)


def stored_or_found(task, store, *, refresh: bool = False, searches: Searches | None = None,
                    **search) -> tuple[GroundTruth, str]:
    """The ground truth of ``task`` and what happened (:data:`STATUSES`).

    The stored truth of the task's ``config_hash`` (``store``: anything with ``find_truth`` and
    ``write_truth``) is reused if there is one, ``refresh`` is not asked and its kind's truth
    module takes it as it is; else that module's search runs (``search``: its budgets) and is
    offered against it. ``searches``: that module (default: the task kind's ``truth``).
    """
    searches = searches_of(task) if searches is None else searches
    stored = store.find_truth(**searches.lookup(task))
    if stored is not None and not refresh and searches.reusable(task, stored):
        return stored, "reused"
    return searches.settle(task, store, stored, searches.search(task, **search))
