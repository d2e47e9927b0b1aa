"""Gathering report data from the store and writing tables and figures to files.

The drawing itself lives in ``figures`` and ``tables`` (pure functions); this
module loads and aggregates once, picks which experiment stands for each
(space, reward) case, and names what is missing and the command that makes it.
Each table and figure is registered in ``reports.artifacts`` (its name, what it
applies to, its caption), which names its build function here.
"""

from __future__ import annotations

import errno
import json
import math
import os
import re
import shlex
import tempfile
from collections import Counter
from dataclasses import dataclass, field
from functools import cached_property, partial
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import pandas as pd

from pogo_cli.config import stored_configs
from pogo_cli.config.loader import compose, default_choice, group_options, load, load_problem
from pogo_cli.errors import UsageError
from pogo_cli.learners import LEARNERS, learns_last_episode
from pogo_cli.output import render_rows
from pogo_cli.physics.command import JumpCommand
from pogo_cli.physics.outcomes import UNITS
from pogo_cli.physics.params import ROD_DESIGN, ROD_TARGETS
from pogo_cli.reports import budget, codesign, control, learners, pareto, tables
from pogo_cli.reports.artifacts import FIGURE, TABLE, artifact, of_kind, unknown
from pogo_cli.reports.artifacts import FIGURES as FIGURES
from pogo_cli.reports.artifacts import TABLES as TABLES
from pogo_cli.reports.artifacts import MissingData as MissingData
from pogo_cli.reports.artifacts import figure_families as figure_families
from pogo_cli.reports.backends import backends_table
from pogo_cli.reports.codesign import load_codesign
from pogo_cli.reports.control import BeatenOptimum, controllers_table, load_controllers
from pogo_cli.reports.learners import LearnerExperiment, SeedTrace, learners_table
from pogo_cli.reports.pareto import ParetoExperiment, ParetoSeed, pareto_table
from pogo_cli.tasks import task_kind
from pogo_cli.tasks.control.config import ControlConfig
from pogo_cli.tasks.control.task import ControlTask
from pogo_cli.tasks.design import truth as design_truth
from pogo_cli.tasks.design.problem import DesignProblem
from pogo_cli.tasks.design.truth import truth_hash, truth_identity

# FIGURES, TABLES, MissingData and figure_families are the registry's (reports.artifacts), kept here
# for build's callers.
SPACES = ("narrow", "broad")
#: The rod's design keys (the spring constant, the damping ratio): the store's rod columns of the
#: learned designs and episodes, and a controller task's fixed design.
_STIFFNESS, _DAMPING = ROD_DESIGN
CURVE_FIGURES = ("height-vs-episode", "reward-vs-episode", "spring-vs-episode", f"{_DAMPING}-vs-episode")
#: The command that makes a co-design experiment.
RUN_CODESIGN = "pogo run task=control codesign=alternating"
#: The command that makes a controller experiment (and its ground truth).
RUN_CONTROL = "pogo run task=control agent=td3"
RUN_ALL = "pogo run -m space=narrow,broad reward=height,target"
#: The command that makes a multi-objective experiment (the pareto table and figures).
RUN_PARETO = "pogo run reward=height-energy agent=nsga2"
#: Why the paper's figures of learned designs are empty, and the command that fills them.
NO_PAPER_CASES = ("no finished TD3 runs of the paper's cases (narrow or broad space, height or target "
                  f"reward, preset model, command and TD3 settings); run `{RUN_ALL}`")


@dataclass
class ReportData:
    """Lazily loaded report inputs: the validated config of the report's overrides, and a store
    (may be None).

    ``config`` is a ``schema.PogoConfig`` (:func:`pogo_cli.config.loader.load`, composed once by the
    caller): its model and command draw the command figures and pick the sweep.
    ``overrides`` are the words it was composed from, used only to write the commands that
    hints name (``pogo optimum space=codesign model=paper_table``). ``warn`` gets each note
    (one line: what a report left out and the command that includes it) as it is made;
    ``notes`` keeps them all. ``described`` maps the stem of each per-experiment or per-case
    figure to what it draws; ``beaten`` names what :func:`report_all` skipped for a stale optimum.
    """

    config: object
    store: object | None
    warn: Callable[[str], None] | None = None
    notes: list[str] = field(default_factory=list)
    described: dict[str, str] = field(default_factory=dict)
    overrides: Sequence[str] = ()
    #: What :func:`report_all` skipped because a stored result beats its stored optimum.
    beaten: list[str] = field(default_factory=list)

    def note(self, key, message: str) -> None:
        """Record (and warn) one note, once per key however many tables and figures make it."""
        seen = self.__dict__.setdefault("_noted", set())
        if key in seen:
            return
        seen.add(key)
        self.notes.append(message)
        if self.warn is not None:
            self.warn(message)

    @cached_property
    def physics(self):
        return self.problem.model, self.problem.command

    @cached_property
    def problem(self):
        """The design problem of the report's config (its model and command draw the command figures)."""
        return DesignProblem.from_config(self.config)

    def normalised(self, section: str) -> dict:
        """A section of the report's validated config, as stored configs hold it."""
        if "_normalised" not in self.__dict__:
            self.__dict__["_normalised"] = self.config.model_dump(mode="json")
        return self.__dict__["_normalised"][section]

    @cached_property
    def command(self):
        model, command = self.physics
        return JumpCommand.build(model, command)

    def _require_store(self, what: str):
        if self.store is None:
            raise MissingData(f"{what}: no pogo database yet; run `{RUN_ALL}` first")
        return self.store

    def no_design_runs(self, what: str, learner: str = "") -> MissingData:
        """MissingData for a design-task report that finds no design experiment (``learner``: of
        that learner only): true on a database of only controller or co-design runs, which it names
        with the table that reports them."""
        others = [(len(self.control_experiments), "controller", "--table controllers"),
                  (len(self.codesign_experiments), "co-design", "--table codesign")]
        held = [f"{n} {kind} experiment{'s' if n > 1 else ''} ({table})" for n, kind, table in others if n]
        if held and self.experiments.empty:
            return MissingData(f"{what}: no finished design-task runs in the database, only "
                               f"{' and '.join(held)}; run `{RUN_ALL}`")
        runs = f"finished {learner + ' ' if learner else ''}runs"
        task = " of the design task" if held else ""
        return MissingData(f"{what}: no {runs}{task} in the database; run `{RUN_ALL}`")

    @cached_property
    def all_experiments(self) -> pd.DataFrame:
        """Every experiment with a finished seed, design and control tasks alike."""
        store = self._require_store("experiments")
        frame = store.experiments()
        return frame[frame.seeds > 0].reset_index(drop=True)

    @cached_property
    def kinds(self) -> pd.Series:
        """The task kind (a ``pogo_cli.tasks.TASKS`` entry) of each of :attr:`all_experiments`."""
        return self.all_experiments.config.map(lambda config: task_kind(_as_dict(config)))

    def _of(self, keep: Callable[[object], bool]) -> pd.DataFrame:
        return self.all_experiments[self.kinds.map(keep).astype(bool)].reset_index(drop=True)

    def experiments_of(self, kind) -> pd.DataFrame:
        """The experiments of one task kind (a ``pogo_cli.tasks.TASKS`` entry)."""
        return self._of(lambda k: k is kind)

    @cached_property
    def experiments(self) -> pd.DataFrame:
        """The design task's experiments (the paper's tables and the learners' are about designs):
        no controller drives their actuator."""
        return self._of(lambda k: not k.controls)

    @cached_property
    def control_experiments(self) -> pd.DataFrame:
        """The control task's experiments (controllers on ControlEnv, one design each)."""
        return self._of(lambda k: k.controls and not k.searches_space)

    @cached_property
    def codesign_experiments(self) -> pd.DataFrame:
        """The co-design experiments (a design and its controller learned together: a controller
        on each design of a space)."""
        return self._of(lambda k: k.controls and k.searches_space)

    @cached_property
    def paper_learner_experiments(self) -> pd.DataFrame:
        """The design experiments of the learners whose settings the paper's Table I prints (TD3)."""
        exps = self.experiments
        # Table I describes one learner's settings; conf/agent/*.yaml hold the others'.
        return exps[exps.agent.map(lambda a: a in LEARNERS and LEARNERS[a].paper_hyperparameters).astype(bool)]

    @cached_property
    def backend_twins(self) -> pd.DataFrame:
        """Each TD3 experiment beside its agent.backend=sb3 twin (reports.backends; empty if none)."""
        return backends_table(self.experiments, self.learned, self._require_store("backends").finished_runs())

    def codesign_cases(self, what: str) -> dict:
        """Co-design experiments (reports.codesign.CodesignExperiment) with a stored joint optimum,
        grouped by their problem's hash (one table block or figure per problem); MissingData naming
        the commands when there are none, a note naming each left out for lack of its optimum."""
        if "_codesign" not in self.__dict__:
            exps = self.codesign_experiments
            if exps.empty:
                raise MissingData(f"{what}: no finished co-design runs in the database; run `{RUN_CODESIGN}`")
            self.__dict__["_codesign"] = load_codesign(self._require_store(what), exps)
        cases: dict = {}
        for exp in self.__dict__["_codesign"]:
            if exp.optimum is None:
                self.note(("no-joint-optimum", exp.experiment_id),
                          f"left out {exp.name} (#{exp.experiment_id}): no stored joint optimum of its space and "
                          f"control task; run `pogo optimum task=control codesign={exp.method} "
                          f"space={exp.problem.space.name}` with its overrides (one search serves every method "
                          "on that space and control task)")
                continue
            cases.setdefault(exp.problem.config_hash, []).append(exp)
        if not cases:
            first = self.__dict__["_codesign"][0]
            raise MissingData(f"{what}: no stored joint optimum for any co-design experiment; run `pogo optimum "
                              f"task=control codesign={first.method} space={first.problem.space.name}` with their "
                              "overrides")
        return cases

    def codesign_references(self, exp) -> list[tuple]:
        """The references without learning of a co-design experiment's problem: (label, design,
        max height m, return) of the fixed stutter command at its stored design optimum over the
        same space, and of the co-designed open-loop command (``space=codesign``'s stored optimum),
        each as an episode of the experiment's control task; a note for each not stored."""
        store = self._require_store("codesign")
        cfg = stored_configs.validated(exp.config)
        out = []
        for space, label in ((None, f"stutter command, optimum of space={exp.problem.space.name}"),
                             ("codesign", "co-designed open-loop command, optimum of space=codesign")):
            problem = DesignProblem.from_config(cfg) if space is None else _with_space(cfg, space)
            found = store.find_truth("optimum", problem.config_hash, names=problem.names)
            if found is None:
                self.note(("no-reference", space or exp.problem.space.name),
                          f"codesign: no stored optimum of space={space or exp.problem.space.name}; run `pogo "
                          f"optimum space={space or exp.problem.space.name}` to add its reference row")
                continue
            rollout = _stutter_on(exp, problem, found)
            out.append((label, dict(found.design), rollout.outcomes["max_height"], rollout.episode_return))
        return out

    def controller_cases(self, what: str) -> list:
        """The controller experiments (reports.control.ControllerExperiment) that have a stored
        trajectory optimum; MissingData naming the commands when there are none, a note naming
        each left out for lack of its optimum."""
        if "_controllers" not in self.__dict__:
            exps = self.control_experiments
            if exps.empty:
                raise MissingData(f"{what}: no finished controller runs in the database; run `{RUN_CONTROL}`")
            self.__dict__["_controllers"] = load_controllers(self._require_store(what), exps)
            by_id = exps.set_index("id")
            for exp in self.__dict__["_controllers"]:
                exp.refresh = self.trajectory_optimum_command(_config(by_id.loc[exp.experiment_id]), exp.task)
        loaded = self.__dict__["_controllers"]
        judged = [e for e in loaded if e.optimum is not None]
        for exp in loaded:
            if exp.optimum is None:
                values = _rod_design(exp.task.model)
                design = " ".join(f"{target}={value:g}" for target, value in zip(ROD_TARGETS, values))
                self.note(("no-trajectory-optimum", exp.experiment_id),
                          f"left out {exp.name}: no stored trajectory optimum of its task; run `pogo optimum "
                          f"task=control {design}` with its control overrides")
        if not judged:
            raise MissingData(f"{what}: no stored trajectory optimum for any controller experiment; run "
                              "`pogo optimum task=control` with their overrides")
        return judged

    def budget_problems(self, what: str) -> list:
        """The controller and co-design experiments with a stored ground truth as regret-against-budget
        problems (reports.budget.BudgetProblem): one per controller task and per co-design problem,
        controllers first; MissingData naming the commands where there are neither."""
        if "_budget" in self.__dict__:
            return self.__dict__["_budget"]
        problems, missing = [], []
        store = self._require_store(what)
        runs = store.finished_runs()
        try:
            groups = _control_groups(self.controller_cases(what))
        except MissingData as exc:
            missing.append(str(exc).split(": ", 1)[1])
            groups = {}
        for stem, case in groups.items():
            first = case[0]
            stutter = first.task.stutter_rollout(first.command)
            optimum = first.optimum.value
            references = [(f"stutter command ({stutter.outcomes['max_height']:.4f} m)",
                           (optimum - stutter.episode_return) / optimum if optimum else math.nan)]
            problems.append(budget.BudgetProblem(stem, _control_title(first.task),
                                                 budget.group_series(case, runs), references))
        try:
            cases = self.codesign_cases(what)
        except MissingData as exc:
            missing.append(str(exc).split(": ", 1)[1])
            cases = {}
        for key, case in cases.items():
            first = case[0]
            problem = first.problem
            optimum = first.optimum.value
            references = [(label.split(",")[0] + f" ({height:.4f} m)",
                           (optimum - value) / optimum if optimum else math.nan)
                          for label, _, height, value in self.codesign_references(first)]
            problems.append(budget.BudgetProblem(
                f"{problem.space.name}-{problem.base.settings.name}-{key[:8]}", _codesign_title(problem),
                budget.group_series(case, runs), references))
        if not problems:
            if all(m.startswith("no finished") for m in missing):
                raise MissingData(f"{what}: no finished controller or co-design runs in the database; run "
                                  f"`{RUN_CONTROL}` or `{RUN_CODESIGN}`")
            raise MissingData(f"{what}: " + "; and ".join(missing))
        self.__dict__["_budget"] = problems
        return problems

    def budget_curves(self, what: str) -> list:
        """The budget problems (:meth:`budget_problems`) with a series at two budgets or more, the
        others noted as left out; MissingData naming the command where there are none."""
        problems = self.budget_problems(what)
        drawn = [p for p in problems if any(len(s.points) > 1 for s in p.series)]
        for p in problems:
            if drawn and p not in drawn:
                self.note(("one-budget", p.key), f"{what}: left out {p.title}: each of its learners or methods "
                          "was run at one budget only")
        if not drawn:
            raise MissingData(f"{what}: no learner or co-design method was run at two budgets or more; run e.g. "
                              "`pogo run -m task=control agent=ppo episodes=100,1000`")
        return drawn

    @cached_property
    def paper_cases(self) -> dict[int, tuple[str, str]]:
        """Experiment id -> (space, reward) for the experiments that are one of the paper's four cases.

        A paper case has the preset's space, reward, model (reference), command
        and TD3 settings exactly; the number of episodes and seeds may differ.
        Only these get the paper's published values and appear in its figures,
        so other models, spaces or learners are never mixed in.
        """
        keys = ("space", "reward", "model", "command", "agent", "env")
        presets = {}
        for space in SPACES:
            for reward in ("height", "target"):
                dump = load([f"space={space}", f"reward={reward}"]).model_dump(mode="json")
                presets[(space, reward)] = {k: dump[k] for k in keys}
        cases = {}
        for _, exp in self.experiments.iterrows():
            config = exp.config if isinstance(exp.config, dict) else json.loads(exp.config)
            for case, preset in presets.items():
                if all(config.get(k) == v for k, v in preset.items()):
                    cases[int(exp.id)] = case
        return cases

    @cached_property
    def representative(self) -> pd.DataFrame:
        """One experiment per paper case (space, reward): the one with most seeds (newest on a tie)."""
        exps = self.experiments
        exps = exps[exps.id.isin(list(self.paper_cases))]
        if exps.empty:
            return exps
        ordered = exps.sort_values(["seeds", "id"], ascending=[False, False])
        return ordered.drop_duplicates(["space", "reward"]).sort_values("id").reset_index(drop=True)

    @cached_property
    def learned(self) -> pd.DataFrame:
        """v_learned_designs of TD3 experiments: their last episode is what the agent learned.

        A sampler's last episode is just its last trial, so the paper's tables
        and figures of learned designs leave sampler learners out; the
        learners table judges them by their recommendations.
        """
        store = self._require_store("learned designs")
        frame = store.learned_designs()
        frame = frame[frame.experiment_id.isin(self.experiments.id.tolist())]  # not a controller's design
        return frame[frame.agent.map(learns_last_episode).astype(bool)].reset_index(drop=True)

    def require_learned(self, what: str) -> pd.DataFrame:
        learned = self.learned
        if learned.empty:
            raise self.no_design_runs(what, "TD3")
        return learned

    @cached_property
    def curves(self) -> pd.DataFrame:
        """Per representative experiment and episode: mean and std (ddof=0) over seeds."""
        reps = self.representative
        if reps.empty:
            return pd.DataFrame()
        store = self._require_store("learning curves")
        episodes = store.episodes(reps.id.tolist(), columns="experiment_id, space, reward_name, "
                                  f"episode, {', '.join(ROD_DESIGN)}, height, reward")
        grouped = episodes.groupby(["experiment_id", "space", "reward_name", "episode"], sort=True)
        stats = grouped[[*ROD_DESIGN, "height", "reward"]].agg(["mean", lambda s: s.std(ddof=0)])
        stats.columns = [f"{col}_{'mean' if how == 'mean' else 'std'}" for col, how in stats.columns]
        return stats.reset_index()

    def optimum_of(self, config: dict):
        """The stored optimum of an experiment's (space, model, command, reward), or None."""
        store = self._require_store("optima")
        identity = truth_identity(config["space"], config["model"], config["command"], config["reward"])
        found = store.find_truth("optimum", truth_hash(identity))
        if found is not None:

            self._note_if_stale(lambda: stored_configs.design_problem(config), found)
        return found

    def _note_if_stale(self, problem_of, found) -> None:
        """A note (once per optimum) when a stored design optimum's design no longer simulates to
        its stored value: found with older physics (before 0.9's grazing contacts), so regrets
        against it are off by that much. ``problem_of`` builds its DesignProblem."""
        try:
            problem = problem_of()
            stale = design_truth.is_stale(problem, found)
        except (UsageError, KeyError, TypeError, ValueError):  # a config today's pogo cannot rebuild
            return
        today = design_truth.current_value(problem, found).height if stale else None
        # Only a stored value above today's is worth a note: one below it makes a learner beat
        # the optimum, which the reports refuse in one line naming the refresh already.
        if stale and today < found.height:
            self.note(("stale-optimum", problem.config_hash),
                      f"the stored optimum of space={problem.space.name} (max height {found.height:.9g} m) was "
                      f"found with older physics: its design gives {today:.9g} m today; run `pogo optimum "
                      f"space={problem.space.name} --refresh` (with the experiment's overrides) to judge against "
                      "today's")

    def optimum_for(self, overrides: list[str], what: str):
        """The stored optimum of these overrides (with the report's own), or MissingData naming the command.

        A key these overrides set replaces the report's override of it (the
        report's `space=narrow` does not reach the co-design optimum's `space=codesign`).
        """
        mine = {_override_key(o) for o in overrides}
        merged = [*overrides, *(o for o in self.overrides if _override_key(o) not in mine)]
        spec = load_problem(merged)
        found = self._require_store(what).find_truth("optimum", spec.config_hash, names=spec.space.names)
        if found is None:
            raise MissingData(f"{what}: no stored optimum of {' '.join(overrides)}; run "
                              f"`{shlex.join(['pogo', 'optimum', *merged])}`")
        self._note_if_stale(lambda: spec, found)
        return spec, found

    @cached_property
    def learner_cases(self) -> dict[str, list]:
        """Experiments with a stored optimum, as LearnerExperiments, grouped by what the optimum
        depends on (space, model, command, reward); keys are figure-name stems.

        Raises MissingData naming `pogo optimum` when no experiment has one;
        :meth:`note_left_out` names the experiments left out for lack of one.
        A (space, reward) stem that several cases share, or that differs only in
        letter case or characters a file name cannot hold, gets the first 8
        digits of each case's hash (``narrow-height-1a2b3c4d``). Multi-objective
        experiments have no single optimum: they are judged by ``--table pareto``.
        """
        exps = self.experiments
        if exps.empty:
            raise self.no_design_runs("learners")
        exps = exps[~exps.config.map(lambda c: _multi_objective(_as_dict(c))).astype(bool)]
        if exps.empty:
            raise MissingData("learners: no finished single-objective runs in the database (multi-objective "
                              f"ones are in --table pareto); run `{RUN_ALL}`")
        store = self._require_store("learners")
        judged, missing = [], {}
        for _, exp in exps.iterrows():
            config = _config(exp)
            found = self.optimum_of(config)
            identity = truth_identity(config["space"], config["model"], config["command"], config["reward"])
            if found is None:
                missing.setdefault(truth_hash(identity), []).append(exp)
            else:
                judged.append((exp, found, truth_hash(identity)))
        if not judged:
            exp = next(iter(missing.values()))[0]
            raise MissingData(f"learners: no stored optimum for {exp['name']}; run `pogo optimum "
                              f"space={exp.space} reward={exp.reward}` with its model and command overrides")
        # One command per missing optimum (experiments of one problem share it).
        self.__dict__["_left_out"] = [(self.optimum_command(_config(group[0])), group)
                                      for group in missing.values()]
        runs = store.finished_runs()
        traces = store.reward_traces([int(exp.id) for exp, _, _ in judged])
        by_run = {run_id: g.reward.to_numpy() for run_id, g in traces.groupby("run_id", sort=False)}
        slugs: dict[str, str] = {}
        for exp, _, key in judged:
            slugs.setdefault(key, f"{_slug(exp.space)}-{_slug(exp.reward)}")
        stems = _case_stems(slugs)
        cases: dict[str, list] = {}
        for exp, found, key in judged:
            mine = runs[runs.experiment_id == exp.id]
            seeds = tuple(SeedTrace(int(r.seed), by_run[int(r.run_id)],
                                    None if pd.isna(r.recommended_reward) else float(r.recommended_reward),
                                    None if pd.isna(r.wall_s) else float(r.wall_s))
                          for r in mine.itertuples())
            cases.setdefault(stems[key], []).append(LearnerExperiment(
                int(exp.id), exp["name"], exp.agent, exp.space, exp.reward, float(found.value), seeds))
        return cases

    @cached_property
    def pareto_cases(self) -> dict[str, list]:
        """Multi-objective experiments with a stored reference front, as ParetoExperiments grouped
        by the problem the front belongs to (space, model, command, reward); keys are the stems of
        their ``pareto-regret`` figures, made as :attr:`learner_cases` makes its stems.

        Raises MissingData when there is no multi-objective experiment, or none with a reference
        front (naming the `pogo optimum` command that stores it); :meth:`note_pareto` names the
        experiments left out for lack of one. :attr:`pareto_stems` names each experiment's
        ``pareto`` figure.
        """
        exps = self.experiments
        exps = exps[exps.config.map(lambda c: _multi_objective(_as_dict(c))).astype(bool)]
        if exps.empty:
            raise MissingData(f"pareto: no finished multi-objective runs in the database; run `{RUN_PARETO}`")
        store = self._require_store("pareto")
        judged, missing, fronts = [], {}, {}
        for _, exp in exps.iterrows():
            problem = stored_configs.design_problem(_config(exp))
            key = problem.config_hash
            if key not in fronts:
                fronts[key] = store.find_truth("front", key, names=problem.names, reward=problem.reward)
            if fronts[key] is None:
                missing.setdefault(key, []).append(exp)
            else:
                judged.append((exp, problem, key))
        if not judged:
            exp = next(iter(missing.values()))[0]
            raise MissingData(f"pareto: no stored reference front for {_printable(exp['name'])}; run "
                              f"{self._optimum_hint(exp)}")
        self.__dict__["_pareto_left_out"] = list(missing.values())
        runs = store.finished_runs()
        values = store.episode_values([int(exp.id) for exp, _, _ in judged], kinds=["objective"],
                                      finished_only=True)
        by_run = {int(run_id): g.pivot(index="episode", columns="name", values="value").sort_index()
                  for run_id, g in values.groupby("run_id", sort=False)}
        made = []
        for exp, problem, key in judged:
            reward = problem.reward
            seeds = []
            for r in runs[runs.experiment_id == exp.id].itertuples():
                table = by_run.get(int(r.run_id))
                if table is None or table.empty:  # a finished run with no evaluations stored
                    continue
                points = table.reindex(columns=list(reward.objective_names)).to_numpy(dtype=float)
                seeds.append(ParetoSeed(int(r.seed), points, None if pd.isna(r.wall_s) else float(r.wall_s)))
            if not seeds:
                continue
            front = fronts[key].front
            made.append((key, ParetoExperiment(
                int(exp.id), exp["name"], exp.agent, exp.space, exp.reward, tuple(reward.objective_names),
                tuple(reward.directions), tuple(UNITS.get(o.outcome, "") for o in reward.objectives),
                tuple(float(o.reference) for o in reward.objectives), np.asarray(front.objectives), tuple(seeds))))
        if not made:
            raise MissingData("pareto: the finished multi-objective runs have no evaluations stored")
        slugs: dict[str, str] = {}
        for key, e in made:
            slugs.setdefault(key, f"{_slug(e.space)}-{_slug(e.reward)}")
        stems = _case_stems(slugs)
        cases: dict[str, list] = {}
        for key, e in made:
            cases.setdefault(stems[key], []).append(e)
        # An experiment named like a regret figure ("regret-narrow-height-energy") gets its id.
        taken = {f"regret-{stem}".casefold() for stem in cases}
        named = _unique_stems([(e.experiment_id, e.name) for _, e in made])
        self.__dict__["_pareto_stems"] = {i: f"{s}-e{i}" if s.casefold() in taken else s for i, s in named.items()}
        return cases

    @property
    def pareto_stems(self) -> dict[int, str]:
        """Experiment id -> the stem of its ``pareto`` figure (after ``pareto-``)."""
        self.pareto_cases  # noqa: B018 (sets it)
        return self.__dict__["_pareto_stems"]

    def _optimum_hint(self, exp) -> str:
        """The `pogo optimum` command that stores the ground truth of a stored experiment, in backticks."""
        command = self.optimum_command(_config(exp))
        return (f"`{command}`" if command else
                f"`pogo optimum space={exp.space} reward={exp.reward}` with its model and command overrides")

    def note_pareto(self, what: str) -> None:
        """One note per multi-objective problem without a reference front (the experiments ``what``
        leaves out, and the command that adds them), and one per experiment some seed of which beat
        its reference front (the front is not the true one: the command that searches again)."""
        cases = self.pareto_cases
        for exps in self.__dict__.get("_pareto_left_out", []):
            listed = ", ".join(f"{int(e.id)} {_printable(e['name'])}" for e in exps)
            one = len(exps) == 1
            which = (f"experiment {listed}, which has" if one else f"experiments {listed}, which have")
            self.note(("pareto left out", int(exps[0].id)),
                      f"{what}: left out {which} no stored reference front; run {self._optimum_hint(exps[0])} "
                      f"to include {'it' if one else 'them'}")
        for case in cases.values():
            for e in case:
                if ("pareto beaten", e.experiment_id) in self.__dict__.get("_noted", set()):
                    continue
                seeds = pareto.beaten(e)
                if seeds:
                    row = self.experiments[self.experiments.id == e.experiment_id].iloc[0]
                    command = self.optimum_command(_config(row))
                    again = (f"`{command} --refresh`" if command else
                             f"`pogo optimum space={e.space} reward={e.reward} --refresh` with its model and "
                             "command overrides")
                    self.note(("pareto beaten", e.experiment_id),
                              f"{what}: experiment {e.experiment_id} {_printable(e.name)}: seed"
                              f"{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))} beat the stored "
                              f"reference front (negative hypervolume regret); run {again} to search again")

    def note_left_out(self, what: str) -> None:
        """One note per missing optimum: the experiments ``what`` leaves out, and the command that adds them."""
        self.learner_cases  # noqa: B018 (finds what is left out)
        for command, exps in self.__dict__.get("_left_out", []):
            listed = ", ".join(f"{int(e.id)} {_printable(e['name'])}" for e in exps)
            one = len(exps) == 1
            which = (f"experiment {listed}, which has" if one else f"experiments {listed}, which have")
            run = (f"`{command}`" if command else
                   f"`pogo optimum space={exps[0].space} reward={exps[0].reward}` with its model and "
                   "command overrides")
            self.note(("left out", int(exps[0].id)),
                      f"{what}: left out {which} no stored optimum; run {run} to include "
                      f"{'it' if one else 'them'}")

    def optimum_command(self, config: dict) -> str | None:
        """The `pogo optimum ...` command whose optimum judges an experiment of this stored config.

        Each of space, reward, model and command is a preset or a preset with
        key overrides; the command is checked to compose exactly that problem
        (None where no such command is found).
        """
        try:
            want = truth_hash(truth_identity(config["space"], config["model"], config["command"],
                                             config["reward"]))
            overrides = [o for group in ("space", "reward", "model", "command")
                         for o in self._preset_overrides(group, config[group])]
            if load_problem(overrides).config_hash == want:
                return shlex.join(["pogo", "optimum", *overrides])
        except (UsageError, KeyError, TypeError):
            pass
        return None

    def trajectory_optimum_command(self, config: dict, task) -> str | None:
        """The `pogo optimum task=control ... --refresh` command that searches again the trajectory
        optimum of a controller experiment's ``task`` (control.task.ControlTask) of this stored
        config: its model and control presets with the keys that differ, checked to compose exactly
        that task (None where no such command is found)."""
        try:
            # Keys the stored section lacks (added since it was stored) as this release reads them.
            stored = config["control"]
            read = ControlConfig.model_validate(stored).model_dump(mode="json")
            control = {**{k: v for k, v in read.items() if k not in stored}, **stored}
            overrides = ["task=control", *self._preset_overrides("model", config["model"]),
                         *self._preset_overrides("control", control)]
            if ControlTask.from_config(load(overrides)).config_hash == task.config_hash:
                return shlex.join(["pogo", "optimum", *overrides, "--refresh"])
        except (UsageError, KeyError, TypeError, ValueError):
            pass
        return None

    def _preset_overrides(self, group: str, section) -> list[str]:
        """Overrides that give a config group this stored section: its preset, then keys that differ."""
        cache = self.__dict__.setdefault("_presets", {})
        if group not in cache:
            cache[group] = {o: load([f"{group}={o}"]).model_dump(mode="json")[group]
                            for o in group_options(group)}
        presets = cache[group]
        default = default_choice(group)
        always = group in ("space", "reward")  # the problem's name; model and command only if not the default
        for option, preset in presets.items():
            if preset == section:
                return [f"{group}={option}"] if always or option != default else []
        named = [o for o, p in presets.items() if isinstance(section, dict) and "name" in p
                 and p["name"] == section.get("name")]
        option = named[0] if named else default
        base = presets[option]
        overrides = [f"{group}={option}"] if always or option != default else []
        for key in base:
            if key not in section:
                overrides.append(f"~{group}.{key}")
        for key, value in _leaves(section):
            old = _leaf(base, key)
            if old is _ABSENT:  # a key (a design variable) the preset lacks
                overrides.append(f"+{group}.{key}={_hydra_value(value)}")
            elif old != value:
                overrides.append(f"{group}.{key}={_hydra_value(value)}")
        return overrides

    def sweep(self, space: str) -> pd.DataFrame:
        store = self._require_store(f"design-space-{space}")
        points = store.latest_sweep(space, self.normalised("model"), self.normalised("command"))
        if points is None:
            raise MissingData(f"design-space-{space}: no sweep of the {space} space; "
                              f"run `pogo sweep space={space}`")
        return points


def _simulate_mean_design(config: dict, stiffness: float, damping: float):
    """The jump of a stored experiment's problem at one spring constant (N/m) and damping ratio."""

    return stored_configs.design_problem(config).simulate_rod(stiffness, damping)


def _rod_design(model) -> tuple:
    """A model's values of the rod's design keys (physics.params.ROD_DESIGN), as it holds them."""
    return tuple(getattr(model, key) for key in ROD_DESIGN)


def _config(experiment) -> dict:
    return _as_dict(experiment.config)


def _as_dict(config) -> dict:
    return config if isinstance(config, dict) else json.loads(config)


def _multi_objective(config: dict) -> bool:
    """Whether a stored experiment's reward has several objectives (its ground truth is a front)."""
    reward = config.get("reward")
    return isinstance(reward, dict) and bool(reward.get("objectives"))


def _case_stems(slugs: dict[str, str]) -> dict[str, str]:
    """Case key (a problem's hash) -> its (space, reward) slug, or ``<slug>-<first 8 digits of the
    hash>`` where cases share a slug (ignoring letter case): another model or command."""
    shared = Counter(slug.casefold() for slug in slugs.values())
    return {key: slug if shared[slug.casefold()] == 1 else f"{slug}-{key[:8]}" for key, slug in slugs.items()}


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def _unique_stems(named: list[tuple[int, str]]) -> dict[int, str]:
    """Experiment id -> its slugged name, or ``<slug>-e<id>`` where that slug is not unique.

    Slugs compare ignoring letter case (macOS and Windows file systems do), and
    after slugging (``a/b`` and ``a_b``, stored by older versions, are one file
    name). A plain slug that equals another's ``-e<id>`` form is suffixed too.
    """
    slugs = {i: _slug(n) for i, n in named}
    count = Counter(s.casefold() for s in slugs.values())
    suffixed = {i for i, s in slugs.items() if count[s.casefold()] > 1}
    stems = {i: f"{s}-e{i}" if i in suffixed else s for i, s in slugs.items()}
    taken = Counter(s.casefold() for s in stems.values())
    return {i: f"{s}-e{i}" if i not in suffixed and taken[s.casefold()] > 1 else s
            for i, s in stems.items()}


def _printable(name: str) -> str:
    """A stored name as one line of text (names stored by older versions may hold anything)."""
    return name if name.isprintable() else ascii(name)


def _override_key(override: str) -> str:
    """The key (or config group) an override sets: ``~space.x`` -> ``space.x``, ``space=broad`` -> ``space``."""
    return override.split("=", 1)[0].lstrip("+~")


def _leaves(node, prefix: str = "") -> list[tuple[str, object]]:
    if isinstance(node, dict):
        return [leaf for key, value in node.items() for leaf in _leaves(value, f"{prefix}{key}.")]
    return [(prefix.rstrip("."), node)]


_ABSENT = object()


def _leaf(node, dotted: str):
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return _ABSENT
        node = node[part]
    return node


def _hydra_value(value) -> str:
    """A value as Hydra's override grammar reads it back."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str) and re.fullmatch(r"[A-Za-z_][A-Za-z0-9_./-]*", value):
        return value
    if isinstance(value, dict):  # Hydra's dict grammar: unquoted keys (JSON's are refused)
        return "{" + ",".join(f"{k}:{_hydra_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list) and any(isinstance(v, dict) for v in value):  # a reward's objectives
        return "[" + ",".join(_hydra_value(v) for v in value) + "]"
    return json.dumps(value) if isinstance(value, (str, list)) else str(value)


def _draw_variable_curves(data: ReportData) -> list[tuple[str, object]]:
    """One figure per experiment, named after it; experiments whose names collide get ``-e<id>``."""
    # matplotlib (0.65 s) only when a figure is drawn: reports.figures imports it, and the tables
    # (`pogo report --table`) never need it.
    from pogo_cli.reports import figures

    exps = data.experiments
    if exps.empty:
        raise data.no_design_runs("variables-vs-episode")
    store = data._require_store("variables-vs-episode")
    variables = store.experiment_variables()
    stems = _unique_stems([(int(e.id), e["name"]) for _, e in exps.iterrows()])
    pairs = []
    for _, exp in exps.iterrows():
        values = store.design_values([exp.id])
        if values.empty:
            continue
        curves = (values.groupby(["variable", "episode"]).value
                  .agg(["mean", lambda v: v.std(ddof=0)]).reset_index())
        curves.columns = ["variable", "episode", "mean", "std"]
        mine = variables[variables.experiment_id == exp.id].sort_values("position")
        units = dict(zip(mine["name"], mine["unit"]))
        name, episodes = _printable(exp["name"]), _config(exp).get("episodes")
        stem = f"variables-vs-episode-{stems[int(exp.id)]}"
        title = (f"{exp['name']} ({exp.seeds} seeds)" if stems[int(exp.id)] == _slug(exp["name"])
                 else f"{exp['name']}, experiment {int(exp.id)} ({exp.seeds} seeds x {episodes} episodes)")
        data.described[stem] = (f"experiment {int(exp.id)} {name} (agent {exp.agent}, {exp.seeds} "
                                f"seeds x {episodes} episodes)")
        pairs.append((stem, figures.variable_curves(curves, units, title)))
    return pairs


def _draw_codesign_jump(data: ReportData) -> list[tuple[str, object]]:
    # matplotlib only when a figure is drawn (see _draw_variable_curves).
    from pogo_cli.reports import figures

    spec, best = data.optimum_for(["space=codesign"], "codesign-jump")
    fixed_spec, fixed = data.optimum_for(["space=narrow"], "codesign-jump")
    # Stored designs are read by name: JSONB (PostgreSQL) reorders a mapping's keys.
    design, f_design = best.values(spec.space.names), fixed.values(fixed_spec.space.names)
    model, command = spec.parameters(design)
    f_model, f_command = fixed_spec.parameters(f_design)
    codesigned, paper = spec.simulate(design), fixed_spec.simulate(f_design)
    (stiffness, _), (f_stiffness, _) = _rod_design(model), _rod_design(f_model)
    return [("codesign-jump", figures.codesign_jump(
        codesigned, paper,
        f"co-designed: k {stiffness:.0f} N/m, pause {command.pause * 1e3:.0f} ms, strokes "
        f"{command.stroke_down * 1e3:.1f}/{command.stroke_up * 1e3:.1f} mm ({best.height:.4f} m)",
        f"paper's command: k {f_stiffness:.0f} N/m, pause {f_command.pause * 1e3:.0f} ms "
        f"({fixed.height:.4f} m)"))]


def _control_groups(experiments) -> dict[str, list]:
    """Controller experiments grouped by their task's ground truth (design and control settings);
    keys are figure-name stems: the control preset, the design, the reward."""
    groups: dict[str, list] = {}
    hashes: dict[str, str] = {}
    for exp in experiments:
        task = exp.task
        stiffness, damping = _rod_design(task.model)
        stem = _slug(f"{task.settings.name}-k{stiffness:g}-{_DAMPING}{damping:g}-{task.settings.reward}")
        if hashes.setdefault(stem, task.config_hash) != task.config_hash:
            stem = f"{stem}-{task.config_hash[:8]}"
        groups.setdefault(stem, []).append(exp)
    return groups


def _control_title(task) -> str:
    stiffness, damping = _rod_design(task.model)
    return (f"control {task.settings.name}, k {stiffness:g} N/m, {_DAMPING} {damping:g}, "
            f"reward {task.settings.reward}")


def _codesign_title(problem) -> str:
    return (f"space {problem.space.name}, control {problem.base.settings.name}, "
            f"reward {problem.base.settings.reward}")


def _controller_label(exp, case) -> str:
    """The learner where one experiment per learner shares the figure, else the experiment's name
    (and id, where names repeat too): a label never stands for two experiments."""
    if [e.agent for e in case].count(exp.agent) == 1:
        return exp.agent
    return exp.name if [e.name for e in case].count(exp.name) == 1 else f"{exp.name} (#{exp.experiment_id})"


def _draw_control(name: str, data: ReportData) -> list[tuple[str, object]]:
    # matplotlib only when a figure is drawn (see _draw_variable_curves).
    from pogo_cli.reports import figures

    pairs = []
    for stem, case in _control_groups(data.controller_cases(name)).items():
        first = case[0]
        task = first.task
        title = _control_title(task)
        stutter = task.stutter_rollout(first.command)
        listed = ", ".join(f"{e.experiment_id} {_printable(e.name)}" for e in case)
        data.described[f"{name}-{stem}"] = f"{title}: experiment{'s' if len(case) > 1 else ''} {listed}"
        if name == "control-learning-curves":
            for exp in case:
                control.check_against_optimum(exp)
            end = int(max(exp.curves.steps.max() for exp in case))
            grid = np.linspace(1, end, 400)
            bands = {f"{_controller_label(e, case)} ({len(e.seeds)} seeds)": control.learning_bands(e, grid)
                     for e in case}
            pairs.append((f"{name}-{stem}", figures.control_learning_curves(
                grid, bands, first.optimum.height, stutter.outcomes["max_height"], title)))
        else:
            rollouts = {}
            for exp in case:
                control.check_against_optimum(exp)
                rollout, seed = control.best_rollout(data._require_store(name), exp)
                rollouts[f"{_controller_label(exp, case)}, best seed {seed} "
                         f"({rollout.outcomes['max_height']:.4f} m)"] = rollout
            best = task.rollout(first.optimum.commands)
            rollouts[f"trajectory optimum ({best.outcomes['max_height']:.4f} m)"] = best
            rollouts[f"stutter command ({stutter.outcomes['max_height']:.4f} m)"] = stutter
            pairs.append((f"{name}-{stem}", figures.control_trajectories(rollouts, title)))
    return pairs


def _with_space(cfg, space: str):
    """The design problem of ``cfg``'s model, command and reward on another space preset
    (conf/space/<space>.yaml)."""
    dump = cfg.model_dump(mode="json")
    return stored_configs.design_problem({"space": compose([f"space={space}"])["space"],
                                      "model": dump["model"], "command": dump["command"], "reward": dump["reward"]})


def _stutter_on(exp, problem, found):
    """The stutter command of a design problem's stored optimum ``found`` (its model keys and
    command keys applied), as an episode of a co-design experiment's control task."""
    values = [found.design[n] for n in problem.names]
    _, command = problem.parameters(values)
    model = {v.key: float(x) for v, x in zip(problem.space.variables, values) if v.section == "model"}
    return exp.problem.base.with_model(**model).stutter_rollout(command)


def _draw_codesign(name: str, data: ReportData) -> list[tuple[str, object]]:
    # matplotlib only when a figure is drawn (see _draw_variable_curves).
    from pogo_cli.reports import figures

    pairs = []
    for key, case in data.codesign_cases(name).items():
        first = case[0]
        problem = first.problem
        stem = f"{name}-{problem.space.name}-{problem.base.settings.name}-{key[:8]}"
        title = _codesign_title(problem)
        data.described[stem] = f"{title}: experiments " + ", ".join(
            f"{e.experiment_id} {_printable(e.name)}" for e in case)
        for exp in case:
            codesign.check_against_optimum(exp)
        references = data.codesign_references(first)
        labels = {e.experiment_id: _codesign_label(e, case) for e in case}
        if name == "codesign-designs":
            pairs.append((stem, figures.codesign_designs(
                {labels[e.experiment_id]: e.curves for e in case}, problem.space, first.optimum.vector, title)))
        elif name == "codesign-heights":
            end = int(max(e.curves.spent.max() for e in case))
            grid = np.linspace(1, end, 400)
            bands = {f"{labels[e.experiment_id]} ({len(e.seeds)} seeds)": codesign.height_bands(e, grid) for e in case}
            stutter = references[0][2] if references else float("nan")
            pairs.append((stem, figures.codesign_heights(grid, bands, first.optimum.height, stutter, title)))
        else:
            rollouts = {}
            for exp in case:
                rollout, seed = codesign.best_final_rollout(data._require_store(name), exp)
                rollouts[f"{labels[exp.experiment_id]}, best seed {seed} "
                         f"({rollout.outcomes['max_height']:.4f} m)"] = rollout
            design = first.optimum.vector
            best = problem.task(design).rollout(first.optimum.commands)
            rollouts[f"joint optimum ({best.outcomes['max_height']:.4f} m)"] = best
            stutter = _stutter_rollout(data, first)
            if stutter is not None:
                rollouts[f"stutter at its optimum ({stutter.outcomes['max_height']:.4f} m)"] = stutter
            pairs.append((stem, figures.control_trajectories(rollouts, title)))
    return pairs


def _stutter_rollout(data, exp):
    """The stutter command at its design optimum over the experiment's space, as an episode of its
    control task (None where that optimum is not stored)."""
    cfg = stored_configs.validated(exp.config)
    problem = DesignProblem.from_config(cfg)
    found = data._require_store("codesign").find_truth("optimum", problem.config_hash, names=problem.names)
    return None if found is None else _stutter_on(exp, problem, found)


def _codesign_label(exp, case) -> str:
    """The method (and its learner) where that names one experiment of the case, else the name."""
    label = f"{exp.label}, {exp.agent}"
    if [f"{e.label}, {e.agent}" for e in case].count(label) == 1:
        return label
    return exp.name if [e.name for e in case].count(exp.name) == 1 else f"{exp.name} (#{exp.experiment_id})"


def _learner_label(exp, case) -> str:
    names = [e.name for e in case]
    agents = [e.agent for e in case]
    if agents.count(exp.agent) == 1:  # one experiment per learner: the learner names it
        label = exp.agent
    else:
        label = exp.name if names.count(exp.name) == 1 else f"{exp.name} (#{exp.experiment_id})"
    budgets = {e.budget for e in case}
    return label if len(budgets) == 1 else f"{label}, {exp.budget} evaluations"


def _draw_learners(name: str, data: ReportData) -> list[tuple[str, object]]:
    # matplotlib only when a figure is drawn (see _draw_variable_curves).
    from pogo_cli.reports import figures

    try:
        cases = data.learner_cases
    except MissingData as exc:  # "learners: why" names this figure instead
        raise MissingData(f"{name}: {str(exc).split(': ', 1)[1]}") from None
    data.note_left_out(name)
    pairs = []
    for stem, case in cases.items():
        first = case[0]
        if first.optimum == 0.0:  # relative regret is undefined: nothing to draw on log axes
            data.note(("zero-optimum", name, stem),
                      f"skipped figure {name}-{stem}: the optimum of this problem is 0, so relative "
                      "regret is undefined")
            continue
        title = f"{first.space} space, reward {first.reward}: {len(case)} learners"
        listed = ", ".join(f"{e.experiment_id} {_printable(e.name)}" for e in case)
        data.described[f"{name}-{stem}"] = (
            f"{_printable(first.space)} space, reward {first.reward} (optimum {first.optimum:.9g}): "
            f"experiment{'s' if len(case) > 1 else ''} {listed}")
        if name == "learner-regret":
            bands = {_learner_label(e, case): learners.regret_bands(e) for e in case}
            pairs.append((f"{name}-{stem}", figures.learner_regret(bands, title)))
        else:
            budget = max(e.budget for e in case)
            grid = np.unique(np.geomspace(1, budget, 400).round().astype(int))
            curves = {_learner_label(e, case): learners.runtime_ecdf(e, grid) for e in case}
            pairs.append((f"{name}-{stem}", figures.learner_ecdf(grid, curves, learners.TARGETS, title)))
    return pairs


def _axis_label(name: str, unit: str) -> str:
    return f"{name} ({unit})" if unit not in ("", "-", None) else name


def _draw_pareto(data: ReportData) -> list[tuple[str, object]]:
    """One figure per multi-objective experiment: its fronts against the reference front."""
    # matplotlib only when a figure is drawn (see _draw_variable_curves).
    from pogo_cli.reports import figures

    cases = data.pareto_cases
    data.note_pareto("pareto")
    stems = data.pareto_stems
    pairs = []
    for exp in sorted((e for case in cases.values() for e in case), key=lambda e: e.experiment_id):
        names, units = exp.objective_names, exp.units
        stem = f"pareto-{stems[exp.experiment_id]}"
        title = f"{exp.name} ({len(exp.seeds)} seeds x {exp.budget} evaluations)"
        if stems[exp.experiment_id] != _slug(exp.name):
            title = f"{exp.name}, experiment {exp.experiment_id} ({len(exp.seeds)} seeds x {exp.budget} evaluations)"
        if len(names) > 2:
            title += f"\nprojection on {names[0]} and {names[1]} of {len(names)} objectives"
        reference = pareto.reference_text(names, exp.reference, units)
        data.described[stem] = (
            f"experiment {exp.experiment_id} {_printable(exp.name)} (agent {exp.agent}, {len(exp.seeds)} seeds x "
            f"{exp.budget} evaluations) against the reference front of {_printable(exp.space)} space, reward "
            f"{exp.reward} ({len(exp.front)} points; reference point {reference})")
        pairs.append((stem, figures.pareto_front(
            exp.front, pareto.seed_fronts(exp), pareto.combined_front(exp),
            (_axis_label(names[1], units[1]), _axis_label(names[0], units[0])), exp.agent, reference, title)))
    return pairs


def _draw_pareto_regret(data: ReportData) -> list[tuple[str, object]]:
    """One figure per multi-objective problem: each learner's relative hypervolume regret."""
    # matplotlib only when a figure is drawn (see _draw_variable_curves).
    from pogo_cli.reports import figures

    cases = data.pareto_cases
    data.note_pareto("pareto-regret")
    pairs = []
    for stem, case in cases.items():
        first = case[0]
        attainable = first.reference_hypervolume
        if not attainable > 0:  # relative regret is undefined
            data.note(("zero-front", stem),
                      f"skipped figure pareto-regret-{stem}: the reference front's hypervolume is 0, so relative "
                      "regret is undefined")
            continue
        title = f"{first.space} space, reward {first.reward}: {len(case)} learners"
        listed = ", ".join(f"{e.experiment_id} {_printable(e.name)}" for e in case)
        data.described[f"pareto-regret-{stem}"] = (
            f"{_printable(first.space)} space, reward {first.reward} (reference front hypervolume "
            f"{attainable:.9g}): experiment{'s' if len(case) > 1 else ''} {listed}")
        bands = {_learner_label(e, case): pareto.regret_bands(e) for e in case}
        pairs.append((f"pareto-regret-{stem}", figures.pareto_regret(bands, title)))
    return pairs


def draw(name: str, data: ReportData) -> list[tuple[str, object]]:
    """(file stem, Figure) pairs for one named figure (its entry of reports.artifacts); raises
    MissingData, naming it, if it cannot be drawn, UsageError for an unknown name."""
    return artifact(FIGURE, name).make(data)


def draw_named(name: str, data: ReportData) -> list[tuple[str, object]]:
    """The pairs of figure ``name`` (:func:`draw`), or the one file of that name that a
    per-experiment or per-case figure draws (``pareto-NAME``); MissingData naming the files
    there are when none is called so, UsageError for an unknown name."""
    families = figure_families(name)
    if not families:
        raise unknown(FIGURE, name)
    if families == [name]:
        return draw(name, data)
    drawn: list[str] = []
    for family in families:
        try:
            pairs = draw(family, data)
        except MissingData:
            if family == families[-1] and not drawn:
                raise
            continue
        chosen = [(stem, fig) for stem, fig in pairs if stem == name]
        _close([fig for stem, fig in pairs if stem != name])
        if chosen:
            return chosen
        drawn += [stem for stem, _ in pairs]
    raise MissingData(f"{name}: no such figure in this database; "
                      + (f"it draws {', '.join(drawn)}" if drawn else f"see `pogo report --figure {families[-1]}`"))


def _close(figs) -> None:
    # matplotlib only once figures are drawn: only figure paths call this.
    import matplotlib.pyplot as plt

    for fig in figs:
        plt.close(fig)


def table(name: str, data: ReportData) -> pd.DataFrame:
    """One named table (its entry of reports.artifacts); raises MissingData, naming it, if the
    database lacks what it needs, UsageError for an unknown name."""
    return artifact(TABLE, name).make(data)


# -- the build functions of the tables and figures, each registered in reports.artifacts ----------

def _table_learned_params(data: ReportData) -> pd.DataFrame:
    return tables.learned_params(data.require_learned("learned-params"), data.paper_cases)


def _table_hyperparameters(data: ReportData) -> pd.DataFrame:
    exps = data.paper_learner_experiments
    if exps.empty:
        raise data.no_design_runs("hyperparameters", "TD3")
    return tables.hyperparameters(exps)


def _table_model_params(data: ReportData) -> pd.DataFrame:
    model, command = data.physics
    return tables.model_params(model, command)


def _table_learned_designs(data: ReportData) -> pd.DataFrame:
    name = "learned-designs"
    learned = data.require_learned(name)
    store = data._require_store(name)
    optima = {}
    for _, exp in data.experiments.iterrows():
        config = _config(exp)
        if _multi_objective(config):  # a reference front, not one optimal design
            continue
        found = data.optimum_of(config)
        if found is not None:
            optima[exp.id] = found
    return tables.learned_designs(store.design_values(last_only=True), learned,
                                  store.experiment_variables(), optima)


def _table_learners(data: ReportData) -> pd.DataFrame:
    cases = data.learner_cases
    data.note_left_out("learners")
    return learners_table([e for case in cases.values() for e in case])


def _table_pareto(data: ReportData) -> pd.DataFrame:
    cases = data.pareto_cases
    data.note_pareto("pareto")
    return pareto_table(sorted((e for case in cases.values() for e in case), key=lambda e: e.experiment_id))


def _table_backends(data: ReportData) -> pd.DataFrame:
    frame = data.backend_twins
    if frame.empty:
        raise MissingData("backends: no TD3 experiment has an agent.backend=sb3 twin (the same config "
                          "with another backend); run e.g. `pogo run agent.backend=sb3 name=narrow-height-td3-sb3`")
    return frame


def _table_controllers(data: ReportData) -> pd.DataFrame:
    return controllers_table(data.controller_cases("controllers"))


def _table_codesign(data: ReportData) -> pd.DataFrame:
    frames = []
    for case in data.codesign_cases("codesign").values():
        for exp in case:  # a ground truth that is not one fails before anything else is said
            codesign.check_against_optimum(exp)
        frames.append(codesign.codesign_table(case, data.codesign_references(case[0])))
    return pd.concat(frames, ignore_index=True) if len(frames) > 1 else frames[0]


def _table_budget(data: ReportData) -> pd.DataFrame:
    return budget.budget_table(data.budget_problems("budget"))


def _draw_regret_vs_budget(data: ReportData) -> list[tuple[str, object]]:
    # matplotlib only when a figure is drawn (see _draw_variable_curves).
    from pogo_cli.reports import figures

    name = "regret-vs-budget"
    pairs = []
    for problem in data.budget_curves(name):
        lines = {}
        for s in problem.series:
            budgets = np.array([p.budget for p in s.points], dtype=float)
            quantiles = np.array([np.percentile(p.relative, [50, 25, 75]) for p in s.points])
            counts = sorted({len(p.regret) for p in s.points})
            seeds = f"{counts[0]}" if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"
            lines[f"{s.label} ({seeds} seeds)"] = (
                budgets, quantiles[:, 0], quantiles[:, 1], quantiles[:, 2])
        stem = f"{name}-{problem.key}"
        data.described[stem] = f"{problem.title}: " + ", ".join(
            f"{s.label} at {', '.join(f'{p.budget:,}' for p in s.points)} steps" for s in problem.series)
        pairs.append((stem, figures.regret_vs_budget(lines, problem.references, budget.TARGETS, problem.title)))
    return pairs


def _draw_jump_command(data: ReportData) -> list[tuple[str, object]]:
    # matplotlib only when a figure is drawn (see _draw_variable_curves).
    from pogo_cli.reports import figures

    return [("jump-command", figures.jump_command(data.command))]


def _draw_actuator_motion(data: ReportData) -> list[tuple[str, object]]:
    # matplotlib only when a figure is drawn (see _draw_variable_curves).
    from pogo_cli.reports import figures

    return [("actuator-motion", figures.actuator_motion(data.command))]


def _draw_impulse_decomposition(data: ReportData) -> list[tuple[str, object]]:
    # matplotlib only when a figure is drawn (see _draw_variable_curves).
    from pogo_cli.reports import figures

    return [("impulse-decomposition", figures.impulse_decomposition(data.command))]


def _draw_stutter_jump(data: ReportData) -> list[tuple[str, object]]:
    # matplotlib only when a figure is drawn (see _draw_variable_curves).
    from pogo_cli.reports import figures

    return [("stutter-jump", figures.stutter_jump(data.problem.simulate_rod(5760.0, 0.01)))]


def _draw_design_space(space: str, data: ReportData) -> list[tuple[str, object]]:
    # matplotlib only when a figure is drawn (see _draw_variable_curves).
    from pogo_cli.reports import figures

    sweep = data.sweep(space)
    learned = data.learned
    # Only designs learned on the same model and command as the sweep's heights.
    same = [int(e.id) for _, e in data.experiments.iterrows()
            if _config(e).get("model") == data.normalised("model")
            and _config(e).get("command") == data.normalised("command")]
    learned = learned[(learned.space == space) & learned.experiment_id.isin(same)]
    return [(f"design-space-{space}", figures.design_space(sweep, learned, space))]


def _draw_curves(name: str, data: ReportData) -> list[tuple[str, object]]:
    """One of CURVE_FIGURES (``height-vs-episode``: its quantity first), one file per space."""
    # matplotlib only when a figure is drawn (see _draw_variable_curves).
    from pogo_cli.reports import figures

    curves = data.curves
    if curves.empty:
        raise MissingData(f"{name}: {NO_PAPER_CASES}")
    quantity = name.split("-")[0]
    return [(f"{name}-{space}", figures.learning_curve(curves[curves.space == space], quantity, space))
            for space in sorted(curves.space.unique(), key=lambda s: (s not in SPACES, s))]


def _draw_height_vs_time(data: ReportData) -> list[tuple[str, object]]:
    # matplotlib only when a figure is drawn (see _draw_variable_curves).
    from pogo_cli.reports import figures

    name = "height-vs-time"
    learned = data.require_learned(name)
    if data.representative.empty:  # TD3 runs, but none of the paper's cases
        raise MissingData(f"{name}: {NO_PAPER_CASES}")
    jumps = {}
    for _, exp in data.representative.iterrows():
        rows = learned[learned.experiment_id == exp.id]
        label = f"{exp.space}, {figures.REWARD_LABELS.get(exp.reward, exp.reward).lower()}"
        jumps[label] = _simulate_mean_design(exp.config, rows[_STIFFNESS].mean(), rows[_DAMPING].mean())
    return [(name, figures.height_vs_time(jumps))]


# The figures of one drawing function each, bound to their names.
_draw_design_space_narrow = partial(_draw_design_space, "narrow")
_draw_design_space_broad = partial(_draw_design_space, "broad")
_draw_height_vs_episode = partial(_draw_curves, "height-vs-episode")
_draw_reward_vs_episode = partial(_draw_curves, "reward-vs-episode")
_draw_spring_vs_episode = partial(_draw_curves, "spring-vs-episode")
_draw_damping_vs_episode = partial(_draw_curves, f"{_DAMPING}-vs-episode")
_draw_learner_regret = partial(_draw_learners, "learner-regret")
_draw_learner_ecdf = partial(_draw_learners, "learner-ecdf")
_draw_control_learning_curves = partial(_draw_control, "control-learning-curves")
_draw_control_trajectories = partial(_draw_control, "control-trajectories")
_draw_codesign_designs = partial(_draw_codesign, "codesign-designs")
_draw_codesign_heights = partial(_draw_codesign, "codesign-heights")
_draw_codesign_trajectory = partial(_draw_codesign, "codesign-trajectory")


def check_out_dir(out: Path) -> None:
    """Refuse an output directory that is a file or cannot be written, before anything is drawn.

    Writability is probed with a temporary file in the directory (or in its
    nearest existing parent, where it would be created), which also holds
    for root and read-only mounts; the probe leaves nothing behind.
    """
    out = out.expanduser().absolute()
    check_writable_folder(out, "--out", out, "the directory is not writable",
                          lambda existing: f"cannot create it in {existing}")


def check_writable_folder(folder: Path, option: str, shown, not_writable: str,
                          cannot_create: Callable[[Path], str]) -> None:
    """UsageError (one line, ``option shown: ...``) where ``folder`` (absolute) has a component too
    long for the file system, or its nearest existing part is a file or cannot be written (probed
    with a temporary file there, which leaves nothing behind); ``not_writable`` says the folder
    itself cannot be written, ``cannot_create(existing)`` that it cannot be made in ``existing``."""
    for part in folder.parts:
        if len(os.fsencode(part)) > 255:
            raise UsageError(f"{option}: a path component is longer than the file system allows")
    existing = folder
    try:
        existing = next(p for p in [folder, *folder.parents] if p.exists())
        if not existing.is_dir():
            raise UsageError(f"{option} {shown}: {existing} is a file, not a directory")
        with tempfile.TemporaryFile(dir=existing):
            pass
    except UsageError:
        raise
    except OSError as exc:
        if exc.errno == errno.ENAMETOOLONG:
            raise UsageError(f"{option}: the path is longer than the file system allows") from None
        what = not_writable if existing == folder else cannot_create(existing)
        raise UsageError(f"{option} {shown}: {what} ({exc.strerror})") from None


def save_figures(pairs, out: Path) -> list[Path]:
    # matplotlib only once figures are drawn: `pogo report --table` saves none.
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    written = []
    for stem, fig in pairs:
        for ext in ("png", "pdf"):
            path = out / f"{stem}.{ext}"
            fig.savefig(path, dpi=150)
            written.append(path)
        plt.close(fig)
    return written


def describe(pairs, data: ReportData) -> list[str]:
    """One line per per-experiment or per-case figure among ``pairs``: its stem and what it draws.

    ``variables-vs-episode-narrow-height-random-e3: experiment 3 narrow-height-random (agent
    random, 2 seeds x 6 episodes)``; figures that are one file (or one per space) get none.
    """
    return [f"figure {stem}: {data.described[stem]}" for stem, _ in pairs if stem in data.described]


def render_table(frame: pd.DataFrame, fmt: str) -> str:
    # NaN, and pandas' NA of a nullable integer column (an integer that a row lacks), print blank.
    rows = [tuple(None if (v is pd.NA or (isinstance(v, float) and pd.isna(v))) else v for v in row)
            for row in frame.itertuples(index=False)]
    return render_rows(list(frame.columns), rows, fmt)


def report_all(data: ReportData, out: Path, warn: Callable[[str], None]) -> list[Path]:
    """Every table (csv, markdown, latex) and figure that the data allows; warns for each skipped,
    and says what each per-experiment or per-case figure draws (:func:`describe`).

    A table or figure whose stored result beats its stored optimum (BeatenOptimum: the optimum is
    stale) is skipped with one line naming the `pogo optimum ... --refresh` command, and the others
    are still written; ``data.beaten`` lists them, and the CLI then exits 1 (missing data is normal
    in a partial database and exits 0; a stale ground truth is a fault to fix)."""
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    data.beaten.clear()
    for item in (*of_kind(TABLE), *of_kind(FIGURE)):  # the registry's order within each kind
        try:
            made = item.make(data)
        except MissingData as exc:
            warn(f"skipped {item.kind} {exc}")
            continue
        except BeatenOptimum as exc:
            warn(f"skipped {item.kind} {item.name}: {exc}")
            data.beaten.append(f"{item.kind} {item.name}")
            continue
        if item.kind == TABLE:
            for fmt, ext in (("csv", "csv"), ("markdown", "md"), ("latex", "tex")):
                path = out / f"{item.name}.{ext}"
                path.write_text(render_table(made, fmt))
                written.append(path)
        else:
            written += save_figures(made, out)
            for line in describe(made, data):
                warn(line)
    return written
