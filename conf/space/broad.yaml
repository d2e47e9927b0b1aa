# Nominal 5760 N/m and zeta 0.075, +-90 % (paper eq. 3).
name: broad
spring_k:
  target: model.spring_k
  low: 576.0     # N/m
  high: 10944.0  # N/m
  unit: N/m
zeta:
  target: model.zeta
  low: 0.0075
  high: 0.1425
  unit: "-"
