"""Evaluating given designs (``pogo simulate``): one design, or a CSV file of them."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Sequence

import numpy as np

from pogo_cli.config import compose, physics_from_config
from pogo_cli.errors import UsageError
from pogo_cli.physics.params import Design

#: Output columns of a design evaluation (DESIGN.md section 3).
COLUMNS = ("spring_k", "zeta", "max_height", "sum_x", "sum_xdot", "sum_xa", "sum_xadot")


def _simulator(overrides: Sequence[str]):
    from pogo_cli.physics.simulator import Simulator

    params, command = physics_from_config(compose(overrides))
    return Simulator(params, command)


def evaluate_design(spring_k: float, zeta: float, overrides: Sequence[str] = ()) -> dict:
    """Simulate one design (spring_k in N/m, zeta dimensionless); heights in m."""
    design = Design(spring_k, zeta)
    jump = _simulator(overrides).simulate(design)
    return {"spring_k": design.spring_k, "zeta": design.zeta,
            "max_height": jump.max_height, "sums": [float(s) for s in jump.sums]}


def read_designs(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Spring constants (N/m) and damping ratios from a CSV with columns spring_k,zeta."""
    try:
        handle = open(path, newline="")
    except OSError as exc:
        raise UsageError(f"{path}: cannot read designs file ({exc.strerror})") from None
    with handle:
        reader = csv.DictReader(handle)
        header = [h.strip() for h in (reader.fieldnames or [])]
        missing = [c for c in ("spring_k", "zeta") if c not in header]
        if missing:
            raise UsageError(f"{path}: missing column {', '.join(missing)} (need spring_k,zeta)")
        reader.fieldnames = header
        ks, zs = [], []
        for line_no, row in enumerate(reader, start=2):
            values = []
            for name in ("spring_k", "zeta"):
                raw = (row.get(name) or "").strip()
                try:
                    value = float(raw)
                except ValueError:
                    raise UsageError(f"{path} line {line_no}: {name}: not a number: {raw!r}") from None
                if not math.isfinite(value) or value < 0:
                    raise UsageError(
                        f"{path} line {line_no}: {name}: must be finite and >= 0, got {raw}")
                values.append(value)
            ks.append(values[0])
            zs.append(values[1])
    if not ks:
        raise UsageError(f"{path}: no designs (empty file)")
    return np.array(ks), np.array(zs)


def evaluate_designs_file(path: Path, overrides: Sequence[str] = ()) -> list[tuple]:
    """One output row (COLUMNS) per input design, in input order, evaluated in parallel."""
    ks, zs = read_designs(path)
    heights, sums = _simulator(overrides).evaluate(ks, zs)
    return [(float(k), float(z), float(h), *map(float, s))
            for k, z, h, s in zip(ks, zs, heights, sums)]
