# One variable: the spring constant over the narrow range; the damping ratio
# stays at the model's nominal zeta (0.01). The low end of concurrent design.
name: spring
spring_k:
  target: model.spring_k
  low: 0.0       # N/m
  high: 11520.0  # N/m
  unit: N/m
