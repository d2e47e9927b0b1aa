"""Regret against budget: how a controller learner or a co-design method improves with its env steps.

A *series* is a set of experiments that differ only in their budget: the same stored config once
its budget (``episodes`` for a controller, ``codesign.steps`` for a co-design method), its name,
its seeds and where it ran (``n_jobs``, ``launcher``) are set aside. Each of its experiments is one
point of the series: its final rollouts' regret against the stored ground truth of its task (the
trajectory optimum of a controller's task, the joint optimum of a co-design problem), both
judged by the numba core.

* ``--table budget``: one row per experiment, grouped by problem and series, ordered by budget
  (see :data:`BUDGET_COLUMNS`): the budget, the seeds, the regret's median and interquartile
  range, the relative regret's, how many seeds' final rollouts are within 5 % and 1 % of the
  ground truth, the env steps a seed's training episodes needed to come within 5 % and 1 % of the
  optimum's height (median over the seeds that did), the smallest budget of the series whose
  median seed is within 5 % and 1 %, and the wall time.
* ``--figure regret-vs-budget``: one file per problem, the median relative regret against the
  budget (log-log), the interquartile range as a band, one line per series, with the stutter
  command's (and, for co-design, the co-designed open-loop command's) relative regret as
  horizontal reference lines.

The relative regret is the regret divided by the ground truth's return (the control reward's
unit cancels): 0.05 is "within 5 %".
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from pogo_cli.reports import codesign, control

#: Relative regrets of the "within" and "steps to" columns: 5 % and 1 %.
TARGETS = (0.05, 0.01)
#: Stored-config keys that do not change what a series learns: its budget and where it ran.
_NOT_IN_SERIES = ("name", "seeds", "n_jobs", "launcher")

BUDGET_COLUMNS = (
    "problem", "series", "kind", "learner", "backend", "experiment_id", "budget_steps", "seeds",
    "steps_per_seed", "simulated_steps_per_seed", "regret_median", "regret_q25", "regret_q75", "regret_unit",
    "relative_regret_median", "relative_regret_q25", "relative_regret_q75",
    "seeds_within_5pct", "seeds_within_1pct", "steps_to_5pct", "seeds_reached_5pct",
    "steps_to_1pct", "seeds_reached_1pct", "budget_to_5pct", "budget_to_1pct",
    "optimum_height", "final_height_median", "wall_s", "s_per_seed")
#: Integer columns (counts, ids, env steps of a budget); blank where there is none.
_INTEGER_COLUMNS = ("experiment_id", "budget_steps", "seeds", "seeds_within_5pct", "seeds_within_1pct",
                    "seeds_reached_5pct", "seeds_reached_1pct", "budget_to_5pct", "budget_to_1pct")


def _percent(fraction: float) -> str:
    return f"{fraction * 100:g}pct"


@dataclass
class BudgetPoint:
    """One experiment of a series: its budget (env steps per seed), each seed's regret (the
    reward's unit) and relative regret, its final heights (m), the env steps each seed's training
    needed to come within each of TARGETS of the optimum's height (NaN where it did not), the
    env steps it spent per seed, and its wall time (s)."""

    experiment_id: int
    budget: int
    regret: np.ndarray
    relative: np.ndarray
    heights: np.ndarray
    reached: dict[float, np.ndarray]
    steps_per_seed: float
    wall_s: float
    s_per_seed: float
    #: Every env step its episodes simulated per seed: the budget's, and under
    #: codesign.designer_budget=apart the design rollouts' beside it too (equal-total-steps comparisons).
    simulated_per_seed: float = math.nan


@dataclass
class BudgetSeries:
    """A learner's or a co-design method's experiments on one problem, at their budgets."""

    label: str
    kind: str  # "control" or "codesign"
    learner: str
    backend: str
    regret_unit: str
    optimum_height: float
    config: dict = field(default_factory=dict)  # its first experiment's stored config
    points: list[BudgetPoint] = field(default_factory=list)

    def budget_to(self, fraction: float) -> int | None:
        """The smallest budget whose median seed's relative regret is within ``fraction``, if any."""
        for point in sorted(self.points, key=lambda p: p.budget):
            if np.median(point.relative) <= fraction:
                return point.budget
        return None


@dataclass
class BudgetProblem:
    """The series that share one ground truth (a controller's task or a co-design problem), with
    the relative regrets of its references without learning: (label, relative regret)."""

    key: str
    title: str
    series: list[BudgetSeries]
    references: list[tuple[str, float]]


def series_key(config: dict, budget_key: tuple[str, ...]) -> str:
    """The identity of an experiment's series: its stored config without ``budget_key`` (a path:
    ``("episodes",)`` or ``("codesign", "steps")``) and the keys of :data:`_NOT_IN_SERIES`."""
    rest = {k: v for k, v in config.items() if k not in _NOT_IN_SERIES}
    node = rest
    for part in budget_key[:-1]:
        node[part] = dict(node[part])
        node = node[part]
    node.pop(budget_key[-1], None)
    return json.dumps(rest, sort_keys=True, separators=(",", ":"))


def wall_seconds(started, finished) -> float:
    """The wall time (s) during which any of the runs [started, finished] ran: the length of the
    union of their intervals (seeds in parallel or vmapped in one batch count once; the gaps
    between resumed sessions not at all)."""
    spans = sorted(zip(pd.to_datetime(pd.Series(started), utc=True), pd.to_datetime(pd.Series(finished), utc=True)))
    total, end = 0.0, None
    for begin, stop in spans:
        if end is None or begin > end:
            total += (stop - begin).total_seconds()
            end = stop
        elif stop > end:
            total += (stop - end).total_seconds()
            end = stop
    return total


def _relative(regret: np.ndarray, optimum_value: float) -> np.ndarray:
    return regret / optimum_value if optimum_value != 0 else np.full_like(regret, np.nan)


def _first_reach(curves: pd.DataFrame, steps: str, target: float) -> np.ndarray:
    """Per run (in run order): the env steps when its first episode reached ``target`` m (NaN if none)."""
    out = []
    for _, run in curves.groupby("run_id"):
        hit = run[run.max_height >= target]
        out.append(float(hit[steps].iloc[0]) if len(hit) else math.nan)
    return np.array(out)


def _label(agent: dict, method: str | None = None) -> str:
    name = control.learner_label(agent)
    return name if method is None else f"{method}, {name}"


def control_point(exp: control.ControllerExperiment, runs: pd.DataFrame) -> BudgetPoint:
    """A controller experiment as a budget point (its budget: episodes x the horizon's steps)."""
    regret = control.check_against_optimum(exp)
    mine = runs[runs.experiment_id == exp.experiment_id]
    reached = {f: _first_reach(exp.curves, "steps", (1.0 - f) * exp.optimum.height) for f in TARGETS}
    budget = int(exp.config["episodes"]) * int(exp.task.steps)
    return BudgetPoint(exp.experiment_id, budget, regret, _relative(regret, exp.optimum.value), exp.heights,
                       reached, exp.steps_per_seed, wall_seconds(mine.started_at, mine.finished_at),
                       float(np.mean(exp.wall_s)), exp.steps_per_seed)


def codesign_point(exp: codesign.CodesignExperiment, runs: pd.DataFrame) -> BudgetPoint:
    """A co-design experiment as a budget point (its budget: codesign.steps)."""
    regret = codesign.check_against_optimum(exp)
    mine = runs[runs.experiment_id == exp.experiment_id]
    reached = {f: _first_reach(exp.curves, "spent", (1.0 - f) * exp.optimum.height) for f in TARGETS}
    spent = exp.curves.groupby("run_id").spent.max()
    simulated = exp.curves.groupby("run_id").steps.sum() if "steps" in exp.curves else spent
    return BudgetPoint(exp.experiment_id, int(exp.budget), regret, _relative(regret, exp.optimum.value),
                       exp.heights, reached, float(spent.mean()) if len(spent) else math.nan,
                       wall_seconds(mine.started_at, mine.finished_at), float(np.mean(exp.wall_s)),
                       float(simulated.mean()) if len(simulated) else math.nan)


def group_series(problem_experiments: list, runs: pd.DataFrame) -> list[BudgetSeries]:
    """The experiments of one problem (all ControllerExperiment or all CodesignExperiment) as series,
    in the order their first experiment was stored; each series' points by budget. Two experiments
    of one series at the same budget (the same config under two names) stay apart: the later
    becomes a series of its own, labelled with its name."""
    series: dict[str, BudgetSeries] = {}
    budgets: dict[str, set] = {}
    is_codesign = any(isinstance(e, codesign.CodesignExperiment) for e in problem_experiments)
    kind = "codesign" if is_codesign else "control"  # the task kinds' names (pogo_cli.tasks.TASKS)
    budget_key = ("codesign", "steps") if is_codesign else ("episodes",)
    for exp in sorted(problem_experiments, key=lambda e: e.experiment_id):
        config = exp.config
        agent = config["agent"]
        key = series_key(config, budget_key)
        if is_codesign:
            point = codesign_point(exp, runs)
            label = _label(agent, exp.label)
            unit = control.return_unit(exp.problem.base)
        else:
            point = control_point(exp, runs)
            label = _label(agent)
            unit = control.return_unit(exp.task)
        if point.budget in budgets.get(key, set()):
            key = f"{key}#{exp.experiment_id}"
            label = f"{label}, {exp.name} (#{exp.experiment_id})"
        budgets.setdefault(key, set()).add(point.budget)
        if key not in series:
            series[key] = BudgetSeries(label, kind, agent["name"], agent.get("backend") or "-", unit,
                                       exp.optimum.height, config)
        series[key].points.append(point)
    _tell_apart(list(series.values()), budget_key)
    for s in series.values():
        s.points.sort(key=lambda p: p.budget)
    return list(series.values())


def _leaves(node, prefix: str = "") -> dict[str, object]:
    if not isinstance(node, dict):
        return {prefix: node}
    out = {}
    for key, value in node.items():
        out.update(_leaves(value, f"{prefix}.{key}" if prefix else key))
    return out


#: How many differing settings a label lists before it falls back to the experiment's id.
_MAX_LISTED = 2


def _tell_apart(series: list[BudgetSeries], budget_key: tuple[str, ...]) -> None:
    """Series of one label (one learner with other settings): each after the first is labelled
    with the settings in which it differs from the first (``ppo, agent.learning_rate=0.001``),
    or with its first experiment's id where they are more than _MAX_LISTED."""
    skip = set(_NOT_IN_SERIES) | {".".join(budget_key)}
    first: dict[str, BudgetSeries] = {}
    for s in series:
        reference = first.setdefault(s.label, s)
        if reference is s:
            continue
        mine, theirs = _leaves(s.config), _leaves(reference.config)
        differ = [k for k in sorted(set(mine) | set(theirs))
                  if k.split(".")[0] not in skip and k not in skip and mine.get(k) != theirs.get(k)]
        listed = ", ".join(f"{k}={json.dumps(mine.get(k))}" for k in differ)
        fallback = f"{s.label} (#{s.points[0].experiment_id})"
        s.label = f"{s.label}, {listed}" if 0 < len(differ) <= _MAX_LISTED else fallback


def _quantiles(values: np.ndarray) -> tuple[float, float, float]:
    q25, median, q75 = np.percentile(values, [25, 50, 75])
    return float(median), float(q25), float(q75)


def budget_table(problems: list[BudgetProblem]) -> pd.DataFrame:
    """One row per experiment (see the module), problems and series in order, budgets ascending."""
    rows = []
    for problem in problems:
        for s in problem.series:
            reach_budget = {f: s.budget_to(f) for f in TARGETS}
            for p in s.points:
                row = {"problem": problem.title, "series": s.label, "kind": s.kind, "learner": s.learner,
                       "backend": s.backend, "experiment_id": p.experiment_id, "budget_steps": p.budget,
                       "seeds": len(p.regret), "steps_per_seed": p.steps_per_seed,
                       "simulated_steps_per_seed": p.simulated_per_seed}
                row["regret_median"], row["regret_q25"], row["regret_q75"] = _quantiles(p.regret)
                row["regret_unit"] = s.regret_unit
                (row["relative_regret_median"], row["relative_regret_q25"],
                 row["relative_regret_q75"]) = _quantiles(p.relative)
                for f in TARGETS:
                    tag = _percent(f)
                    row[f"seeds_within_{tag}"] = int(np.count_nonzero(p.relative <= f))
                    hit = p.reached[f][np.isfinite(p.reached[f])]
                    row[f"steps_to_{tag}"] = float(np.median(hit)) if len(hit) else math.nan
                    row[f"seeds_reached_{tag}"] = len(hit)
                    row[f"budget_to_{tag}"] = reach_budget[f]
                row.update(optimum_height=s.optimum_height, final_height_median=float(np.median(p.heights)),
                           wall_s=p.wall_s, s_per_seed=p.s_per_seed)
                rows.append(row)
    frame = pd.DataFrame(rows, columns=list(BUDGET_COLUMNS))
    for column in _INTEGER_COLUMNS:
        frame[column] = frame[column].astype("Int64")
    return frame
