"""Gathering report data from the store and writing tables and figures to files.

The drawing itself lives in ``figures`` and ``tables`` (pure functions); this
module loads and aggregates once, picks which experiment stands for each
(space, reward) case, and names what is missing and the command that makes it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Callable, Sequence

import pandas as pd

from pogo_cli.errors import RuntimeFault, UsageError

SPACES = ("narrow", "broad")
CURVE_FIGURES = ("height-vs-episode", "reward-vs-episode", "spring-vs-episode", "zeta-vs-episode")
FIGURES = ("jump-command", "actuator-motion", "impulse-decomposition", "stutter-jump",
           "design-space-narrow", "design-space-broad", *CURVE_FIGURES, "height-vs-time",
           "variables-vs-episode", "codesign-jump", "learner-regret", "learner-ecdf")
TABLES = ("learned-params", "hyperparameters", "model-params", "learned-designs", "learners")
RUN_ALL = "pogo run -m space=narrow,broad reward=height,target"


class MissingData(RuntimeFault):
    """The database lacks what a table or figure needs; the message names the command."""


@dataclass
class ReportData:
    """Lazily loaded report inputs: the model preset from overrides, and a store (may be None)."""

    overrides: Sequence[str]
    store: object | None

    @cached_property
    def physics(self):
        from pogo_cli.config import physics_preset

        return physics_preset(self.overrides)

    def normalised(self, section: str) -> dict:
        """A section of the validated config of these overrides, as stored configs hold it."""
        from pogo_cli.config import compose, validate

        if "_normalised" not in self.__dict__:
            self.__dict__["_normalised"] = validate(compose(self.overrides)).model_dump(mode="json")
        return self.__dict__["_normalised"][section]

    @cached_property
    def command(self):
        from pogo_cli.physics.command import JumpCommand

        model, command = self.physics
        return JumpCommand.build(model, command)

    def _require_store(self, what: str):
        if self.store is None:
            raise MissingData(f"{what}: no pogo database yet; run `{RUN_ALL}` first")
        return self.store

    @cached_property
    def experiments(self) -> pd.DataFrame:
        store = self._require_store("experiments")
        frame = store.experiments()
        return frame[frame.seeds > 0].reset_index(drop=True)

    @cached_property
    def paper_cases(self) -> dict[int, tuple[str, str]]:
        """Experiment id -> (space, reward) for the experiments that are one of the paper's four cases.

        A paper case has the preset's space, reward, model (reference), command
        and TD3 settings exactly; the number of episodes and seeds may differ.
        Only these get the paper's published values and appear in its figures,
        so other models, spaces or learners are never mixed in.
        """
        from pogo_cli.config import compose, validate

        keys = ("space", "reward", "model", "command", "agent", "env")
        presets = {}
        for space in SPACES:
            for reward in ("height", "target"):
                dump = validate(compose([f"space={space}", f"reward={reward}"])).model_dump(mode="json")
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
        return frame[frame.agent == "td3"].reset_index(drop=True)

    def require_learned(self, what: str) -> pd.DataFrame:
        learned = self.learned
        if learned.empty:
            raise MissingData(f"{what}: no finished TD3 runs in the database; run `{RUN_ALL}`")
        return learned

    @cached_property
    def curves(self) -> pd.DataFrame:
        """Per representative experiment and episode: mean and std (ddof=0) over seeds."""
        reps = self.representative
        if reps.empty:
            return pd.DataFrame()
        store = self._require_store("learning curves")
        episodes = store.episodes(reps.id.tolist(), columns="experiment_id, space, reward_name, "
                                  "episode, spring_k, zeta, height, reward")
        grouped = episodes.groupby(["experiment_id", "space", "reward_name", "episode"], sort=True)
        stats = grouped[["spring_k", "zeta", "height", "reward"]].agg(["mean", lambda s: s.std(ddof=0)])
        stats.columns = [f"{col}_{'mean' if how == 'mean' else 'std'}" for col, how in stats.columns]
        return stats.reset_index()

    def optimum_of(self, config: dict):
        """The stored optimum of an experiment's (space, model, command, reward), or None."""
        from pogo_cli.truth import truth_hash, truth_identity

        store = self._require_store("optima")
        identity = truth_identity(config["space"], config["model"], config["command"], config["reward"])
        return store.find_optimum(truth_hash(identity))

    def optimum_for(self, overrides: list[str], what: str):
        """The stored optimum of these overrides (with the report's own), or MissingData naming the command."""
        from pogo_cli.truth import truth_spec

        spec = truth_spec([*self.overrides, *overrides])
        found = self._require_store(what).find_optimum(spec.config_hash)
        if found is None:
            raise MissingData(f"{what}: no stored optimum of {' '.join(overrides)}; run "
                              f"`pogo optimum {' '.join([*overrides, *self.overrides])}`")
        return spec, found

    @cached_property
    def learner_cases(self) -> dict[str, list]:
        """Experiments with a stored optimum, as LearnerExperiments, grouped by what the optimum
        depends on (space, model, command, reward); keys are figure-name stems.

        Raises MissingData naming `pogo optimum` when no experiment has one.
        """
        from pogo_cli.reports.learners import LearnerExperiment, SeedTrace
        from pogo_cli.truth import truth_hash, truth_identity

        exps = self.experiments
        if exps.empty:
            raise MissingData(f"learners: no finished runs in the database; run `{RUN_ALL}`")
        store = self._require_store("learners")
        judged, missing = [], []
        for _, exp in exps.iterrows():
            config = _config(exp)
            found = self.optimum_of(config)
            if found is None:
                missing.append(exp)
            else:
                identity = truth_identity(config["space"], config["model"], config["command"],
                                          config["reward"])
                judged.append((exp, found, truth_hash(identity)))
        if not judged:
            exp = missing[0]
            raise MissingData(f"learners: no stored optimum for {exp['name']}; run `pogo optimum "
                              f"space={exp.space} reward={exp.reward}` with its model and command overrides")
        runs = store.finished_runs()
        traces = store.reward_traces([int(exp.id) for exp, _, _ in judged])
        by_run = {run_id: g.reward.to_numpy() for run_id, g in traces.groupby("run_id", sort=False)}
        cases: dict[str, list] = {}
        stems: dict[str, str] = {}
        for exp, found, key in judged:
            mine = runs[runs.experiment_id == exp.id]
            seeds = tuple(SeedTrace(int(r.seed), by_run[int(r.run_id)],
                                    None if pd.isna(r.recommended_reward) else float(r.recommended_reward),
                                    None if pd.isna(r.wall_s) else float(r.wall_s))
                          for r in mine.itertuples())
            stem = f"{_slug(exp.space)}-{_slug(exp.reward)}"
            if stems.setdefault(stem, key) != key:  # the same names, another model or command
                stem = f"{stem}-{key[:8]}"
            cases.setdefault(stem, []).append(LearnerExperiment(
                int(exp.id), exp["name"], exp.agent, exp.space, exp.reward, float(found.value), seeds))
        return cases

    def sweep(self, space: str) -> pd.DataFrame:
        store = self._require_store(f"design-space-{space}")
        points = store.latest_sweep(space, self.normalised("model"), self.normalised("command"))
        if points is None:
            raise MissingData(f"design-space-{space}: no sweep of the {space} space; "
                              f"run `pogo sweep space={space}`")
        return points


def _simulate_mean_design(config: dict, spring_k: float, zeta: float):
    from pogo_cli import schema
    from pogo_cli.physics.command import CommandParams
    from pogo_cli.physics.params import Design, ModelParams
    from pogo_cli.physics.simulator import Simulator

    model = schema.validate_section(schema.ModelConfig, config["model"], "model")
    command = schema.validate_section(schema.CommandConfig, config["command"], "command")
    sim = Simulator(ModelParams(**model.model_dump()), CommandParams(**command.model_dump()))
    return sim.simulate(Design(spring_k, zeta))


def _config(experiment) -> dict:
    return experiment.config if isinstance(experiment.config, dict) else json.loads(experiment.config)


def _slug(name: str) -> str:
    import re

    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def _draw_variable_curves(data: ReportData) -> list[tuple[str, object]]:
    from pogo_cli.reports import figures

    exps = data.experiments
    if exps.empty:
        raise MissingData(f"variables-vs-episode: no finished runs in the database; run `{RUN_ALL}`")
    store = data._require_store("variables-vs-episode")
    variables = store.experiment_variables()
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
        pairs.append((f"variables-vs-episode-{_slug(exp['name'])}",
                      figures.variable_curves(curves, units, f"{exp['name']} ({exp.seeds} seeds)")))
    return pairs


def _draw_codesign_jump(data: ReportData) -> list[tuple[str, object]]:
    from pogo_cli.physics.params import Design
    from pogo_cli.physics.simulator import Simulator
    from pogo_cli.reports import figures

    spec, best = data.optimum_for(["space=codesign"], "codesign-jump")
    fixed_spec, fixed = data.optimum_for(["space=narrow"], "codesign-jump")
    model, command = spec.space.apply(spec.model, spec.command, list(best.design.values()))
    codesigned = Simulator(model, command).simulate(Design(model.spring_k, model.zeta))
    f_model, f_command = fixed_spec.space.apply(fixed_spec.model, fixed_spec.command,
                                                list(fixed.design.values()))
    paper = Simulator(f_model, f_command).simulate(Design(f_model.spring_k, f_model.zeta))
    return [("codesign-jump", figures.codesign_jump(
        codesigned, paper,
        f"co-designed: k {model.spring_k:.0f} N/m, pause {command.pause * 1e3:.0f} ms, strokes "
        f"{command.stroke_down * 1e3:.1f}/{command.stroke_up * 1e3:.1f} mm ({best.height:.4f} m)",
        f"paper's command: k {f_model.spring_k:.0f} N/m, pause {f_command.pause * 1e3:.0f} ms "
        f"({fixed.height:.4f} m)"))]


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
    import numpy as np

    from pogo_cli.reports import figures, learners

    try:
        cases = data.learner_cases
    except MissingData as exc:  # "learners: why" names this figure instead
        raise MissingData(f"{name}: {str(exc).split(': ', 1)[1]}") from None
    pairs = []
    for stem, case in cases.items():
        first = case[0]
        title = f"{first.space} space, reward {first.reward}: {len(case)} learners"
        if name == "learner-regret":
            bands = {_learner_label(e, case): learners.regret_bands(e) for e in case}
            pairs.append((f"{name}-{stem}", figures.learner_regret(bands, title)))
        else:
            budget = max(e.budget for e in case)
            grid = np.unique(np.geomspace(1, budget, 400).round().astype(int))
            curves = {_learner_label(e, case): learners.runtime_ecdf(e, grid) for e in case}
            pairs.append((f"{name}-{stem}", figures.learner_ecdf(grid, curves, learners.TARGETS, title)))
    return pairs


def draw(name: str, data: ReportData) -> list[tuple[str, object]]:
    """(file stem, Figure) pairs for one named figure; raises MissingData if it cannot be drawn."""
    from pogo_cli.physics.params import Design
    from pogo_cli.physics.simulator import Simulator
    from pogo_cli.reports import figures

    if name == "jump-command":
        return [(name, figures.jump_command(data.command))]
    if name == "actuator-motion":
        return [(name, figures.actuator_motion(data.command))]
    if name == "impulse-decomposition":
        return [(name, figures.impulse_decomposition(data.command))]
    if name == "stutter-jump":
        model, command = data.physics
        return [(name, figures.stutter_jump(Simulator(model, command).simulate(Design(5760.0, 0.01))))]
    if name.startswith("design-space-"):
        space = name.removeprefix("design-space-")
        sweep = data.sweep(space)
        learned = data.learned
        # Only designs learned on the same model and command as the sweep's heights.
        same = [int(e.id) for _, e in data.experiments.iterrows()
                if _config(e).get("model") == data.normalised("model")
                and _config(e).get("command") == data.normalised("command")]
        learned = learned[(learned.space == space) & learned.experiment_id.isin(same)]
        return [(name, figures.design_space(sweep, learned, space))]
    if name in CURVE_FIGURES:
        curves = data.curves
        if curves.empty:
            raise MissingData(f"{name}: no finished runs in the database; run `{RUN_ALL}`")
        quantity = name.split("-")[0]
        return [(f"{name}-{space}", figures.learning_curve(curves[curves.space == space], quantity, space))
                for space in sorted(curves.space.unique(), key=lambda s: (s not in SPACES, s))]
    if name == "height-vs-time":
        learned = data.require_learned(name)
        jumps = {}
        for _, exp in data.representative.iterrows():
            rows = learned[learned.experiment_id == exp.id]
            label = f"{exp.space}, {figures.REWARD_LABELS.get(exp.reward, exp.reward).lower()}"
            jumps[label] = _simulate_mean_design(exp.config, rows.spring_k.mean(), rows.zeta.mean())
        return [(name, figures.height_vs_time(jumps))]
    if name == "variables-vs-episode":
        return _draw_variable_curves(data)
    if name == "codesign-jump":
        return _draw_codesign_jump(data)
    if name in ("learner-regret", "learner-ecdf"):
        return _draw_learners(name, data)
    raise UsageError(f"--figure {name}: unknown figure (valid: {', '.join(FIGURES)})")


def table(name: str, data: ReportData) -> pd.DataFrame:
    from pogo_cli.reports import tables

    if name == "learned-params":
        return tables.learned_params(data.require_learned(name), data.paper_cases)
    if name == "hyperparameters":
        exps = data.experiments
        exps = exps[exps.agent == "td3"]  # Table I is TD3's; conf/agent/*.yaml hold the samplers'
        if exps.empty:
            raise MissingData(f"{name}: no finished TD3 runs in the database; run `{RUN_ALL}`")
        return tables.hyperparameters(exps)
    if name == "model-params":
        model, command = data.physics
        return tables.model_params(model, command)
    if name == "learned-designs":
        learned = data.require_learned(name)
        store = data._require_store(name)
        optima = {}
        for _, exp in data.experiments.iterrows():
            found = data.optimum_of(exp.config if isinstance(exp.config, dict) else json.loads(exp.config))
            if found is not None:
                optima[exp.id] = found
        return tables.learned_designs(store.design_values(last_only=True), learned,
                                      store.experiment_variables(), optima)
    if name == "learners":
        from pogo_cli.reports.learners import learners_table

        return learners_table([e for case in data.learner_cases.values() for e in case])
    raise UsageError(f"--table {name}: unknown table (valid: {', '.join(TABLES)})")


def check_out_dir(out: Path) -> None:
    """Refuse an output directory that is a file or cannot be written, before anything is drawn.

    Writability is probed with a temporary file in the directory (or in its
    nearest existing parent, where it would be created), which also holds
    for root and read-only mounts; the probe leaves nothing behind.
    """
    import errno
    import os
    import tempfile

    out = out.expanduser().absolute()
    for part in out.parts:
        if len(os.fsencode(part)) > 255:
            raise UsageError("--out: a path component is longer than the file system allows")
    existing = out
    try:
        existing = next(p for p in [out, *out.parents] if p.exists())
        if not existing.is_dir():
            raise UsageError(f"--out {out}: {existing} is a file, not a directory")
        with tempfile.TemporaryFile(dir=existing):
            pass
    except UsageError:
        raise
    except OSError as exc:
        if exc.errno == errno.ENAMETOOLONG:
            raise UsageError("--out: the path is longer than the file system allows") from None
        what = "the directory is not writable" if existing == out else f"cannot create it in {existing}"
        raise UsageError(f"--out {out}: {what} ({exc.strerror})") from None


def save_figures(pairs, out: Path) -> list[Path]:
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


def render_table(frame: pd.DataFrame, fmt: str) -> str:
    from pogo_cli.output import render_rows

    rows = [tuple(None if (isinstance(v, float) and pd.isna(v)) else v for v in row)
            for row in frame.itertuples(index=False)]
    return render_rows(list(frame.columns), rows, fmt)


def report_all(data: ReportData, out: Path, warn: Callable[[str], None]) -> list[Path]:
    """Every table (csv, markdown, latex) and figure that the data allows; warns for each skipped."""
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for name in TABLES:
        try:
            frame = table(name, data)
        except MissingData as exc:
            warn(f"skipped table {exc}")
            continue
        for fmt, ext in (("csv", "csv"), ("markdown", "md"), ("latex", "tex")):
            path = out / f"{name}.{ext}"
            path.write_text(render_table(frame, fmt))
            written.append(path)
    for name in FIGURES:
        try:
            written += save_figures(draw(name, data), out)
        except MissingData as exc:
            warn(f"skipped figure {exc}")
    return written
