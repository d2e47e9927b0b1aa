# Nominal 5760 N/m and zeta 0.01, +-100 % (docs/study.md: the paper's +-0.9 cannot give its narrow results).
# Each variable: the model or command key it sets, its bounds and unit; the
# order is the order of the action's components.
name: narrow
spring_k:
  target: model.spring_k
  low: 0.0       # N/m
  high: 11520.0  # N/m
  unit: N/m
zeta:
  target: model.zeta
  low: 0.0
  high: 0.02
  unit: "-"
