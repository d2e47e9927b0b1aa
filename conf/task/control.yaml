# @package _global_
# A learned controller (issue 17): a policy drives the actuator every control.dt on one design
# (the model's spring_k and zeta; conf/control/); one episode = one horizon.
task: control
