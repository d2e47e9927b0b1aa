"""The original's 4004-input observation against pogo's 4 sums with the original's initial scale.

Trains the same seeds three ways (narrow space, max height, 1000 episodes):
the original's exact set-up (`env.observation=series`, PyTorch's default
init for its 4004 inputs), pogo's default (`sums` with `agent.init_obs_dim=4004`),
and `sums` with PyTorch's default scale for 4 inputs. Prints the learned
designs' spread and the cost per seed; the first two should agree, the third
spreads wider (docs/study.md, "Why the original agents converged so tightly").
Slow: about 3 minutes per series seed per worker.
Set POGO_BENCH_SEEDS (default 4) to change how many.
"""

from __future__ import annotations

import os
import tempfile
import time

SETUPS = {
    "series, init default (original)": ["env.observation=series", "agent.init_obs_dim=null",
                                        "name=obs-series-default"],
    "sums, init_obs_dim 4004 (pogo)": ["name=obs-sums-4004"],
    "sums, init default": ["agent.init_obs_dim=null", "name=obs-sums-default"],
}


def run() -> dict:
    from pogo_cli.experiments.orchestrate import run_experiment, summarize
    from pogo_cli.experiments.spec import build_run_spec
    from pogo_cli.store import Store

    seeds = int(os.environ.get("POGO_BENCH_SEEDS", "4"))
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        store = Store.open(os.path.join(tmp, "obs.db"))
        for label, overrides in SETUPS.items():
            spec = build_run_spec([f"seeds.count={seeds}", *overrides])
            start = time.perf_counter()
            outcome = run_experiment(spec, store, progress=False)
            wall = time.perf_counter() - start
            frame = store.learned_designs([outcome.experiment_id])
            (row,) = summarize(frame)
            results[label] = (row, wall / seeds * min(spec.n_jobs, seeds), sorted(frame.spring_k.round(0)))
        store.close()
    print(f"{seeds} seeds each, narrow space, max height, 1000 episodes; mean +- std (ddof=0)")
    base = results["sums, init_obs_dim 4004 (pogo)"][1]
    for label, (row, per_seed, ks) in results.items():
        _, n, k, k_sd, z, z_sd, h, h_sd = row
        print(f"{label:34s} k {k:7.1f} +- {k_sd:5.1f} N/m  zeta {z:.2e} +- {z_sd:.1e}  "
              f"h {h:.5f} +- {h_sd:.5f} m  {per_seed:6.1f} s/seed/worker ({per_seed / base:4.1f}x)")
        print(f"{'':34s} learned k per seed: {', '.join(f'{v:.0f}' for v in ks)}")
    return results


if __name__ == "__main__":
    run()
