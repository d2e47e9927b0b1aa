# The values printed in the paper's Table I, with g = 9.81 m/s^2. With these the
# nominal design jumps only about 0.018 m; the paper's results used `reference`.
spring_k: 5760.0             # N/m, alpha: the nominal design (a design variable sets it per design)
zeta: 0.01                   # damping ratio, nominal
rod_mass: 0.175              # kg
actuator_mass: 1.003         # kg
gravity: 9.81                # m/s^2
spring_cubic: 1.0e8          # N/m^3
compression_limit: 0.008     # m
actuator_max_accel: 10.0     # m/s^2
actuator_max_velocity: 1.0   # m/s
duration: 1.0                # s
sample_interval: 0.001       # s
