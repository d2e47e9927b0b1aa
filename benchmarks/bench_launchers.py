"""Seeds per minute: launcher=local (loky) and launcher=dask on a LocalCluster of 1 and 2 workers.

Baseline, measured in the same run: loky with n_jobs=1. Every set-up trains
the same TD3 seeds (narrow space, POGO_BENCH_EPISODES episodes, default 300)
into a fresh SQLite database through pogo's own run_experiment, so the
figure includes scheduling, transfer of results and the database writes.
Cluster start-up is not counted (a cluster outlives many runs).
"""

from __future__ import annotations

import os
import tempfile
import time

EPISODES = int(os.environ.get("POGO_BENCH_EPISODES", "300"))
SEEDS = int(os.environ.get("POGO_BENCH_SEEDS", "8"))


def _seeds_per_minute(overrides: list[str]) -> float:
    from pogo_cli.experiments.orchestrate import run_experiment, shutdown_workers
    from pogo_cli.experiments.spec import build_run_spec
    from pogo_cli.store import Store

    spec = build_run_spec([f"episodes={EPISODES}", f"seeds.count={SEEDS}", *overrides])
    with tempfile.TemporaryDirectory() as folder:
        store = Store.open(os.path.join(folder, "b.db"))
        try:
            start = time.perf_counter()
            run_experiment(spec, store, progress=False)
            wall = time.perf_counter() - start
        finally:
            store.close()
            shutdown_workers()
    return SEEDS / wall * 60


def run() -> None:
    import dask
    import distributed

    rows = [("local (loky), n_jobs=1", _seeds_per_minute(["n_jobs=1"]))]
    rows.append(("local (loky), n_jobs=2", _seeds_per_minute(["n_jobs=2"])))
    for workers in (1, 2):
        with dask.config.set({"distributed.worker.daemon": False}):
            with distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                          dashboard_address=None, silence_logs=50) as cluster:
                rate = _seeds_per_minute(["launcher=dask", f"launcher.address={cluster.scheduler_address}"])
        rows.append((f"dask LocalCluster, {workers} worker{'s' if workers > 1 else ''}", rate))
    base = rows[0][1]
    print(f"TD3, narrow, {EPISODES} episodes, {SEEDS} seeds per set-up")
    print(f"{'launcher':<30} {'seeds/min':>10} {'vs loky n_jobs=1':>17}")
    for name, rate in rows:
        print(f"{name:<30} {rate:>10.2f} {rate / base:>16.2f}x", flush=True)
