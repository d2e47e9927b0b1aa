# Optuna 5's QMCSampler: a Sobol sequence, scrambled with the trial seed
# (an unscrambled sequence would give every seed the same designs, so
# scramble must stay true). Optuna draws the first trial with its independent
# random sampler, because the search space is unknown until then; the rest
# are the Sobol points 0, 1, 2, ... of the scrambled sequence.
name: sobol
qmc_type: sobol
scramble: true
