# Two objectives: the max height (m), maximised, and the actuator energy (J),
# E = integral |F_a xdot_a| dt over the simulated second, minimised. Learners
# look for the Pareto front; `reference` is the hypervolume's reference point:
# no jump (0 m), and more energy than any design of narrow, broad or codesign
# spends (the highest jump of codesign spends 0.52 J, random designs of each at
# most 0.495 J), so every point of their fronts counts.
name: height-energy
objectives:
  - {name: height, outcome: max_height, direction: maximize, reference: 0.0}
  - {name: energy, outcome: energy, direction: minimize, reference: 0.6}
