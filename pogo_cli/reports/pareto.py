"""Multi-objective learners against a reference front, per experiment (pure pandas/numpy).

Input: each seed's objective values in evaluation order (one column per
objective, in the objectives' units) and the stored reference front of the
experiment's (space, model, command, reward). The indicators are those of
:mod:`pogo_cli.core.pareto`: hypervolume against the reward's reference point, its
regret relative to the reference front's hypervolume, and IGD+ (each
objective divided by the reference front's range). Unlike a single optimum,
a reference front is an approximation: a learner may beat it, which shows as
a negative regret (reported as is; ``beaten`` says which seeds did).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from pogo_cli.core import pareto

#: Relative hypervolume regret drawn for a seed at (or past) the reference front: log axes cannot show <= 0.
REGRET_FLOOR = 1e-9
#: Log-spaced evaluation counts at which the regret figure evaluates each seed's hypervolume.
CHECKPOINTS = 60
#: A relative regret below -this is a seed beating the reference front, not round-off.
NEGATIVE_TOLERANCE = 1e-9

PARETO_COLUMNS = ["experiment", "space", "reward", "agent", "seeds", "evaluations", "reference_point",
                  "reference_hypervolume", "hypervolume_median", "relative_regret_median",
                  "relative_regret_q25", "relative_regret_q75", "igd_plus_median", "front_points_median",
                  "s_per_seed"]


@dataclass(frozen=True)
class ParetoSeed:
    """One seed: its evaluations' objective values (n x m, evaluation order; NaN rows are failed
    evaluations) and its wall time (s; None where not recorded)."""

    seed: int
    points: np.ndarray
    wall_s: float | None


@dataclass(frozen=True)
class ParetoExperiment:
    """One multi-objective experiment's seeds and the reference front they are judged against.

    ``objective_names``, ``directions``, ``units`` and ``reference`` (the hypervolume's reference
    point) have one entry per objective; ``front`` is the reference front's objectives (k x m).
    """

    experiment_id: int
    name: str
    agent: str
    space: str
    reward: str
    objective_names: tuple[str, ...]
    directions: tuple[str, ...]
    units: tuple[str, ...]
    reference: tuple[float, ...]
    front: np.ndarray
    seeds: tuple[ParetoSeed, ...]

    @property
    def budget(self) -> int:
        """Evaluations per seed (the longest seed's, should they differ)."""
        return max(len(s.points) for s in self.seeds)

    @property
    def reference_hypervolume(self) -> float:
        return pareto.hypervolume(self.front, np.asarray(self.reference), self.directions)


def reference_text(names, reference, units) -> str:
    """``height 0 m, energy 0.5 J``: the reference point, objective by objective."""
    return ", ".join(f"{n} {v:g}" + (f" {u}" if u not in ("", "-", None) else "")
                     for n, v, u in zip(names, reference, units))


def seed_metrics(exp: ParetoExperiment) -> list[pareto.FrontMetrics]:
    """:func:`pareto.front_metrics` of each seed's evaluations against the reference front."""
    reference = np.asarray(exp.reference)
    return [pareto.front_metrics(s.points, exp.front, reference, exp.directions) for s in exp.seeds]


def beaten(exp: ParetoExperiment) -> list[int]:
    """The seeds whose hypervolume exceeds the reference front's (the front is not the true one)."""
    return [s.seed for s, m in zip(exp.seeds, seed_metrics(exp))
            if m.relative_hypervolume_regret < -NEGATIVE_TOLERANCE]


def _median(values) -> float | None:
    values = [v for v in values if v is not None and not np.isnan(v)]
    return float(np.median(values)) if values else None


def pareto_row(exp: ParetoExperiment) -> dict:
    """The ``--table pareto`` row of one experiment (see :data:`PARETO_COLUMNS`)."""
    found = seed_metrics(exp)
    relative = [m.relative_hypervolume_regret for m in found if not np.isnan(m.relative_hypervolume_regret)]
    q25, q50, q75 = (float(q) for q in np.percentile(relative, [25, 50, 75])) if relative else (None,) * 3
    walls = [s.wall_s for s in exp.seeds if s.wall_s is not None]
    return {"experiment": exp.name, "space": exp.space, "reward": exp.reward, "agent": exp.agent,
            "seeds": len(exp.seeds), "evaluations": exp.budget,
            "reference_point": reference_text(exp.objective_names, exp.reference, exp.units),
            "reference_hypervolume": exp.reference_hypervolume,
            "hypervolume_median": _median([m.hypervolume for m in found]),
            "relative_regret_median": q50, "relative_regret_q25": q25, "relative_regret_q75": q75,
            # No valid evaluation at all has IGD+ inf: the median stays inf (rendered blank).
            "igd_plus_median": float(np.median([m.igd_plus for m in found])),
            "front_points_median": float(np.median([m.points for m in found])),
            # The median: one seed slowed by a busy machine should not move it.
            "s_per_seed": float(np.median(walls)) if walls else None}


def pareto_table(experiments: list[ParetoExperiment]) -> pd.DataFrame:
    """One row per experiment, in the order given."""
    return pd.DataFrame([pareto_row(e) for e in experiments], columns=PARETO_COLUMNS)


def checkpoints(n: int, count: int = CHECKPOINTS) -> np.ndarray:
    """About ``count`` log-spaced evaluation counts from 1 to ``n`` (both included, no repeats)."""
    return np.unique(np.geomspace(1, n, count).round().astype(int))


def regret_bands(exp: ParetoExperiment, count: int = CHECKPOINTS) -> pd.DataFrame:
    """Per checkpoint (evaluations): 25/50/75 % quantiles over seeds of the relative hypervolume
    regret (HV(reference front) - HV(first n evaluations)) / HV(reference front).

    Checkpoints stop at the shortest seed's budget; values below :data:`REGRET_FLOOR` (a seed
    at or past the reference front) are drawn at the floor.
    """
    n = min(len(s.points) for s in exp.seeds)
    grid = checkpoints(n, count)
    reference = np.asarray(exp.reference)
    attainable = exp.reference_hypervolume
    traces = np.array([(attainable - pareto.hypervolume_history(s.points[:n], reference, exp.directions, grid))
                       / attainable for s in exp.seeds])
    q25, q50, q75 = np.percentile(np.maximum(traces, REGRET_FLOOR), [25, 50, 75], axis=0)
    return pd.DataFrame({"evaluations": grid, "q25": q25, "median": q50, "q75": q75})


def front_of(points: np.ndarray, directions) -> np.ndarray:
    """The non-dominated rows of ``points`` (NaN rows dropped), sorted by the first objective."""
    points = np.asarray(points, dtype=float).reshape(-1, len(directions))
    front = points[pareto.non_dominated(points, directions)]
    return front[np.argsort(front[:, 0], kind="stable")]


def seed_fronts(exp: ParetoExperiment) -> list[np.ndarray]:
    """Each seed's non-dominated set, sorted by the first objective."""
    return [front_of(s.points, exp.directions) for s in exp.seeds]


def combined_front(exp: ParetoExperiment) -> np.ndarray:
    """The non-dominated set of all seeds' evaluations together, sorted by the first objective."""
    return front_of(np.vstack([s.points for s in exp.seeds]), exp.directions)
