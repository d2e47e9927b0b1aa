# @package _global_
# Concurrent design as the authors' follow-up code did it (docs/study.md): the controller (agent, TD3 by
# default) trains on the current design; every design_every of its env steps a fresh design
# learner (codesign.designer, any design agent: `agent@codesign.designer=td3
# codesign.designer.learning_starts=1` for the paper's one-step TD3, its first 10 % random as the
# authors' 100 of 1000) spends designer_evaluations rollouts of the frozen controller on the next design.
# pogo run task=control codesign=alternating
defaults:
  - /agent@codesign.designer: cmaes
codesign:
  name: alternating
  steps: 30000                 # simulated env steps per seed, design evaluations included
  design_every: 3000           # controller env steps between design updates
  designer_evaluations: 10     # rollouts (of control.horizon each) per design update
  designer_budget: shared      # shared: its rollouts are spent from steps; apart: recorded beside them (the authors')
