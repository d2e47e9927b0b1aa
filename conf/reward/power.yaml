# The actuator's peak power (W), minimised: how small an actuator a design needs.
# One outcome as the reward: its reward is the negative peak power (learners maximise).
name: power
outcome: peak_power
direction: minimize
