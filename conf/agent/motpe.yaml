# Optuna 5's TPESampler on several objectives (MOTPE), seeded from the trial seed.
name: motpe
n_startup_trials: 10       # random designs before the Parzen estimators are used
n_ei_candidates: 24        # candidates scored per trial
multivariate: true         # one joint density over all variables
