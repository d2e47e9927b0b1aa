# @package _global_
# Schaff et al. 2019: a Gaussian over the normalised design, a design sampled per episode, one
# design-conditioned policy (PPO by default) and a score-function update of the distribution.
# pogo run task=control codesign=distribution
defaults:
  - override /agent: ppo
codesign:
  name: distribution
  steps: 30000                 # simulated env steps per seed
  update_episodes: 10          # episodes per distribution update (one PPO rollout of 1000 steps)
  learning_rate: 0.1           # normalised design units per step, returns normalised per batch
  init_std: 0.5                # normalised units: [-1, 1] spans the space
  min_std: 0.05
control:
  observe_design: true         # the policy sees the design it was given
