"""Evaluating given designs (``pogo simulate``): one design, or a CSV file of them."""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Sequence

import numpy as np

from pogo_cli.config import compose, validate
from pogo_cli.errors import RuntimeFault, UsageError
from pogo_cli.physics.command import CommandParams
from pogo_cli.physics.params import Design, ModelParams

#: Output columns of a design evaluation (DESIGN.md section 3).
COLUMNS = ("spring_k", "zeta", "max_height", "sum_x", "sum_xdot", "sum_xa", "sum_xadot")
DESIGN_COLUMNS = ("spring_k", "zeta")
#: Largest designs file read (bytes); a sweep belongs in `pogo sweep`.
MAX_DESIGNS_BYTES = 64 * 2**20


def _validated(overrides: Sequence[str]):
    # The whole config is validated (n_jobs, agent, ...), not only the physics:
    # every command accepts exactly what `pogo run` accepts.
    return validate(compose(overrides))


def _simulator(cfg):
    from pogo_cli.physics.simulator import Simulator

    return Simulator(ModelParams(**cfg.model.model_dump()), CommandParams(**cfg.command.model_dump()))


def _finite_or_fail(values, what: str) -> None:
    bad = ~np.isfinite(np.asarray(values, dtype=float))
    if bad.any():
        # Inside the validated range this is a simulator bug; say so rather than print NaN.
        raise RuntimeFault(f"{what}: the simulation gave a non-finite result "
                           f"(design {int(np.argmax(bad)) + 1}); please report it")


def evaluate_design(spring_k: float, zeta: float, overrides: Sequence[str] = ()) -> dict:
    """Simulate one design (spring_k in N/m, zeta dimensionless); heights in m."""
    from pogo_cli.schema import validate_design

    cfg = _validated(overrides)
    design_input = validate_design(spring_k, zeta, cfg.model, names=("--spring-k", "--zeta"))
    design = Design(design_input.spring_k, design_input.zeta)
    jump = _simulator(cfg).simulate(design)
    sums = [float(s) for s in jump.sums]
    _finite_or_fail([jump.max_height, *sums], "simulate")
    return {"spring_k": design.spring_k, "zeta": design.zeta,
            "max_height": jump.max_height, "sums": sums}


def _decode(path: Path, raw: bytes) -> str:
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise UsageError(f"{path}: is UTF-16 text; save it as UTF-8 (CSV columns spring_k,zeta)")
    try:
        # utf-8-sig: a UTF-8 byte-order mark (Excel writes one) is simply skipped.
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise UsageError(f"{path}: not UTF-8 text (byte {exc.start + 1} is 0x{raw[exc.start]:02x}); "
                         "save it as UTF-8") from None


def read_designs(path: Path, model=None) -> tuple[np.ndarray, np.ndarray]:
    """Spring constants (N/m) and damping ratios from a UTF-8 CSV with columns spring_k,zeta.

    ``model`` (a validated ``schema.ModelConfig``) adds the simulator's step
    budget to the per-design range checks.
    """
    from pogo_cli.schema import validate_design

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
        raise UsageError(f"{path}: the designs file is empty (need a header spring_k,zeta and rows)")
    if "\x00" in text:
        raise UsageError(f"{path}: contains NUL bytes; not a CSV text file")
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        header = [h.strip() for h in next(reader)]
        duplicates = sorted({h for h in header if header.count(h) > 1 and h})
        if duplicates:
            raise UsageError(f"{path}: duplicate column {', '.join(duplicates)} in the header")
        missing = [c for c in DESIGN_COLUMNS if c not in header]
        if missing:
            raise UsageError(f"{path}: missing column {', '.join(missing)} (need spring_k,zeta)")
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
                values = [checked.spring_k, checked.zeta]
            ks.append(values[0])
            zs.append(values[1])
    except csv.Error as exc:
        raise UsageError(f"{path} line {reader.line_num}: not valid CSV ({exc})") from None
    if not ks:
        raise UsageError(f"{path}: no designs (only a header)")
    return np.array(ks), np.array(zs)


def evaluate_designs_file(path: Path, overrides: Sequence[str] = ()) -> list[tuple]:
    """One output row (COLUMNS) per input design, in input order, evaluated in parallel."""
    cfg = _validated(overrides)
    ks, zs = read_designs(path, cfg.model)
    heights, sums = _simulator(cfg).evaluate(ks, zs)
    _finite_or_fail(np.concatenate([heights, sums.ravel()]), str(path))
    return [(float(k), float(z), float(h), *map(float, s))
            for k, z, h, s in zip(ks, zs, heights, sums)]

