# Max height (m) per joule of actuator energy, E = integral |F_a xdot_a| dt over the
# simulated second, F_a = m_a (xddot + xddot_a + g_eff) (docs/study.md, "Outcomes beyond height").
name: efficiency
