# stable-baselines3 PPO, a step-level controller (task=control only); SB3 2.x's defaults written
# out, but for n_steps: 1000 env steps per rollout (10 episodes of control=pogo).
name: ppo
backend: sb3                 # sb3 | jax (compiled with the env, seeds vmapped in one process)
physics: numba               # what the env steps: numba (the core; with backend=jax through XLA's FFI, CPU only)
                             # | jax (its XLA mirror, backend=jax only: any device, a GPU included)
learning_rate: 0.0003
n_steps: 1000
batch_size: 100
n_epochs: 10
gamma: 0.99
gae_lambda: 0.95
clip_range: 0.2
ent_coef: 0.0
vf_coef: 0.5
max_grad_norm: 0.5
net_arch: [64, 64]
