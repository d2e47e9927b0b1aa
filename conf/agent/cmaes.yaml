# Optuna 5's CmaEsSampler (the cmaes package), seeded from the trial seed.
# Starts at the centre of the space with sigma0 = 1/6 of the (normalised)
# width, Optuna's choice. No restarts: Optuna 5 dropped them (OptunaHub has
# IPOP), and the README's learner results show why none are needed here.
# The recommendation is the distribution's mean after the last full generation.
name: cmaes
n_startup_trials: 1        # Optuna's default: the first design at random, then CMA-ES
popsize: null              # null: 4 + floor(3 ln d) (6 in 2-D, 8 in 5-D)
use_separable_cma: false
with_margin: false         # only for discrete variables; pogo's are continuous
lr_adapt: false
