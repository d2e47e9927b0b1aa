# Optuna 5's CmaEsSampler (the cmaes package), seeded from the trial seed.
# Each run starts at the centre of the space with sigma0 = 1/6 of the
# (normalised) width, Optuna's choice.
#
# Restarts: Optuna 5 dropped them from CmaEsSampler (OptunaHub has IPOP),
# but this problem needs them. A plain run converges in a few hundred
# evaluations and would spend the rest of the budget on one point; on the
# target reward, whose optimum is a whole curve of designs with height
# exactly x_s, its covariance then degenerates until its state overflows
# and Optuna refuses the NaN design, which fails the seed (2 of the first 60
# seeds of narrow-target, after about 930 evaluations; measured). So pogo
# restarts it (IPOP): when cmaes's own stopping
# test fires or its state stops being finite, a fresh run starts with
# inc_popsize times the population. The recommendation is the final mean of
# the run that found the best design.
name: cmaes
n_startup_trials: 1        # Optuna's default: the first design at random, then CMA-ES
popsize: null              # null: 4 + floor(3 ln d) (6 in 2-D, 8 in 5-D)
use_separable_cma: false
with_margin: false         # only for discrete variables; pogo's are continuous
lr_adapt: false
restart_strategy: ipop     # none: one run (an overflowing state is then an error)
inc_popsize: 2             # IPOP's population factor per restart
