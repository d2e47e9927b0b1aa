"""The ``pogo`` command line: parse, make one library call, print.

Heavy modules (numba, torch, SQLAlchemy, matplotlib) are imported inside the
commands, so ``pogo --help`` stays fast and never imports torch. Domain errors
become one line on stderr and an exit code (2 bad input, 1 runtime failure).
"""

from __future__ import annotations

import importlib
import inspect
import json
import math
import os
import shlex
import signal
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from pogo_cli import __version__, signals
from pogo_cli.errors import PogoError, RuntimeFault, UsageError
from pogo_cli.output import Format, render_rows
from pogo_cli.physics.params import ROD_DESIGN, ROD_DESIGN_UNITS
from pogo_cli.reports import artifacts

app = typer.Typer(
    name="pogo",
    add_completion=True,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"]},
)

#: The rod's design keys (physics.params.ROD_DESIGN): the spring constant, the damping ratio.
_STIFFNESS, _DAMPING = ROD_DESIGN


def _complete_overrides(ctx: typer.Context, incomplete: str) -> list[str]:
    """Shell completion of overrides: group options after ``group=``, else the keys of the
    config that the group choices already on the command line compose."""
    # The loader (numpy; Hydra on a cache miss) only when the shell completes: `pogo --help` imports this module.
    from pogo_cli.config.loader import completions

    try:
        # Typer passes no args to the callback; click has parsed the words before this one.
        typed = (ctx.params.get("overrides") if ctx is not None else None) or []
        return completions(incomplete, typed)
    except Exception:  # completion must never print a traceback into the shell
        return []


OverridesArg = Annotated[
    Optional[list[str]],
    typer.Argument(help="Hydra overrides, e.g. model=paper_table space=broad.", show_default=False,
                   autocompletion=_complete_overrides),
]


def _version(value: bool) -> None:
    if value:
        sys.stdout.write(f"pogo {__version__}\n")
        raise typer.Exit(0)


@app.callback()
def _root(
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Print pogo's version and exit.")] = False,
) -> None:
    """Reinforcement learning of a pogo-stick robot's spring and damper.

    Runs TD3 experiments over design spaces, stores every episode in SQLite,
    and regenerates the paper's tables and figures.

    Example: pogo simulate --spring-k 3600 --zeta 0.0075
    """


def _format_option(allowed: tuple[str, ...], what: str = "Output format"):
    """``--format`` of a command: the one Format type, limited to what the command prints."""
    def only(value: str) -> Format:
        if value not in allowed:
            raise typer.BadParameter(f"{value!r} is not one of {', '.join(map(repr, allowed))}")
        return Format(value)

    return typer.Option("--format", help=f"{what}.", callback=only, metavar=f"[{'|'.join(allowed)}]")


@app.command()
def simulate(
    stiffness: Annotated[Optional[float], typer.Option("--spring-k",
                                                       help="Spring constant alpha in N/m (>= 0).")] = None,
    damping: Annotated[Optional[float], typer.Option("--zeta",
                                                     help=f"Damping ratio {_DAMPING} (>= 0).")] = None,
    designs: Annotated[Optional[Path], typer.Option("--designs",
                                                    help=f"CSV file with columns {','.join(ROD_DESIGN)}; "
                                                         "one output row per design.")] = None,
    actions: Annotated[Optional[Path], typer.Option("--actions",
                                                    help="CSV file with a column accel: one acceleration command "
                                                         "(m/s^2) per control period (control.dt), replayed "
                                                         "through the actuator's limits on one design.")] = None,
    physics: Annotated[str, typer.Option("--physics", metavar="[numba|jax]",
                                         help="Which rollout core replays --actions: numba (the reference) or "
                                              "jax (its XLA mirror, agent.physics=jax's physics), to compare "
                                              "the two.")] = "numba",
    fmt: Annotated[str, _format_option(("text", "json", "csv"))] = "text",
    overrides: OverridesArg = None,
) -> None:
    """Simulate the stutter jump of one design, or of every design in a CSV file,
    or replay a command sequence (--actions) on one design.

    Prints the max height (m) over the 1 ms samples, the four sums of the
    paper's eq. 4 (x, xdot, x_a, xdot_a), and every other outcome: the apex
    time (s), the actuator energy (J, the integral of |F_a xdot_a|), its peak
    power (W), the max spring compression (m) and the command's own energy
    (J, the authors' integral of |m_a xddot_a xdot_a|).

    Examples:

      pogo simulate --spring-k 3600 --zeta 0.0075 --format json

      pogo simulate --spring-k 5760 --zeta 0.01 model=paper_table

      pogo simulate --designs designs.csv --format csv

      pogo simulate --actions trajectory.csv --spring-k 3605 --zeta 0 control=pogo

      pogo simulate --actions trajectory.csv --physics jax --format json
    """
    # The simulator and the config (numpy, pydantic) only when the command runs: `pogo --help` imports this module.
    from pogo_cli.cli import simulate as evaluate
    from pogo_cli.config import loader as config

    if physics not in ("numba", "jax"):
        raise UsageError(f"--physics: {physics!r} is not numba or jax")
    if physics != "numba" and actions is None:
        raise UsageError("--physics applies to --actions only (a design's jump has one simulator)")
    overrides = config.load(overrides or [], replay=actions is not None)  # composed and validated once
    if actions is not None and designs is not None:
        raise UsageError("--actions cannot be combined with --designs")
    if actions is not None:
        result = evaluate.evaluate_actions(actions, stiffness, damping, overrides, physics=physics)
    elif designs is not None:
        if stiffness is not None or damping is not None:
            raise UsageError("--designs cannot be combined with --spring-k/--zeta")
        table = evaluate.evaluate_designs_table(designs, overrides)
        sys.stdout.write(render_rows(evaluate.COLUMNS, table, fmt.value))
        return
    elif stiffness is None or damping is None:
        raise UsageError("give --spring-k and --zeta, --designs FILE.csv, or --actions FILE.csv")
    else:
        result = evaluate.evaluate_design(stiffness, damping, overrides)
    if fmt is Format.json:
        sys.stdout.write(json.dumps(result, allow_nan=False) + "\n")
        return
    row = evaluate.design_row(result)
    if fmt is Format.csv:
        sys.stdout.write(render_rows(evaluate.COLUMNS, [row], "csv"))
        return
    width = max(map(len, evaluate.COLUMNS))
    for name, value in zip(evaluate.COLUMNS, row):
        unit = "" if evaluate.UNITS[name] in ("", "-") else evaluate.UNITS[name]
        sys.stdout.write(f"{name.ljust(width)}  {value:.9g} {unit}".rstrip() + "\n")


DbOption = Annotated[
    Optional[str],
    typer.Option("--db", help="Database path or SQLAlchemy URL [default: $POGO_DB, else results/pogo.db].",
                 show_default=False),
]


@app.command()
def run(
    overrides: OverridesArg = None,
    db: DbOption = None,
    multirun: Annotated[bool, typer.Option("--multirun", "-m",
                                           help="Run the Cartesian product of comma lists "
                                                "(space=narrow,broad).")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Train agents (one per seed) and store every episode in the database.

    An experiment is identified by the hash of its validated, normalised
    config: rerunning the same command trains only the seeds not yet stored. Prints, per
    experiment, the mean and std over seeds of the learned (last-episode)
    spring constant, damping ratio and height.

    Examples:

      pogo run space=broad reward=target

      pogo run -m space=narrow,broad reward=height,target

      pogo run seeds.count=4 episodes=200 n_jobs=2 --db /tmp/try.db

      pogo run task=control agent=sac episodes=100 seeds.count=10

      pogo run task=control codesign=alternating seeds.count=10
    """
    # The config, the orchestrator and the store (numpy, pydantic, SQLAlchemy) only when the
    # command runs: `pogo --help` imports this module.
    from pogo_cli.config import loader as config
    from pogo_cli.experiments import launchers, orchestrate
    from pogo_cli.experiments.spec import build_run_spec
    from pogo_cli.store import Store
    from pogo_cli.store.db import display_url

    overrides = overrides or []
    override_sets = config.expand_multirun(overrides) if multirun else [overrides]
    # validate all before any work
    specs = config.validate_combinations("run", overrides, override_sets, build_run_spec)
    launchers.preflight(specs)  # a Dask scheduler that does not answer: before the database exists
    store = Store.open(db)
    where = display_url(store.url).removeprefix("sqlite:///")  # a server's password as ***
    # SIGINT and SIGTERM raise signals.Stop (named) from here to the process's
    # end (the console script installs it at start-up already); main() takes
    # over for the last moments of interpreter exit.
    signals.install()
    spec = specs[0]
    try:
        outcomes = []
        for spec in specs:
            outcomes.append(orchestrate.run_experiment(spec, store, progress=not quiet))
        signals.check()  # a Stop that a library swallowed still stops pogo here
        summary = "".join(render_rows(columns, rows, "text")
                          for columns, rows in orchestrate.summaries(store, specs, outcomes))
        orchestrate.shutdown_workers()
        store.close()
        signals.check()
        sys.stdout.write(summary)
        sys.stdout.flush()
    except (orchestrate.Interrupted, KeyboardInterrupt) as stop:
        signals.ignore()  # a second Ctrl-C must not cut the report short
        name = getattr(stop, "signal_name", None) or signals.received() or "SIGINT"
        orchestrate.shutdown_workers()
        stored, total = store.seed_counts(spec)
        store.close()
        sys.stderr.write(
            f"pogo: interrupted ({name}): {stored} of {total} seeds of {spec.name} are stored "
            f"in {where}; rerun the same command to resume\n")
        raise SystemExit(signals.EXIT_CODES[name]) from None
    stored = sum(o.stored for o in outcomes)
    total = sum(o.total for o in outcomes)
    global _FINISHED
    _FINISHED = f"{stored} of {total} seeds are stored in {where}"


@app.command()
def tune(
    overrides: OverridesArg = None,
    trials: Annotated[int, typer.Option("--trials", help="Complete or pruned trials the study ends with.")] = 20,
    seeds: Annotated[int, typer.Option("--seeds", help="Tuning seeds per trial (trained one after another; "
                                                        "the pruner may stop a trial after any of them).")] = 3,
    seed_base: Annotated[Optional[int], typer.Option("--seed-base", help="Base of the tuning seeds' list; it must "
                                                                         "share no seed with the results' list "
                                                                         "[default: 20261221].",
                                                     show_default=False)] = None,
    study: Annotated[Optional[str], typer.Option("--study", help="The study's name [default: the experiment's "
                                                                 "name + -tune].", show_default=False)] = None,
    storage: Annotated[Optional[str], typer.Option("--storage", help="Optuna storage URL [default: DB.optuna.db "
                                                                     "beside a SQLite --db].",
                                                   show_default=False)] = None,
    preset: Annotated[Optional[str], typer.Option("--preset", help="The preset the best settings are written to, "
                                                                   "conf/agent_task/NAME.yaml [default: "
                                                                   "AGENT-TASK-tuned].", show_default=False)] = None,
    param: Annotated[Optional[list[str]], typer.Option("--param", help="A searched setting in Hydra's Optuna-sweeper "
                                                                       "grammar, replacing the learner's space: "
                                                                       "KEY=choice(a,b) | interval(lo,hi) | "
                                                                       "tag(log,interval(lo,hi)) | range(lo,hi).",
                                                       show_default=False)] = None,
    pruner: Annotated[str, typer.Option("--pruner", help="median or none.")] = "median",
    startup_trials: Annotated[int, typer.Option("--startup-trials", help="Trials before TPE models and the "
                                                                         "pruner prunes.")] = 5,
    db: DbOption = None,
) -> None:
    """Tune a learner's hyperparameters on a task (Optuna TPE, median pruner): every trial is an experiment
    on the tuning seeds, and the best settings become a preset that `pogo run` names.

    Trial 0 is the learner's own settings. Rerunning the same command resumes the study. Prints one line
    per trial on stderr, then the trials, the best and the preset.

    Examples:

      pogo tune task=control agent=ppo episodes=300 --trials 20

      pogo tune task=control agent=ppo episodes=100 --param 'agent.learning_rate=tag(log,interval(1e-5,1e-2))'

      pogo run task=control agent=ppo agent_task=ppo-control-tuned
    """
    # Optuna, the orchestrator and the store only when the command runs: `pogo --help` imports this module.
    from pogo_cli.experiments import orchestrate
    from pogo_cli.experiments import tune as tuning
    from pogo_cli.store import Store

    overrides = overrides or []

    def say(record) -> None:
        value = "-" if record.value is None else f"{record.value:.6g}"
        sys.stderr.write(f"trial {record.number} {record.state.lower()} ({record.seeds} seeds, {value}) "
                         f"{record.experiment}{': ' + record.note if record.state == 'FAIL' else ''}\n")

    store = Store.open(db)
    signals.install()
    try:
        result = tuning.tune(overrides, store, trials=trials, seeds=seeds,
                             seed_base=tuning.TUNING_SEED_BASE if seed_base is None else seed_base, study_name=study,
                             storage=storage, preset=preset, params=param or (), pruner=pruner,
                             startup_trials=startup_trials, progress=say)
    except (orchestrate.Interrupted, KeyboardInterrupt) as stop:
        signals.ignore()
        name = getattr(stop, "signal_name", None) or signals.received() or "SIGINT"
        orchestrate.shutdown_workers()
        store.close()
        sys.stderr.write(f"pogo: interrupted ({name}): the study keeps its finished trials and the cut trial's "
                         "stored seeds; rerun the same command to resume\n")
        raise SystemExit(signals.EXIT_CODES[name]) from None
    orchestrate.shutdown_workers()
    store.close()
    sys.stdout.write(render_tune(result))


def render_tune(result) -> str:
    """`pogo tune`'s report: the trials (settings, state, seeds, value), the best, the seed lists and the
    preset."""
    keys = sorted({k for t in result.trials for k in t.params})
    rows = [(t.number, t.state.lower(), t.seeds, "" if t.value is None else t.value,
             *(t.params.get(k, "") for k in keys)) for t in result.trials]
    text = render_rows(("trial", "state", "seeds", "mean_reward", *keys), rows, "text")
    lines = [f"study      {result.study} ({result.storage}): {len(result.trials)} trials, "
             f"{result.new_trials} run now" + (f", trial {', '.join(map(str, result.resumed))} resumed"
                                              if result.resumed else "")]
    if result.best is None:
        lines.append("best       none: no trial completed")
    else:
        settings = " ".join(f"{k}={v}" for k, v in result.best.params.items())
        lines.append(f"best       trial {result.best.number}: mean final reward {result.best.value:.6g} over "
                     f"{result.best.seeds} seeds ({settings})")
        lines.append(f"preset     {result.preset} (pogo run ... agent_task={result.preset.stem})")
    lines.append(f"seeds      tuning {result.tuning_seeds}; results' first {len(result.results_seeds)} "
                 f"{result.results_seeds[:10]}{' ...' if len(result.results_seeds) > 10 else ''}: none shared")
    return text + "\n".join(lines) + "\n"


#: What a signal during interpreter exit reports, set by a command that finished its work.
_FINISHED: str | None = None


def _late_signals() -> None:
    """A signal while the interpreter exits: one line and the signal's exit code, no traceback.

    By then every result is stored and reported; Python's own handling would
    print "Exception ignored in threading ..." and exit 0.
    """
    def handler(signum, _frame):
        signals.ignore()
        name = signal.Signals(signum).name
        done = f" as pogo finished: {_FINISHED}" if _FINISHED else ""
        sys.stderr.write(f"pogo: interrupted ({name}){done}\n")
        sys.stderr.flush()
        os._exit(signals.EXIT_CODES[name])

    for sig in signals.EXIT_CODES:
        signal.signal(getattr(signal, sig), handler)


@app.command()
def sweep(
    overrides: OverridesArg = None,
    resolution: Annotated[int, typer.Option("--resolution", help="Grid points per axis (N x N designs).")] = 201,
    db: DbOption = None,
    fmt: Annotated[str, _format_option(("text", "json"))] = "text",
) -> None:
    """Evaluate every design of an N x N grid over a design space and store the heights.

    An identical sweep already stored is reused. Prints the best design on the
    grid and that design refined by a local optimiser (Nelder-Mead).

    Examples:

      pogo sweep space=narrow

      pogo sweep space=broad --resolution 101 model=paper_table
    """
    # The config, the sweep and the store (numpy, pydantic, SQLAlchemy) only when the command
    # runs: `pogo --help` imports this module.
    from pogo_cli.config import loader as config
    from pogo_cli.experiments import sweep as sweeps
    from pogo_cli.store import Store

    spec = sweeps.sweep_spec(config.load(overrides or []), resolution)
    store = Store.open(db)
    try:
        done = sweeps.sweep_and_refine(spec, store)
    finally:
        store.close()
    result, grid_best, refined = done.result, done.grid_best, done.refined
    if fmt is Format.json:
        keys = (*ROD_DESIGN, "max_height")
        sys.stdout.write(json.dumps({
            "sweep_id": result.sweep_id, "space": spec.space.name, "resolution": resolution,
            "reused": result.reused, "wall_s": result.wall_s,
            "best_on_grid": dict(zip(keys, grid_best)), "refined": dict(zip(keys, refined)),
            "ground_truth": done.truth,
        }, allow_nan=False) + "\n")
        return
    how = "reused stored sweep" if result.reused else "stored as sweep"
    sys.stdout.write(
        f"sweep {spec.space.name}: {resolution} x {resolution} = {resolution ** 2} designs in "
        f"{result.wall_s:.2f} s ({how} {result.sweep_id})\n"
        f"best on grid: {_STIFFNESS} {grid_best[0]:.6g} N/m, {_DAMPING} {grid_best[1]:.6g}, "
        f"max_height {grid_best[2]:.6f} m\n"
        f"refined:      {_STIFFNESS} {refined[0]:.6g} N/m, {_DAMPING} {refined[1]:.6g}, "
        f"max_height {refined[2]:.6f} m\n")
    truth = {"stored": "stored as the optimum of this problem (reward height)",
             "replaced": "replaced a worse stored optimum of this problem (reward height)",
             "kept": "the stored optimum of this problem is as good or better; kept",
             "refreshed": "replaced the stored optimum of this problem, stale under today's physics",
             None: f"not stored (the grid ranks by height, not reward {spec.problem.reward.name}; "
                   f"use `pogo optimum`)"}[done.truth]
    sys.stdout.write(f"ground truth: {truth}\n")


@app.command()
def optimum(
    overrides: OverridesArg = None,
    db: DbOption = None,
    fmt: Annotated[str, _format_option(("text", "json"))] = "text",
    refresh: Annotated[bool, typer.Option("--refresh", help="Search again; keep whichever optimum is better.")] = False,
    multirun: Annotated[bool, typer.Option("--multirun", "-m",
                                           help="Every problem of the Cartesian product of comma lists "
                                                "(space=narrow,broad).")] = False,
) -> None:
    """Find and store the ground truth of a design space: the design with the best reward.

    Any number of variables: scipy's differential evolution on the batch
    simulator, then Nelder-Mead inside the bounds. Keyed by space, model,
    command and reward; an identical optimum already stored is reused.
    With -m, every problem is validated first, then solved in turn: text
    gives one block per problem, headed by its own `pogo optimum` command,
    blocks apart by a blank line; JSON gives a list, each object with its "overrides".

    Examples:

      pogo optimum space=codesign

      pogo optimum space=narrow reward=target

      pogo optimum -m space=narrow,broad reward=height,target

      pogo optimum task=control model.spring_k=3605 model.zeta=0

      pogo optimum task=control codesign=alternating space=narrow

    With task=control: the best open-loop command sequence of the control
    task (CMA-ES with IPOP restarts, and DE over bang-bang commands; the
    better kept), beside the stutter command on the same task. With a
    codesign method too (pogo optimum task=control codesign=alternating):
    the joint optimum over the space's designs and their open-loop
    trajectories, beside the stutter command at its own optimum of the
    space; an optimum on a bound that is not a physical limit says so.
    """
    # The config, the ground truths and the store (numpy, pydantic, SQLAlchemy) only when the
    # command runs: `pogo --help` imports this module.
    from pogo_cli.config import loader as config
    from pogo_cli.core.truth import stored_or_found
    from pogo_cli.store import Store
    from pogo_cli.tasks import task_kind

    overrides = overrides or []
    override_sets = config.expand_multirun(overrides, "problems") if multirun else [overrides]
    cfgs = config.validate_combinations("optimum", overrides, override_sets, config.load)  # all before any work
    specs = [cfg if task_kind(cfg).controls else config.load_problem(cfg) for cfg in cfgs]
    opened = Store.open(db)
    store = opened if opened.read_only is None else _ReuseOnly(opened)
    results = []
    try:
        if refresh and opened.read_only is not None:
            raise opened.read_only_fault("--refresh searches again and stores what it finds")
        for i, (problem, spec) in enumerate(zip(override_sets, specs)):
            beside = None  # a control or joint optimum's references: the stutter, how it ends
            if task_kind(spec).controls:  # the control task and co-design: a config, not a problem
                truths = importlib.import_module(task_kind(spec).truth)
                beside = truths.ground_truth(spec, store, refresh=refresh)
                found, status = beside.optimum, beside.status
            else:
                found, status = stored_or_found(spec, store, refresh=refresh)
            if fmt is Format.json:
                result = _truth_json(spec, found, status, beside)
                results.append({"overrides": problem, **result} if multirun else result)
                continue
            block = _truth_text(spec, found, status, beside)
            if multirun:  # each block says which problem it is, and they stream as they are solved
                block = f"{chr(10) if i else ''}{shlex.join(['pogo', 'optimum', *problem])}\n{block}"
            sys.stdout.write(block)
            sys.stdout.flush()
    finally:
        opened.close()
    if fmt is Format.json:
        sys.stdout.write(json.dumps(results if multirun else results[0], allow_nan=False) + "\n")


class _ReuseOnly:
    """`pogo optimum`'s view of a database it cannot write: stored optima are reused as usual,
    and a problem whose optimum is not stored is refused before its search runs (the
    result could not be kept)."""

    _FINDERS = ("find_truth",)

    def __init__(self, store):
        self._store = store

    def __getattr__(self, name):
        attr = getattr(self._store, name)
        if name not in self._FINDERS:
            return attr

        def find(*args, **kwargs):
            found = attr(*args, **kwargs)
            if found is None:
                raise self._store.read_only_fault(
                    "this optimum is not stored in it, and `pogo optimum` stores what it finds")
            return found

        return find


#: What each kind's status says (core.truth.STATUSES), ``what`` naming it.
_STATUS = {"reused": "reused stored {what}", "stored": "stored", "replaced": "replaced the stored {what}",
           "kept": "the stored {what} is as good or better; kept",
           "refreshed": "the stored {what} was stale under today's physics; searched again and replaced"}

#: Per kind of ground truth: its header (``what`` it is called, what its cost counts, the label
#: column's separator) and the order of its JSON keys.
_LAYOUT = {
    "optimum": dict(what="optimum", cost="evaluations", sep="  ",
                    keys=("space", "reward", "design", "max_height", "reward_value", "method", "evaluations",
                          "wall_s", "reused", "status")),
    "front": dict(what="front", cost="evaluations", sep="  ",
                  keys=("space", "reward", "method", "evaluations", "wall_s", "status", "reused", "hypervolume",
                        "reference_point", "front")),
    "trajectory": dict(what="optimum", cost="evaluations", sep=" ",
                       keys=("max_height", "reward_value", "commands", "stutter_max_height", "stutter_reward_value",
                             "gain_over_stutter", "method", "evaluations", "wall_s", "status", "reused")),
    "joint": dict(what="optimum", cost="rollouts", sep=" ",
                  keys=("space", "control", "design", "max_height", "reward_value", "bounded_by", "commands",
                        "stutter_design", "stutter_max_height", "gain_over_stutter", "method", "evaluations",
                        "wall_s", "status", "reused")),
}
#: The units of a control task's model design (a trajectory optimum's design).
_MODEL_UNITS = dict(ROD_DESIGN_UNITS)


def _finite_or_none(value: float):
    return float(value) if math.isfinite(value) else None


def _truth_json(spec, found, status: str, beside=None) -> dict:
    """`pogo optimum --format json` of any ground truth (core.truth.GroundTruth): its fields, a
    front's points, and ``beside`` (a control or joint optimum's references: the stutter command,
    how its trajectory ends) where it has them."""
    kind = found.kind
    out = {"space": spec.space.name, "method": found.method,
           "evaluations": found.evaluations, "wall_s": found.wall_s, "status": status,
           "reused": status in ("reused", "kept")}
    if kind in ("optimum", "front"):
        out["reward"] = spec.reward.name
    if kind == "front":
        front = found.front
        out.update({"hypervolume": front.hypervolume,
                    "reference_point": dict(zip(front.objective_names, front.reference)),
                    "front": [{"design": dict(zip(front.names, map(float, d))),
                               "objectives": dict(zip(front.objective_names, map(float, o)))}
                              for d, o in zip(front.designs, front.objectives)]})
    else:
        out.update({"design": dict(found.design), "max_height": found.height, "reward_value": found.value})
    if found.commands is not None:
        out["commands"] = [float(u) for u in found.commands]
    if beside is not None:
        gain = beside.gain
        out.update({"stutter_max_height": beside.stutter_height, "gain_over_stutter": gain})
        if kind == "joint":
            out.update({"control": spec.control.name, "bounded_by": list(beside.bounded_by),
                        "stutter_design": dict(zip(spec.space.variables, map(float, beside.stutter_design))),
                        "gain_over_stutter": gain if math.isfinite(gain) else None})
        else:
            out["stutter_reward_value"] = beside.stutter_value
    result = {key: out[key] for key in _LAYOUT[kind]["keys"]}
    if beside is not None:  # every control and joint optimum: its uncertainty and how it ends
        result.update({"uncertainty": _finite_or_none(found.uncertainty),
                       "max_height_uncertainty": _finite_or_none(found.height_uncertainty),
                       "restart_values": list(found.restart_values), "current_search": found.current,
                       "end_velocity": beside.end_velocity, "rising_at_end": bool(beside.rising_at_end),
                       "ballistic_apex": beside.ballistic_apex})
    return result


def _uncertainty_text(found) -> str:
    """How sure a control or joint optimum's search is (core.truth.GroundTruth.uncertainty)."""
    # core.truth (numpy) only for `pogo optimum`'s output: `pogo --help` imports this module.
    from pogo_cli.core.truth import AGREEING

    if found.restart_values and math.isfinite(found.uncertainty):
        n, m = len(found.restart_values), len(found.trajectory_values)
        if found.kind == "joint" and m == 0:
            how = f"the spread of its {n} outer restarts"
        elif found.kind == "joint":  # two searches, two spreads
            how = (f"the larger of the spread of its {n} outer restarts and that of the best "
                   f"{min(m, AGREEING)} of its design's {m} trajectory restarts")
        else:
            how = f"the spread of the best {min(n, AGREEING)} of {n} independent restarts"
        return (f"{found.uncertainty:.3g} in the reward, {found.height_uncertainty:.3g} m in max height "
                f"({how}: a regret below it is at the optimum)")
    if not found.current:
        return "unknown: found by an older search; `--refresh` searches again"
    return "unknown: one restart"


def _truth_text(spec, found, status: str, beside=None, shown: int = 9) -> str:
    """`pogo optimum`'s text block for any ground truth (core.truth.GroundTruth): a header (what it
    is, how it was found, ``status``), then a line per field it has (its design, max height and
    reward; a front's size, hypervolume and ``shown`` of its points, evenly spread along it: all of
    them with --format json), and ``beside`` it a control or joint optimum's references."""
    # numpy only for `pogo optimum`'s output: `pogo --help` imports this module.
    import numpy as np

    kind, layout = found.kind, _LAYOUT[found.kind]
    how = _STATUS[status].format(what=layout["what"]) if status in _STATUS else status
    cost = f"{found.method}, {found.evaluations} {layout['cost']}, {found.wall_s:.1f} s ({how})"
    if kind == "front":
        # The outcome registry (numpy) only for `pogo optimum`'s output, as above.
        from pogo_cli.physics.outcomes import UNITS

        front = found.front
        units = {o.name: UNITS[o.outcome] for o in spec.reward.objectives}
        units.update({v.name: v.unit for v in spec.space.variables})
        reference = ", ".join(f"{n} {v:g} {units[n]}" for n, v in zip(front.objective_names, front.reference))
        lines = [f"reference front of {spec.space.name}, reward {spec.reward.name}: {cost}",
                 f"{front.size} non-dominated points; hypervolume {front.hypervolume:.6g} against the reference "
                 f"point ({reference})"]
        picks = np.unique(np.linspace(0, front.size - 1, min(shown, front.size)).round().astype(int))
        names = [*front.objective_names, *front.names]
        header = [f"{n} ({units[n]})" if units.get(n) not in ("-", "", None) else n for n in names]
        rows = [[f"{v:.6g}" for v in (*front.objectives[i], *front.designs[i])] for i in picks]
        widths = [max(len(h), *(len(r[j]) for r in rows)) for j, h in enumerate(header)]
        lines.append("  ".join(h.rjust(w) for h, w in zip(header, widths)))
        lines += ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in rows]
        return "\n".join(lines) + "\n"
    if kind == "trajectory":
        control = spec.control
        head = f"trajectory optimum of control {control.name}, reward {control.reward}: {cost}"
        units = _MODEL_UNITS
    elif kind == "joint":
        head = (f"joint optimum of space {spec.space.name} x open-loop trajectory on control {spec.control.name}, "
                f"reward {spec.control.reward}: {cost}")
        units = {name: v.unit for name, v in spec.space.variables.items()}
    else:
        head = f"optimum of {spec.space.name}, reward {spec.reward.name}: {cost}"
        units = {v.name: v.unit for v in spec.space.variables}
    unit = {name: "" if units.get(name) in ("-", "") else f" {units.get(name)}" for name in found.design}
    rows = [(name, f"{value:.9g}{unit[name]}") for name, value in found.design.items()]
    rows += [("max_height", f"{found.height:.9g} m"), ("reward", f"{found.value:.9g}")]
    notes = []
    if kind == "optimum":
        # The co-design problem (numpy) only for `pogo optimum`'s output, as above.
        from pogo_cli.tasks.codesign.problem import bounds_hit

        hit = bounds_hit(spec.space, [found.design[name] for name in spec.space.names])
        if hit:  # e.g. space=codesign's spring constant: heights still rise past it
            notes.append(f"bounded: on {', '.join(hit)}; the optimum of the bounded space, not a physical limit")
    if kind == "joint" and beside.bounded_by:
        rows.append(("bounded", f"on {', '.join(beside.bounded_by)}: the optimum of the bounded space, not a "
                                "physical limit"))
    if kind == "trajectory":
        rows += [("stutter max_height", f"{beside.stutter_height:.9g} m (the fixed command on the same design)"),
                 ("stutter reward", f"{beside.stutter_value:.9g}")]
    if kind == "joint":
        stutter = ", ".join(f"{n} {v:.6g}{unit[n]}" for n, v in zip(found.design, beside.stutter_design))
        rows.append(("stutter max_height", f"{beside.stutter_height:.9g} m (the fixed command at its optimum of "
                                           f"the space: {stutter})"))
    if beside is not None:
        rising = (f"rising at {beside.end_velocity:.3g} m/s when the horizon ends; its flight peaks at "
                  f"{beside.ballistic_apex:.9g} m (control.reward=apex counts that)") if beside.rising_at_end else \
            f"not rising when the horizon ends ({beside.end_velocity:.3g} m/s)"
        rows += [("gain", f"{beside.gain:+.1%} in max height over the stutter"),
                 ("uncertainty", _uncertainty_text(found)), ("end", rising),
                 ("commands", f"{len(found.commands)} periods of {spec.control.dt:g} s (optimum_points, kind command)")]
    width = max(len(label) for label, _ in rows)
    lines = [head, *(f"{label.ljust(width)}{layout['sep']}{text}" for label, text in rows), *notes]
    return "\n".join(lines) + "\n"


def _with_artifacts(command):
    """Fill a command's help ({tables}, {figures}) with the registered artefacts' names and captions."""
    command.__doc__ = inspect.cleandoc(command.__doc__).format(tables=artifacts.help_text(artifacts.TABLE),
                                                               figures=artifacts.help_text(artifacts.FIGURE))
    return command


def _complete_tables(incomplete: str) -> list[str]:
    return artifacts.complete(artifacts.TABLE, incomplete)


def _complete_figures(incomplete: str) -> list[str]:
    return artifacts.complete(artifacts.FIGURE, incomplete)


def _listing(kind: str) -> str:
    return artifacts.listing(kind)


@app.command()
@_with_artifacts
def report(
    overrides: OverridesArg = None,
    table: Annotated[Optional[str], typer.Option("--table", help=f"{_listing('table')}.",
                                                 autocompletion=_complete_tables)] = None,
    figure: Annotated[Optional[str], typer.Option("--figure", help="A figure name (see pogo report --help).",
                                                  autocompletion=_complete_figures)] = None,
    all_: Annotated[bool, typer.Option("--all", help="Every table and figure the database allows.")] = False,
    fmt: Annotated[str, _format_option(("text", "markdown", "csv", "latex", "json"), "Table output format")] = "text",
    out: Annotated[Path, typer.Option("--out",
                                      help="Directory for figures and --all output.")] = Path("results/figures"),
    html_page: Annotated[Optional[Path], typer.Option(
        "--html", metavar="FILE.html", help="Write every table and figure --all would, with interactive figures "
        "and an experiments overview, as one self-contained HTML page (no network needed).")] = None,
    db: DbOption = None,
) -> None:
    """Regenerate the paper's tables and figures from the database.

    The learners, pareto, controllers and codesign tables, and their
    figures, judge learners against a stored ground truth: run `pogo optimum`
    (task=control, codesign=METHOD where they apply) with the experiments'
    overrides first.

    Tables (--table NAME; --all writes each as csv, markdown and latex):

    {tables}

    Figures (--figure NAME; PNG and PDF):

    {figures}

    Files are named after the experiment (variables-vs-episode-NAME,
    pareto-NAME) or the space and reward; where names collide, the experiment
    id (NAME-e3) or the case's hash follows; --figure takes such a file's
    name too (--figure pareto-NAME draws that one file). Written paths go to stdout, one
    per line; stderr says what each per-experiment or per-case file draws
    ("figure STEM: experiment 3 NAME (agent random, 2 seeds x 6 episodes)"),
    what was skipped, and which experiments the learners and pareto tables
    leave out for lack of an optimum or a reference front.

    --html FILE.html writes the same tables (their CSV cells) and figures
    (inline SVG) as one page that opens from the file, with an overview of
    every experiment (seeds stored and missing, budget, wall time, the `pogo
    run` command that reproduces it, its config) and interactive figures;
    seeds missing count up to seeds.count (default 100, e.g. `pogo report
    --html r.html seeds.count=10`). The page is written to a temporary file
    and renamed, never left half-written; its path goes to stdout.

    Examples:

      pogo report --table learned-params --format markdown

      pogo report --figure design-space-narrow --out figs

      pogo report --all

      pogo report --html results/report.html
    """
    # The report builder and the store (pandas, pydantic, SQLAlchemy; matplotlib once a figure is
    # drawn) only when the command runs: `pogo --help` imports this module.
    from pogo_cli.config.loader import load
    from pogo_cli.reports import build
    from pogo_cli.store import Store

    chosen = [bool(table), bool(figure), all_, html_page is not None]
    if sum(chosen) != 1:
        raise UsageError("give exactly one of --table NAME, --figure NAME, --all or --html FILE.html")
    if table:
        artifacts.artifact(artifacts.TABLE, table)  # UsageError listing the registered names
    if figure and not artifacts.figure_families(figure):
        raise artifacts.unknown(artifacts.FIGURE, figure)
    if figure or all_:
        build.check_out_dir(out)
    if html_page is not None:
        # The page builder (pandas, matplotlib, plotly) only when the command runs, as above.
        from pogo_cli.reports import html as html_report

        html_report.check_html_path(html_page)  # before the database is read or anything drawn

    def warn(message: str) -> None:
        sys.stderr.write(message + "\n")

    store = Store.open_existing(db)
    words = list(overrides or [])
    data = build.ReportData(load(words), store, warn=warn, overrides=words)  # composed once, here
    _ = data.physics  # validate overrides before any drawing
    if table:
        sys.stdout.write(build.render_table(build.table(table, data), fmt.value))
    elif figure:
        pairs = build.draw_named(figure, data)
        for path in build.save_figures(pairs, out):
            sys.stdout.write(f"{path}\n")
        for line in build.describe(pairs, data):
            warn(line)
    elif html_page is not None:
        sys.stdout.write(f"{html_report.write_html(data, html_page, warn).path}\n")
    else:
        for path in build.report_all(data, out, warn):
            sys.stdout.write(f"{path}\n")
    if data.beaten:  # everything else is written; a stale ground truth still fails the command
        flag = "--all" if all_ else "--html"
        raise RuntimeFault(f"report {flag}: skipped {', '.join(data.beaten)}: a stored result beats "
                           "its stored optimum; refresh it with the command named above")


@app.command()
def sql(
    query: Annotated[str, typer.Argument(help="One SELECT (or WITH ... SELECT) query.")],
    db: DbOption = None,
    fmt: Annotated[str, _format_option(("text", "csv", "json"))] = "text",
    timeout: Annotated[float, typer.Option("--timeout", help="Stop the query after this many seconds.")] = 10.0,
) -> None:
    """Run one read-only SQL query over the results database.

    Writes, ATTACH, VACUUM INTO, PRAGMA changes, extension loading and multiple
    statements are refused. Tables: experiments, runs, experiment_variables,
    episode_values (per run, chunks of 64 episodes as float64 arrays),
    recommendation_values, rollout_values (a controller's evaluation rollout,
    chunked alike), sweeps, sweep_points, optima, optimum_points.
    Views: v_episode_values (every variable, outcome and objective of every
    episode, long form), episodes, v_episodes, v_learned_designs,
    v_design_values, episode_designs, recommendations, recommendation_designs,
    v_recommendations, v_rollout_values (every rollout value, long form).

    A result may hold at most 64 MiB (text counted in characters, each number
    8 bytes); past it the query stops (exit 1): add a LIMIT. Values print
    the same on SQLite and PostgreSQL. NULL is blank in text and csv, null in
    JSON; inf, -inf and nan print as such in text and csv, and as the strings
    "Infinity", "-Infinity", "NaN" in JSON. A BLOB (bytea) is <N bytes> in
    text, X'0A1B' in csv, {"$base64": true, "encoded": "..."} in JSON. JSON
    columns (config, versions, design) are compact JSON text, keys sorted,
    in text and csv, and nested in JSON.

    Examples:

      pogo sql "SELECT experiment, seed, spring_k, height FROM v_learned_designs"

      pogo sql "SELECT episode, avg(height) FROM v_episodes GROUP BY episode" --format csv
    """
    # The read-only store (SQLAlchemy) only when the command runs: `pogo --help` imports this module.
    from pogo_cli.store.readonly import run_query

    if not math.isfinite(timeout) or timeout <= 0:
        raise UsageError(f"--timeout: must be a positive number of seconds, got {timeout}")
    columns, rows = run_query(query, db, timeout)
    sys.stdout.write(render_rows(columns, rows, fmt.value, keep_nonfinite=True))


config_app = typer.Typer(help="The resolved config.\n\nExample: pogo config show space=broad reward=target",
                         no_args_is_help=True)
app.add_typer(config_app, name="config")


@config_app.command("show")
def config_show(overrides: OverridesArg = None) -> None:
    """Print the resolved and validated config as YAML (like Hydra's --cfg job).

    Every value is the one `pogo run` with the same overrides would use;
    an invalid override exits 2 naming the key, as for every command.

    Example: pogo config show space=broad reward=target agent.learning_rate=3e-4
    """
    # The loader (numpy, pydantic; Hydra on a cache miss) only when the command runs: `pogo --help` imports this module.
    from pogo_cli.config import loader as config

    sys.stdout.write(config.show(overrides or []))


db_app = typer.Typer(help="Database schema: upgrade to this pogo's schema, or show the current revision.\n\n"
                          "Example: pogo db upgrade --db results/pogo.db",
                     no_args_is_help=True)
app.add_typer(db_app, name="db")


@db_app.command("upgrade")
def db_upgrade(db: DbOption = None) -> None:
    """Create the database or upgrade its schema to this pogo's revision.

    Example: pogo db upgrade --db results/pogo.db
    """
    # SQLAlchemy and alembic only when the command runs: `pogo --help` imports this module.
    from pogo_cli.store import migrate

    before, head = migrate.upgrade_database(db)
    if before == head:
        sys.stdout.write(f"already at {head} (head)\n")
    else:
        sys.stdout.write(f"upgraded {before or 'empty database'} -> {head} (head)\n")


@db_app.command("copy")
def db_copy(
    source: Annotated[str, typer.Argument(metavar="SRC", help="Database to read: a path or SQLAlchemy URL.")],
    target: Annotated[str, typer.Argument(metavar="DST", help="Empty or new database to write.")],
) -> None:
    """Copy every row of a pogo database into an empty one, e.g. SQLite into PostgreSQL and back.

    SRC is only read; DST must be empty (it is created if new) and gets
    everything in one transaction, ids included.

    Example: pogo db copy results/pogo.db postgresql+psycopg://pogo@db.example/pogo
    """
    # SQLAlchemy only when the command runs: `pogo --help` imports this module.
    from pogo_cli.store import Store
    from pogo_cli.store.copy import copy_database, require_empty
    from pogo_cli.store.db import resolve_url

    if _as_argument("SRC", resolve_url, source) == _as_argument("DST", resolve_url, target):
        raise UsageError("db copy: SRC and DST are the same database")
    src = _as_argument("SRC", Store.open_existing, source)
    if src is None:
        raise UsageError(f"SRC {source}: no pogo database there to copy")
    try:
        # read-only: a refused DST is left byte for byte
        existing = _as_argument("DST", Store.open_existing, target)
        if existing is not None:
            try:
                require_empty(existing)
            finally:
                existing.close()
        dst = _as_argument("DST", Store.open, target)
        try:
            copied = copy_database(src, dst)
        finally:
            dst.close()
    finally:
        src.close()
    summary = ", ".join(f"{n} {table}" for table, n in copied.items())
    sys.stdout.write(f"copied {summary}\n")


def _as_argument(name: str, open_db, value):
    """``open_db(value)``, its usage errors naming the argument ``name`` (SRC, DST) where they
    name --db: `db copy` takes its two databases as arguments, not as --db."""
    try:
        return open_db(value)
    except UsageError as exc:
        message = str(exc)
        if message.startswith("--db"):
            raise UsageError(name + message[len("--db"):]) from None
        raise


@db_app.command("current")
def db_current(db: DbOption = None) -> None:
    """Print the database's schema revision (reads only; creates nothing).

    Example: pogo db current --db results/pogo.db
    """
    # SQLAlchemy and alembic only when the command runs: `pogo --help` imports this module.
    from pogo_cli.store import migrate
    from pogo_cli.store.db import is_sqlite_memory, make_engine, resolve_url, sqlite_path

    url = resolve_url(db)
    if is_sqlite_memory(url):
        raise UsageError(f"--db {url}: an in-memory database holds no pogo schema; give a file path")
    path = sqlite_path(url)
    engine = None if path is not None else make_engine(url)
    state = migrate.inspect_schema(url, engine)
    head = migrate.head_revision()
    if state.status == "new":
        sys.stdout.write(f"none (no pogo schema in {path or url}; head is {head})\n")
    elif state.status == "current":
        sys.stdout.write(f"{state.revision} (head)\n")
    elif state.status == "old":
        sys.stdout.write(f"{state.revision} (head is {head}: run `pogo db upgrade`)\n")
    else:
        sys.stdout.write(f"{state.revision} (unknown to this pogo {head}: from a newer pogo)\n")


def main(argv: Optional[list[str]] = None) -> None:
    """Console entry point: runs the app and maps errors to exit codes."""
    signals.reset()
    if argv is None:  # the console script (tests call with argv and keep pytest's handlers)
        signals.install()
        signals.quiet_logged_stops()
    code = _dispatch(argv)
    if argv is None:  # the console script: cover the exit itself (tests call with argv)
        _late_signals()
        # Interpreter finalisation (joining loky's threads, closing what is left,
        # then resetting the signal handlers to the default) is a window in which a
        # Ctrl-C would kill pogo without a word (exit 130 and nothing printed, seen
        # right after a `pogo db upgrade`). Every command has stored, closed and
        # written what it does by now, so leave at once, whatever the command.
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):  # a closed pipe (| head) or stream: nothing more to say
                pass
        os._exit(code)
    sys.exit(code)


def _interrupted(name: str) -> int:
    """Report an interrupt in one line and return its exit code."""
    signals.ignore()
    sys.stderr.write(f"pogo: interrupted ({name})\n")
    return signals.EXIT_CODES[name]


def _dispatch(argv) -> int:
    try:
        return _dispatch_unguarded(argv)
    except (Exception, KeyboardInterrupt) as exc:
        # Once a signal has come, whatever failed after it failed because of it: a library may
        # catch the Stop raised inside its own code and raise something else instead (pydantic
        # wraps it in a SchemaError when the Ctrl-C lands while it builds a model's validator).
        # The user stopped pogo, so that is what is said, with the signal's exit code. A first
        # Stop can also land while one of the handlers below reports another error.
        name = getattr(exc, "signal_name", None) or signals.received()
        if name is None:
            raise
        return _interrupted(name)


def _dispatch_unguarded(argv) -> int:
    try:
        command = typer.main.get_command(app)
        code = command.main(args=argv, prog_name="pogo", standalone_mode=False)
    except typer.TyperException as exc:  # typer's (vendored click's) parse errors
        if signals.received() is not None:
            raise
        if type(exc).__name__ == "NoArgsIsHelpError":
            # A bare `pogo` or `pogo db`: the help is what a user expects to see.
            sys.stdout.write(exc.format_message() + "\n")
            return 0
        sys.stderr.write(f"pogo: error: {' '.join(exc.format_message().split())}\n")
        return exc.exit_code
    except PogoError as exc:
        if signals.received() is not None:
            raise
        sys.stderr.write(f"pogo: error: {' '.join(str(exc).split())}\n")
        return exc.exit_code
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except (typer.Abort, KeyboardInterrupt) as exc:
        return _interrupted(getattr(exc, "signal_name", None) or signals.received() or "SIGINT")
    except BrokenPipeError:  # the reader went away (| head): nothing more to say, unless stopped
        if signals.received() is not None:
            raise
        return 0
    except Exception as exc:  # a bug or an environment fault: one line, unless asked for more
        if signals.received() is not None or os.environ.get("POGO_DEBUG"):
            raise
        # SQLAlchemy only to tell a database lock from a bug, once a command has failed: `pogo --help`
        # imports this module.
        from pogo_cli.store.db import is_locked, locked_fault

        if is_locked(exc):  # a lock met outside a write (those name what was not stored)
            sys.stderr.write(f"pogo: error: {locked_fault()}\n")
            return 1
        sys.stderr.write(f"pogo: error: internal error: {type(exc).__name__}: "
                         f"{' '.join(str(exc).split())[:500]} (set POGO_DEBUG=1 for a traceback)\n")
        return 1
    name = signals.received()
    if name is not None:
        # typer turns a KeyboardInterrupt inside a command into a silent
        # `return 130`; the recorded signal says what happened.
        return _interrupted(name)
    return code if isinstance(code, int) else 0

if __name__ == "__main__":  # pragma: no cover
    main()
