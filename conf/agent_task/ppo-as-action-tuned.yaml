# @package agent
# Tuned by `pogo tune` on 2026-12-21: study codesign-as-action-narrow-pogo-ppo-tune, trial 15 (experiment codesign-as-action-narrow-pogo-ppo-tune-t015) of 9 complete and 7 pruned trials,
# mean final reward 0.296132 over 3 tuning seeds. Its learner: agent=ppo.
# Name it as: pogo run task=control space=narrow agent.backend=jax codesign=as-action codesign.steps=300000 agent_task=ppo-as-action-tuned
backend: jax
batch_size: 50
clip_range: 0.1
ent_coef: 0.002294180946863421
gae_lambda: 0.9
gamma: 0.99
learning_rate: 0.0006109183564639419
max_grad_norm: 0.5
n_epochs: 19
n_steps: 2000
net_arch: [64, 64]
physics: numba
vf_coef: 0.5
