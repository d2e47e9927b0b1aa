# stable-baselines3 SAC, a step-level controller (task=control only); SB3 2.x's defaults written out.
name: sac
backend: sb3                  # stable-baselines3's own SAC.train (the only backend)
learning_rate: 0.0003
buffer_size: 1000000          # transitions
learning_starts: 500          # env steps of uniform random actions first
batch_size: 256
tau: 0.005
gamma: 0.99
train_freq: [1, step]
gradient_steps: 1
ent_coef: auto                # entropy coefficient: auto (learned, SB3's auto_1.0) or a number
target_entropy: auto          # auto: -dim(action)
net_arch: [256, 256]
