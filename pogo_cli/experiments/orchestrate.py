"""Experiments: which seeds to train, resume, progress, storing. The parent is the only database writer.

The launchers (pogo_cli.experiments.launchers) decide where seeds train.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from typing import Callable, Iterable, Iterator

import numpy as np
import pandas as pd

from pogo_cli import signals
from pogo_cli.core import pareto
from pogo_cli.core.results import SeedFailure
from pogo_cli.errors import RuntimeFault
from pogo_cli.experiments import launchers
from pogo_cli.experiments.spec import former_default_hashes
from pogo_cli.learners import learns_last_episode
from pogo_cli.physics.params import ROD_DESIGN


def run_seeds(spec, seeds: Iterable[int]) -> Iterator:
    """Train ``seeds`` with the spec's launcher (local loky workers or a Dask cluster)."""
    return launchers.run_seeds(spec, seeds)


def shutdown_workers() -> None:
    """Stop the local launcher's idle worker pool (a no-op if it never started)."""
    try:
        # Imported here, under try: this runs after a Ctrl-C, which may have cut the launcher's
        # own import short (tests/test_signals.py).
        from pogo_cli.experiments.launchers.local import shutdown_workers as stop
    except ImportError:  # an interrupt cut the launcher's own import short: it started nothing
        return
    stop()


@dataclass(frozen=True)
class ExperimentOutcome:
    experiment_id: int
    name: str
    trained: int  # seeds trained now
    stored: int  # seeds stored in total
    total: int  # seeds asked for


class Interrupted(Exception):
    """Raised through run_experiment when the user stops it; carries how much is stored."""

    def __init__(self, stored: int, total: int, signal_name: str):
        super().__init__(signal_name)
        self.stored = stored
        self.total = total
        self.signal_name = signal_name


class _Progress:
    """A rich progress bar on stderr: seeds done of total, episodes/s, ETA."""

    def __init__(self, enabled: bool):
        self.enabled = enabled
        self._progress = None

    def __enter__(self):
        if self.enabled:
            # rich's progress bar (40 ms) only when one is drawn: --quiet runs never import it.
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self._progress = Progress(
                TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                TextColumn("seeds"), TextColumn("{task.fields[rate]}"),
                TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
                console=Console(stderr=True), transient=False,
            )
            self._progress.__enter__()
        return self

    def add(self, name: str, total: int, done: int):
        if self._progress is None:
            return None
        return self._progress.add_task(name, total=total, completed=done, rate="")

    def advance(self, task, episodes_per_s: float):
        if self._progress is not None and task is not None:
            self._progress.update(task, advance=1, rate=f"{episodes_per_s:,.0f} episodes/s")

    def __exit__(self, *exc):
        if self._progress is not None:
            self._progress.__exit__(*exc)
        return False


def _note_former_defaults(spec, store) -> None:
    """A new experiment that a stored one differs from only in a default that has changed since:
    one line on stderr naming it and the override that resumes it (an old command rerun today
    would otherwise start afresh without a word)."""
    for override, config_hash, release in former_default_hashes(spec):
        found = store.find_experiment(config_hash)
        if found is not None:
            key, _, value = override.partition("=")
            sys.stderr.write(f"pogo: note: starting a new experiment {spec.name}; the stored experiment "
                             f"{found.id} ({found.name}, {len(found.finished_seeds)} finished seeds) is the same "
                             f"but for {key}, {value} by default before {release}: add {override} to resume it\n")


def run_experiment(spec, store, *, progress: bool = True,
                   runner: Callable = run_seeds) -> ExperimentOutcome:
    """Train the seeds of ``spec`` not yet stored; commit each seed as it finishes."""
    record = store.open_experiment(spec)
    if record.created:
        _note_former_defaults(spec, store)
    missing = [s for s in spec.seeds if s not in record.finished_seeds]
    stored = len(set(spec.seeds) & record.finished_seeds)
    total = len(spec.seeds)
    trained = 0
    failures = []
    with _Progress(progress) as bar:
        task = bar.add(spec.name, total, stored)
        start = time.perf_counter()
        try:
            for result in runner(spec, missing):
                if isinstance(result, SeedFailure):  # the launcher gave up on it; the others go on
                    failures.append(result)
                    continue
                try:
                    written = store.write_seed(record.id, result)
                except RuntimeFault as exc:
                    raise RuntimeFault(f"{spec.name}: {exc} ({stored} of {total} seeds are "
                                       "stored)") from None
                if written:
                    stored += 1
                trained += 1
                bar.advance(task, trained * spec.episodes / (time.perf_counter() - start))
                signals.check()  # a Ctrl-C that a library callback swallowed stops here
        except KeyboardInterrupt as exc:
            raise Interrupted(stored, total, getattr(exc, "signal_name", "SIGINT")) from None
        except RuntimeFault:
            raise
        except Exception as exc:  # a worker died or raised: what was committed stays
            raise RuntimeFault(
                f"{spec.name}: training failed after {stored} of {total} seeds were stored "
                f"({type(exc).__name__}: {' '.join(str(exc).split())[:300]}); rerun the same "
                "command to resume") from exc
    if failures:
        first = failures[0]
        raise RuntimeFault(
            f"{spec.name}: {len(failures)} seed(s) failed ({', '.join(str(f.seed) for f in failures)}; "
            f"seed {first.seed}: {' '.join(first.reason.split())[:200]}); {stored} of {total} seeds "
            "are stored; rerun the same command to retry the failed ones")
    return ExperimentOutcome(record.id, spec.name, trained, stored, total)


#: summarize's columns: the mean and std of each of the rod's design keys (physics.params.ROD_DESIGN,
#: the spring constant in N/m, the damping ratio), then of the height (m).
SUMMARY_COLUMNS = ("experiment", "seeds", *(f"{key}_{stat}" for key in ROD_DESIGN for stat in ("mean", "std")),
                   "height_mean", "height_std")


def summarize(frame: pd.DataFrame) -> list[tuple]:
    """Per experiment: mean and std (ddof=0) over seeds of the last episode's design and height.

    ``frame`` has v_learned_designs' columns. Rows follow experiment id order.
    """
    rows = []
    for (_, name), group in frame.groupby(["experiment_id", "experiment"], sort=True):
        rod = [stat for key in ROD_DESIGN for stat in (float(group[key].mean()), float(group[key].std(ddof=0)))]
        rows.append((name, len(group), *rod, float(group.height.mean()), float(group.height.std(ddof=0))))
    return rows


CONTROL_SUMMARY_COLUMNS = ("experiment", "seeds", "final_height_mean", "final_height_std", "return_mean",
                           "return_std")


def _control_summary(store, outcomes) -> list[tuple]:
    """Per controller experiment: mean and std (ddof=0) over seeds of its final policy's evaluation
    rollout (max height in m, return in the control reward's unit)."""
    runs = store.finished_runs()
    rows = []
    for outcome in outcomes:
        mine = runs[runs.experiment_id == outcome.experiment_id]
        rows.append((outcome.name, len(mine), float(mine.recommended_height.mean()),
                     float(mine.recommended_height.std(ddof=0)), float(mine.recommended_reward.mean()),
                     float(mine.recommended_reward.std(ddof=0))))
    return rows


FRONT_SUMMARY_COLUMNS = ("experiment", "seeds", "front_points_median", "hypervolume_median", "hypervolume_std")


def summaries(store, specs, outcomes) -> list[tuple[tuple[str, ...], list[tuple]]]:
    """What `pogo run` prints after its experiments: (columns, rows) per kind of experiment.

    One reward: each learner's registered rule says which design it learned
    (TD3's last episode, as in the paper; a sampler's recommendation, since its
    last episode is only its last trial), summarised by :func:`summarize`.
    Several objectives: per experiment, each seed's non-dominated evaluations
    (their number, and their hypervolume against the reward's reference point).
    """
    codesign = [(o, s) for o, s in zip(outcomes, specs) if s.kind.summary == "joint"]
    controllers = [(o, s) for o, s in zip(outcomes, specs) if s.kind.summary == "controllers"]
    designs = [(o, s) for o, s in zip(outcomes, specs) if s.kind.summary == "designs"]
    single = [(o, s) for o, s in designs if not s.reward.multi_objective]
    several = [(o, s) for o, s in designs if s.reward.multi_objective]
    blocks = []
    for outcome, spec in codesign:  # one block each: their spaces' variables differ
        blocks.append(_codesign_summary(store, outcome, spec))
    if controllers:
        blocks.append((CONTROL_SUMMARY_COLUMNS, _control_summary(store, [o for o, _ in controllers])))
    if single or (not several and not controllers and not codesign):
        # A controller's learned design is the one it was given; its rollout is its recommendation.
        last = [o.experiment_id for o, s in single if learns_last_episode(s.agent_name)]
        others = [o.experiment_id for o, s in single if o.experiment_id not in last]
        frame = pd.concat([store.learned_designs(last), store.recommended_designs(others)])
        blocks.append((SUMMARY_COLUMNS, summarize(frame)))
    if several:
        blocks.append((FRONT_SUMMARY_COLUMNS, [_front_summary(store, o, s) for o, s in several]))
    return blocks


def _codesign_summary(store, outcome, spec) -> tuple[tuple[str, ...], list[tuple]]:
    """A co-design experiment's final designs (mean and std over seeds, ddof=0, per variable) and
    the final controller's max height on them (m)."""
    names = spec.space.names
    runs = store.finished_runs()
    mine = runs[runs.experiment_id == outcome.experiment_id]
    values = store.recommendation_frame([outcome.experiment_id])
    values = values[values.kind == "variable"]
    row = [outcome.name, len(mine)]
    for name in names:
        v = values[values.name == name].value
        row += [float(v.mean()), float(v.std(ddof=0))]
    row += [float(mine.recommended_height.mean()), float(mine.recommended_height.std(ddof=0))]
    columns = ("experiment", "seeds", *[f"{n}_{s}" for n in names for s in ("mean", "std")],
               "final_height_mean", "final_height_std")
    return columns, [tuple(row)]


def _front_summary(store, outcome, spec) -> tuple:
    reward = spec.reward
    long = store.episode_values([outcome.experiment_id], kinds=["objective"], finished_only=True)
    sizes, volumes = [], []
    for _, run in long.groupby("run_id"):
        values = run.pivot(index="episode", columns="name", values="value")[list(reward.objective_names)]
        points = values.to_numpy()
        sizes.append(int(pareto.non_dominated(points, reward.directions).sum()))
        volumes.append(pareto.hypervolume(points, np.array([o.reference for o in reward.objectives]),
                                          reward.directions))
    if not volumes:
        return (outcome.name, 0, float("nan"), float("nan"), float("nan"))
    return (outcome.name, len(volumes), float(np.median(sizes)), float(np.median(volumes)),
            float(np.std(volumes)))
