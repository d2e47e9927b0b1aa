"""The ``pogo`` command line: parse, make one library call, print.

Heavy modules (numba, torch, SQLAlchemy, matplotlib) are imported inside the
commands, so ``pogo --help`` stays fast and never imports torch. Domain errors
become one line on stderr and an exit code (2 bad input, 1 runtime failure).
"""

from __future__ import annotations

import json
import sys
from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer

from pogo_cli.errors import PogoError, UsageError

app = typer.Typer(
    name="pogo",
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"]},
)

OverridesArg = Annotated[
    Optional[list[str]],
    typer.Argument(help="Hydra overrides, e.g. model=paper_table space=broad.", show_default=False),
]


def _version(value: bool) -> None:
    if value:
        from pogo_cli import __version__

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


class SimulateFormat(str, Enum):
    text = "text"
    json = "json"
    csv = "csv"


@app.command()
def simulate(
    spring_k: Annotated[Optional[float], typer.Option("--spring-k", help="Spring constant alpha in N/m (>= 0).")] = None,
    zeta: Annotated[Optional[float], typer.Option("--zeta", help="Damping ratio zeta (>= 0).")] = None,
    designs: Annotated[Optional[Path], typer.Option("--designs", help="CSV file with columns spring_k,zeta; one output row per design.")] = None,
    fmt: Annotated[SimulateFormat, typer.Option("--format", help="Output format.")] = SimulateFormat.text,
    overrides: OverridesArg = None,
) -> None:
    """Simulate the stutter jump of one design, or of every design in a CSV file.

    Prints the max height (m) over the 1 ms samples and the four sums of the
    paper's eq. 4 (x, xdot, x_a, xdot_a).

    Examples:

      pogo simulate --spring-k 3600 --zeta 0.0075 --format json

      pogo simulate --spring-k 5760 --zeta 0.01 model=paper_table

      pogo simulate --designs designs.csv --format csv
    """
    from pogo_cli import evaluate
    from pogo_cli.output import render_rows

    overrides = overrides or []
    if designs is not None:
        if spring_k is not None or zeta is not None:
            raise UsageError("--designs cannot be combined with --spring-k/--zeta")
        rows = evaluate.evaluate_designs_file(designs, overrides)
        sys.stdout.write(render_rows(evaluate.COLUMNS, rows, fmt.value))
        return
    if spring_k is None or zeta is None:
        raise UsageError("give --spring-k and --zeta, or --designs FILE.csv")
    result = evaluate.evaluate_design(spring_k, zeta, overrides)
    if fmt is SimulateFormat.json:
        sys.stdout.write(json.dumps(result) + "\n")
        return
    row = (result["spring_k"], result["zeta"], result["max_height"], *result["sums"])
    if fmt is SimulateFormat.csv:
        sys.stdout.write(render_rows(evaluate.COLUMNS, [row], "csv"))
        return
    units = ("N/m", "", "m", "m", "m/s", "m", "m/s")
    width = max(map(len, evaluate.COLUMNS))
    for name, value, unit in zip(evaluate.COLUMNS, row, units):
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
    multirun: Annotated[bool, typer.Option("--multirun", "-m", help="Run the Cartesian product of comma lists (space=narrow,broad).")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Train agents (one per seed) and store every episode in the database.

    An experiment is identified by the hash of its resolved config: rerunning
    the same command trains only the seeds not yet stored. Prints, per
    experiment, the mean and std over seeds of the learned (last-episode)
    spring constant, damping ratio and height.

    Examples:

      pogo run space=broad reward=target

      pogo run -m space=narrow,broad reward=height,target

      pogo run seeds.count=4 episodes=200 n_jobs=2 --db /tmp/try.db
    """
    import signal

    from pogo_cli import config, orchestrate
    from pogo_cli.output import render_rows
    from pogo_cli.store import Store

    overrides = overrides or []
    override_sets = config.expand_multirun(overrides) if multirun else [overrides]
    specs = [config.build_run_spec(o) for o in override_sets]  # validate all before any work
    store = Store.open(db)
    where = store.url.removeprefix("sqlite:///")

    def _terminate(signum, _frame):
        exc = KeyboardInterrupt()
        exc.signal_name = "SIGTERM"
        raise exc

    previous = signal.signal(signal.SIGTERM, _terminate)
    outcomes = []
    try:
        for spec in specs:
            outcomes.append(orchestrate.run_experiment(spec, store, progress=not quiet))
    except orchestrate.Interrupted as stop:
        sys.stderr.write(
            f"pogo: interrupted ({stop.signal_name}): {stop.stored} of {stop.total} seeds of "
            f"{spec.name} are stored in {where}; rerun the same command to resume\n")
        sys.exit(143 if stop.signal_name == "SIGTERM" else 130)
    finally:
        signal.signal(signal.SIGTERM, previous)
    frame = store.learned_designs([o.experiment_id for o in outcomes])
    sys.stdout.write(render_rows(orchestrate.SUMMARY_COLUMNS, orchestrate.summarize(frame), "text"))


db_app = typer.Typer(help="Database schema: upgrade to this pogo's schema, or show the current revision.\n\nExample: pogo db upgrade --db results/pogo.db", no_args_is_help=True)
app.add_typer(db_app, name="db")


@db_app.command("upgrade")
def db_upgrade(db: DbOption = None) -> None:
    """Create the database or upgrade its schema to this pogo's revision.

    Example: pogo db upgrade --db results/pogo.db
    """
    from pogo_cli.store import migrate
    from pogo_cli.store.db import make_engine, resolve_url, sqlite_path

    url = resolve_url(db)
    engine = None if sqlite_path(url) is not None else make_engine(url)
    state = migrate.inspect_schema(url, engine)
    head = migrate.head_revision()
    if state.status == "newer":
        migrate.require_current(url, engine, create=True)  # raises with the message
    if state.status == "current":
        sys.stdout.write(f"already at {head} (head)\n")
        return
    engine = engine or make_engine(url)
    migrate.upgrade(engine)
    engine.dispose()
    sys.stdout.write(f"upgraded {state.revision or 'empty database'} -> {head} (head)\n")


@db_app.command("current")
def db_current(db: DbOption = None) -> None:
    """Print the database's schema revision (reads only; creates nothing).

    Example: pogo db current --db results/pogo.db
    """
    from pogo_cli.store import migrate
    from pogo_cli.store.db import make_engine, resolve_url, sqlite_path

    url = resolve_url(db)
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
    command = typer.main.get_command(app)
    try:
        code = command.main(args=argv, prog_name="pogo", standalone_mode=False)
    except typer.TyperException as exc:  # typer's (vendored click's) parse errors
        if type(exc).__name__ == "NoArgsIsHelpError":
            # A bare `pogo` or `pogo db`: the help is what a user expects to see.
            sys.stdout.write(exc.format_message() + "\n")
            sys.exit(0)
        sys.stderr.write(f"pogo: error: {' '.join(exc.format_message().split())}\n")
        sys.exit(exc.exit_code)
    except PogoError as exc:
        sys.stderr.write(f"pogo: error: {' '.join(str(exc).split())}\n")
        sys.exit(exc.exit_code)
    except (typer.Abort, KeyboardInterrupt):
        sys.stderr.write("pogo: interrupted\n")
        sys.exit(130)
    except BrokenPipeError:
        sys.exit(0)
    sys.exit(code if isinstance(code, int) else 0)

if __name__ == "__main__":  # pragma: no cover
    main()
