# @package _global_
# Hardware as action: the first env step of each episode chooses the design (the policy's action,
# normalised over the space), then the same policy (PPO by default) controls it.
# pogo run task=control codesign=as-action
defaults:
  - override /agent: ppo
codesign:
  name: as-action
  steps: 30000                 # simulated env steps per seed, the design steps included
