# Optuna 5's GPSampler: a Gaussian-process surrogate (Matern 5/2, fitted on
# torch) and log expected improvement, seeded from the trial seed. Its cost
# per trial grows roughly with the cube of the trials so far, so it runs a
# smaller budget than `episodes` (the reports state each experiment's budget).
name: gp
n_startup_trials: 10       # random designs before the GP is fitted
deterministic_objective: true   # the simulator is deterministic: no noise term
max_evaluations: 100       # null: `episodes`. About 5 s a seed at 100 (0.05 s a trial)
