"""The same equations solved "the library way" with scipy, for validation and benchmarks.

Not used by pogo's own code paths. Two solvers:

* :func:`simulate_converged` splits the run at the command's switching instants
  and at every regime change (ground contact, the compression stop, leaving the
  stop) using ``solve_ivp`` terminal events, so each piece has a smooth
  right-hand side and DOP853 at rtol 1e-12 converges to ~1e-11 m.
* :func:`simulate_naive` is how the original code did it: one ``solve_ivp``
  call over the whole second with a Python right-hand side holding all the
  switches (rtol 1e-6, max_step 1 ms). It is the speed baseline.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from pogo_cli.physics.command import CommandParams, JumpCommand
from pogo_cli.physics.params import Design, ModelParams


def _rod_accel(x, v, a_act, alpha, c, p: ModelParams):
    m_t = p.total_mass
    spring = alpha * x + p.spring_cubic * x**3 + c * v if x <= 0.0 else 0.0
    return -spring / m_t - p.actuator_mass / m_t * a_act - p.gravity


def simulate_naive(design: Design, params: ModelParams, command: CommandParams, rtol: float = 1e-6,
                   max_step: float = 1e-3):
    """Rod height samples x (m) and velocity (m/s), one solve_ivp call, original style."""
    p = params
    cmd = JumpCommand.build(p, command)
    alpha, c = design.spring_k, design.damping_coefficient(p)
    limit = -p.compression_limit

    def rhs(t, y):
        x, v = y
        a = _rod_accel(x, v, float(cmd.acceleration(t)), alpha, c, p)
        if x <= limit:
            return [max(v, 0.0), max(a, 0.0)]
        return [v, a]

    t_eval = np.arange(p.n_samples) * p.sample_interval
    sol = solve_ivp(rhs, (0.0, t_eval[-1]), [0.0, 0.0], t_eval=t_eval, rtol=rtol,
                    max_step=max_step)
    return sol.y[0], sol.y[1]


def simulate_converged(design: Design, params: ModelParams, command: CommandParams, rtol: float = 1e-12,
                       atol: float = 1e-14):
    """Rod samples x (m) and xdot (m/s) with every discontinuity handled as an event."""
    p = params
    cmd = JumpCommand.build(p, command)
    alpha, c = design.spring_k, design.damping_coefficient(p)
    m_t, L = p.total_mass, p.compression_limit
    t_eval = np.arange(p.n_samples) * p.sample_interval
    t_final = t_eval[-1]
    bounds = [t for t in cmd.segment_starts if 0.0 < t < t_final] + [t_final]
    out_x = np.full(t_eval.size, np.nan)
    out_v = np.full(t_eval.size, np.nan)
    out_x[0] = out_v[0] = 0.0

    def contact_accel(x, v, free):
        return -(alpha * x + p.spring_cubic * x**3 + c * v) / m_t + free

    def liftoff(_t, s):
        return s[0]
    liftoff.terminal, liftoff.direction = True, 1

    def touchdown(_t, s):
        return s[0]
    touchdown.terminal, touchdown.direction = True, -1

    def hit_stop(_t, s):
        return s[0] + L
    hit_stop.terminal, hit_stop.direction = True, -1

    def leave_stop(_t, s):
        return s[1]
    leave_stop.terminal, leave_stop.direction = True, 1

    t, x, v = 0.0, 0.0, 0.0
    seg_start = 0.0
    for seg_end in bounds:
        # Free acceleration of the rod (m/s^2) with the spring and damper unloaded.
        free = -p.actuator_mass / m_t * float(cmd.acceleration(0.5 * (seg_start + seg_end))) - p.gravity
        while t < seg_end:
            if x > 0.0 or (x == 0.0 and (v > 0.0 or (v == 0.0 and free > 0.0))):
                mode, events = "flight", [touchdown]

                def rhs(_t, s):
                    return [s[1], free]
            elif x <= -L and (v < 0.0 or (v == 0.0 and contact_accel(-L, 0.0, free) <= 0.0)):
                mode, events = "stop", [leave_stop]

                def rhs(_t, s):
                    return [0.0, max(contact_accel(-L, s[1], free), 0.0)]
            else:
                mode, events = "contact", [liftoff, hit_stop]

                def rhs(_t, s):
                    return [s[1], contact_accel(s[0], s[1], free)]
            sol = solve_ivp(rhs, (t, seg_end), [x, v], method="DOP853", rtol=rtol, atol=atol,
                            events=events, dense_output=True)
            t_stop = sol.t[-1]
            mask = (t_eval > t) & (t_eval <= t_stop)
            if mask.any():
                ys = sol.sol(t_eval[mask])
                out_x[mask] = -L if mode == "stop" else ys[0]
                out_v[mask] = ys[1]
            x, v = sol.y[0, -1], sol.y[1, -1]
            if sol.status == 1:  # an event ended the piece: put the state exactly on it
                if mode == "stop":
                    x, v = -L, 0.0
                elif mode == "contact" and sol.t_events[1].size:
                    x = -L
                else:
                    x = 0.0
            if mode == "stop" and sol.status != 1:
                x = -L
            t = t_stop
        seg_start = seg_end
    return out_x, out_v
