# pogo's root config. Override any key from the command line in Hydra's grammar,
# e.g. `pogo run space=broad reward=target seeds.count=10 episodes=300`.
defaults:
  - model: reference
  - command: stutter
  - space: narrow
  - reward: height
  - agent: td3
  - launcher: local
  - control: pogo
  # design: the paper's task, a learner picks designs for the fixed command. control: a policy
  # drives the actuator every control.dt on one design (conf/control/).
  - task: design
  # Concurrent design (task=control): alternating | distribution | nested | as-action (conf/codesign/).
  - codesign: none
  # A learner's settings for the task, where they differ (conf/agent_task/<agent>-<task>.yaml).
  - optional agent_task: ${agent}-${task}
  - _self_

# Experiment name; null derives "<space>-<reward>-<agent>".
name: null

seeds:
  count: 100       # how many of the seed list to train (the first N)
  base: 70504      # seeds = numpy.random.default_rng(base).integers(0, 10000, size=count)

episodes: 1000     # episodes (= designs tried) per agent
n_jobs: 2          # parallel worker processes

env:
  # sums: the paper's eq. 4 observation (4 numbers). series: the original code's
  # whole 4 x 1001 time series (slow; same learning dynamics, see docs/results/td3.md).
  observation: sums
