"""Learners on an equal budget: regret against the ground truth, per experiment (pure pandas/numpy).

Input: each seed's rewards in evaluation order and its recommendation's
reward, plus the stored optimum of the experiment's (space, model, command,
reward). Definitions are those of :mod:`pogo_cli.core.metrics` (Ax's traces,
COCO's aRT); a regret below zero raises :class:`~pogo_cli.core.metrics.GroundTruthError`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from pogo_cli.core import metrics

#: Relative regrets a seed must reach (1 %, 0.1 %, 0.01 % of the optimum).
TARGETS = (1e-2, 1e-3, 1e-4)
#: Evaluation counts at which simple regret is reported.
CHECKPOINTS = (10, 30, 100, 300, 1000)
#: Relative regret drawn for a seed that has hit the optimum (log axes cannot show 0).
REGRET_FLOOR = 1e-9


def _target_label(tol: float) -> str:
    return f"{tol * 100:g}pct"


@dataclass(frozen=True)
class SeedTrace:
    """One seed: rewards of its evaluations in order; its recommendation's reward (None if it made none)."""

    seed: int
    rewards: np.ndarray
    recommended: float | None
    wall_s: float | None


@dataclass(frozen=True)
class LearnerExperiment:
    """One experiment's seeds and the optimum they are judged against (reward units)."""

    experiment_id: int
    name: str
    agent: str
    space: str
    reward: str
    optimum: float
    seeds: tuple[SeedTrace, ...]

    @property
    def budget(self) -> int:
        return max(len(s.rewards) for s in self.seeds)


def _quantiles(values: list[float]) -> tuple[float | None, float | None]:
    """(median, IQR = q75 - q25) or (None, None) for no values."""
    if not values:
        return None, None
    q25, q50, q75 = np.percentile(values, [25, 50, 75])
    return float(q50), float(q75 - q25)


def _median(values) -> float | None:
    values = [v for v in values if v is not None]
    return float(np.median(values)) if values else None


def learner_row(exp: LearnerExperiment) -> dict:
    """The ``--table learners`` row of one experiment (see :data:`LEARNER_COLUMNS`)."""
    opt = exp.optimum
    inference = [metrics.inference_regret(s.recommended, opt) for s in exp.seeds if s.recommended is not None]
    inf_median, inf_iqr = _quantiles(inference)
    rel_median, rel_iqr = _quantiles([float(metrics.relative(r, opt)) for r in inference])
    row = {"experiment": exp.name, "agent": exp.agent, "space": exp.space, "reward": exp.reward,
           "seeds": len(exp.seeds), "budget": exp.budget, "optimum": opt,
           "inference_regret_median": inf_median, "inference_regret_iqr": inf_iqr,
           "inference_rel_median": rel_median, "inference_rel_iqr": rel_iqr}
    at = [metrics.regret_at(s.rewards, opt, CHECKPOINTS) for s in exp.seeds]
    for j, n in enumerate(CHECKPOINTS):
        values = [seed_at[j] for seed_at in at]
        # Past some seed's budget the checkpoint is not reported at all.
        median = None if any(v is None for v in values) else float(np.median(values))
        row[f"simple_regret_at_{n}"] = median
        row[f"simple_rel_at_{n}"] = None if median is None else float(metrics.relative(median, opt))
    budgets = [len(s.rewards) for s in exp.seeds]
    for tol in TARGETS:
        runtimes = [metrics.evaluations_to_target(s.rewards, opt, tol) for s in exp.seeds]
        label = _target_label(tol)
        row[f"within_{label}"] = sum(r is not None for r in runtimes) / len(runtimes)
        row[f"evaluations_{label}"] = _median(runtimes)
        art = metrics.average_runtime(runtimes, budgets)
        row[f"aRT_{label}"] = None if not np.isfinite(art) else art
    walls = [s.wall_s for s in exp.seeds if s.wall_s is not None]
    # The median: one seed slowed by a busy machine should not move it.
    row["s_per_seed"] = float(np.median(walls)) if walls else None
    return row


LEARNER_COLUMNS = (
    ["experiment", "agent", "space", "reward", "seeds", "budget", "optimum",
     "inference_regret_median", "inference_regret_iqr", "inference_rel_median", "inference_rel_iqr"]
    + [f"simple_regret_at_{n}" for n in CHECKPOINTS] + [f"simple_rel_at_{n}" for n in CHECKPOINTS]
    + [f"{what}_{_target_label(t)}" for t in TARGETS for what in ("within", "evaluations", "aRT")]
    + ["s_per_seed"])


def learners_table(experiments: list[LearnerExperiment]) -> pd.DataFrame:
    """One row per experiment, in the order given."""
    return pd.DataFrame([learner_row(e) for e in experiments], columns=LEARNER_COLUMNS)


def regret_bands(exp: LearnerExperiment) -> pd.DataFrame:
    """Per evaluation count n: the 25/50/75 % quantiles over seeds of the relative simple regret.

    Rows stop at the shortest seed's budget; values below :data:`REGRET_FLOOR`
    are drawn at the floor.
    """
    n = min(len(s.rewards) for s in exp.seeds)
    traces = np.array([metrics.relative(metrics.simple_regret(s.rewards[:n], exp.optimum), exp.optimum)
                       for s in exp.seeds])
    q25, q50, q75 = np.percentile(np.maximum(traces, REGRET_FLOOR), [25, 50, 75], axis=0)
    return pd.DataFrame({"evaluations": np.arange(1, n + 1), "q25": q25, "median": q50, "q75": q75})


def runtime_ecdf(exp: LearnerExperiment, grid: np.ndarray) -> np.ndarray:
    """COCO-style ECDF: the fraction of (seed, target) pairs reached within each evaluation count of ``grid``."""
    runtimes = [metrics.evaluations_to_target(s.rewards, exp.optimum, tol)
                for s in exp.seeds for tol in TARGETS]
    return metrics.runtime_ecdf(runtimes, grid)
