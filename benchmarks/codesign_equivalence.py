"""Do the co-design methods on JAX learn as on SB3? Read the stored experiments of one database.

Not a timing benchmark: for every co-design method and budget stored with both PPO backends
(``agent.backend=sb3`` and ``jax``, the same settings otherwise), the two-sample
Kolmogorov-Smirnov test of the seeds' final heights (the numba core's final rollout of each
seed's design and controller; scipy.stats.ks_2samp, "indistinguishable" at p >= 0.05). Make the
experiments with the loop of docs/results/budget.md, once with each backend, then:

    python -m benchmarks.codesign_equivalence results/budget.db
"""

from __future__ import annotations

import json
import sqlite3
import sys


def compare(db: str) -> list[tuple[str, int, float, float]]:
    """(method, budget, KS statistic, p) per method and budget stored on both backends (4 seeds at least each)."""
    from scipy.stats import ks_2samp

    conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        heights: dict[tuple[str, int], dict[str, list[float]]] = {}
        for experiment_id, config in conn.execute("SELECT id, config FROM experiments").fetchall():
            config = json.loads(config)
            method = (config.get("codesign") or {}).get("name")
            if method in (None, "none"):
                continue
            backend = config["agent"].get("backend", "sb3")
            found = [h for (h,) in conn.execute("SELECT height FROM v_recommendations WHERE experiment_id = ?",
                                                (experiment_id,))]
            heights.setdefault((method, int(config["codesign"]["steps"])), {}).setdefault(backend, []).extend(found)
    finally:
        conn.close()
    rows = []
    for (method, budget), by_backend in sorted(heights.items()):
        sb3, jax = by_backend.get("sb3", []), by_backend.get("jax", [])
        if len(sb3) >= 4 and len(jax) >= 4:
            test = ks_2samp(sb3, jax)
            rows.append((method, budget, float(test.statistic), float(test.pvalue)))
            print(f"{method:<14} {budget:>9,} steps: SB3 {len(sb3)} seeds, JAX {len(jax)}: KS {test.statistic:.2f}, "
                  f"p = {test.pvalue:.3f} ({'indistinguishable' if test.pvalue >= 0.05 else 'different'} at 0.05)")
    return rows


if __name__ == "__main__":
    compare(sys.argv[1] if len(sys.argv) > 1 else "results/budget.db")
