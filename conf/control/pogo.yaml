# The step-level control task on the paper's model (issue 17): a policy commands the actuator's
# acceleration every dt seconds; A and V are the model's (63.2 m/s^2, 2.0 m/s).
name: pogo
dt: 0.01                     # s, control period (a multiple of model.sample_interval)
horizon: 1.0                 # s, as the design simulation
travel: 0.008                # m, (x_a)max of Table I: x_a in [-0.008, 0]
actuator_start: 0.0          # m, the top of the travel (the stutter command moves down first)
actuator_start_training: fixed
rod_start: rest              # x = 0, xdot = 0, as the design simulation
landings: null               # the episode runs the whole horizon
reward: max_height           # max_height | efficiency | apex (at the end) | step_height (every period; old name: height)
height_scale: 0.1            # m, the observation's unit of rod height
observe_design: false
n_envs: 1                    # episodes a training steps at once (one kernel call); SB3's n_steps is per env
model: {}                    # model keys the control task sets over model's (none: the paper's model)
