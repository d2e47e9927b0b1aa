"""Evaluating given designs (``pogo simulate``): one design, or a CSV file of them."""

from __future__ import annotations

import csv
import io
import re
from dataclasses import replace
from itertools import chain
from operator import itemgetter
from pathlib import Path
from typing import Sequence

import numpy as np

from pogo_cli.config.errors import validate_design
from pogo_cli.config.loader import _printable, resolved
from pogo_cli.core.space import DesignSpace, DesignVariable
from pogo_cli.errors import RuntimeFault, UsageError
from pogo_cli.physics.config import SPRING_K_MAX, ZETA_MAX, check_cost
from pogo_cli.physics.outcomes import NAMES
from pogo_cli.physics.outcomes import UNITS as UNITS_OF
from pogo_cli.physics.params import ROD_DESIGN, ROD_DESIGN_UNITS, ROD_TARGETS, Design
from pogo_cli.tasks.control.task import ControlTask
from pogo_cli.tasks.design.problem import DesignProblem

#: The design columns of `pogo simulate` (the rod's design keys, physics.params.ROD_DESIGN: the
#: spring constant, the damping ratio); every outcome follows them. A designs file's header names them.
DESIGN_COLUMNS = ROD_DESIGN
#: The same two values as the command line names them (the options, in DESIGN_COLUMNS' order).
DESIGN_OPTIONS = ("--spring-k", "--zeta")
#: A designs file's required header, as the messages spell it.
_HEADER = ",".join(DESIGN_COLUMNS)
#: Outcome columns: the contract of docs/usage/simulate.md first (max height, the four sums), then the others
#: in physics.outcomes' order.
OUTCOME_COLUMNS = ("max_height", "sum_x", "sum_xdot", "sum_xa", "sum_xadot",
                   *(n for n in NAMES if n not in ("max_height", "sum_x", "sum_xdot", "sum_xa", "sum_xadot")))
#: Output columns of a design evaluation (docs/usage/simulate.md, outcomes added).
COLUMNS = (*DESIGN_COLUMNS, *OUTCOME_COLUMNS)
#: Unit of each output column ("" for dimensionless).
UNITS = {**{key: "" if ROD_DESIGN_UNITS[key] == "-" else ROD_DESIGN_UNITS[key] for key in DESIGN_COLUMNS},
         **{n: UNITS_OF[n] for n in OUTCOME_COLUMNS}}
#: Largest designs file read (bytes); a sweep belongs in `pogo sweep`.
MAX_DESIGNS_BYTES = 64 * 2**20


def _problem(overrides: Sequence[str]):
    """The design problem over the rod's design (the spring constant, the damping ratio) with the
    overrides' model and command.

    The whole config is validated (n_jobs, agent, ...), not only the physics:
    every command accepts exactly what `pogo run` accepts.
    """
    cfg = resolved(overrides)
    rod = DesignSpace("designs", tuple(DesignVariable(key, target, 0.0, high, ROD_DESIGN_UNITS[key])
                                       for key, target, high in zip(ROD_DESIGN, ROD_TARGETS, (SPRING_K_MAX, ZETA_MAX))))
    return cfg, replace(DesignProblem.from_config(cfg), space=rod)


def _finite_or_fail(values, what: str) -> None:
    bad = ~np.isfinite(np.asarray(values, dtype=float))
    if bad.any():
        # Inside the validated range this is a simulator bug; say so rather than print NaN.
        raise RuntimeFault(f"{what}: the simulation gave a non-finite result "
                           f"(design {int(np.argmax(bad)) + 1}); please report it")


def _values(design_input) -> tuple[float, float]:
    """A validated design's (``schema.DesignInput``) values, in DESIGN_COLUMNS' order."""
    return tuple(getattr(design_input, key) for key in DESIGN_COLUMNS)  # type: ignore[return-value]


def evaluate_design(stiffness: float, damping: float, overrides: Sequence[str] = ()) -> dict:
    """Simulate one design (the spring constant in N/m, the damping ratio): every outcome by name.

    Keys: DESIGN_COLUMNS, ``max_height`` (m), ``sums`` (eq. 4's four,
    the JSON contract of docs/usage/simulate.md), then every other outcome (physics.outcomes).
    """
    cfg, problem = _problem(overrides)
    design = _values(validate_design(stiffness, damping, cfg.model, names=DESIGN_OPTIONS))
    outcomes = problem.evaluate(list(design)).row(0)
    _finite_or_fail(list(outcomes.values()), "simulate")
    return _result(design, outcomes)


def _result(design: Sequence[float], outcomes: dict) -> dict:
    """The design (DESIGN_COLUMNS' values) and its outcomes in docs/usage/simulate.md's JSON contract
    (the four sums as ``sums``)."""
    result = {**dict(zip(DESIGN_COLUMNS, design)), "max_height": outcomes["max_height"],
              "sums": [outcomes[n] for n in ("sum_x", "sum_xdot", "sum_xa", "sum_xadot")]}
    result.update((n, outcomes[n]) for n in OUTCOME_COLUMNS if n not in result and not n.startswith("sum_"))
    return result


def design_row(result: dict) -> tuple:
    """One evaluated design (``evaluate_design``'s dict) as a row of COLUMNS."""
    sums = dict(zip(("sum_x", "sum_xdot", "sum_xa", "sum_xadot"), result["sums"]))
    return tuple(result[c] if c in result else sums[c] for c in COLUMNS)


def _decode(path: Path, raw: bytes, columns: str = _HEADER) -> str:
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise UsageError(f"{path}: is UTF-16 text; save it as UTF-8 (CSV columns {columns})")
    try:
        # utf-8-sig: a UTF-8 byte-order mark (Excel writes one) is simply skipped.
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise UsageError(f"{path}: not UTF-8 text (byte {exc.start + 1} is 0x{raw[exc.start]:02x}); "
                         "save it as UTF-8") from None


def read_designs(path: Path, model=None) -> tuple[np.ndarray, np.ndarray]:
    """Spring constants (N/m) and damping ratios from a UTF-8 CSV with the columns DESIGN_COLUMNS.

    ``model`` (a validated ``schema.ModelConfig``) adds the simulator's step
    budget to the per-design range checks.
    """
    try:
        if path.is_dir():
            raise UsageError(f"{path}: is a directory, not a designs file")
        size = path.stat().st_size
        if size > MAX_DESIGNS_BYTES:
            raise UsageError(f"{path}: designs file is {size} bytes, over the "
                             f"{MAX_DESIGNS_BYTES // 2**20} MiB limit; use `pogo sweep` for grids")
        raw = path.read_bytes()
    except OSError as exc:
        raise UsageError(f"{path}: cannot read designs file ({exc.strerror})") from None
    text = _decode(path, raw)
    if not text.strip():
        raise UsageError(f"{path}: the designs file is empty (need a header {_HEADER} and rows)")
    if "\x00" in text:
        raise UsageError(f"{path}: contains NUL bytes; not a CSV text file")
    designs = _read_valid_designs(text, model)
    if designs is not None:
        return designs
    return _read_designs_by_row(path, text, model)  # finds the first bad row and says what is wrong


def _read_valid_designs(text: str, model) -> tuple[np.ndarray, np.ndarray] | None:
    """A valid designs file read whole-array (numpy, C loops); None if anything in it is not
    plainly valid, left to :func:`_read_designs_by_row` to accept or to name the line.

    What it accepts, _read_designs_by_row accepts with the same values: every row has the
    header's fields, the same ``float(cell.strip())``, the same range, and the step budget
    checked at the stiffest spring and highest damping of the file, which bounds every
    design's steps (they only grow with either).
    """
    try:
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error:
        return None
    if not rows:
        return None
    header = [h.strip() for h in rows[0]]
    if len(set(header)) != len(header) or any(c not in header for c in DESIGN_COLUMNS):
        return None
    body = [row for row in rows[1:] if row]  # csv gives [] for an empty line
    if not body or set(map(len, body)) != {len(header)}:
        return None
    cells = chain.from_iterable(map(itemgetter(*(header.index(c) for c in DESIGN_COLUMNS)), body))
    try:
        values = np.fromiter(map(float, map(str.strip, cells)), dtype=np.float64, count=2 * len(body))
    except ValueError:  # an empty cell (a blank row), or not a number
        return None
    ks, zs = values[0::2].copy(), values[1::2].copy()
    if model is not None:
        # NaN fails every comparison, inf the upper bounds: as schema.DesignInput refuses them.
        if not ((ks >= 0.0) & (ks <= SPRING_K_MAX) & (zs >= 0.0) & (zs <= ZETA_MAX)).all():
            return None
        try:
            check_cost(model, float(ks.max()), float(zs.max()), keys=DESIGN_COLUMNS)
        except UsageError:
            return None
        ks, zs = ks + 0.0, zs + 0.0  # -0.0 becomes 0.0, as schema.Real makes it
    return ks, zs


def _read_designs_by_row(path: Path, text: str, model) -> tuple[np.ndarray, np.ndarray]:
    """The designs file checked row by row: the first bad row's line number and what is wrong."""
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        header = [h.strip() for h in next(reader)]
        duplicates = sorted({h for h in header if header.count(h) > 1 and h})
        if duplicates:
            raise UsageError(f"{path}: duplicate column {', '.join(duplicates)} in the header")
        missing = [c for c in DESIGN_COLUMNS if c not in header]
        if missing:
            raise UsageError(f"{path}: missing column {', '.join(missing)} (need {_HEADER})")
        where = [header.index(c) for c in DESIGN_COLUMNS]
        ks, zs = [], []
        for row in reader:
            line_no = reader.line_num
            if not any(cell.strip() for cell in row):
                continue  # blank lines carry no design
            if len(row) != len(header):
                raise UsageError(f"{path} line {line_no}: {len(row)} fields, the header has "
                                 f"{len(header)}")
            values = []
            for name, index in zip(DESIGN_COLUMNS, where):
                raw_value = row[index].strip()
                try:
                    value = float(raw_value)
                except ValueError:
                    raise UsageError(f"{path} line {line_no}: {name}: not a number: "
                                     f"{raw_value!r}") from None
                values.append(value)
            if model is not None:
                checked = validate_design(values[0], values[1], model, where=f"{path} line {line_no}: ")
                values = list(_values(checked))
            ks.append(values[0])
            zs.append(values[1])
    except csv.Error as exc:
        raise UsageError(f"{path} line {reader.line_num}: not valid CSV ({exc})") from None
    if not ks:
        raise UsageError(f"{path}: no designs (only a header)")
    return np.array(ks), np.array(zs)


def evaluate_designs_table(path: Path, overrides: Sequence[str] = ()) -> np.ndarray:
    """One row (COLUMNS; N/m, -, then each outcome's unit) per input design, in input order,
    evaluated in parallel: an (n, len(COLUMNS)) float array."""
    cfg, problem = _problem(overrides)
    ks, zs = read_designs(path, cfg.model)
    outcomes = problem.evaluate(np.column_stack([ks, zs]))
    table = np.column_stack([ks, zs, *(outcomes[n] for n in OUTCOME_COLUMNS)])
    _finite_or_fail(table[:, 2:].ravel(), str(path))
    return table


def evaluate_designs_file(path: Path, overrides: Sequence[str] = ()) -> list[tuple]:
    """One output row (COLUMNS) per input design, in input order, evaluated in parallel."""
    return [tuple(row) for row in evaluate_designs_table(path, overrides).tolist()]


#: Largest actions file read (bytes): 100,000 control periods are far less.
MAX_ACTIONS_BYTES = 16 * 2**20


#: A number as an actions file may write it: decimal, optional exponent; inf and nan are
#: read so that they are refused as not finite.
_DECIMAL = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[+-]?(?:inf|infinity|nan)",
                      re.ASCII | re.IGNORECASE)


def read_actions(path: Path) -> np.ndarray:
    """Acceleration commands (m/s^2) from a UTF-8 CSV with a column ``accel``, one row per period."""
    try:
        if path.is_dir():
            raise UsageError(f"{path}: is a directory, not an actions file")
        # Read at most one byte past the limit: a pipe or a device (/dev/zero) has no size to check.
        with open(path, "rb") as handle:
            raw = handle.read(MAX_ACTIONS_BYTES + 1)
    except OSError as exc:
        raise UsageError(f"{path}: cannot read actions file ({exc.strerror})") from None
    if len(raw) > MAX_ACTIONS_BYTES:
        raise UsageError(f"{path}: actions file is over the {MAX_ACTIONS_BYTES // 2**20} MiB limit")
    text = _decode(path, raw, "accel")
    if "\x00" in text:
        raise UsageError(f"{path}: contains NUL bytes; not a CSV text file")
    # strict: a quote that is never closed ("1) or text after a closing quote ("1"x) is an
    # error, not a value (csv's lenient default reads "1 as 1).
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    rows, lines = [], []  # each row and the line it starts on (a quoted cell may span lines)
    end = 0  # the line the previous row ended on
    try:
        for row in reader:
            rows.append(row)
            lines.append(end + 1)
            end = reader.line_num
    except csv.Error as exc:
        reason = "a quote opened here is never closed" if "end of data" in str(exc) else _printable(str(exc))
        raise UsageError(f"{path}: line {end + 1}: not a valid CSV row ({reason})") from None
    start = next((i for i, row in enumerate(rows) if any(cell.strip() for cell in row)), None)
    if start is None:
        raise UsageError(f"{path}: the actions file is empty (need a header accel and one row per "
                         "control period)")
    # A byte-order mark after leading blank lines is not the file's first character: drop it too.
    header = [cell.strip().lstrip("\ufeff") for cell in rows[start]]
    if "accel" not in header:
        shown = _printable(",".join(header))
        shown = shown if len(shown) <= 80 else f"{shown[:80]}..."
        raise UsageError(f"{path}: no column accel in the header ({shown}); one acceleration "
                         "command in m/s^2 per control period")
    if header.count("accel") > 1:
        raise UsageError(f"{path}: the column accel appears {header.count('accel')} times")
    column = header.index("accel")
    values = []
    for line, row in zip(lines[start + 1:], rows[start + 1:]):
        if not row or not any(cell.strip() for cell in row):
            continue  # a blank line (a trailing newline)
        if len(row) != len(header):
            raise UsageError(f"{path}: line {line} has {len(row)} fields, the header {len(header)}")
        cell = row[column].strip()
        try:
            # Plain decimal notation only: float() also reads 1_000 and non-ASCII digits.
            if not _DECIMAL.fullmatch(cell):
                raise ValueError(cell)
            value = float(cell)
        except ValueError:
            raise UsageError(f"{path}: line {line}: accel {_printable(cell)[:40]!r} is not a number") from None
        if not np.isfinite(value):
            raise UsageError(f"{path}: line {line}: accel {cell!r} is not finite")
        values.append(value)
    if not values:
        raise UsageError(f"{path}: no commands (need one row per control period)")
    return np.array(values, dtype=np.float64)


def evaluate_actions(path: Path, stiffness: float | None = None, damping: float | None = None,
                     overrides: Sequence[str] = (), physics: str = "numba") -> dict:
    """Replay a command sequence (``read_actions``) on one design with the control settings.

    The design is (the spring constant in N/m, the damping ratio), else the model's nominal one. The
    commands go through the actuator's limit rule (pogo_cli.tasks.control); the keys
    are :func:`evaluate_design`'s, so a replayed trajectory and a design print
    alike. The file gives one command per control.horizon / control.dt period:
    more or fewer is an error, except fewer whose episode control.landings
    ends before they run out. ``physics``: ``numba`` (the rollout core) or ``jax`` (its JAX mirror,
    physics.jax_rollout, which prints the same outcomes to rounding; docs/performance.md).
    """
    cfg = resolved(overrides)
    commands = read_actions(path)
    design = None
    if stiffness is not None or damping is not None:
        if stiffness is None or damping is None:
            raise UsageError("give both --spring-k and --zeta, or neither (the model's design)")
        # The control task's model (control.model over model): the one the replay simulates.
        design = Design(*_values(validate_design(stiffness, damping, cfg.control_model, names=DESIGN_OPTIONS)))
    task = ControlTask.from_config(cfg, design)
    count, landings = commands.shape[0], task.settings.landings
    # Fewer commands would simulate a shorter episode than the task's, unnoticed (one command:
    # 0.01 s, height 0); only an episode that control.landings ends before they run out is whole.
    rollout = task.rollout(commands) if landings is not None and count < task.steps else None
    ended = rollout is not None and sum(task.landed(rollout.x, k) for k in range(count)) >= landings
    if count > task.steps or (count < task.steps and not ended):
        needs = f"the horizon needs {task.steps} commands, one per period"
        if landings is not None and count < task.steps:
            needs += f" (fewer only if control.landings {landings} ends the episode before they run out)"
        raise UsageError(f"{path}: {count} command{'s' if count != 1 else ''}, but control.horizon "
                         f"{task.settings.horizon!r} s / control.dt {task.settings.dt!r} s is "
                         f"{task.steps} periods: {needs}")
    if physics == "jax":
        outcomes = _jax_outcomes(task, commands)
    else:
        outcomes = task.evaluate(commands).row(0)
    _finite_or_fail(list(outcomes.values()), "simulate --actions")
    return _result(task.model.rod_design(), outcomes)


def _jax_outcomes(task: ControlTask, commands: np.ndarray) -> dict:
    """The outcomes of ``commands`` (m/s^2) replayed by the JAX mirror of the rollout core."""
    # JAX (and its compile, a few seconds) only for --physics jax.
    from pogo_cli.physics import jax_rollout

    # Commands after an episode's landings end it are ignored: the horizon is filled with zeros.
    full = np.zeros(task.steps)
    full[:commands.shape[0]] = np.clip(commands, -task.accel_max, task.accel_max)  # as ControlTask.rollout
    _, row = jax_rollout.run_episode(task.rollout_params, full, task.settings.actuator_start)
    return dict(zip(jax_rollout.OUTCOME_NAMES, np.asarray(row).tolist()))
