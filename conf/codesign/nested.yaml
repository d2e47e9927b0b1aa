# @package _global_
# The classical baseline: outer CMA-ES over the normalised design, a fresh controller (PPO by
# default) trained for inner_steps per candidate, judged by one deterministic rollout.
# pogo run task=control codesign=nested
defaults:
  - override /agent: ppo
codesign:
  name: nested
  steps: 30000                 # simulated env steps per seed: 14 candidates of 2000 + 100, 600 more for the best
  inner_steps: 2000            # controller training steps per candidate (2 PPO rollouts of 1000)
  popsize: null                # null: 4 + floor(3 ln d), 6 in 2-D
  sigma0: 0.5                  # normalised design units
