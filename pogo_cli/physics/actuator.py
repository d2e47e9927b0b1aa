"""The actuator's limit rule: what a commanded acceleration does to an actuator with hard limits.

The actuator (position x_a in m, velocity xdot_a in m/s, relative to the rod)
has three hard limits: |xddot_a| <= A, |xdot_a| <= V, and x_a inside its
travel [low, high]. A controller commands an acceleration u, held for one
control period; the acceleration actually applied is u, limited so that the
actuator never strikes an end of its travel (no impacts: momentum stays
honest) and never exceeds V:

1. u is clipped to [-A, A].
2. Braking envelope. Moving up (xdot_a > 0) the actuator must still be able to
   stop at A before the top: x_a + xdot_a^2 / (2A) <= high. On that envelope
   the applied acceleration is -A whatever u is, which follows the envelope
   exactly and brings the actuator to rest at the top. Moving down, the same
   with x_a - xdot_a^2 / (2A) >= low and +A.
3. Speed limit. At xdot_a = V an upward u (> 0) applies 0 (the actuator
   coasts at V); at -V a downward u likewise.
4. At rest at an end, a u into that end applies 0.
5. Otherwise the applied acceleration is u.

Inside a period the applied acceleration is therefore piecewise constant,
and its switching instants (reaching V, reaching the envelope, coming to
rest at an end) are solved in closed form, so the rod's simulator sees exact
segments, as it does for the stutter command. A state within ENVELOPE_TOL of
the envelope counts as on it, and a state reaching a limit is put exactly on
it, so rounding never lets the actuator creep past an end.

The functions here are kernels (physics.jit): plain Python at first, numba
once a process simulates many rollouts.
"""

from __future__ import annotations

import math

from pogo_cli.physics import jit

#: Distance (m) within which a state counts as on the braking envelope or at an end.
ENVELOPE_TOL = 1e-12

#: Most constant-acceleration phases one control period can have: u, then a
#: coast at V, then braking, then rest, and room for a move away from an end.
MAX_PHASES = 6


@jit.kernel(cache=True)
def applied_acceleration(position, velocity, command, accel_max, velocity_max, low, high):
    """The acceleration (m/s^2) the limit rule applies at (x_a in m, xdot_a in m/s) for command u (m/s^2)."""
    u = min(max(command, -accel_max), accel_max)
    if velocity > 0.0 and position + velocity * velocity / (2.0 * accel_max) >= high - ENVELOPE_TOL:
        return -accel_max
    if velocity < 0.0 and position - velocity * velocity / (2.0 * accel_max) <= low + ENVELOPE_TOL:
        return accel_max
    if u > 0.0 and (velocity >= velocity_max or (velocity == 0.0 and position >= high - ENVELOPE_TOL)):
        return 0.0
    if u < 0.0 and (velocity <= -velocity_max or (velocity == 0.0 and position <= low + ENVELOPE_TOL)):
        return 0.0
    return u


@jit.kernel(cache=True)
def _phase(position, velocity, accel, accel_max, velocity_max, low, high, remaining):
    """Length (s) of the phase at constant ``accel`` from (position, velocity), at most ``remaining``,
    and what ends it: 0 the period, 1 speed limit, 2 rest (velocity 0), 3 the envelope."""
    length = remaining
    event = 0
    # Each candidate is compared before it is divided out (a tiny acceleration would overflow).
    if accel != 0.0 and velocity * accel < 0.0 and abs(velocity) < length * abs(accel):
        length = -velocity / accel  # slowing down: the velocity's zero
        event = 2
    if accel > 0.0 and velocity < velocity_max and velocity_max - velocity < length * accel:
        length = (velocity_max - velocity) / accel
        event = 1
    elif accel < 0.0 and velocity > -velocity_max and velocity + velocity_max < -length * accel:
        length = (-velocity_max - velocity) / accel
        event = 1
    # The envelope of the end the actuator moves towards (velocity's sign, else accel's).
    direction = 1.0 if velocity > 0.0 or (velocity == 0.0 and accel > 0.0) else -1.0
    if velocity == 0.0 and accel == 0.0:
        return length, event
    w = direction * velocity
    a = direction * accel
    end = high if direction > 0.0 else -low
    margin = end - direction * position - w * w / (2.0 * accel_max)
    if margin > ENVELOPE_TOL and a > -accel_max:
        # margin(t) = margin - b t - q t^2 along the phase (w, a the motion towards the end)
        b = w * (1.0 + a / accel_max)
        q = 0.5 * a * (1.0 + a / accel_max)
        disc = b * b + 4.0 * q * margin
        if disc >= 0.0 and b + math.sqrt(disc) > 0.0:
            t = 2.0 * margin / (b + math.sqrt(disc))
            if t < length:
                length = t
                event = 3
    return length, event


@jit.kernel(cache=True)
def advance_actuator(position, velocity, command, start, period, accel_max, velocity_max, low, high,
                     seg_starts, seg_accels, seg_vels, seg_poss, n_seg):
    """Apply command u (m/s^2) for ``period`` s from t = ``start`` s; append the applied segments.

    Appends to the buffers (segment start in s, acceleration in m/s^2, and the
    actuator's velocity and position at the start) from index ``n_seg``; a
    segment whose acceleration equals the last one's extends it instead (no
    switch). The buffers need room for MAX_PHASES more. Returns (the new
    segment count, x_a in m and xdot_a in m/s at ``start + period``).
    """
    t = 0.0
    for _ in range(MAX_PHASES):
        remaining = period - t
        if remaining <= 0.0:
            break
        accel = applied_acceleration(position, velocity, command, accel_max, velocity_max, low, high)
        if n_seg == 0 or seg_accels[n_seg - 1] != accel:
            seg_starts[n_seg] = start + t
            seg_accels[n_seg] = accel
            seg_vels[n_seg] = velocity
            seg_poss[n_seg] = position
            n_seg += 1
        length, event = _phase(position, velocity, accel, accel_max, velocity_max, low, high, remaining)
        position = position + velocity * length + 0.5 * accel * length * length
        velocity = velocity + accel * length
        if event == 1:
            velocity = velocity_max if velocity > 0.0 else -velocity_max
        elif event == 2:
            velocity = 0.0
        elif event == 3:
            if velocity > 0.0:
                position = high - velocity * velocity / (2.0 * accel_max)
            else:
                position = low + velocity * velocity / (2.0 * accel_max)
        if velocity == 0.0 and accel != 0.0 and event == 2:
            # Braking on the envelope ends exactly at an end; elsewhere at the point reached.
            if position >= high - ENVELOPE_TOL:
                position = high
            elif position <= low + ENVELOPE_TOL:
                position = low
        position = min(max(position, low), high)
        t = t + length if event != 0 else period
    return n_seg, position, velocity


@jit.kernel(cache=True)
def applied_segments(commands, period_starts, position, accel_max, velocity_max, low, high,
                     seg_starts, seg_accels, seg_vels, seg_poss):
    """The applied segments of a whole command sequence (m/s^2, one per period; period k runs from
    ``period_starts[k]`` to ``period_starts[k + 1]`` s) from rest at x_a = ``position`` (m).

    Returns (segments written to the buffers, x_a m and xdot_a m/s at the end); each buffer
    needs room for len(commands) * MAX_PHASES. The same segments as :func:`advance_actuator`
    period by period (ControlEnv's steps).
    """
    n_seg = 0
    velocity = 0.0
    for k in range(commands.shape[0]):
        n_seg, position, velocity = advance_actuator(position, velocity, commands[k], period_starts[k],
                                                     period_starts[k + 1] - period_starts[k], accel_max,
                                                     velocity_max, low, high, seg_starts, seg_accels,
                                                     seg_vels, seg_poss, n_seg)
    return n_seg, position, velocity
