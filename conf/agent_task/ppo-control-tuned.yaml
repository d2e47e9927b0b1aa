# @package agent
# Tuned by `pogo tune` on 2026-12-21: study control-pogo-max_height-ppo-tune, trial 6 (experiment control-pogo-max_height-ppo-tune-t006) of 10 complete and 2 pruned trials,
# mean final reward 0.205701 over 3 tuning seeds. Its learner: agent=ppo.
# Name it as: pogo run task=control agent=ppo agent.backend=jax episodes=300 agent_task=ppo-control-tuned
backend: jax
batch_size: 50
clip_range: 0.1
ent_coef: 7.404167172828708e-05
gae_lambda: 0.9
gamma: 0.99
learning_rate: 0.0020650740682774376
max_grad_norm: 0.5
n_epochs: 16
n_steps: 500
net_arch: [64, 64]
vf_coef: 0.5
