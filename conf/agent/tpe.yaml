# Optuna 5's TPESampler, seeded from the trial seed.
name: tpe
n_startup_trials: 10       # random designs before the Parzen estimators are used
n_ei_candidates: 24        # candidates scored by expected improvement per trial
multivariate: true         # one joint density over all variables (Optuna's recommendation)
group: false
constant_liar: true        # Optuna 5's default; no effect with one trial at a time
