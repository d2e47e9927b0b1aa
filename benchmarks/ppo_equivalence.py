"""Does PPO on JAX learn as SB3's PPO does (issue 27, "Equivalence")? Read two stored experiments.

Not a timing benchmark: the statistics of two stored experiments of the same settings, one per
backend, on the nominal design (control=pogo, 100-step episodes). Make them (docs/performance.md
states the wall times measured here):

    pogo run task=control agent=ppo seeds.count=20 episodes=1000 name=ppo-sb3 --db results/equivalence.db
    pogo run task=control agent=ppo agent.backend=jax seeds.count=20 episodes=1000 name=ppo-jax \\
        --db results/equivalence.db
    pogo run task=control agent=ppo agent.backend=jax agent.physics=jax seeds.count=20 episodes=1000 \\
        name=ppo-jax-mirror --db results/equivalence.db
    python -m benchmarks.ppo_equivalence results/equivalence.db                       # ppo-sb3 against ppo-jax
    python -m benchmarks.ppo_equivalence results/equivalence.db ppo-sb3 ppo-jax-mirror

(``ppo-jax``: the JAX learner on the numba core, agent.physics's default; ``ppo-jax-mirror``: on
its XLA mirror.)

It prints, per backend, the final height (the evaluation rollout of each seed's final policy,
the numba core's) as median and interquartile range, the two-sample Kolmogorov-Smirnov test of
the two sets of final heights (scipy.stats.ks_2samp; "indistinguishable" at p >= 0.05), and the
learning curve (the median and IQR over seeds of each seed's training height, a moving mean over
10 episodes) at a few budgets with a KS test at each; and draws the curves to
results/figures/<second name>-equivalence.png.
"""

from __future__ import annotations

import sqlite3
import sys
from pathlib import Path

import numpy as np

#: Episodes a moving mean of the training heights spans, and the budgets (env steps) reported.
WINDOW = 10
CHECKPOINTS = (10_000, 30_000, 50_000, 100_000)
STEPS_PER_EPISODE = 100


def _experiment(conn, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(training heights (seeds, episodes) m, final heights (seeds,) m) of one stored experiment."""
    rows = conn.execute("SELECT seed, episode, height FROM v_episodes WHERE experiment = ? ORDER BY seed, episode",
                        (name,)).fetchall()
    if not rows:
        raise SystemExit(f"ppo_equivalence: no experiment {name!r} in the database; run the commands in its docstring")
    seeds = sorted({s for s, _, _ in rows})
    episodes = max(e for _, e, _ in rows) + 1
    heights = np.full((len(seeds), episodes), np.nan)
    index = {s: i for i, s in enumerate(seeds)}
    for seed, episode, height in rows:
        heights[index[seed], episode] = height
    final = conn.execute(
        "SELECT c.height FROM recommendations c JOIN runs r ON r.id = c.run_id JOIN experiments e "
        "ON e.id = r.experiment_id WHERE e.name = ? ORDER BY r.seed", (name,)).fetchall()
    return heights, np.array([h for (h,) in final])


def _smoothed(heights: np.ndarray) -> np.ndarray:
    kernel = np.ones(WINDOW) / WINDOW
    return np.array([np.convolve(row, kernel, mode="valid") for row in heights])


def compare(db: str, names=("ppo-sb3", "ppo-jax"), figure: str | None = "results/figures/ppo-jax-equivalence.png"):
    from scipy.stats import ks_2samp

    conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        data = {name: _experiment(conn, name) for name in names}
    finally:
        conn.close()
    print(f"{'backend':<16} {'seeds':>5} {'final height median (m)':>24} {'IQR (m)':>22}")
    for name, (_, final) in data.items():
        q1, med, q3 = np.percentile(final, [25, 50, 75])
        print(f"{name:<16} {len(final):>5} {med:>24.4f} {f'{q1:.4f} - {q3:.4f}':>22}")
    (_, a), (_, b) = data.values()
    test = ks_2samp(a, b)
    print(f"final heights: KS statistic {test.statistic:.3f}, p = {test.pvalue:.3f} "
          f"({'indistinguishable' if test.pvalue >= 0.05 else 'different'} at 0.05)")
    curves = {name: _smoothed(heights) for name, (heights, _) in data.items()}
    print(f"{'steps':>8} " + " ".join(f"{name + ' median [IQR]':>28}" for name in names) + f" {'KS p':>7}")
    for steps in CHECKPOINTS:
        column = steps // STEPS_PER_EPISODE - WINDOW
        cells = []
        values = []
        for name in names:
            curve = curves[name]
            if column >= curve.shape[1]:
                cells.append(f"{'-':>28}")
                continue
            v = curve[:, column]
            values.append(v)
            q1, med, q3 = np.percentile(v, [25, 50, 75])
            cells.append(f"{f'{med:.4f} [{q1:.4f}, {q3:.4f}]':>28}")
        p = ks_2samp(*values).pvalue if len(values) == 2 else float("nan")
        print(f"{steps:>8,} " + " ".join(cells) + f" {p:>7.3f}")
    if figure:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6.4, 4.0))
        for name, curve in curves.items():
            steps = (np.arange(curve.shape[1]) + WINDOW) * STEPS_PER_EPISODE
            q1, med, q3 = np.percentile(curve, [25, 50, 75], axis=0)
            ax.plot(steps, med, label=f"{name} (median of {curve.shape[0]} seeds)")
            ax.fill_between(steps, q1, q3, alpha=0.25)
        ax.set(xlabel="env steps", ylabel=f"training height (m, mean of {WINDOW} episodes)",
               title=f"{names[0]} and {names[1]}, control=pogo")
        ax.legend()
        Path(figure).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(figure, dpi=120, bbox_inches="tight")
        print(f"wrote {figure}")
    return test.pvalue


if __name__ == "__main__":
    pair = tuple(sys.argv[2:4]) if len(sys.argv) > 3 else ("ppo-sb3", "ppo-jax")
    compare(sys.argv[1] if len(sys.argv) > 1 else "results/equivalence.db", pair,
            figure=f"results/figures/{pair[1]}-equivalence.png")
