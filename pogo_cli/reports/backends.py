"""TD3 backends side by side: is a faster backend statistically SB3's TD3? (``--table backends``)

Two experiments are one comparison when their stored configs are the same but
for ``agent.backend`` (and the experiment's name): same problem, settings,
episodes and seed list. The reference is SB3's own ``TD3.train``
(``agent.backend=sb3``); every other backend is compared against it on what
the agents learned (each seed's last episode):

- the mean learned spring constant, relative difference (criterion: within 1 %);
- the two-sample Kolmogorov-Smirnov test of the learned spring constants
  (scipy.stats.ks_2samp, two-sided, exact for these sample sizes; criterion:
  p >= 0.05, i.e. no evidence that the distributions differ);
- the mean learned height, relative difference (criterion: within 0.1 %).

``equivalent`` is true when all three hold.
"""

from __future__ import annotations

import json

import pandas as pd

from pogo_cli.learners import reference_backend
from pogo_cli.physics.params import ROD_DESIGN

#: The reference backend every other one is compared against.
REFERENCE = "sb3"
#: Criteria of statistical equivalence (issue: the faster path may become the default only if met).
SPRING_K_MEAN_TOLERANCE = 0.01
KS_P_MIN = 0.05
HEIGHT_MEAN_TOLERANCE = 0.001
#: The learned designs' rod columns (the spring constant in N/m, the damping ratio).
_STIFFNESS, _DAMPING = ROD_DESIGN

COLUMNS = ["space", "reward", "backend", "seeds", "reference_seeds",
           "spring_k_mean", "reference_spring_k_mean", "spring_k_mean_rel_diff",
           "spring_k_std", "reference_spring_k_std", "ks_statistic", "ks_p",
           "zeta_mean", "reference_zeta_mean",
           "height_mean", "reference_height_mean", "height_mean_rel_diff",
           "s_per_seed", "reference_s_per_seed", "equivalent"]


def _without_backend(config) -> str:
    config = json.loads(json.dumps(config if isinstance(config, dict) else json.loads(config)))
    config.pop("name", None)
    agent = config.get("agent") or {}
    agent.pop("backend", None)
    return json.dumps(config, sort_keys=True)


def backends_table(experiments: pd.DataFrame, learned: pd.DataFrame, runs: pd.DataFrame) -> pd.DataFrame:
    """One row per (experiment of a non-reference backend, its SB3 twin); empty when there is none.

    ``experiments``: the store's experiments (id, config, space, reward, agent);
    ``learned``: v_learned_designs rows (experiment_id, seed, the rod's design columns
    (physics.params.ROD_DESIGN), height); ``runs``: finished runs (experiment_id, wall_s).
    """
    # scipy.stats (0.75 s) only for this table: reports.build imports this module for every report.
    from scipy.stats import ks_2samp

    groups: dict[str, dict[str, list]] = {}
    for _, exp in experiments.iterrows():
        if reference_backend(exp.agent) != REFERENCE:
            continue
        config = exp.config if isinstance(exp.config, dict) else json.loads(exp.config)
        backend = (config.get("agent") or {}).get("backend", REFERENCE)
        groups.setdefault(_without_backend(config), {}).setdefault(backend, []).append(exp)
    rows = []
    for by_backend in groups.values():
        if REFERENCE not in by_backend or len(by_backend) < 2:
            continue
        reference = max(by_backend[REFERENCE], key=lambda e: (e.seeds, e.id))
        ref = learned[learned.experiment_id == reference.id]
        ref_wall = runs[runs.experiment_id == reference.id].wall_s.median()
        for backend, exps in sorted(by_backend.items()):
            if backend == REFERENCE:
                continue
            for exp in exps:
                mine = learned[learned.experiment_id == exp.id]
                if mine.empty or ref.empty:
                    continue
                ks = ks_2samp(mine[_STIFFNESS].to_numpy(), ref[_STIFFNESS].to_numpy())
                k_diff = mine[_STIFFNESS].mean() / ref[_STIFFNESS].mean() - 1.0
                h_diff = mine.height.mean() / ref.height.mean() - 1.0
                equivalent = bool(abs(k_diff) <= SPRING_K_MEAN_TOLERANCE and ks.pvalue >= KS_P_MIN
                                  and abs(h_diff) <= HEIGHT_MEAN_TOLERANCE)
                rows.append([exp.space, exp.reward, backend, len(mine), len(ref),
                             mine[_STIFFNESS].mean(), ref[_STIFFNESS].mean(), k_diff,
                             mine[_STIFFNESS].std(ddof=0), ref[_STIFFNESS].std(ddof=0),
                             float(ks.statistic), float(ks.pvalue),
                             mine[_DAMPING].mean(), ref[_DAMPING].mean(),
                             mine.height.mean(), ref.height.mean(), h_diff,
                             runs[runs.experiment_id == exp.id].wall_s.median(), ref_wall, equivalent])
    return pd.DataFrame(rows, columns=COLUMNS)
