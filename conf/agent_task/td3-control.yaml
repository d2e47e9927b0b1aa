# @package agent
# TD3 as a step-level controller: stable-baselines3's defaults for continuous control (what the
# authors' follow-up code used, docs/study.md), with a learning start of 5 % of a 100-episode budget.
# Chosen by task=control agent=td3 (config.yaml: agent_task).
learning_starts: 500          # env steps of uniform random actions first
batch_size: 256
train_freq: [1, step]
gradient_steps: 1
action_noise: 0.1             # Gaussian exploration noise, sigma (normalised action)
buffer_size: 1000000          # transitions
net_arch: [400, 300]
init_obs_dim: null            # PyTorch's default initialisation for the real observation
