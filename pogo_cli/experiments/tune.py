"""`pogo tune`: a learner's hyperparameters on a task, searched as rl-baselines3-zoo's ``--optimize`` does.

* **Sampler and pruner**: Optuna's TPE (multivariate, seeded) proposes a trial's settings; a
  median pruner stops a trial whose intermediate value is below the median of the earlier
  trials' at the same step.
* **A trial is an experiment**: the task's config with the trial's settings over it, trained on
  the *tuning seeds* (``seeds.base`` = :data:`TUNING_SEED_BASE` unless told otherwise, a list that
  shares no seed with the results' list) and stored in pogo's database like any `pogo run`,
  under the name ``<study>-t<number>``. Its seeds train one after another (the experiment at
  ``seeds.count`` = 1, 2, ...: each run trains only the seed not yet stored), and after each the
  mean final reward of its stored seeds is the trial's intermediate value at that step (the
  reward of what the learner learned: the final rollout's return for a controller, the
  recommended design's reward for a design learner; the max height under the default rewards).
  A pruned trial keeps the seeds it trained. The objective is the mean over all tuning seeds.
* **The study** (trial states, settings, values) lives in Optuna's RDB storage, by default a
  SQLite file beside a SQLite results database (``results/pogo.db`` ->
  ``results/pogo.optuna.db``): Optuna's tables are its own, managed by its own migrations, and
  are kept out of pogo's schema. Rerunning the same command resumes it: a trial cut off by a
  crash or Ctrl-C is marked failed and its settings are tried again first, and pogo resumes
  that experiment's stored seeds.
* **Trial 0 is the learner's own settings** (those of the search space's keys, where each is
  one of the space's values), so "tuned" is judged against the default on the same seeds.
* **The best settings become a preset**: ``conf/agent_task/<preset>.yaml``, every agent key of the
  best trial's config, which `pogo run ... agent_task=<preset>` names.

The search spaces (:data:`SEARCH_SPACES`) follow rl-zoo's (``hyperparams_opt.py``), narrowed to
values pogo's validation accepts (a PPO minibatch divides every rollout); ``--param`` replaces
them with Hydra's Optuna-sweeper grammar: ``choice(a,b)``, ``interval(lo,hi)``,
``tag(log,interval(lo,hi))``, ``range(lo,hi)`` (integers lo..hi-1).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import optuna
import yaml
from optuna.trial import TrialState

from pogo_cli.config.loader import compose
from pogo_cli.errors import RuntimeFault, UsageError
from pogo_cli.experiments import orchestrate
from pogo_cli.experiments.spec import build_run_spec
from pogo_cli.learners.tuning import SEARCH_SPACES, Param
from pogo_cli.resources import config_dir

#: The base of the tuning seeds' list (numpy.random.default_rng(base).integers(0, 10000, count), as
#: every seed list); checked to share no seed with the results' list (seeds.base of the config).
TUNING_SEED_BASE = 20261221
#: How many of the results' seeds the tuning seeds must stay clear of (the results use up to 100).
RESULT_SEEDS_CHECKED = 100
#: Trials the median pruner lets finish before it prunes any.
DEFAULT_STARTUP_TRIALS = 5
#: Failed trials (settings pogo's validation refuses, a training fault) tolerated per requested trial.
MAX_FAILURES_PER_TRIAL = 2
_PRESET_HEADER = "# Tuned by `pogo tune`"
_PRESET_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,79}")


# -- --param: Hydra's Optuna-sweeper grammar --------------------------------------------------------

def _number(text: str, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise UsageError(f"--param {where}: {text.strip()!r} is not a number") from None
    if not math.isfinite(value):
        raise UsageError(f"--param {where}: {text.strip()!r} is not finite")
    return value


def _scalar(text: str):
    """A choice's value as YAML would read it: an int, a float, true/false/null, else a string."""
    text = text.strip()
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return {"true": True, "false": False, "null": None}.get(text.lower(), text.strip("'\""))


def parse_param(text: str) -> Param:
    """``KEY=SPEC`` (Hydra's Optuna-sweeper grammar, see the module) as a Param; UsageError naming
    what is wrong."""
    key, sep, spec = text.partition("=")
    key, spec = key.strip(), spec.strip()
    if not sep or not re.fullmatch(r"[a-z_][a-z0-9_]*(\.[a-z_][a-z0-9_]*)+", key):
        raise UsageError(f"--param {text}: expected KEY=SPEC with a dotted config key, e.g. "
                         "agent.learning_rate='tag(log, interval(1e-5, 1e-3))'")
    log = False
    tagged = re.fullmatch(r"tag\(\s*log\s*,\s*(.+)\)", spec)
    if tagged:
        log, spec = True, tagged.group(1).strip()
    match = re.fullmatch(r"(choice|interval|range)\((.*)\)", spec)
    if not match:
        raise UsageError(f"--param {text}: the distribution must be choice(...), interval(lo, hi), "
                         "tag(log, interval(lo, hi)) or range(lo, hi)")
    kind, body = match.groups()
    parts = [p for p in body.split(",")]
    if kind == "choice":
        if log:
            raise UsageError(f"--param {text}: a choice has no log scale")
        values = tuple(_scalar(p) for p in parts if p.strip())
        if not values or len(set(map(json.dumps, values))) != len(values):
            raise UsageError(f"--param {text}: a choice needs one value or more, each once")
        return Param(key, "choice", choices=values)
    if len(parts) != 2:
        raise UsageError(f"--param {text}: {kind} takes two bounds, lo and hi")
    low, high = (_number(p, text) for p in parts)
    if kind == "range":
        if not (low.is_integer() and high.is_integer()):
            raise UsageError(f"--param {text}: range takes integer bounds")
        low, high = low, high - 1  # Python's and Hydra's range: hi excluded
    if not low < high if kind == "interval" else not low <= high:
        raise UsageError(f"--param {text}: the lower bound must be below the upper")
    if log and low <= 0:
        raise UsageError(f"--param {text}: a log scale needs a positive lower bound")
    return Param(key, "int" if kind == "range" else "float", low, high, log)


def search_space(learner: str, params: Sequence[str]) -> tuple[Param, ...]:
    """The ``--param`` settings if any, else the learner's registered space; UsageError where
    there is neither, or a key is given twice."""
    if params:
        parsed = tuple(parse_param(p) for p in params)
        keys = [p.key for p in parsed]
        twice = sorted({k for k in keys if keys.count(k) > 1})
        if twice:
            raise UsageError(f"--param {twice[0]}: given twice")
        return parsed
    if learner not in SEARCH_SPACES:
        raise UsageError(f"pogo tune: agent={learner} has no search space of its own (tunable: "
                         f"{', '.join(SEARCH_SPACES)}); give one with --param KEY=SPEC")
    return SEARCH_SPACES[learner]


# -- the study --------------------------------------------------------------------------------------

def study_storage_url(db_url: str, storage: str | None) -> str:
    """Optuna's storage: ``storage`` if given, else a SQLite file beside a SQLite results database
    (``x.db`` -> ``x.optuna.db``); UsageError for a server database without ``--storage``."""
    if storage:
        return storage if "://" in storage else f"sqlite:///{storage}"
    if not db_url.startswith("sqlite:///") or db_url == "sqlite:///:memory:":
        raise UsageError("pogo tune: the results database is not a SQLite file; give the study's storage "
                         "with --storage URL (an Optuna RDB URL, e.g. sqlite:///study.db)")
    path = Path(db_url.removeprefix("sqlite:///"))
    return f"sqlite:///{path.with_suffix('.optuna.db') if path.suffix == '.db' else Path(f'{path}.optuna.db')}"


def tuning_seeds(base: int, count: int, results_base: int) -> list[int]:
    """The tuning seeds (pogo's seed list of ``base``); UsageError if one is among the first
    RESULT_SEEDS_CHECKED seeds of the results' list (``results_base``)."""

    seeds = [int(s) for s in np.random.default_rng(base).integers(0, 10000, size=count)]
    results = {int(s) for s in np.random.default_rng(results_base).integers(0, 10000, size=RESULT_SEEDS_CHECKED)}
    shared = sorted(set(seeds) & results)
    if shared:
        raise UsageError(f"--seed-base {base}: tuning seed {shared[0]} is also one of the results' seeds "
                         f"(seeds.base={results_base}); choose another --seed-base")
    if len(set(seeds)) != len(seeds):
        raise UsageError(f"--seed-base {base}: its first {count} seeds repeat one; choose another --seed-base")
    return seeds


@dataclass
class TrialRecord:
    """One finished trial: its number, state (``COMPLETE``, ``PRUNED`` or ``FAIL``), settings, value
    (mean final reward over its seeds; None if failed), seeds trained and experiment."""

    number: int
    state: str
    params: dict[str, Any]
    value: float | None
    seeds: int
    experiment: str
    note: str = ""


@dataclass
class TuneResult:
    """What a tuning run left: the study, its trials (number order), the best one, the preset
    written (None: no trial completed) and the two seed lists."""

    study: str
    storage: str
    trials: list[TrialRecord]
    best: TrialRecord | None
    preset: Path | None
    tuning_seeds: list[int]
    results_seeds: list[int]
    new_trials: int = 0
    resumed: list[int] = field(default_factory=list)


def make_sampler(seed: int, startup_trials: int):

    return optuna.samplers.TPESampler(seed=seed, n_startup_trials=startup_trials, multivariate=True)


def make_pruner(startup_trials: int, pruner: str):
    """The median pruner (warm-up: none, every seed after the first can stop a trial), or none."""

    if pruner == "none":
        return optuna.pruners.NopPruner()
    return optuna.pruners.MedianPruner(n_startup_trials=startup_trials, n_warmup_steps=0)


def _overrides_of(params: dict[str, Any]) -> list[str]:
    return [f"{key}={json.dumps(value) if isinstance(value, str) else value}" for key, value in params.items()]


def _trial_name(study: str, number: int) -> str:
    return f"{study}-t{number:03d}"


def _base_spec(overrides, space: tuple[Param, ...], build):
    """The spec of ``overrides`` as they are, or, where the learner's own settings do not validate on
    this task (a PPO rollout longer than a small budget), with the space's first values over them:
    the tuning is of the space's settings. The first error if neither validates."""
    try:
        return build(list(overrides))
    except UsageError as first:
        low = [f"{p.key}={p.choices[0] if p.kind == 'choice' else p.low}" for p in space]
        try:
            return build([*overrides, *low])
        except UsageError:
            raise first from None


def _default_params(space: tuple[Param, ...], overrides: Sequence[str], build) -> dict[str, Any] | None:
    """The task's own values of the space's keys (trial 0), where each is one the space can propose and
    they validate on this task; None otherwise."""
    try:
        cfg = build(list(overrides)).config
    except UsageError:
        return None
    values = {}
    for param in space:
        node: Any = cfg
        for part in param.key.split("."):
            if not isinstance(node, dict) or part not in node:
                return None
            node = node[part]
        if isinstance(node, list) or not param.holds(node):
            return None
        values[param.key] = node
    return values


def tune(overrides: Sequence[str], store, *, trials: int, seeds: int, seed_base: int = TUNING_SEED_BASE,
         study_name: str | None = None, storage: str | None = None, preset: str | None = None,
         params: Sequence[str] = (), pruner: str = "median", startup_trials: int = DEFAULT_STARTUP_TRIALS,
         sampler_seed: int = 0, progress: Callable[[TrialRecord], None] | None = None,
         run_experiment: Callable | None = None) -> TuneResult:
    """Tune the learner of ``overrides`` (a `pogo run` command's) until the study holds ``trials``
    complete or pruned trials, each on the first ``seeds`` tuning seeds; store every trial's seeds
    in ``store``; write the best settings as a preset. Returns what the study holds."""


    run_experiment = run_experiment or (lambda spec: orchestrate.run_experiment(spec, store, progress=False))
    if trials < 1 or seeds < 1:
        raise UsageError(f"pogo tune: --trials and --seeds must be at least 1 (got {trials} and {seeds})")
    if pruner not in ("median", "none"):
        raise UsageError(f"--pruner {pruner}: expected median or none")
    overrides = [o for o in overrides]
    for item in overrides:
        if item.split("=", 1)[0].lstrip("+~") in ("seeds.base", "seeds.count", "name", "seeds"):
            raise UsageError(f"pogo tune: {item}: the tuning seeds and the trials' names are pogo tune's "
                             "(--seeds, --seed-base, --study)")

    learner = compose(overrides)["agent"]["name"]
    space = search_space(learner, params)
    base_spec = _base_spec(overrides, space, build_run_spec)  # the task and learner, validated before any work
    keys = {p.key.split("=")[0] for p in space}
    for item in overrides:
        if item.split("=", 1)[0].lstrip("+~") in keys:
            raise UsageError(f"pogo tune: {item} is a searched setting; leave it out or drop it from the space")
    seed_list = tuning_seeds(seed_base, seeds, base_spec.seed_base)
    results_list = [int(s) for s in np.random.default_rng(base_spec.seed_base).integers(
        0, 10000, size=min(base_spec.seed_count, RESULT_SEEDS_CHECKED))]
    study_name = study_name or f"{base_spec.name}-tune"
    if not _PRESET_NAME.fullmatch(study_name):
        raise UsageError(f"--study {study_name}: letters, digits, - and _ only (80 at most)")
    preset_name = preset or f"{learner}-{base_spec.kind.name}-tuned"
    if not _PRESET_NAME.fullmatch(preset_name):
        raise UsageError(f"--preset {preset_name}: letters, digits, - and _ only (80 at most)")
    preset_path = _preset_path(preset_name)
    url = study_storage_url(store.url, storage)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        study = optuna.create_study(study_name=study_name, storage=url, direction="maximize", load_if_exists=True,
                                    sampler=make_sampler(sampler_seed, startup_trials),
                                    pruner=make_pruner(startup_trials, pruner))
    except Exception as exc:  # a storage Optuna cannot open or migrate
        raise RuntimeFault(f"pogo tune: cannot open the study {study_name} in {url} "
                           f"({type(exc).__name__}: {' '.join(str(exc).split())[:200]})") from None
    _check_study(study, overrides, seed_base, seeds, space)
    resumed = _resume_cut_trials(study)
    if not study.trials:
        study.set_user_attr("pogo", {"overrides": overrides, "seed_base": seed_base, "seeds": seeds,
                                     "space": {p.key: p.describe() for p in space}})
        defaults = _default_params(space, overrides, build_run_spec)
        if defaults is not None:
            study.enqueue_trial(defaults, user_attrs={"pogo_note": "the learner's own settings"})
    done = lambda: sum(t.state.name in ("COMPLETE", "PRUNED") for t in study.trials)  # noqa: E731
    failures = 0
    new = 0
    while done() < trials:
        trial = study.ask()
        values = {p.key: p.suggest(trial) for p in space}
        # A resumed trial keeps its experiment's name (pogo resumes its stored seeds either way).
        name = trial.user_attrs.get("experiment") or _trial_name(study_name, trial.number)
        trial.set_user_attr("experiment", name)
        record = _run_trial(study, trial, values, overrides, name, seed_base, seed_list, store,
                            run_experiment, build_run_spec)
        new += 1
        if record.state == "FAIL":
            failures += 1
            if failures > MAX_FAILURES_PER_TRIAL * trials:
                raise RuntimeFault(f"pogo tune: {failures} trials failed (the last: {record.note}); the study "
                                   f"{study_name} keeps them; narrow the search space")
        if progress is not None:
            progress(record)
    records = [_record(t) for t in study.trials if t.state.name in ("COMPLETE", "PRUNED", "FAIL")]
    complete = [r for r in records if r.state == "COMPLETE"]
    best = max(complete, key=lambda r: (r.value, -r.number)) if complete else None
    written = None
    if best is not None:
        written = write_preset(preset_path, study, best, overrides)
    return TuneResult(study_name, url, records, best, written, seed_list, results_list, new, resumed)


def _check_study(study, overrides, seed_base, seeds, space) -> None:
    """A resumed study must be the same tuning: its overrides, seeds and space (UsageError if not)."""
    if not study.trials:
        return
    stored = study.user_attrs.get("pogo")
    if stored is None:
        return
    mine = {"overrides": list(overrides), "seed_base": seed_base, "seeds": seeds,
            "space": {p.key: p.describe() for p in space}}
    for key in mine:
        if stored.get(key) != mine[key]:
            raise UsageError(f"--study {study.study_name}: it was made with other {key.replace('_', ' ')} "
                             f"({json.dumps(stored.get(key))}); resume it with the same command, or name a new "
                             "study with --study")


def _resume_cut_trials(study) -> list[int]:
    """Trials left running by a crash or a Ctrl-C: marked failed and their settings enqueued, so the
    next trials retry them (pogo resumes their stored seeds)."""

    cut = [t for t in study.trials if t.state == TrialState.RUNNING]
    for t in cut:
        study.tell(t.number, state=TrialState.FAIL)
        study.enqueue_trial(t.params, user_attrs={"pogo_note": f"resumes trial {t.number}",
                                                  "experiment": t.user_attrs.get("experiment")}, skip_if_exists=False)
    return [t.number for t in cut]


def _run_trial(study, trial, values, overrides, name, seed_base, seed_list, store, run_experiment, build):
    """Train a trial's seeds one by one, reporting the mean final reward after each; prune or finish."""


    common = [*overrides, *_overrides_of(values), f"seeds.base={seed_base}", f"name={name}"]
    try:
        specs = [build([*common, f"seeds.count={k}"]) for k in range(1, len(seed_list) + 1)]
    except UsageError as exc:  # settings the learner refuses (the space allows what validation does not)
        study.tell(trial, state=TrialState.FAIL)
        trial_note = str(exc)
        return TrialRecord(trial.number, "FAIL", values, None, 0, name, trial_note)
    rewards: list[float] = []
    for step, spec in enumerate(specs, start=1):
        try:
            outcome = run_experiment(spec)
        except orchestrate.Interrupted:
            raise  # the trial stays running in the study: the next run resumes it
        except RuntimeFault as exc:
            study.tell(trial, state=TrialState.FAIL)
            return TrialRecord(trial.number, "FAIL", values, None, len(rewards), name, str(exc))
        rewards = _seed_rewards(store, outcome.experiment_id, seed_list[:step])
        value = sum(rewards) / len(rewards)
        trial.report(value, step)
        if step < len(specs) and trial.should_prune():
            study.tell(trial, state=TrialState.PRUNED)
            return TrialRecord(trial.number, "PRUNED", values, value, step, name)
    study.tell(trial, value)
    return TrialRecord(trial.number, "COMPLETE", values, value, len(specs), name)


def _seed_rewards(store, experiment_id: int, seeds: list[int]) -> list[float]:
    """The stored final reward of each of ``seeds`` of the experiment (its recommendation's)."""
    runs = store.finished_runs()
    mine = runs[(runs.experiment_id == experiment_id) & runs.seed.isin(seeds)]
    rewards = mine.set_index("seed").recommended_reward
    missing = [s for s in seeds if s not in rewards.index or not math.isfinite(float(rewards[s]))]
    if missing:
        raise RuntimeFault(f"pogo tune: seed {missing[0]} of experiment {experiment_id} has no stored final reward")
    return [float(rewards[s]) for s in seeds]


def _record(t) -> TrialRecord:
    value = t.value if t.state.name == "COMPLETE" else (
        t.intermediate_values[max(t.intermediate_values)] if t.intermediate_values else None)
    seeds = max(t.intermediate_values) if t.intermediate_values else 0
    return TrialRecord(t.number, t.state.name, dict(t.params), value, seeds, t.user_attrs.get("experiment", ""),
                       t.user_attrs.get("pogo_note", ""))


# -- the preset -------------------------------------------------------------------------------------

def _preset_path(name: str) -> Path:

    path = config_dir() / "agent_task" / f"{name}.yaml"
    if path.exists() and _PRESET_HEADER not in path.read_text().split("\n", 2)[1]:
        raise UsageError(f"--preset {name}: {path} exists and was not written by pogo tune; choose another "
                         "--preset")
    return path


def write_preset(path: Path, study, best: TrialRecord, overrides) -> Path:
    """The best trial's agent settings as ``conf/agent_task/<preset>.yaml`` (every key of its
    validated agent config but ``name``), written atomically, with a header saying where it came from."""


    spec = build_run_spec([*overrides, *_overrides_of(best.params)])
    agent = {k: v for k, v in spec.config["agent"].items() if k != "name"}
    complete = sum(t.state.name == "COMPLETE" for t in study.trials)
    pruned = sum(t.state.name == "PRUNED" for t in study.trials)
    command = " ".join(["pogo run", *overrides, f"agent_task={path.stem}"])
    header = [
        "# @package agent",
        f"{_PRESET_HEADER} on {datetime.now(timezone.utc):%Y-%m-%d}: study {study.study_name}, trial "
        f"{best.number} (experiment {best.experiment}) of {complete} complete and {pruned} pruned trials,",
        f"# mean final reward {best.value:.6g} over {best.seeds} tuning seeds. Its learner: agent={spec.agent_name}.",
        f"# Name it as: {command}",
    ]
    text = "\n".join(header) + "\n" + yaml.safe_dump(agent, sort_keys=False, default_flow_style=None)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.partial")
    partial.write_text(text)
    partial.replace(path)
    return path
