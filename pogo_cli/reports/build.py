"""Gathering report data from the store and writing tables and figures to files.

The drawing itself lives in ``figures`` and ``tables`` (pure functions); this
module loads and aggregates once, picks which experiment stands for each
(space, reward) case, and names what is missing and the command that makes it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Callable, Sequence

import pandas as pd

from pogo_cli.errors import RuntimeFault, UsageError

SPACES = ("narrow", "broad")
CURVE_FIGURES = ("height-vs-episode", "reward-vs-episode", "spring-vs-episode", "zeta-vs-episode")
FIGURES = ("jump-command", "actuator-motion", "impulse-decomposition", "stutter-jump",
           "design-space-narrow", "design-space-broad", *CURVE_FIGURES, "height-vs-time")
TABLES = ("learned-params", "hyperparameters", "model-params")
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
    def representative(self) -> pd.DataFrame:
        """One experiment per (space, reward): the one with most seeds (newest on a tie)."""
        exps = self.experiments
        if exps.empty:
            return exps
        ordered = exps.sort_values(["seeds", "id"], ascending=[False, False])
        return ordered.drop_duplicates(["space", "reward"]).sort_values("id").reset_index(drop=True)

    @cached_property
    def learned(self) -> pd.DataFrame:
        store = self._require_store("learned designs")
        return store.learned_designs()

    def require_learned(self, what: str) -> pd.DataFrame:
        learned = self.learned
        if learned.empty:
            raise MissingData(f"{what}: no finished runs in the database; run `{RUN_ALL}`")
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
        return [(name, figures.design_space(sweep, learned[learned.space == space], space))]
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
    raise UsageError(f"--figure {name}: unknown figure (valid: {', '.join(FIGURES)})")


def table(name: str, data: ReportData) -> pd.DataFrame:
    from pogo_cli.reports import tables

    if name == "learned-params":
        return tables.learned_params(data.require_learned(name))
    if name == "hyperparameters":
        exps = data.experiments
        if exps.empty:
            raise MissingData(f"{name}: no finished runs in the database; run `{RUN_ALL}`")
        return tables.hyperparameters(exps)
    if name == "model-params":
        model, command = data.physics
        return tables.model_params(model, command)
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
