# A budget-matched grid (pogo_cli.learners.samplers): per variable as
# equal a number of evenly spaced values (both bounds included) as the
# budget allows, the product at most `episodes`; the trial seed shuffles the
# order in which the grid is visited. Evaluations left over after the last
# grid point (episodes minus the grid's size: 8 for 1000 designs in 2-D,
# 32 x 31, 40 in 5-D, 5 x 4 x 4 x 4 x 3) are uniform random designs, so every
# learner spends exactly its budget. Not Optuna's GridSampler, which rescans
# every trial per ask (59 s a seed) and errors after its last point.
name: grid
