# @package _global_
# The paper's task: a learner picks designs (spring constant, damping ratio, ...) for the fixed
# stutter command; one episode = one design.
task: design
