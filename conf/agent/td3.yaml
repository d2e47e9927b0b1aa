# stable-baselines3 TD3 as in the paper's Table I (docs/study.md, "TD3 settings"). Every setting is written
# out: SB3 2.3+ changed the defaults (batch 256, [256, 256]), so nothing is left to them.
name: td3
# fused: the same update as SB3's, computed with less overhead (pogo_cli/learners/fused_td3.py);
# statistically SB3's on the paper's four cases, 100 seeds each (docs/results/td3.md, "TD3 backends").
# sb3: stable-baselines3's own TD3.train, the reference.
backend: fused
learning_rate: 0.001
learning_starts: 100          # episodes of uniform random designs first
batch_size: 100
tau: 0.005
gamma: 0.99
train_freq: [1, episode]
gradient_steps: -1            # as many gradient steps as env steps collected (1 per episode)
action_noise: null
policy_delay: 2
target_policy_noise: 0.2
target_noise_clip: 0.5
buffer_size: null             # null: one slot per episode (>= the number of episodes)
net_arch: [400, 300]          # actor and both critics
# Initialise the first layers as if the observation had this many inputs
# (fan_in 4004 for the actor, 4006 for each critic), like the original code,
# whose observation was the whole 4 x 1001 series. null: PyTorch's default for
# the real input size. See docs/study.md, "Why the original agents converged so tightly".
init_obs_dim: 4004
