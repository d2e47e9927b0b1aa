# The parameter set behind the paper's results (docs/study.md): inclined rig, fast actuator.
spring_k: 5760.0             # N/m, alpha: the nominal design (a design variable sets it per design)
zeta: 0.01                   # damping ratio, nominal
rod_mass: 0.175              # kg, m_l
actuator_mass: 1.003         # kg, m_a
gravity: 2.70756             # m/s^2, 0.276 * 9.81 (rig inclined at 16 deg)
spring_cubic: 1.0e8          # N/m^3, beta
compression_limit: 0.008     # m, spring stop at x = -0.008
actuator_max_accel: 63.2     # m/s^2
actuator_max_velocity: 2.0   # m/s
duration: 1.0                # s simulated per design
sample_interval: 0.001       # s between stored samples (1001 samples)
