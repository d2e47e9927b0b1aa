# @package agent
# Tuned by `pogo tune` on 2026-12-22: study control-pogo-max_height-ppo-tune, trial 5 (experiment control-pogo-max_height-ppo-tune-t005) of 8 complete and 4 pruned trials,
# mean final reward 0.130569 over 3 tuning seeds. Its learner: agent=ppo.
# Name it as: pogo run task=control agent=ppo agent.backend=jax agent.physics=jax episodes=300 agent_task=ppo-control-tuned
backend: jax
batch_size: 250
clip_range: 0.2
ent_coef: 3.390711303549163e-05
gae_lambda: 0.98
gamma: 0.995
learning_rate: 0.0018670434233879138
max_grad_norm: 0.5
n_epochs: 16
n_steps: 250
net_arch: [64, 64]
physics: jax
vf_coef: 0.5
