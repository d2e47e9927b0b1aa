"""Reports and sweeps at full size: `pogo report --all` on four full experiments (400,000 episodes).

Builds a database like the paper's four experiments (100 seeds x 1000
episodes each, synthetic learning curves) plus 201 x 201 sweeps of both
spaces, then times `pogo report --all` as a user runs it (a fresh process).
Baseline, same run: reading v_episodes into pandas, the floor of any
DataFrame-based report.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone

import numpy as np

SEEDS = 100
EPISODES = 1000


def _build(path: str) -> float:
    from pogo_cli.core.results import SeedResult
    from pogo_cli.experiments.spec import build_run_spec
    from pogo_cli.experiments.sweep import run_sweep, sweep_spec
    from pogo_cli.physics.params import ROD_DESIGN
    from pogo_cli.store import Store

    store = Store.open(path)
    rng = np.random.default_rng(0)
    now = datetime.now(timezone.utc)
    for space in ("narrow", "broad"):
        for reward in ("height", "target"):
            spec = build_run_spec([f"space={space}", f"reward={reward}"])
            record = store.open_experiment(spec)
            for seed in spec.seeds:
                decay = np.exp(-np.arange(EPISODES) / 150.0)
                k = 3600 + 4000 * decay * rng.standard_normal(EPISODES)
                z = np.abs(0.01 * decay * rng.standard_normal(EPISODES))
                h = 0.116 - 0.02 * decay * rng.random(EPISODES)
                sums = np.column_stack([h * 500, h * 400, np.full(EPISODES, -0.719), np.full(EPISODES, 0.007)])
                store.write_seed(record.id, SeedResult(seed, ROD_DESIGN, np.column_stack([k, z]), h, h.copy(), sums,
                                                       now, now, 1.0))
    start = time.perf_counter()
    for space in ("narrow", "broad"):
        run_sweep(sweep_spec([f"space={space}"], 201), store)
    sweep_s = (time.perf_counter() - start) / 2
    store.close()
    return sweep_s


def run() -> dict:
    import pandas as pd
    from sqlalchemy import create_engine

    with tempfile.TemporaryDirectory() as tmp:
        db = os.path.join(tmp, "four.db")
        start = time.perf_counter()
        sweep_s = _build(db)
        build_s = time.perf_counter() - start
        engine = create_engine(f"sqlite:///{db}")
        start = time.perf_counter()
        with engine.connect() as conn:
            rows = len(pd.read_sql_query("SELECT * FROM v_episodes", conn))
        read_s = time.perf_counter() - start
        engine.dispose()
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "pogo_cli.cli.main", "report", "--all", "--db", db,
                        "--out", os.path.join(tmp, "figs")], check=True, capture_output=True)
        report_s = time.perf_counter() - start
        figures = len(os.listdir(os.path.join(tmp, "figs")))
    print(f"database: {rows:,} episode rows + two 201 x 201 sweeps (built in {build_s:.1f} s)")
    print(f"201 x 201 sweep incl. storing 40,401 points, 2 cores: {sweep_s:6.2f} s  (limit 10 s)")
    print(f"baseline: read v_episodes into pandas:               {read_s:6.2f} s")
    print(f"pogo report --all ({figures} files), fresh process:     {report_s:6.2f} s  (limit 30 s)")
    print(f"ratio report --all / baseline read:                  {report_s / read_s:6.2f}")
    return {"rows": rows, "sweep_s": sweep_s, "read_s": read_s, "report_s": report_s}


if __name__ == "__main__":
    run()
