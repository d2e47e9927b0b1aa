"""Reports of concurrent design: the methods against the joint optimum and the references.

* ``--table codesign``: per co-design experiment, its method, controller
  learner and budget (env steps per seed, design evaluations included), the
  final design (mean/std over seeds per variable), the final height of the
  final controller on it, the regret against the stored joint optimum, the
  env steps each seed needed before an episode came within 1 % and 0.1 % of
  the optimum's height (median over the seeds that did; how many did), and
  the env steps until an episode first jumped above the stutter command at its design optimum
  (median over the seeds that did) and how many seeds' final rollouts end above it, seconds per
  seed, and the bounds the optimum sits on (a bounded optimum); then how the seeds agree
  (:func:`seed_agreement`: each variable's range, the seeds at the optimum's design within 2 %,
  whether the seeds that jump within 5 % of the optimum agree). Below them, the references without learning: the fixed
  stutter command at its design optimum over the same space, and the
  co-designed open-loop command (``space=codesign``'s optimum), both as
  episodes of the same control task. A final rollout above the joint
  optimum fails loudly, as for controllers.
* ``--figure codesign-designs``: each method's current design against env
  steps, per seed, one panel per variable.
* ``--figure codesign-heights``: max height per episode against env steps,
  median and IQR over seeds per method, with the joint optimum and the
  stutter's optimum as lines.
* ``--figure codesign-trajectory``: the best seed's final rollout of every
  method and the joint optimum's trajectory, beside the stutter at its optimum.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pandas as pd

from pogo_cli.config import stored_configs
from pogo_cli.errors import RuntimeFault
from pogo_cli.reports.control import BeatenOptimum, learner_label, replays
from pogo_cli.store import variable_order

TIE = 1e-12
SMOOTHING_EPISODES = 10
#: Relative distances to the optimum's height of the table's "steps to reach" columns.
REACH = (0.01, 0.001)
#: Seed agreement: a design is at the joint optimum's when each variable is within this fraction of
#: its range of the optimum's (normalised units, [0, 1] over each variable's bounds).
DESIGN_AGREEMENT = 0.02
#: Seed agreement: the seeds that jump high are those whose final rollout is within this fraction of
#: the joint optimum's height.
HIGH_JUMP = 0.05
#: The codesign table's integer columns (ids, env steps of the budget, seed counts).
INTEGER_COLUMNS = ("experiment_id", "budget_steps", "seeds", "seeds_within_1pct", "seeds_within_0.1pct",
                   "seeds_above_stutter", "seeds_at_optimum_design", "high_seeds")


@dataclass
class CodesignExperiment:
    """One co-design experiment with what its report needs."""

    experiment_id: int
    name: str
    method: str
    agent: str
    problem: object  # codesign.problem.CodesignProblem of its stored config
    config: dict
    seeds: np.ndarray
    designs: np.ndarray  # (seeds, d) final designs
    returns: np.ndarray  # (seeds,) final rollouts' returns
    heights: np.ndarray  # (seeds,) their max heights (m)
    wall_s: np.ndarray
    curves: pd.DataFrame  # run_id, seed, episode, spent (env steps when it ended), max_height, phase, current_<var>
    optimum: object  # core.truth.GroundTruth (kind joint) or None

    @property
    def budget(self) -> int:
        return self.problem.budget

    @property
    def label(self) -> str:
        """The method, with its designer where it has one (``alternating (cmaes designer)``)."""
        designer = getattr(self.problem.settings, "designer", None)
        return self.method if designer is None else f"{self.method} ({designer.name} designer)"


def load_codesign(store, experiments: pd.DataFrame) -> list[CodesignExperiment]:
    """Every co-design experiment of ``experiments`` (rows of store.experiments()) with its data."""
    out = []
    if experiments.empty:
        return out
    ids = [int(i) for i in experiments.id]
    runs = store.finished_runs()
    runs = runs[runs.experiment_id.isin(ids)]
    recommended = store.recommendation_frame(ids)
    long = store.episode_values(ids, kinds=["outcome", "episode", "current"], finished_only=True)
    long = long[(long.kind != "outcome") | (long.name == "max_height")]
    variables = store.experiment_variables()
    for _, exp in experiments.iterrows():
        config = exp.config if isinstance(exp.config, dict) else json.loads(exp.config)
        problem = stored_configs.codesign_problem(config, variable_order(variables, exp.id))
        mine = runs[runs.experiment_id == exp.id].sort_values("seed")
        rec = recommended[(recommended.experiment_id == exp.id) & (recommended.kind == "variable")]
        designs = np.array([[rec[(rec.seed == s) & (rec.name == n)].value.iloc[0] for n in problem.names]
                            for s in mine.seed], dtype=float).reshape(len(mine), problem.dim)
        values = long[long.experiment_id == exp.id].copy()
        values["column"] = np.where(values.kind == "current", "current_" + values.name, values.name)
        wide = values.pivot_table(index=["run_id", "seed", "episode"], columns="column", values="value").reset_index()
        wide = wide.sort_values(["run_id", "episode"]).rename(columns={"budget_spent": "spent"})
        # The controller learner, and its backend where that is not SB3's ("ppo (jax)"), as the budget table.
        agent = learner_label({"name": str(exp.agent), **(config.get("agent") or {})})
        out.append(CodesignExperiment(
            int(exp.id), str(exp["name"]), problem.method, agent, problem, config, mine.seed.to_numpy(),
            designs, mine.recommended_reward.to_numpy(float), mine.recommended_height.to_numpy(float),
            mine.wall_s.to_numpy(float), wide,
            store.find_truth("joint", problem.config_hash, names=problem.names, steps=problem.episode_steps)))
    return out


def check_against_optimum(exp: CodesignExperiment) -> np.ndarray:
    """Each seed's regret (the joint optimum's return less its final rollout's). A final rollout above
    the optimum fails loudly: the stored ground truth would not be the optimum."""
    regret = exp.optimum.value - exp.returns
    worst = int(np.argmin(regret))
    if regret[worst] < -TIE * max(abs(exp.optimum.value), 1.0):
        raise BeatenOptimum(
            f"{exp.name}: seed {int(exp.seeds[worst])}'s final return {exp.returns[worst]:.9g} beats the stored "
            f"joint optimum {exp.optimum.value:.9g}: the ground truth is not optimal; run `pogo optimum "
            f"task=control codesign={exp.method} space={exp.problem.space.name} --refresh` with the experiment's "
            "overrides")
    return np.maximum(regret, 0.0)


def steps_to_reach(exp: CodesignExperiment, fraction: float) -> tuple[float, int]:
    """(median env steps, seeds) at which a seed's episode first came within ``fraction`` of the
    joint optimum's height, over the seeds that did (NaN when none did)."""
    return steps_to_height(exp, (1.0 - fraction) * exp.optimum.height)


def steps_to_height(exp: CodesignExperiment, target: float) -> tuple[float, int]:
    """(median env steps, seeds) at which a seed's episode (training or design evaluation) first
    reached ``target`` m, over the seeds that did (NaN when none did)."""
    reached = []
    for _, run in exp.curves.groupby("run_id"):
        hit = run[run.max_height >= target]
        if len(hit):
            reached.append(float(hit.spent.iloc[0]))
    return (float(np.median(reached)) if reached else float("nan")), len(reached)


def evaluation_steps(exp: CodesignExperiment) -> float:
    """Env steps of design-evaluation rollouts per seed (mean): spent from the budget, or, under
    ``codesign.designer_budget=apart``, recorded beside it."""
    if "phase" not in exp.curves or "steps" not in exp.curves:
        return float("nan")
    evaluation = exp.curves[exp.curves.phase == 1.0]
    per_run = evaluation.groupby("run_id").steps.sum().reindex(exp.curves.run_id.unique(), fill_value=0.0)
    return float(per_run.mean())


def seed_agreement(exp: CodesignExperiment) -> dict:
    """How the seeds' final designs agree (see the module): the range of each variable (its units),
    the seeds whose design is at the joint optimum's (every variable within DESIGN_AGREEMENT of its
    range), and for the seeds that jump high (final height within HIGH_JUMP of the optimum's) how
    many they are, the widest spread of their designs (the largest range of a variable over them,
    normalised units) and whether they agree (that spread within DESIGN_AGREEMENT; None for fewer
    than two such seeds)."""
    normalised = (np.array([exp.problem.unit(d) for d in exp.designs]).reshape(len(exp.designs), -1) + 1.0) / 2.0
    optimum = (exp.problem.unit(exp.optimum.vector) + 1.0) / 2.0
    at_optimum = np.all(np.abs(normalised - optimum) <= DESIGN_AGREEMENT + 1e-12, axis=1)
    high = exp.heights >= (1.0 - HIGH_JUMP) * exp.optimum.height
    spread = float(np.max(np.ptp(normalised[high], axis=0))) if high.sum() >= 1 else float("nan")
    out = {f"{n}_range": float(np.ptp(exp.designs[:, j])) for j, n in enumerate(exp.problem.names)}
    out.update(seeds_at_optimum_design=int(at_optimum.sum()),
               fraction_at_optimum_design=float(at_optimum.mean()) if len(at_optimum) else float("nan"),
               high_seeds=int(high.sum()), high_seeds_spread=spread if high.sum() >= 2 else float("nan"),
               high_seeds_agree=bool(spread <= DESIGN_AGREEMENT + 1e-12) if high.sum() >= 2 else None)
    return out


def codesign_table(experiments: list[CodesignExperiment], references: list[tuple]) -> pd.DataFrame:
    """One row per co-design experiment, then one per reference (see the module). ``references``:
    (label, design dict, max height m, return) each."""
    names = []
    for exp in experiments:
        names += [n for n in exp.problem.names if n not in names]
    columns = ["experiment_id", "method", "learner", "budget_steps", "seeds",
               *[f"{n}_{s}" for n in names for s in ("mean", "std")],
               "final_height_mean", "final_height_std", "regret_mean", "regret_std", "relative_regret_median",
               "steps_to_1pct", "seeds_within_1pct", "steps_to_0.1pct", "seeds_within_0.1pct",
               "steps_to_stutter", "seeds_above_stutter", "optimum_height",
               "optimum_bounded_by", "s_per_seed", *[f"{n}_range" for n in names], "seeds_at_optimum_design",
               "fraction_at_optimum_design", "high_seeds", "high_seeds_spread", "high_seeds_agree",
               "designer_budget", "evaluation_steps_per_seed"]
    rows = []
    for exp in experiments:
        regret = check_against_optimum(exp)
        relative = regret / exp.optimum.value if exp.optimum.value != 0 else np.full_like(regret, np.nan)
        design = {}
        for n in names:
            j = exp.problem.names.index(n) if n in exp.problem.names else None
            design[f"{n}_mean"] = float(np.mean(exp.designs[:, j])) if j is not None else np.nan
            design[f"{n}_std"] = float(np.std(exp.designs[:, j])) if j is not None else np.nan
        reach = [steps_to_reach(exp, f) for f in REACH]
        # Above the first reference (the stutter at its design optimum), where it is stored.
        above = steps_to_height(exp, np.nextafter(references[0][2], np.inf)) if references else (np.nan, 0)
        finals_above = int(np.sum(exp.heights > references[0][2])) if references else 0
        rows.append({"experiment_id": exp.experiment_id, "method": exp.label, "learner": exp.agent,
                     "budget_steps": exp.budget, "seeds": len(exp.seeds), **design,
                     "final_height_mean": float(np.mean(exp.heights)), "final_height_std": float(np.std(exp.heights)),
                     "regret_mean": float(np.mean(regret)), "regret_std": float(np.std(regret)),
                     "relative_regret_median": float(np.median(relative)),
                     "steps_to_1pct": reach[0][0], "seeds_within_1pct": reach[0][1],
                     "steps_to_0.1pct": reach[1][0], "seeds_within_0.1pct": reach[1][1],
                     "steps_to_stutter": above[0], "seeds_above_stutter": finals_above,
                     "optimum_height": exp.optimum.height,
                     "optimum_bounded_by": "; ".join(exp.optimum.bounded_by(exp.problem)) or "-",
                     "s_per_seed": float(np.mean(exp.wall_s)), **seed_agreement(exp),
                     "designer_budget": getattr(exp.problem.settings, "designer_budget", "-"),
                     "evaluation_steps_per_seed": evaluation_steps(exp)})
    optimum = experiments[0].optimum if experiments else None
    for label, design, height, value in references:
        regret = optimum.value - value if optimum is not None else np.nan
        rows.append({"experiment_id": np.nan, "method": label, "learner": "-", "budget_steps": np.nan, "seeds": 0,
                     **{f"{n}_mean": design.get(n, np.nan) for n in names}, **{f"{n}_std": np.nan for n in names},
                     "final_height_mean": height, "final_height_std": np.nan, "regret_mean": regret,
                     "regret_std": np.nan,
                     "relative_regret_median": regret / optimum.value if optimum is not None else np.nan,
                     "steps_to_1pct": np.nan, "seeds_within_1pct": 0, "steps_to_0.1pct": np.nan,
                     "seeds_within_0.1pct": 0, "steps_to_stutter": np.nan, "seeds_above_stutter": 0,
                     "optimum_height": optimum.height if optimum is not None else np.nan,
                     "optimum_bounded_by": "; ".join(optimum.bounded_by(experiments[0].problem)) or "-"
                     if optimum is not None else "-", "s_per_seed": np.nan,
                     **{f"{n}_range": np.nan for n in names}, "seeds_at_optimum_design": 0,
                     "fraction_at_optimum_design": np.nan, "high_seeds": 0, "high_seeds_spread": np.nan,
                     "high_seeds_agree": None, "designer_budget": "-", "evaluation_steps_per_seed": np.nan})
    frame = pd.DataFrame(rows, columns=columns)
    # Counts stay integers where a reference row lacks them (NaN would make the column float:
    # experiment_id 1.0, budget_steps 300.0 in CSV and JSON); the missing ones print blank.
    for column in INTEGER_COLUMNS:
        frame[column] = frame[column].astype("Int64")
    return frame


def height_bands(exp: CodesignExperiment, grid: np.ndarray, window: int = SMOOTHING_EPISODES):
    """(median, 25th, 75th percentile) over seeds of the max height of the episode running (or last
    ended) at each env step of ``grid``, each seed's heights averaged over its last ``window`` episodes."""
    per_seed = []
    for _, run in exp.curves.groupby("run_id"):
        ends = run.spent.to_numpy()
        heights = run.max_height.rolling(window, min_periods=1).mean().to_numpy()
        index = np.clip(np.searchsorted(ends, grid, "left"), 0, len(ends) - 1)
        per_seed.append(heights[index])
    stacked = np.array(per_seed)
    return tuple(np.percentile(stacked, q, axis=0) for q in (50, 25, 75))


def best_final_rollout(store, exp: CodesignExperiment):
    """The final rollout (control.task.Rollout) of the seed with the best final return, replayed on
    its final design from its stored commands (checked against the stored samples), and that seed."""
    best = int(np.argmax(exp.returns))
    seed = int(exp.seeds[best])
    long = store.rollout_values([exp.experiment_id])
    mine = long[long.seed == seed]
    commands = mine[(mine.kind == "period") & (mine.name == "command")].sort_values("index").value.to_numpy()
    stored_x = mine[(mine.kind == "sample") & (mine.name == "x")].sort_values("index").value.to_numpy()
    rollout = exp.problem.task(exp.designs[best]).rollout(commands)
    if not replays(rollout.x, stored_x):
        raise RuntimeFault(f"{exp.name}: seed {seed}'s stored final rollout does not replay from its commands")
    return rollout, seed
