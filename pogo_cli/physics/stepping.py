"""How finely contact must be integrated: the RK4 step from a design's stiffness and damping.

Contact is the only regime the simulator integrates numerically (flight and
the compression stop are exact). Its fastest rate is bounded by
``omega + c / m_t``, with ``omega = sqrt((alpha + 3 beta L^2) / m_t)`` the
stiffest linearised spring inside the stop (x in [-L, 0]) and ``c / m_t`` the
damper's rate. Keeping ``h * rate <= STEP_RATE`` holds RK4's error at the same
level for every design, so a 1e10 N/m spring is no longer stepped like a
5760 N/m one. Plain Python (no numba) so config validation can use it; the
simulator compiles the same function.
"""

from __future__ import annotations

import math

#: Contact sub-steps per sample at least (RK4 step = sample_interval / this).
#: 10 at 1 ms is the step every design of the paper's spaces gets: their
#: fastest rate (190 1/s) gives h * rate = 0.019 < STEP_RATE, so their results
#: are unchanged by the rate rule.
DEFAULT_SUBSTEPS = 10

#: Largest h * rate allowed (dimensionless). At 0.02 the max height stays
#: within 1e-8 m of a converged solution over the whole accepted range (tests).
STEP_RATE = 0.02

#: Most RK4 steps one simulated design may need if it stayed in contact for the
#: whole duration (about 0.3 s of one core); config validation refuses more.
MAX_CONTACT_STEPS = 10_000_000


def contact_rate(alpha: float, c: float, total_mass: float, beta: float, limit: float) -> float:
    """Upper bound (1/s) of the contact dynamics' fastest rate.

    alpha in N/m, c in N s/m, total_mass in kg, beta in N/m^3, limit (the
    compression limit) in m.
    """
    stiffness = alpha + 3.0 * beta * limit * limit
    return math.sqrt(stiffness / total_mass) + c / total_mass


def substeps(alpha: float, c: float, total_mass: float, beta: float, limit: float,
             sample_interval: float, minimum: int = DEFAULT_SUBSTEPS) -> int:
    """RK4 steps per sample interval (s) so that h * rate <= STEP_RATE; at least ``minimum``."""
    stiffness = alpha + 3.0 * beta * limit * limit
    rate = math.sqrt(stiffness / total_mass) + c / total_mass
    needed = int(math.ceil(sample_interval * rate / STEP_RATE))
    return max(minimum, needed)


def damping_coefficient(alpha: float, zeta: float, total_mass: float) -> float:
    """c = 2 zeta sqrt(alpha m_t) in N s/m (alpha in N/m, m_t in kg)."""
    return 2.0 * zeta * math.sqrt(alpha * total_mass)


def contact_steps(alpha: float, zeta: float, total_mass: float, beta: float, limit: float,
                  duration: float, sample_interval: float) -> int:
    """RK4 steps of a design (N/m, -) that stayed in contact for the whole duration (s)."""
    c = damping_coefficient(alpha, zeta, total_mass)
    samples = int(round(duration / sample_interval))
    return samples * substeps(alpha, c, total_mass, beta, limit, sample_interval)
