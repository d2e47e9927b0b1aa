# @package _global_
# The authors' follow-up controller settings (docs/study.md, "The learned controller"), on pogo's
# converged physics instead of their 10 ms explicit Euler steps: a linear spring, g = 9.81 m/s^2,
# A = 10 m/s^2, V = 1.0 m/s, 400 steps of 10 ms ending after two landings, the rod height as the
# reward of every step, the rod starting at rest on its static compression and the actuator at
# the centre of its travel (anywhere in it while training).
control:
  name: crawlab
  # The control task's model: these keys win over model's with task=control (and co-design);
  # the design task never reads them (pogo config show task=control control=crawlab).
  model:
    spring_cubic: 0.0
    gravity: 9.81
    actuator_max_accel: 10.0
    actuator_max_velocity: 1.0
  dt: 0.01
  horizon: 4.0
  travel: 0.008
  actuator_start: -0.004
  actuator_start_training: uniform
  rod_start: static
  landings: 2
  reward: step_height
  height_scale: 0.1
  observe_design: false
  n_envs: 1
