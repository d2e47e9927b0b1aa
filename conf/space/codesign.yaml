# Concurrent design: the mechanism (spring, damper) and its control (the stutter
# command's pause and strokes) chosen together. See docs/configuration.md, "Design spaces"
# for the reason behind each bound.
name: codesign
spring_k:
  target: model.spring_k
  low: 0.0       # N/m, as narrow
  high: 11520.0
  unit: N/m
zeta:
  target: model.zeta
  low: 0.0       # as narrow
  high: 0.02
  unit: "-"
pause:
  target: command.pause
  low: 0.0       # s: the up move may follow the down move at once
  high: 0.5      # s: the command ends by 0.545 s, leaving time to rise to the apex inside 1 s
  unit: s
stroke_down:
  target: command.stroke_down
  low: 0.0       # m
  high: 0.008    # m: the actuator's travel (x_a)max, Table I
  unit: m
stroke_up:
  target: command.stroke_up
  low: 0.0       # m
  high: 0.008    # m: the actuator's travel
  unit: m
