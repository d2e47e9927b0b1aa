# The design space of the authors' follow-up concurrent design (docs/study.md, "The learned
# controller"): the natural frequency within +-30 % of their nominal one, whose spring constant is
# about 4,160 N/m (k scales with omega_n squared: 0.7^2 x 4,160 = 2,038 and 1.3^2 x 4,160 = 7,030,
# their bounds), and the damping ratio from none to 0.01. Use it with control=crawlab:
#   pogo run task=control control=crawlab space=crawlab codesign=alternating ...
name: crawlab
spring_k:
  target: model.spring_k
  low: 2038.0    # N/m
  high: 7030.0   # N/m
  unit: N/m
zeta:
  target: model.zeta
  low: 0.0
  high: 0.01
  unit: "-"
