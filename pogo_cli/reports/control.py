"""Reports of the control task: controllers against the trajectory optimum and the stutter.

* ``--table controllers``: per controller experiment, its env steps per seed,
  the final policy's evaluation rollout (max height mean/std over seeds), its
  regret against the stored trajectory optimum of the same task, the
  exploring policy's max height over its last 10 training episodes, and
  seconds per seed. Heights are in m; the regret is a difference of returns, in the
  control reward's unit (``regret_unit``). A rollout whose return beats the stored optimum is an error (the
  ground truth would not be one), as negative regret is.
* ``--figure control-learning-curves``: max height per episode against env
  steps, median and IQR over seeds, per learner, one figure per task (design
  and control settings), with the optimum and the stutter as lines.
* ``--figure control-trajectories``: rod height, actuator position and
  applied acceleration over time of each learner's best seed, beside the
  trajectory optimum and the stutter command.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from pogo_cli.config import stored_configs
from pogo_cli.core.rewards import control_reward_unit
from pogo_cli.errors import RuntimeFault
from pogo_cli.physics.command import CommandParams
from pogo_cli.physics.params import ROD_DESIGN
from pogo_cli.tasks.control.task import ControlTask


class BeatenOptimum(RuntimeFault):
    """A stored result beats the stored ground truth it is judged against: that optimum is stale.
    ``pogo report --all`` skips what it judges, names the command that refreshes it and goes on."""


#: Relative slack for a rollout that equals the optimum (the same trajectory found twice).
TIE = 1e-12
#: Episodes of the trailing mean each seed's learning curve is smoothed with, and of the
#: table's training height (the exploring policy's last episodes).
SMOOTHING_EPISODES = 10


@dataclass
class ControllerExperiment:
    """One controller experiment with what its report needs."""

    experiment_id: int
    name: str
    agent: str
    task: object  # control.task.ControlTask of its stored config
    command: object  # the config's stutter command (physics.command.CommandParams)
    seeds: np.ndarray
    returns: np.ndarray  # (seeds,) the evaluation rollouts' returns
    heights: np.ndarray  # (seeds,) their max heights (m)
    wall_s: np.ndarray  # (seeds,)
    curves: pd.DataFrame  # run_id, episode, steps (cumulative env steps), max_height
    optimum: object  # core.truth.GroundTruth (kind trajectory) or None
    #: The `pogo optimum ... --refresh` command that searches this task's optimum again (None:
    #: none composes exactly its task; the message then says "with the experiment's overrides").
    refresh: str | None = None
    #: Its stored config (the normalised dump).
    config: dict | None = None

    @property
    def steps_per_seed(self) -> float:
        last = self.curves.groupby("run_id").steps.max()
        return float(last.mean()) if len(last) else float("nan")


def learner_label(agent: dict) -> str:
    """A controller learner (its stored agent config) as the reports name it: its name, with its
    backend where that is not the reference one ("ppo (jax)", the JAX learner on the XLA mirror;
    "ppo (jax+numba)", on the numba core itself: agent.physics=numba)."""
    name, backend = agent["name"], agent.get("backend")
    if backend in (None, "sb3", "torch", "fused"):
        return name
    if backend == "jax" and agent.get("physics") == "numba":
        return f"{name} (jax+numba)"
    return f"{name} ({backend})"


def control_task_of(config: dict):
    """The ControlTask and stutter command of a stored control experiment's config."""
    cfg = stored_configs.validated(config)
    return ControlTask.from_config(cfg), CommandParams(**cfg.command.model_dump())


def load_controllers(store, experiments: pd.DataFrame) -> list[ControllerExperiment]:
    """Every control experiment of ``experiments`` (rows of store.experiments()) with its data."""
    out = []
    if experiments.empty:
        return out
    ids = [int(i) for i in experiments.id]
    runs = store.finished_runs()
    runs = runs[runs.experiment_id.isin(ids)]
    long = store.episode_values(ids, kinds=["outcome", "episode"], names=["max_height", "steps"],
                                finished_only=True)
    for _, exp in experiments.iterrows():
        config = exp.config if isinstance(exp.config, dict) else json.loads(exp.config)
        task, command = control_task_of(config)
        mine = runs[runs.experiment_id == exp.id].sort_values("seed")
        values = long[long.experiment_id == exp.id]
        wide = values.pivot_table(index=["run_id", "episode"], columns="name", values="value").reset_index()
        wide = wide.sort_values(["run_id", "episode"])
        wide["steps"] = wide.groupby("run_id")["steps"].cumsum()
        out.append(ControllerExperiment(
            int(exp.id), str(exp["name"]), str(exp.agent), task, command, mine.seed.to_numpy(),
            mine.recommended_reward.to_numpy(float), mine.recommended_height.to_numpy(float),
            mine.wall_s.to_numpy(float), wide[["run_id", "episode", "steps", "max_height"]],
            store.find_truth("trajectory", task.config_hash, steps=task.steps), config=config))
    return out


def check_against_optimum(exp: ControllerExperiment) -> np.ndarray:
    """Each seed's regret (the optimum's return less its rollout's; the reward's unit). A rollout
    above the optimum fails loudly: the stored ground truth would not be the optimum."""
    regret = exp.optimum.value - exp.returns
    worst = int(np.argmin(regret))
    if regret[worst] < -TIE * max(abs(exp.optimum.value), 1.0):
        run = (f"`{exp.refresh}`" if exp.refresh else
               "`pogo optimum task=control --refresh` with the experiment's overrides")
        raise BeatenOptimum(
            f"{exp.name}: seed {int(exp.seeds[worst])}'s rollout return {exp.returns[worst]:.9g} beats the "
            f"stored trajectory optimum {exp.optimum.value:.9g}: the ground truth is not optimal; run {run}")
    return np.maximum(regret, 0.0)


#: A controller task's fixed design sits in the rod's design columns (physics.params.ROD_DESIGN).
CONTROLLERS_COLUMNS = ("experiment_id", "experiment", "learner", *ROD_DESIGN, "seeds", "steps_per_seed",
                       "final_height_mean", "final_height_std", "regret_mean", "regret_std", "regret_unit",
                       "relative_regret_median", "training_height_mean", "optimum_height",
                       "optimum_uncertainty", "seeds_at_optimum", "stutter_height", "s_per_seed")


def return_unit(task) -> str:
    """The unit of a ControlTask's episode return, and so of its regret (core.rewards.VOCABULARY)."""
    return control_reward_unit(task.settings.reward)


def _at_optimum(optimum, regret: np.ndarray) -> tuple[float, object]:
    """The optimum's own uncertainty (the spread of its search's best restarts, the reward's unit;
    NaN when unknown: found by an older search) and how many seeds' regret is within it (pd.NA
    when unknown): those are at the optimum as far as the search can tell."""
    spread = getattr(optimum, "uncertainty", math.nan)
    if not math.isfinite(spread):
        return math.nan, pd.NA
    return float(spread), int(np.count_nonzero(regret <= spread))


def controllers_table(experiments: list[ControllerExperiment]) -> pd.DataFrame:
    """One row per controller experiment (see the module); regret in the control reward's unit
    (named by ``regret_unit``: under ``control.reward=height`` a difference of summed heights,
    not a height), relative regret = regret / the optimum's return."""
    rows = []
    for exp in experiments:
        regret = check_against_optimum(exp)
        stutter = exp.task.stutter_rollout(exp.command).outcomes["max_height"]
        relative = regret / exp.optimum.value if exp.optimum.value != 0 else np.full_like(regret, np.nan)
        # The exploring policy's last SMOOTHING_EPISODES training episodes, per seed, then averaged.
        training = exp.curves.groupby("run_id").max_height.apply(lambda h: h.iloc[-SMOOTHING_EPISODES:].mean())
        rows.append((exp.experiment_id, exp.name, exp.agent, *(getattr(exp.task.model, key) for key in ROD_DESIGN),
                     len(exp.seeds), exp.steps_per_seed, float(np.mean(exp.heights)), float(np.std(exp.heights)),
                     float(np.mean(regret)), float(np.std(regret)), return_unit(exp.task),
                     float(np.median(relative)),
                     float(training.mean()), exp.optimum.height, *_at_optimum(exp.optimum, regret), stutter,
                     float(np.mean(exp.wall_s))))
    frame = pd.DataFrame(rows, columns=list(CONTROLLERS_COLUMNS))
    frame["seeds_at_optimum"] = frame["seeds_at_optimum"].astype("Int64")  # a count, blank if unknown
    return frame


def learning_bands(exp: ControllerExperiment, grid: np.ndarray,
                   window: int = SMOOTHING_EPISODES) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(median, 25th, 75th percentile) over seeds of the max height of the episode that is running
    (or last ended) at each env step of ``grid``, each seed's heights first averaged over its last
    ``window`` episodes (fewer at the start)."""
    per_seed = []
    for _, run in exp.curves.groupby("run_id"):
        ends = run.steps.to_numpy()
        heights = run.max_height.rolling(window, min_periods=1).mean().to_numpy()
        index = np.clip(np.searchsorted(ends, grid, "left"), 0, len(ends) - 1)
        per_seed.append(heights[index])
    stacked = np.array(per_seed)
    return tuple(np.percentile(stacked, q, axis=0) for q in (50, 25, 75))


#: How far (m) a replayed rollout may lie from its stored samples: bit for bit on the same release,
#: up to a few 1e-6 m for a rollout stored before 0.9 whose rod grazed the compression stop (a
#: contact 0.8 missed); a different trajectory is centimetres away.
REPLAY_TOLERANCE = 1e-5


def replays(x: np.ndarray, stored_x: np.ndarray) -> bool:
    """Whether replayed samples ``x`` (m) are the stored ones (same length, within REPLAY_TOLERANCE)."""
    return x.shape == stored_x.shape and bool(np.all(np.abs(x - stored_x) <= REPLAY_TOLERANCE))


def best_rollout(store, exp: ControllerExperiment):
    """The rollout (control.task.Rollout) of the seed whose evaluation return is highest, replayed
    from its stored commands (and checked against its stored samples), and that seed."""
    best = int(np.argmax(exp.returns))
    seed = int(exp.seeds[best])
    long = store.rollout_values([exp.experiment_id])
    mine = long[long.seed == seed]
    commands = mine[(mine.kind == "period") & (mine.name == "command")].sort_values("index").value.to_numpy()
    stored_x = mine[(mine.kind == "sample") & (mine.name == "x")].sort_values("index").value.to_numpy()
    rollout = exp.task.rollout(commands)
    if not replays(rollout.x, stored_x):
        raise RuntimeFault(f"{exp.name}: seed {seed}'s stored rollout does not replay from its commands")
    return rollout, seed
