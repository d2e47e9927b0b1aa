# Nominal 5760 N/m and zeta 0.01, +-100 % (SPEC.md: the paper's +-0.9 cannot give its narrow results).
name: narrow
spring_k:
  low: 0.0       # N/m
  high: 11520.0  # N/m
zeta:
  low: 0.0
  high: 0.02
