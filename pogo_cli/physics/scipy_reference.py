"""The same equations solved "the library way" with scipy, for validation and benchmarks.

Not used by pogo's own code paths. Three solvers:

* :func:`simulate_converged` splits the run at the command's switching instants
  and at every regime change (ground contact, the compression stop, leaving the
  stop) using ``solve_ivp`` terminal events, so each piece has a smooth
  right-hand side and DOP853 at rtol 1e-12 converges to ~1e-11 m.
* :func:`simulate_naive` is how the original code did it: one ``solve_ivp``
  call over the whole second with a Python right-hand side holding all the
  switches (rtol 1e-6, max_step 1 ms). It is the speed baseline.
* :func:`simulate_converged_outcomes` is :func:`simulate_converged` with the
  actuator's energy as one more state and every outcome of physics.outcomes
  (pieces also end where the actuator's power changes sign), to validate the
  simulator's outcomes.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from pogo_cli.physics.command import CommandParams, JumpCommand
from pogo_cli.physics.params import Design, ModelParams


def _rod_accel(x, v, a_act, alpha, c, p: ModelParams):
    m_t = p.total_mass
    spring = alpha * x + p.spring_cubic * x**3 + c * v if x <= 0.0 else 0.0
    return -spring / m_t - p.actuator_mass / m_t * a_act - p.gravity


def _grazed_stop(sol, t0: float, turns, limit: float, rhs_accel) -> float | None:
    """Time (s) at which a contact piece from ``t0`` first reached the stop x = -limit, if it did
    between two step ends; None if it did not.

    solve_ivp looks for an event's sign change only between its steps' ends,
    so a rod that dips below -limit and back up inside one step (a grazing
    contact) slips past the ``hit_stop`` event. Its turning points cannot slip
    past: v changes sign once there. So every turning point ``turns`` (times of
    v = 0) that is a minimum below -limit marks a missed crossing, which lies
    on the monotone descent between the previous turning point (or ``t0``) and
    it; brentq finds it on the dense output.
    """
    previous = t0
    for t_turn in turns:
        state = sol.sol(t_turn)
        if state[0] < -limit and rhs_accel(state) > 0.0:
            return brentq(lambda time: sol.sol(time)[0] + limit, previous, t_turn, xtol=1e-16,
                          rtol=4 * np.finfo(float).eps, maxiter=500)
        previous = t_turn
    return None


def _sample_time(index: int, dt: float) -> float:
    """Time of sample ``index`` (s), as the kernel writes it: index * dt to 12 decimals."""
    return float(np.round(index * dt, 12))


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
    cmd = JumpCommand.build(params, command)
    return simulate_converged_segments(design, params, cmd.segment_starts, cmd.acceleration,
                                       rtol=rtol, atol=atol)


def simulate_converged_segments(design: Design, params: ModelParams, segment_starts, acceleration,
                                x0: float = 0.0, v0: float = 0.0, n_samples: int | None = None,
                                rtol: float = 1e-12, atol: float = 1e-14):
    """:func:`simulate_converged` for any piecewise-constant actuator acceleration (a zero-order hold).

    ``segment_starts`` (s) are the switching instants; ``acceleration(t)`` gives
    xddot_a (m/s^2) at a time inside a segment (an array of per-segment values
    works too). The rod starts at (x0 m, v0 m/s); ``n_samples`` samples of
    ``params.sample_interval`` (default: the model's duration).
    """
    p = params
    if not callable(acceleration):
        starts_array, values = np.asarray(segment_starts, dtype=float), np.asarray(acceleration, dtype=float)
        acceleration = lambda t: values[max(int(np.searchsorted(starts_array, t, "right")) - 1, 0)]  # noqa: E731
    alpha, c = design.spring_k, design.damping_coefficient(p)
    m_t, L = p.total_mass, p.compression_limit
    t_eval = np.arange(p.n_samples if n_samples is None else n_samples) * p.sample_interval
    t_final = t_eval[-1]
    bounds = [t for t in segment_starts if 0.0 < t < t_final] + [t_final]
    out_x = np.full(t_eval.size, np.nan)
    out_v = np.full(t_eval.size, np.nan)
    out_x[0], out_v[0] = x0, v0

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

    def turn(_t, s):
        return s[1]

    t, x, v = 0.0, float(x0), float(v0)
    seg_start = 0.0
    for seg_end in bounds:
        # Free acceleration of the rod (m/s^2) with the spring and damper unloaded.
        free = -p.actuator_mass / m_t * float(acceleration(0.5 * (seg_start + seg_end))) - p.gravity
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
                mode, events = "contact", [liftoff, hit_stop, turn]

                def rhs(_t, s):
                    return [s[1], contact_accel(s[0], s[1], free)]
            sol = solve_ivp(rhs, (t, seg_end), [x, v], method="DOP853", rtol=rtol, atol=atol,
                            events=events, dense_output=True)
            grazed = None
            if mode == "contact":
                grazed = _grazed_stop(sol, t, sol.t_events[2], L,
                                      lambda s: contact_accel(s[0], s[1], free))
            if grazed is not None:
                # Solve the piece again up to the missed crossing, and go on from the stop.
                sol = solve_ivp(rhs, (t, grazed), [x, v], method="DOP853", rtol=rtol, atol=atol,
                                dense_output=True)
            t_stop = sol.t[-1]
            mask = (t_eval > t) & (t_eval <= t_stop)
            if mask.any():
                ys = sol.sol(t_eval[mask])
                out_x[mask] = -L if mode == "stop" else ys[0]
                out_v[mask] = ys[1]
            x, v = sol.y[0, -1], sol.y[1, -1]
            if grazed is not None:
                x = -L
            elif sol.status == 1:  # an event ended the piece: put the state exactly on it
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


def command_energy_closed_form(params: ModelParams, command: CommandParams) -> float:
    """The authors' command energy (J), integral of |m_a xddot_a xdot_a| over the simulated time.

    Per segment xddot_a = A_j is constant and xdot_a linear, so the integral is
    m_a |A_j| times the area under |xdot_a|, split at its zero. Independent of
    the design; for the bang-bang strokes of the reference command it is
    m_a A (Delta_1 + Delta_2).
    """
    p = params
    cmd = JumpCommand.build(p, command)
    t_final = (p.n_samples - 1) * p.sample_interval
    starts = list(cmd.segment_starts) + [np.inf]
    total = 0.0
    for j, a in enumerate(cmd.segment_accels):
        t0, t1 = starts[j], min(starts[j + 1], t_final)
        if t0 >= t_final:
            break
        v0 = cmd.segment_velocities[j]
        v1 = v0 + a * (t1 - t0)
        if v0 * v1 >= 0.0:
            area = 0.5 * (t1 - t0) * abs(v0 + v1)
        else:
            area = 0.5 * (t1 - t0) * (v0 * v0 + v1 * v1) / (abs(v0) + abs(v1))
        total += p.actuator_mass * abs(a) * area
    return total


def simulate_converged_outcomes(design: Design, params: ModelParams, command: CommandParams,
                                rtol: float = 1e-12, atol: float = 1e-14) -> dict:
    """The rod's samples and every outcome (physics.outcomes) from the same equations, with scipy.

    As :func:`simulate_converged`, with the actuator energy as a third state,
    E' = |P|, P = F_a xdot_a, F_a = m_a (xddot + xddot_a + g_eff) and xddot the
    regime's dv/dt (flight: the free acceleration; contact: eq. 1; stop:
    max(a, 0)). Pieces also end where F_a changes sign (a terminal event) and
    where xdot_a does (split analytically), so E' is smooth on every piece and
    DOP853 keeps its accuracy for E too. Peak power is the max of |P| over the
    piece ends (both one-sided limits) and the zeros of dP/dt (events, on
    DOP853's dense output); the max compression is the lowest x over the
    zeros of v in contact, the piece ends and the stop.

    Returns a dict: ``x`` (m) and ``xdot`` (m/s) samples, and every outcome
    name of physics.outcomes with its value in its unit.
    """
    p = params
    cmd = JumpCommand.build(p, command)
    alpha, c = design.spring_k, design.damping_coefficient(p)
    m_t, m_a, L, g = p.total_mass, p.actuator_mass, p.compression_limit, p.gravity
    t_eval = np.arange(p.n_samples) * p.sample_interval
    t_final = t_eval[-1]
    out_x = np.full(t_eval.size, np.nan)
    out_v = np.full(t_eval.size, np.nan)
    out_x[0] = out_v[0] = 0.0

    # Pieces of constant command: segment starts, plus interior zeros of xdot_a.
    bounds = []
    starts = list(cmd.segment_starts) + [np.inf]
    for j, a_cmd in enumerate(cmd.segment_accels):
        t0, t1 = starts[j], min(starts[j + 1], t_final)
        if t0 >= t_final:
            break
        v0 = cmd.segment_velocities[j]
        if a_cmd != 0.0:
            root = t0 - v0 / a_cmd
            if t0 < root < t1:
                bounds.append((t0, root, j))
                t0 = root
        bounds.append((t0, t1, j))

    def contact_accel(x, v, free):
        return -(alpha * x + p.spring_cubic * x**3 + c * v) / m_t + free

    energy = 0.0
    peak = 0.0
    low = 0.0
    t, x, v = 0.0, 0.0, 0.0
    fa_crossed = None  # ((mode, segment), direction) of an F_a sign change that ended the last piece
    for _seg_start, seg_end, j in bounds:
        a_cmd = float(cmd.segment_accels[j])
        t_j, v_j = float(cmd.segment_starts[j]), float(cmd.segment_velocities[j])
        free = -m_a / m_t * a_cmd - g
        lift = a_cmd + g

        def va(time):
            return v_j + a_cmd * (time - t_j)

        while t < seg_end:
            if x > 0.0 or (x == 0.0 and (v > 0.0 or (v == 0.0 and free > 0.0))):
                mode = "flight"
            elif x <= -L and (v < 0.0 or (v == 0.0 and contact_accel(-L, 0.0, free) <= 0.0)):
                mode = "stop"
            else:
                mode = "contact"

            def xddot(s, mode=mode):
                if mode == "flight":
                    return free
                if mode == "stop":
                    return max(contact_accel(-L, s[1], free), 0.0)
                return contact_accel(s[0], s[1], free)

            def jerk(s, mode=mode):
                if mode == "flight":
                    return 0.0
                a = xddot(s)
                if mode == "stop":
                    return -c / m_t * a
                return -((alpha + 3.0 * p.spring_cubic * s[0] ** 2) * s[1] + c * a) / m_t

            def power(time, s):
                return m_a * (xddot(s) + lift) * va(time)

            def rhs(time, s, mode=mode):
                dx = 0.0 if mode == "stop" else s[1]
                return [dx, xddot(s), abs(power(time, s))]

            def fa_zero(_t, s):
                return xddot(s) + lift
            fa_zero.terminal = True
            # Only a crossing away from the side the piece starts on ends it. Just
            # after an F_a event that side is the far one (the state sits on the
            # root, where the sign of F_a is round-off), so the root cannot end the
            # next piece at once.
            if fa_crossed is not None and fa_crossed[0] == (mode, j):
                fa_zero.direction = -fa_crossed[1]
            else:
                fa_zero.direction = -1 if fa_zero(t, [x, v]) > 0.0 else 1
            fa_crossed = None

            def dp_zero(time, s):
                return m_a * (jerk(s) * va(time) + (xddot(s) + lift) * a_cmd)

            def v_zero(_t, s):
                return s[1]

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

            if mode == "flight":
                events = [touchdown]
            elif mode == "stop":
                events = [leave_stop, fa_zero, dp_zero]
            else:
                events = [liftoff, hit_stop, fa_zero, dp_zero, v_zero]
            peak = max(peak, abs(power(t, [x, v])))  # right-hand limit at the piece's start
            sol = solve_ivp(rhs, (t, seg_end), [x, v, 0.0], method="DOP853", rtol=rtol, atol=atol,
                            events=events, dense_output=True)
            grazed = None
            if mode == "contact":
                grazed = _grazed_stop(sol, t, sol.t_events[4], L, xddot)
            if grazed is not None:
                # Solve the piece again up to the missed crossing, and go on from the stop.
                sol = solve_ivp(rhs, (t, grazed), [x, v, 0.0], method="DOP853", rtol=rtol,
                                atol=atol, events=events, dense_output=True)
            t_stop = sol.t[-1]
            mask = (t_eval > t) & (t_eval <= t_stop)
            if mask.any():
                ys = sol.sol(t_eval[mask])
                out_x[mask] = -L if mode == "stop" else ys[0]
                out_v[mask] = ys[1]
            for ev, times in zip(events, sol.t_events):
                for te_ in times:
                    s = sol.sol(te_)
                    if ev is dp_zero:
                        peak = max(peak, abs(power(te_, s)))
                    elif ev is v_zero:
                        low = min(low, s[0])
            x, v, e_piece = sol.y[0, -1], sol.y[1, -1], sol.y[2, -1]
            energy += e_piece
            end_state = [x, v]
            if mode == "stop":
                end_state = [-L, v]
                low = -L
            peak = max(peak, abs(power(t_stop, end_state)))  # left-hand limit at its end
            if mode != "flight":
                low = min(low, end_state[0])
            if sol.status == 1:  # a terminal event ended the piece: put the state exactly on it
                fired = [ev for ev, times in zip(events, sol.t_events)
                         if getattr(ev, "terminal", False) and times.size and times[-1] == t_stop]
                fired = fired[0] if fired else None
                if fired is fa_zero:
                    fa_crossed = ((mode, j), fa_zero.direction)
                if mode == "stop" and fired is leave_stop:
                    x, v = -L, 0.0
                elif fired is hit_stop:
                    x = -L
                elif fired in (liftoff, touchdown):
                    x = 0.0
            if grazed is not None:
                x = -L
                low = -L
            if mode == "stop":
                x = -L
            t = t_stop
    apex = int(np.argmax(out_x))
    result = {"x": out_x, "xdot": out_v}
    result.update(max_height=float(out_x[apex]), apex_time=_sample_time(apex, p.sample_interval),
                  energy=float(energy), peak_power=float(peak), max_compression=float(0.0 - low),
                  command_energy=command_energy_closed_form(p, command))
    x_a, xdot_a = cmd.position(t_eval), cmd.velocity(t_eval)
    result.update(sum_x=float(np.sum(out_x)), sum_xdot=float(np.sum(out_v)),
                  sum_xa=float(np.sum(x_a)), sum_xadot=float(np.sum(xdot_a)))
    return result
