"""The control episode of physics.rollout in JAX, float64: pure, jittable and vmappable env functions.

A mirror of the numba rollout core (physics.rollout's period, physics.actuator's
limit rule, simulator.advance_rod's resumable rod step and simulator.rod_outcomes),
operation for operation: the same constant-acceleration segments, the same
parabolas and stop exponentials, the same RK4 contact grid, the same crossing
location (safeguarded Newton on the step length, 60 iterations at most) and
grazing bisection (200 at most), the same power integrals and peak refinement.
Only the libm functions (exp, log, log1p) are XLA's, so results agree with the
numba core to rounding, not bit for bit (tests/test_jax_physics.py).

Shaped like gymnax's pure env functions, for a PureJaxRL-style learner jitted
with the env and vmapped over envs and seeds:

* ``params``: the numba core's parameter array (physics.rollout.make_params,
  PARAMS_SIZE floats; ``ControlTask.rollout_params``), as a numpy or jax array;
* :func:`reset` -> :class:`EnvState`, :func:`step` -> (state, reward, done),
  :func:`outcomes` -> the outcomes so far (physics.outcomes.NAMES' order);
* :func:`run_episode`: a whole command sequence through :func:`step` (lax.scan).

How the data-dependent loops of the numba step become one loop: a period is a
``lax.while_loop`` of *micro-steps*, each doing one unit of the numba event
loop (a segment switch, a flight or stop piece's start, one 1 ms sample of it,
one RK4 contact step, one Newton iteration of a crossing, one bisection step of
a grazing contact, the located step) with exactly one RK4 evaluation, every
branch computed and the lane's own selected (``jnp.where``). Under ``vmap`` the
loop runs as long as the busiest lane, and a lane's event costs the batch one
micro-step per iteration rather than a whole nested loop. The only nested loop
is the Gauss-Legendre stop-power sum, whose trip count is zero unless some lane
ends a piece on the stop in that micro-step.

The 1 ms samples are not stored: every outcome and reward needs only their
sums, max, landings and the last one, which are accumulated as each sample is
written (in sample order, as the numba core sums its window).

Not mirrored: the fixed (paper stutter) command. The two last segments of the
periods before are carried into a period (a phase of the limit rule can end on
a period's end, rounded, and start a segment there that only the next period
enters); three would need a phase ending within rounding of a period's end twice.

Imports jax at import: nothing else in pogo imports this module.
"""

from __future__ import annotations

import os
from typing import NamedTuple

# XLA's CPU compiler contracts a * b + c into one fused multiply-add where the machine has FMA
# (AVX2), which rounds once instead of twice: the numba core's bits are lost, and the limit rule's
# and the events' ties (ENVELOPE_TOL, a phase ending on a period's end) come out differently.
# Capping the instruction set at AVX (no FMA) keeps every product and sum rounded as numba's.
# Read when XLA's CPU backend starts, so it only applies if this module is imported before the
# process's first JAX computation; it applies to every JAX computation of the process.
if "xla_cpu_max_isa" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_max_isa=AVX").strip()

import jax  # noqa: E402  (after XLA_FLAGS)

# The rollout core is float64 throughout (its tolerances are 1e-12 m and 1e-12 relative); JAX
# computes in float32 unless x64 is on, and the flag must be set before the first array is made.
# It is process-wide: a program that imports this module computes its other JAX arrays in float64 too.
jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402  (after the x64 switch, which must come first)
import numpy as np  # noqa: E402
from jax import lax  # noqa: E402

from pogo_cli.physics import actuator as _actuator  # noqa: E402
from pogo_cli.physics import rollout as _core  # noqa: E402
from pogo_cli.physics.outcomes import NAMES  # noqa: E402
from pogo_cli.physics.stepping import STEP_RATE as _STEP_RATE  # noqa: E402

FLIGHT, CONTACT, STOP = 0, 1, 2
_TOL = _actuator.ENVELOPE_TOL
_MAX_PHASES = _actuator.MAX_PHASES
#: Segments of the periods before that a period carries (the rod's and the samples' may be either).
_TAIL = 2
#: Segments a period's rod step sees: the carried ones, then the new ones.
_SLOTS = _TAIL + _MAX_PHASES
_NEGLIGIBLE_POWER = 1e-9  # simulator._NEGLIGIBLE_POWER
_GL_U0 = 0.5 - 0.5 * np.sqrt(0.6)
_GL_U2 = 0.5 + 0.5 * np.sqrt(0.6)
_GL_W_OUTER = 5.0 / 18.0
_GL_W_INNER = 8.0 / 18.0
#: Iteration caps of simulator._locate_crossing and simulator._grazing_step.
_NEWTON_ITERATIONS = 60
_BISECTIONS = 200

# Micro-step modes of a period's loop.
_PASS, _SAMPLES, _BISECT, _GRAZE_HI, _GRAZE_LO, _NEWTON, _LOCATED, _PLAIN, _SEG_END, _DONE = range(10)

_F = jnp.float64
_I = jnp.int64


class EnvState(NamedTuple):
    """An episode's state: simulator.advance_rod's rod state, then physics.rollout's episode entries.

    Units as there: times s, heights m, velocities m/s, accelerations m/s^2, ``work`` / ``cmd_work``
    J/kg and ``peak`` / ``around`` W/kg of actuator mass. ``tail_*``: the actuator's last two segments
    (start s, acceleration m/s^2, xdot_a m/s and x_a m at its start), the last one second; the
    next period extends or follows the last. ``rod_back`` / ``act_back``: how many segments before
    the last one the rod's segment and the last sample's are (-1 before the first period).
    """

    # the rod (simulator.ROD_*)
    t: jax.Array
    x: jax.Array
    v: jax.Array
    t_reached: jax.Array
    regime: jax.Array
    entered: jax.Array
    seg_start: jax.Array
    seg_accel: jax.Array
    va_seg: jax.Array
    a_cur: jax.Array
    a_known: jax.Array
    on_index: jax.Array
    g_q: jax.Array
    g_r: jax.Array
    work: jax.Array
    peak: jax.Array
    around: jax.Array
    armed: jax.Array
    low: jax.Array
    cmd_work: jax.Array
    written: jax.Array
    k_next: jax.Array
    passes_left: jax.Array
    failed: jax.Array
    # the actuator and the episode (physics.rollout's entries)
    act_x: jax.Array
    act_v: jax.Array
    n_seg: jax.Array
    tail_starts: jax.Array
    tail_accels: jax.Array
    tail_vels: jax.Array
    tail_poss: jax.Array
    rod_back: jax.Array
    act_back: jax.Array
    period: jax.Array
    steps: jax.Array
    landings: jax.Array
    episode_return: jax.Array
    done: jax.Array
    max_x: jax.Array
    apex: jax.Array
    sum_x: jax.Array
    sum_v: jax.Array
    sum_xa: jax.Array
    sum_va: jax.Array
    x_end: jax.Array
    v_end: jax.Array


class _Physics(NamedTuple):
    """The parameter array's entries a period reads, by name."""

    alpha: jax.Array
    c: jax.Array
    total_mass: jax.Array
    mass_ratio: jax.Array
    actuator_mass: jax.Array
    gravity: jax.Array
    beta: jax.Array
    limit: jax.Array
    dt: jax.Array
    n_sub: jax.Array
    spp: jax.Array
    accel_max: jax.Array
    velocity_max: jax.Array
    low: jax.Array
    high: jax.Array
    reward: jax.Array
    landings: jax.Array

    @classmethod
    def of(cls, params) -> "_Physics":
        p = jnp.asarray(params, dtype=_F)
        return cls(p[_core.P_ALPHA], p[_core.P_C], p[_core.P_TOTAL_MASS], p[_core.P_MASS_RATIO],
                   p[_core.P_ACTUATOR_MASS], p[_core.P_GRAVITY], p[_core.P_BETA], p[_core.P_LIMIT],
                   p[_core.P_DT], p[_core.P_N_SUB].astype(_I), p[_core.P_SPP].astype(_I),
                   p[_core.P_ACCEL_MAX], p[_core.P_VELOCITY_MAX], p[_core.P_LOW], p[_core.P_HIGH],
                   p[_core.P_REWARD].astype(_I), p[_core.P_LANDINGS].astype(_I))


# -- the simulator's small kernels, expression for expression ---------------------------------

def _contact_accel(x, v, alpha, beta, c, inv_m, force):
    return -(alpha * x + beta * x * x * x + c * v) * inv_m + force


def _rk4_carried(x, v, a1, h, alpha, beta, c, inv_m, force):
    x2 = x + 0.5 * h * v
    v2 = v + 0.5 * h * a1
    a2 = _contact_accel(x2, v2, alpha, beta, c, inv_m, force)
    x3 = x + 0.5 * h * v2
    v3 = v + 0.5 * h * a2
    a3 = _contact_accel(x3, v3, alpha, beta, c, inv_m, force)
    x4 = x + h * v3
    v4 = v + h * a3
    a4 = _contact_accel(x4, v4, alpha, beta, c, inv_m, force)
    x_new = x + h / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4)
    v_new = v + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return x_new, v_new, _contact_accel(x_new, v_new, alpha, beta, c, inv_m, force), a2, a3, a4


def _abs_linear_integral(p0, p1, length):
    same_sign = 0.5 * length * jnp.abs(p0 + p1)
    triangles = 0.5 * length * (p0 * p0 + p1 * p1) / (jnp.abs(p0) + jnp.abs(p1))
    return jnp.where(p0 * p1 >= 0.0, same_sign, triangles)


def _abs_quadratic_integral(p0, pm, p1):
    b = 4.0 * pm - 3.0 * p0 - p1
    c2 = 2.0 * (p0 + p1) - 4.0 * pm
    linear_root = jnp.where(b != 0.0, -p0 / b, 2.0)
    disc = b * b - 4.0 * c2 * p0
    s = jnp.sqrt(jnp.where(disc > 0.0, disc, 0.0))
    qq = jnp.where(b >= 0.0, -0.5 * (b + s), -0.5 * (b - s))
    quadratic = (c2 != 0.0) & (disc > 0.0)
    r_a = jnp.where(c2 == 0.0, linear_root, jnp.where(quadratic, qq / c2, 2.0))
    r_b = jnp.where(quadratic & (qq != 0.0), p0 / qq, 2.0)
    u_lo = jnp.minimum(r_a, r_b)
    u_hi = jnp.maximum(r_a, r_b)
    lo_inside = (0.0 < u_lo) & (u_lo < 1.0)
    g_lo = u_lo * (p0 + u_lo * (0.5 * b + u_lo * c2 / 3.0))
    g_prev = jnp.where(lo_inside, g_lo, 0.0)
    total = jnp.where(lo_inside, 0.0 + jnp.abs(g_lo), 0.0)
    hi_inside = (0.0 < u_hi) & (u_hi < 1.0)
    g_hi = u_hi * (p0 + u_hi * (0.5 * b + u_hi * c2 / 3.0))
    total = jnp.where(hi_inside, total + jnp.abs(g_hi - g_prev), total)
    g_prev = jnp.where(hi_inside, g_hi, g_prev)
    return total + jnp.abs(p0 + 0.5 * b + c2 / 3.0 - g_prev)


def _step_power(a1, a2, a3, a4, a_end, va, h, acc, lift):
    d = 0.5 * h * acc
    va_mid = va + d
    work = jnp.abs(va_mid * (a1 + 2.0 * a2 + 2.0 * a3 + a4 + 6.0 * lift) + d * (a4 - a1)) * (h / 6.0)
    p_start = (a1 + lift) * va
    p_mid = (0.5 * (a2 + a3) + lift) * va_mid
    p_end = (a_end + lift) * (va + h * acc)
    return work, p_start, p_mid, p_end


def _kink_work(p_start, p_mid, p_end, h, work):
    negligible = jnp.maximum(jnp.abs(p_start), jnp.abs(p_end)) < _NEGLIGIBLE_POWER
    return jnp.where(negligible, work, _abs_quadratic_integral(p_start, p_mid, p_end) * h)


def _vertex(p0, pm, p1):
    b = 4.0 * pm - 3.0 * p0 - p1
    c2 = 2.0 * (p0 + p1) - 4.0 * pm
    inside = b * (b + 2.0 * c2) < 0.0
    return jnp.where(inside, jnp.abs(p0 - 0.25 * b * b / jnp.where(inside, c2, 1.0)), 0.0)


def _dip(x0, v0, a0, x1, v1, a1):
    from_start = jnp.where(a0 > 0.0, x0 - v0 * v0 / (2.0 * a0), x0)
    from_end = jnp.where(a1 > 0.0, x1 - v1 * v1 / (2.0 * a1), x1)
    return jnp.where(-v0 <= v1, from_start, from_end)


def _classify(x, v, force, alpha, beta, c, inv_m, limit):
    at_ground = jnp.where((v > 0.0) | ((v == 0.0) & (force > 0.0)), FLIGHT, CONTACT)
    pushed_off = _contact_accel(-limit, 0.0, alpha, beta, c, inv_m, force) > 0.0
    at_stop = jnp.where((v > 0.0) | ((v == 0.0) & pushed_off), CONTACT, STOP)
    return jnp.where(x > 0.0, FLIGHT, jnp.where(x == 0.0, at_ground, jnp.where(x <= -limit, at_stop, CONTACT)))


def _stop_power(a0, rate, lift, va0, acc, length, h, active):
    """simulator._stop_power (J/kg, W/kg) for the lanes where ``active``; (0, 0) elsewhere.

    The Gauss-Legendre pieces of its three sign-keeping stretches run as one loop over a lane's
    pieces, stretch after stretch, summed in the numba kernel's order.
    """
    end_p0 = (a0 + lift) * va0
    undamped_p1 = (a0 + lift) * (va0 + acc * length)
    end_p1 = (a0 * jnp.exp(-rate * length) + lift) * (va0 + acc * length)
    velocity_root = -va0 / jnp.where(acc != 0.0, acc, 1.0)
    s1 = jnp.where((acc != 0.0) & (0.0 < velocity_root) & (velocity_root < length), velocity_root, length)
    force_turns = (lift < 0.0) & (a0 > -lift)
    force_root = jnp.log(jnp.where(force_turns, a0 / -lift, 1.0)) / jnp.where(rate != 0.0, rate, 1.0)
    s2 = jnp.where(force_turns & (0.0 < force_root) & (force_root < length), force_root, length)
    bounds = jnp.stack([jnp.zeros_like(length), jnp.minimum(s1, s2), jnp.maximum(s1, s2), length])
    lengths = bounds[1:] - bounds[:-1]
    damped = active & (rate != 0.0)
    counts = jnp.where(damped & (lengths > 0.0),
                       jnp.maximum(1, jnp.ceil(lengths / h).astype(_I)), 0)
    widths = lengths / jnp.maximum(counts, 1).astype(_F)
    total_count = counts.sum()

    def body(carry):
        index, totals, top = carry
        stretch = jnp.where(index < counts[0], 0, jnp.where(index < counts[0] + counts[1], 1, 2))
        first = jnp.where(stretch == 0, 0, jnp.where(stretch == 1, counts[0], counts[0] + counts[1]))
        width = widths[stretch]
        base = bounds[stretch] + (index - first).astype(_F) * width
        s = 0.0
        for node, weight in ((_GL_U0, _GL_W_OUTER), (0.5, _GL_W_INNER), (_GL_U2, _GL_W_OUTER)):
            u = base + node * width
            p = (a0 * jnp.exp(-rate * u) + lift) * (va0 + acc * u)
            s = s + weight * p
            top = jnp.maximum(top, jnp.abs(p))
        totals = totals.at[stretch].add(s * width)
        return index + 1, totals, top

    _, totals, top = lax.while_loop(lambda carry: carry[0] < total_count, body,
                                    (jnp.zeros((), _I), jnp.zeros(3, _F), jnp.zeros((), _F)))
    damped_work = jnp.abs(totals[0]) + jnp.abs(totals[1]) + jnp.abs(totals[2])
    damped_top = jnp.maximum(jnp.maximum(jnp.abs(end_p0), jnp.abs(end_p1)), top)
    undamped_work = _abs_linear_integral(end_p0, undamped_p1, length)
    undamped_top = jnp.maximum(jnp.abs(end_p0), jnp.abs(undamped_p1))
    work = jnp.where(rate == 0.0, undamped_work, damped_work)
    top = jnp.where(rate == 0.0, undamped_top, damped_top)
    return jnp.where(active, work, 0.0), jnp.where(active, top, 0.0)


# -- the actuator's limit rule (physics.actuator) -------------------------------------------

def _applied_acceleration(position, velocity, command, accel_max, velocity_max, low, high):
    u = jnp.minimum(jnp.maximum(command, -accel_max), accel_max)
    braking_down = (velocity > 0.0) & (position + velocity * velocity / (2.0 * accel_max) >= high - _TOL)
    braking_up = (velocity < 0.0) & (position - velocity * velocity / (2.0 * accel_max) <= low + _TOL)
    held_up = (u > 0.0) & ((velocity >= velocity_max) | ((velocity == 0.0) & (position >= high - _TOL)))
    held_down = (u < 0.0) & ((velocity <= -velocity_max) | ((velocity == 0.0) & (position <= low + _TOL)))
    return jnp.where(braking_down, -accel_max, jnp.where(braking_up, accel_max,
                     jnp.where(held_up | held_down, 0.0, u)))


def _phase(position, velocity, accel, accel_max, velocity_max, low, high, remaining):
    length = remaining
    event = jnp.zeros((), _I)
    rest = (accel != 0.0) & (velocity * accel < 0.0) & (jnp.abs(velocity) < length * jnp.abs(accel))
    length = jnp.where(rest, -velocity / jnp.where(accel != 0.0, accel, 1.0), length)
    event = jnp.where(rest, 2, event)
    safe_accel = jnp.where(accel != 0.0, accel, 1.0)
    up_limit = (accel > 0.0) & (velocity < velocity_max) & (velocity_max - velocity < length * accel)
    down_limit = ~up_limit & (accel < 0.0) & (velocity > -velocity_max) & (velocity + velocity_max < -length * accel)
    length = jnp.where(up_limit, (velocity_max - velocity) / safe_accel,
                       jnp.where(down_limit, (-velocity_max - velocity) / safe_accel, length))
    event = jnp.where(up_limit | down_limit, 1, event)
    direction = jnp.where((velocity > 0.0) | ((velocity == 0.0) & (accel > 0.0)), 1.0, -1.0)
    moving = ~((velocity == 0.0) & (accel == 0.0))
    w = direction * velocity
    a = direction * accel
    end = jnp.where(direction > 0.0, high, -low)
    margin = end - direction * position - w * w / (2.0 * accel_max)
    b = w * (1.0 + a / accel_max)
    q = 0.5 * a * (1.0 + a / accel_max)
    disc = b * b + 4.0 * q * margin
    root = jnp.sqrt(jnp.where(disc >= 0.0, disc, 0.0))
    reaches = moving & (margin > _TOL) & (a > -accel_max) & (disc >= 0.0) & (b + root > 0.0)
    t = 2.0 * margin / jnp.where(reaches, b + root, 1.0)
    envelope = reaches & (t < length)
    return jnp.where(envelope, t, length), jnp.where(envelope, 3, event)


def _advance_actuator(state: EnvState, command, start, period, ph: _Physics):
    """physics.actuator.advance_actuator on the period's segment slots: the last _TAIL segments of
    the periods before (dummies starting at -inf where there are fewer), then the new ones."""
    has_previous = state.n_seg > 0
    carried = jnp.arange(_TAIL) >= _TAIL - state.n_seg
    pad = jnp.zeros(_SLOTS - _TAIL)
    starts = jnp.concatenate([jnp.where(carried, state.tail_starts, -jnp.inf), jnp.full(_SLOTS - _TAIL, -jnp.inf)])
    accels = jnp.concatenate([state.tail_accels, pad])
    vels = jnp.concatenate([state.tail_vels, pad])
    poss = jnp.concatenate([state.tail_poss, pad])
    slots = jnp.arange(_SLOTS)
    n_local = jnp.full((), _TAIL, _I)
    appended = jnp.zeros((), _I)
    position, velocity = state.act_x, state.act_v
    t = jnp.zeros((), _F)
    for _ in range(_MAX_PHASES):
        remaining = period - t
        active = remaining > 0.0
        accel = _applied_acceleration(position, velocity, command, ph.accel_max, ph.velocity_max, ph.low, ph.high)
        last_accel = accels[n_local - 1]
        append = active & (((n_local == _TAIL) & ~has_previous) | (last_accel != accel))
        at = append & (slots == n_local)
        starts = jnp.where(at, start + t, starts)
        accels = jnp.where(at, accel, accels)
        vels = jnp.where(at, velocity, vels)
        poss = jnp.where(at, position, poss)
        n_local = jnp.where(append, n_local + 1, n_local)
        appended = jnp.where(append, appended + 1, appended)
        length, event = _phase(position, velocity, accel, ph.accel_max, ph.velocity_max, ph.low, ph.high,
                               remaining)
        new_position = position + velocity * length + 0.5 * accel * length * length
        new_velocity = velocity + accel * length
        new_velocity = jnp.where(event == 1, jnp.where(new_velocity > 0.0, ph.velocity_max, -ph.velocity_max),
                                 jnp.where(event == 2, 0.0, new_velocity))
        on_envelope = jnp.where(new_velocity > 0.0, ph.high - new_velocity * new_velocity / (2.0 * ph.accel_max),
                                ph.low + new_velocity * new_velocity / (2.0 * ph.accel_max))
        new_position = jnp.where(event == 3, on_envelope, new_position)
        at_end = (new_velocity == 0.0) & (accel != 0.0) & (event == 2)
        new_position = jnp.where(at_end & (new_position >= ph.high - _TOL), ph.high,
                                 jnp.where(at_end & (new_position <= ph.low + _TOL), ph.low, new_position))
        new_position = jnp.minimum(jnp.maximum(new_position, ph.low), ph.high)
        position = jnp.where(active, new_position, position)
        velocity = jnp.where(active, new_velocity, velocity)
        t = jnp.where(active, jnp.where(event != 0, t + length, period), t)
    return (starts, accels, vels, poss, n_local), appended, position, velocity


# -- one period of the rod: simulator.advance_rod as micro-steps ------------------------------

def _merge(carry: dict, where, updates: dict) -> dict:
    """``carry`` with ``updates`` taken in the lanes where ``where`` holds."""
    out = dict(carry)
    for key, value in updates.items():
        out[key] = jnp.where(where, value, carry[key])
    return out


def _advance_rod(state: EnvState, segments, t_stop, k_end, ph: _Physics):
    """simulator.advance_rod from ``state`` to ``t_stop`` (s) over the period's segment slots, the
    samples' sums, max, landings and actuator sums accumulated as they are written. Returns the
    loop's final carry."""
    starts, accels, vels, poss, n_local = segments
    alpha, c, total_mass, beta, limit, dt, gravity = ph.alpha, ph.c, ph.total_mass, ph.beta, ph.limit, ph.dt, \
        ph.gravity
    n_sub = ph.n_sub
    inv_m = 1.0 / total_mass
    h = dt / n_sub.astype(_F)
    zero = jnp.zeros((), _F)

    def begin_segment(cr, where):
        """The outer loop's head for segment cr['j']: stop, or set up the segment (and enter it)."""
        j = cr["j"]
        seg_start = starts[j]
        stop = cr["failed"] | (j >= n_local) | (~cr["entered"] & (seg_start >= t_stop))
        has_next = j + 1 < n_local
        next_start = starts[jnp.minimum(j + 1, _SLOTS - 1)]
        ends = has_next & (next_start < t_stop)
        acc = accels[j]
        force = -ph.mass_ratio * acc - gravity
        entering = ~cr["entered"]
        updates = dict(seg_start=seg_start, ends=ends, te=jnp.where(ends, next_start, t_stop), force=force,
                       acc=acc, lift=acc + gravity,
                       a_known=jnp.where(entering, False, cr["a_known"]),
                       regime=jnp.where(entering, _classify(cr["x"], cr["v"], force, alpha, beta, c, inv_m, limit),
                                        cr["regime"]),
                       entered=jnp.ones((), bool), mode=jnp.full((), _PASS, _I))
        cr = _merge(cr, where & ~stop, updates)
        return _merge(cr, where & stop, dict(mode=jnp.full((), _DONE, _I)))

    def emit(cr, where, k, xs, vs):
        """Sample k (x m, xdot m/s) written: its sums, the max, the landing count, the actuator there."""
        t_k = k.astype(_F) * dt
        ahead = (starts < t_k) & (jnp.arange(_SLOTS) < n_local)
        act_j = jnp.maximum(cr["act_j"], ahead.sum() - 1)
        tau = t_k - starts[act_j]
        tau = jnp.where(tau < 0.0, 0.0, tau)
        x_a = poss[act_j] + vels[act_j] * tau + 0.5 * accels[act_j] * tau * tau
        v_a = vels[act_j] + accels[act_j] * tau
        higher = xs > cr["max_x"]
        return _merge(cr, where, dict(
            sum_x=cr["sum_x"] + xs, sum_v=cr["sum_v"] + vs, sum_xa=cr["sum_xa"] + x_a, sum_va=cr["sum_va"] + v_a,
            max_x=jnp.where(higher, xs, cr["max_x"]), apex=jnp.where(higher, k, cr["apex"]), act_j=act_j,
            landed=cr["landed"] + ((cr["last_x"] > 0.0) & (xs <= 0.0)).astype(_I), last_x=xs, last_v=vs))

    def reclassify(cr, where, x_new, v_new, t_new):
        return _merge(cr, where, dict(
            x=x_new, v=v_new, t=t_new, armed=False, on_index=False, a_known=False,
            regime=_classify(x_new, v_new, cr["force"], alpha, beta, c, inv_m, limit),
            mode=jnp.full((), _PASS, _I)))

    def start_crossing(cr, where, level, h_full, f_hi):
        """simulator._locate_crossing's set-up: the located step at once, or Newton's iterations."""
        f_lo = cr["x"] - level
        exact = f_hi == 0.0
        guess = h_full * f_lo / jnp.where(exact, 1.0, f_lo - f_hi)
        return _merge(cr, where, dict(
            level=level, h_full=h_full, f_lo=f_lo, lo=zero, hi=h_full, tau=guess, tau_final=h_full,
            iteration=jnp.zeros((), _I), mode=jnp.where(exact, _LOCATED, _NEWTON)))

    def body(cr):
        mode = cr["mode"]
        x, v, t = cr["x"], cr["v"], cr["t"]
        force, acc, lift, te = cr["force"], cr["acc"], cr["lift"], cr["te"]
        out = dict(cr)
        # -- the inner loop's head: the segment is over, or one more pass
        at_pass = mode == _PASS
        over = at_pass & ~(t < te)
        passing = at_pass & (t < te)
        passes_left = cr["passes_left"] - 1
        stuck = passing & (passes_left < 0)
        out = _merge(out, passing, dict(passes_left=passes_left))
        out = _merge(out, stuck, dict(failed=True, mode=jnp.full((), _DONE, _I)))
        passing = passing & ~stuck
        regime = cr["regime"]
        contact_pass = passing & (regime == CONTACT)
        va_t = cr["va_seg"] + acc * (t - cr["seg_start"])
        # A contact piece starts: the right-hand limit of the power is a candidate for the peak.
        starting = contact_pass & ~cr["a_known"]
        a_start = _contact_accel(x, v, alpha, beta, c, inv_m, force)
        a_cur = jnp.where(starting, a_start, cr["a_cur"])
        peak = jnp.where(starting, jnp.maximum(cr["peak"], jnp.abs((a_start + lift) * va_t)), cr["peak"])
        out = _merge(out, starting, dict(a_cur=a_cur, peak=peak, a_known=True))
        # The next grid point: counted on from the last, or found from t.
        g_r_next = cr["g_r"] + 1
        g_q_counted = jnp.where(g_r_next == n_sub, cr["g_q"] + 1, cr["g_q"])
        g_r_counted = jnp.where(g_r_next == n_sub, 0, g_r_next)
        i_next = jnp.floor(t / h).astype(_I) + 1

        def grid_time(i):
            return (i // n_sub).astype(_F) * dt + (i % n_sub).astype(_F) * h

        passed = grid_time(i_next) <= t
        stepped_back = i_next
        for _ in range(2):  # t / h rounds past at most one grid point just after t
            back = ~passed & (stepped_back > 0) & (grid_time(stepped_back - 1) > t)
            stepped_back = jnp.where(back, stepped_back - 1, stepped_back)
        i_found = jnp.where(passed, i_next + 1, stepped_back)
        g_q = jnp.where(cr["on_index"], g_q_counted, i_found // n_sub)
        g_r = jnp.where(cr["on_index"], g_r_counted, i_found % n_sub)
        target = g_q.astype(_F) * dt + g_r.astype(_F) * h
        on_grid = jnp.where(target >= te, target == te, True)
        target = jnp.where(target >= te, te, target)
        step = target - t
        out = _merge(out, contact_pass, dict(g_q=g_q, g_r=g_r, target=target, on_grid=on_grid, step=step))
        # -- the micro-step's one RK4 step, of the length its mode needs
        mid = 0.5 * (cr["lo"] + cr["hi"])
        tau_fixed = jnp.where((cr["lo"] < cr["tau"]) & (cr["tau"] < cr["hi"]), cr["tau"], mid)
        h_rk = jnp.where(contact_pass, step,
                         jnp.where(mode == _PLAIN, cr["step"],
                                   jnp.where(mode == _BISECT, mid,
                                             jnp.where(mode == _GRAZE_HI, cr["hi"],
                                                       jnp.where(mode == _GRAZE_LO, cr["lo"],
                                                                 jnp.where(mode == _NEWTON, tau_fixed,
                                                                           cr["tau_final"]))))))
        x1, v1, a_end, a2, a3, a4 = _rk4_carried(x, v, a_cur, h_rk, alpha, beta, c, inv_m, force)
        w, p_start, p_mid, p_end = _step_power(a_cur, a2, a3, a4, a_end, va_t, h_rk, acc, lift)
        w = jnp.where((p_start < 0.0) != (p_end < 0.0), _kink_work(p_start, p_mid, p_end, h_rk, w), w)
        turning = (v < 0.0) & (0.0 <= v1)
        dip = _dip(x, v, a_cur, x1, v1, a_end)
        # -- a contact pass: a grazing contact, a crossing, or a plain step
        grazes = contact_pass & turning & (x1 > -limit) & \
            (jnp.minimum(x, x1) - jnp.maximum(-v, v1) * step <= -limit)
        first_mid = 0.5 * step
        out = _merge(out, grazes, dict(lo=zero, hi=step, iteration=jnp.zeros((), _I), saved_x1=x1,
                                       mode=jnp.where((0.0 < first_mid) & (first_mid < step), _BISECT, _GRAZE_HI)))
        crosses = contact_pass & ~grazes & ((x1 > 0.0) | (x1 <= -limit))
        level = jnp.where(x1 <= -limit, -limit, 0.0)
        out = start_crossing(out, crosses, level, step, x1 - level)
        plain = (contact_pass & ~grazes & ~crosses) | (mode == _PLAIN)
        new_peak = plain & (jnp.abs(p_end) > peak)
        refine = plain & ~new_peak & cr["armed"]
        around = jnp.where(new_peak, jnp.stack([p_start, p_mid, p_end, zero, zero, zero]),
                           jnp.where(refine, cr["around"].at[3].set(p_start).at[4].set(p_mid).at[5].set(p_end),
                                     cr["around"]))
        low = jnp.minimum(cr["low"], x1)
        low = jnp.where(turning, jnp.minimum(low, dip), low)
        step_on_grid = jnp.where(mode == _PLAIN, cr["on_grid"], on_grid)
        out = _merge(out, plain, dict(
            work=cr["work"] + w, peak=jnp.where(new_peak, jnp.abs(p_end), peak), around=around,
            armed=jnp.where(new_peak, True, jnp.where(refine, False, cr["armed"])), low=low, x=x1, v=v1,
            a_cur=a_end, t=jnp.where(mode == _PLAIN, cr["target"], target), on_index=step_on_grid,
            mode=jnp.full((), _PASS, _I)))
        plain_g_q = jnp.where(mode == _PLAIN, cr["g_q"], g_q)
        plain_g_r = jnp.where(mode == _PLAIN, cr["g_r"], g_r)
        sample = plain & step_on_grid & (plain_g_r == 0) & (plain_g_q < k_end) & (plain_g_q >= cr["k_next"])
        out = _merge(out, sample, dict(written=cr["written"] + plain_g_q - cr["k_next"] + 1, k_next=plain_g_q + 1))
        out = emit(out, sample, plain_g_q, x1, v1)
        # -- grazing: bisection on the step length for the velocity's zero, then its two ends
        bisecting = mode == _BISECT
        lo_b = jnp.where(v1 < 0.0, mid, cr["lo"])
        hi_b = jnp.where(v1 < 0.0, cr["hi"], mid)
        next_mid = 0.5 * (lo_b + hi_b)
        count = cr["iteration"] + 1
        bisected = (count >= _BISECTIONS) | ~((lo_b < next_mid) & (next_mid < hi_b))
        out = _merge(out, bisecting, dict(lo=lo_b, hi=hi_b, iteration=count,
                                          mode=jnp.where(bisected, _GRAZE_HI, _BISECT)))
        graze_hi = (mode == _GRAZE_HI) & (x1 <= -limit)
        out = start_crossing(out, graze_hi, -limit, cr["hi"], x1 + limit)
        out = _merge(out, (mode == _GRAZE_HI) & ~graze_hi, dict(mode=jnp.full((), _GRAZE_LO, _I)))
        at_lo = mode == _GRAZE_LO
        graze_lo = at_lo & (x1 <= -limit) & (cr["lo"] > 0.0)
        out = start_crossing(out, graze_lo, -limit, cr["lo"], x1 + limit)
        # No turn at the stop after all: the full step leaves the ground, or is a plain step (redone).
        missed = at_lo & ~graze_lo
        out = start_crossing(out, missed & (cr["saved_x1"] > 0.0), zero, cr["step"], cr["saved_x1"])
        out = _merge(out, missed & ~(cr["saved_x1"] > 0.0), dict(mode=jnp.full((), _PLAIN, _I)))
        # -- Newton on the step length for the crossing (simulator._locate_crossing)
        newton = mode == _NEWTON
        f = x1 - cr["level"]
        hit = f == 0.0
        same_side = (f > 0.0) == (cr["f_lo"] > 0.0)
        lo_n = jnp.where(same_side, tau_fixed, cr["lo"])
        hi_n = jnp.where(same_side, cr["hi"], tau_fixed)
        closed = hi_n - lo_n <= 1e-15 * cr["h_full"]
        tau_next = jnp.where(v1 != 0.0, tau_fixed - f / jnp.where(v1 != 0.0, v1, 1.0), 0.5 * (lo_n + hi_n))
        count = cr["iteration"] + 1
        # A state that repeats repeats to the last iteration: the loop's answer is then hi already.
        repeats = (lo_n == cr["lo"]) & (hi_n == cr["hi"]) & (tau_next == cr["tau"])
        located = hit | closed | (count >= _NEWTON_ITERATIONS) | repeats
        out = _merge(out, newton, dict(lo=lo_n, hi=hi_n, tau=tau_next, iteration=count,
                                       tau_final=jnp.where(hit, tau_fixed, hi_n),
                                       mode=jnp.where(located, _LOCATED, _NEWTON)))
        # -- the located step: to the crossing, the rod put exactly on its level
        at_located = mode == _LOCATED
        low_l = jnp.where((cr["level"] == 0.0) & turning, jnp.minimum(cr["low"], dip), cr["low"])
        out = _merge(out, at_located, dict(work=cr["work"] + w,
                                           peak=jnp.maximum(cr["peak"], jnp.maximum(jnp.abs(p_end),
                                                                                    _vertex(p_start, p_mid, p_end))),
                                           low=jnp.minimum(low_l, cr["level"])))
        out = reclassify(out, at_located, cr["level"], v1, t + cr["tau_final"])
        # -- a flight or stop pass: the piece to its end (an event, the segment's end or the stop)
        flight_pass = passing & (regime == FLIGHT)
        a = force
        disc = v * v - 2.0 * a * x
        root = jnp.sqrt(jnp.where(disc >= 0.0, disc, 0.0))
        falling = jnp.where(v <= 0.0, 2.0 * x / (root - v), (v + root) / -a)
        rising_back = jnp.where((v < 0.0) & (disc >= 0.0), 2.0 * x / (root - v), jnp.inf)
        coasting = jnp.where(v < 0.0, -x / v, jnp.inf)
        flight_tau = jnp.where(a < 0.0, falling, jnp.where(a > 0.0, rising_back, coasting))
        stop_pass = passing & (regime == STOP)
        drive = alpha * limit + beta * limit * limit * limit + total_mass * force
        moving = drive - c * v > 0.0
        v_inf = drive / jnp.where(c > 0.0, c, 1.0)
        damped_tau = jnp.where(v_inf > 0.0, jnp.log1p(-v / v_inf) * total_mass / jnp.where(c > 0.0, c, 1.0),
                               jnp.inf)
        undamped_tau = jnp.where(drive > 0.0, -v * total_mass / drive, jnp.inf)
        stop_tau = jnp.where(moving, jnp.where(c > 0.0, damped_tau, undamped_tau), jnp.inf)
        piece_tau = jnp.where(regime == FLIGHT, flight_tau, stop_tau)
        event = t + piece_tau < te
        out = _merge(out, flight_pass | stop_pass, dict(t_end=jnp.where(event, t + piece_tau, te), event=event,
                                                        mode=jnp.full((), _SAMPLES, _I)))
        # -- a piece's samples, one per micro-step, then its end
        at_samples = mode == _SAMPLES
        t_end = cr["t_end"]
        k_next = cr["k_next"]
        writes = at_samples & (k_next < k_end) & (k_next.astype(_F) * dt <= t_end)
        ts = k_next.astype(_F) * dt - t
        in_flight = regime == FLIGHT
        stop_v = jnp.where(~moving, v, jnp.where(c > 0.0, v_inf + (v - v_inf) * jnp.exp(-c * inv_m * ts),
                                                 v + drive * inv_m * ts))
        xs = jnp.where(in_flight, x + v * ts + 0.5 * a * ts * ts, -limit)
        vs = jnp.where(in_flight, v + a * ts, stop_v)
        out = _merge(out, writes, dict(k_next=k_next + 1, written=cr["written"] + 1))
        out = emit(out, writes, k_next, xs, vs)
        piece_over = at_samples & ~writes
        out = _merge(out, piece_over & ~in_flight, dict(low=-limit))
        runs_on = piece_over & ~cr["event"] & ~cr["ends"]  # under way past the stop: kept from its start
        out = _merge(out, runs_on, dict(mode=jnp.full((), _DONE, _I)))
        finishing = piece_over & ~runs_on
        te_tau = t_end - t
        p0 = (a + lift) * (cr["va_seg"] + acc * (t - cr["seg_start"]))
        p1 = (a + lift) * (cr["va_seg"] + acc * (t_end - cr["seg_start"]))
        flight_end = finishing & in_flight
        out = _merge(out, flight_end, dict(work=cr["work"] + _abs_linear_integral(p0, p1, te_tau),
                                           peak=jnp.maximum(cr["peak"], jnp.maximum(jnp.abs(p0), jnp.abs(p1)))))
        x_flight = jnp.where(cr["event"], 0.0, x + v * te_tau + 0.5 * a * te_tau * te_tau)
        out = reclassify(out, flight_end, x_flight, v + a * te_tau, t_end)
        stop_end = finishing & ~in_flight
        xdd0 = jnp.where(moving, (drive - c * v) * inv_m, 0.0)
        rate = jnp.where(moving, c * inv_m, 0.0)
        w_stop, top = _stop_power(xdd0, rate, lift, va_t, acc, te_tau, h, stop_end)
        out = _merge(out, stop_end, dict(work=cr["work"] + w_stop, peak=jnp.maximum(cr["peak"], top)))
        v_stop = jnp.where(cr["event"], 0.0, jnp.where(moving, jnp.where(
            c > 0.0, v_inf + (v - v_inf) * jnp.exp(-c * inv_m * te_tau), v + drive * inv_m * te_tau), v))
        out = reclassify(out, stop_end, -limit, v_stop, t_end)
        # -- the segment is over: its command work, then the next segment (or the call's end)
        finished = over & (cr["failed"] | ~cr["ends"])
        out = _merge(out, finished, dict(mode=jnp.full((), _DONE, _I)))
        switching = over & ~finished
        j = cr["j"]
        next_start = starts[jnp.minimum(j + 1, _SLOTS - 1)]
        cmd = _abs_linear_integral(acc * cr["va_seg"], acc * (cr["va_seg"] + acc * (te - cr["seg_start"])),
                                   te - cr["seg_start"])
        out = _merge(out, switching, dict(cmd_work=cr["cmd_work"] + cmd,
                                          va_seg=cr["va_seg"] + acc * (next_start - starts[j]), j=j + 1,
                                          entered=False))
        return begin_segment(out, switching)

    carry = dict(
        t=state.t, x=state.x, v=state.v, regime=state.regime, entered=state.entered, va_seg=state.va_seg,
        a_cur=state.a_cur, a_known=state.a_known, on_index=state.on_index, g_q=state.g_q, g_r=state.g_r,
        work=state.work, peak=state.peak, around=state.around, armed=state.armed, low=state.low,
        cmd_work=state.cmd_work, written=state.written, k_next=state.k_next, passes_left=state.passes_left,
        failed=state.failed, j=(_TAIL - 1 - state.rod_back).astype(_I),
        seg_start=zero, ends=jnp.zeros((), bool), te=zero, force=zero, acc=zero, lift=zero,
        t_end=zero, event=jnp.zeros((), bool), target=zero, on_grid=jnp.zeros((), bool), step=zero,
        level=zero, h_full=zero, f_lo=zero, lo=zero, hi=zero, tau=zero, tau_final=zero, saved_x1=zero,
        iteration=jnp.zeros((), _I),
        sum_x=state.sum_x, sum_v=state.sum_v, sum_xa=state.sum_xa, sum_va=state.sum_va, max_x=state.max_x,
        apex=state.apex.astype(_I), act_j=(_TAIL - 1 - state.act_back).astype(_I), landed=jnp.zeros((), _I),
        last_x=state.x_end, last_v=state.v_end, mode=jnp.full((), _PASS, _I))
    carry = begin_segment(carry, ~state.done)
    carry = _merge(carry, state.done, dict(mode=jnp.full((), _DONE, _I)))
    return _packed_while(lambda cr: cr["mode"] != _DONE, body, carry)


def _packed_while(cond, body, carry: dict) -> dict:
    """``lax.while_loop(cond, body, carry)`` with the carry's entries packed into one array per
    dtype. The loop body computes the same values from the same operands (bit for bit); packed,
    XLA's CPU compiler fuses its elementwise work into far fewer kernels than with sixty separate
    loop variables, and a micro-step costs that many kernel launches."""
    keys = list(carry)
    groups: dict[str, list[str]] = {}
    for key in keys:
        groups.setdefault(jnp.asarray(carry[key]).dtype.name, []).append(key)
    shapes = {key: jnp.shape(carry[key]) for key in keys}

    def pack(cr):
        return {dtype: jnp.concatenate([jnp.ravel(jnp.asarray(cr[k], dtype)) for k in names])
                for dtype, names in groups.items()}

    def unpack(packed):
        out = {}
        for dtype, names in groups.items():
            at = 0
            for k in names:
                size = int(np.prod(shapes[k], dtype=np.int64))
                out[k] = packed[dtype][at:at + size].reshape(shapes[k])
                at += size
        return out

    final = lax.while_loop(lambda packed: cond(unpack(packed)), lambda packed: pack(body(unpack(packed))),
                           pack(carry))
    return unpack(final)


# -- outcomes and rewards ---------------------------------------------------------------

def _rod_outcomes(state: EnvState, ph: _Physics):
    """simulator.rod_outcomes: (energy J, peak power W, max compression m, command energy J) so far."""
    work, peak, cmd_work = state.work, state.peak, state.cmd_work
    t, t_end = state.t, state.t_reached
    seg_start, acc, va_seg = state.seg_start, state.seg_accel, state.va_seg
    lift = acc + ph.gravity
    entered = state.entered
    cmd_work = jnp.where(entered, cmd_work + _abs_linear_integral(
        acc * va_seg, acc * (va_seg + acc * (t_end - seg_start)), t_end - seg_start), cmd_work)
    under_way = entered & (t < t_end)
    force = -ph.mass_ratio * acc - ph.gravity
    te_tau = t_end - t
    in_flight = state.regime == FLIGHT
    p0 = (force + lift) * (va_seg + acc * (t - seg_start))
    p1 = (force + lift) * (va_seg + acc * (t_end - seg_start))
    flight = under_way & in_flight
    work = jnp.where(flight, work + _abs_linear_integral(p0, p1, te_tau), work)
    peak = jnp.where(flight, jnp.maximum(peak, jnp.maximum(jnp.abs(p0), jnp.abs(p1))), peak)
    inv_m = 1.0 / ph.total_mass
    drive = ph.alpha * ph.limit + ph.beta * ph.limit * ph.limit * ph.limit + ph.total_mass * force
    moving = drive - ph.c * state.v > 0.0
    xdd0 = jnp.where(moving, (drive - ph.c * state.v) * inv_m, 0.0)
    rate = jnp.where(moving, ph.c * inv_m, 0.0)
    stop = under_way & ~in_flight
    w, top = _stop_power(xdd0, rate, lift, va_seg + acc * (t - seg_start), acc, te_tau,
                         ph.dt / ph.n_sub.astype(_F), stop)
    work = jnp.where(stop, work + w, work)
    peak = jnp.where(stop, jnp.maximum(peak, top), peak)
    ar = state.around
    peak = jnp.maximum(peak, jnp.maximum(_vertex(ar[0], ar[1], ar[2]), _vertex(ar[3], ar[4], ar[5])))
    failed = state.failed
    nan = jnp.nan
    return (jnp.where(failed, nan, ph.actuator_mass * work), jnp.where(failed, nan, ph.actuator_mass * peak),
            jnp.where(failed, nan, 0.0 - jnp.maximum(state.low, -ph.limit)),
            jnp.where(failed, nan, ph.actuator_mass * cmd_work))


def _outcome_row(state: EnvState, ph: _Physics):
    energy, peak, compression, cmd_energy = _rod_outcomes(state, ph)
    row = jnp.stack([state.max_x, jnp.round(state.apex * ph.dt, 12), energy, peak, compression, cmd_energy,
                     state.sum_x, state.sum_v, state.sum_xa, state.sum_va])
    complete = ~state.failed & (state.written == state.period * ph.spp + 1)
    return jnp.where(complete & ~jnp.isnan(row).any(), row, jnp.nan)


def _ballistic_apex(x_end, v_end, gravity):
    flying = (x_end > 0.0) & (v_end > 0.0) & (gravity > 0.0)
    return jnp.where(flying, x_end + v_end * v_end / (2.0 * jnp.where(flying, gravity, 1.0)), x_end)


def _period_reward(state: EnvState, ph: _Physics, row):
    efficiency = jnp.where(row[2] > 0.0, row[0] / jnp.where(row[2] > 0.0, row[2], 1.0), 0.0)
    apex = jnp.maximum(row[0], _ballistic_apex(state.x_end, state.v_end, ph.gravity)) + 0.0
    judged = jnp.where(ph.reward == _core.REWARD_EFFICIENCY, efficiency,
                       jnp.where(ph.reward == _core.REWARD_APEX, apex, row[0] + 0.0))
    return jnp.where(ph.reward == _core.REWARD_STEP_HEIGHT, state.x_end, jnp.where(state.done, judged, 0.0))


# -- the env functions ------------------------------------------------------------------

def reset(params, actuator_start, steps) -> EnvState:
    """The episode's start (physics.rollout.start_episode with commands): the rod at the params' x0 (m)
    and v0 (m/s), the actuator at rest at ``actuator_start`` (m), a horizon of ``steps`` periods."""
    ph = _Physics.of(params)
    steps = jnp.asarray(steps, _I)
    x0 = jnp.asarray(params, _F)[_core.P_X0]
    v0 = jnp.asarray(params, _F)[_core.P_V0]
    zero = jnp.zeros((), _F)
    no = jnp.zeros((), bool)
    n_samples = steps * ph.spp + 1
    return EnvState(
        t=zero, x=x0, v=v0, t_reached=zero, regime=jnp.zeros((), _I), entered=no, seg_start=zero, seg_accel=zero,
        va_seg=zero, a_cur=zero, a_known=no, on_index=no, g_q=jnp.zeros((), _I), g_r=jnp.zeros((), _I),
        work=zero, peak=zero, around=jnp.zeros(6, _F), armed=no, low=jnp.minimum(0.0, x0), cmd_work=zero,
        written=jnp.ones((), _I), k_next=jnp.ones((), _I),
        passes_left=4 * (n_samples - 1) * ph.n_sub + 100_000, failed=no,
        act_x=jnp.asarray(actuator_start, _F), act_v=zero, n_seg=jnp.zeros((), _I), tail_starts=jnp.zeros(_TAIL),
        tail_accels=jnp.zeros(_TAIL), tail_vels=jnp.zeros(_TAIL), tail_poss=jnp.zeros(_TAIL),
        rod_back=jnp.full((), -1, _I), act_back=jnp.full((), -1, _I), period=jnp.zeros((), _I), steps=steps,
        landings=jnp.zeros((), _I), episode_return=zero, done=steps <= 0, max_x=jnp.asarray(-jnp.inf, _F),
        apex=jnp.zeros((), _I), sum_x=zero, sum_v=zero, sum_xa=zero, sum_va=zero, x_end=x0, v_end=v0)


def step(state: EnvState, params, command):
    """One control period (physics.rollout.advance_period): ``command`` (m/s^2) through the limit
    rule, the rod to the period's end. Returns (state, reward in the reward's unit, done); a state
    already done is returned as it is, with reward 0. A failed simulation gives reward NaN and done."""
    ph = _Physics.of(params)
    command = jnp.asarray(command, _F)
    k = state.period
    base = k * ph.spp
    start = base.astype(_F) * ph.dt
    stop = (base + ph.spp).astype(_F) * ph.dt
    segments, appended, act_x, act_v = _advance_actuator(state, command, start, stop - start, ph)
    starts, accels, vels, poss, n_local = segments
    # The episode's first sample (the rod's start) counts once, with the actuator there.
    first = k == 0
    x_a0 = poss[_TAIL] + vels[_TAIL] * 0.0 + 0.5 * accels[_TAIL] * 0.0 * 0.0
    v_a0 = vels[_TAIL] + accels[_TAIL] * 0.0
    state = state._replace(
        sum_x=jnp.where(first, state.sum_x + state.x_end, state.sum_x),
        sum_v=jnp.where(first, state.sum_v + state.v_end, state.sum_v),
        sum_xa=jnp.where(first, state.sum_xa + x_a0, state.sum_xa),
        sum_va=jnp.where(first, state.sum_va + v_a0, state.sum_va),
        max_x=jnp.where(first & (state.x_end > state.max_x), state.x_end, state.max_x))
    cr = _advance_rod(state, segments, stop, base + ph.spp + 1, ph)
    tail = n_local - _TAIL + jnp.arange(_TAIL)
    advanced = state._replace(
        t=cr["t"], x=cr["x"], v=cr["v"], t_reached=stop, regime=cr["regime"], entered=cr["entered"],
        seg_start=jnp.where(cr["entered"], starts[cr["j"]], state.seg_start),
        seg_accel=jnp.where(cr["entered"], accels[cr["j"]], state.seg_accel),
        va_seg=cr["va_seg"], a_cur=cr["a_cur"], a_known=cr["a_known"], on_index=cr["on_index"], g_q=cr["g_q"],
        g_r=cr["g_r"], work=cr["work"], peak=cr["peak"], around=cr["around"], armed=cr["armed"], low=cr["low"],
        cmd_work=cr["cmd_work"], written=cr["written"], k_next=cr["k_next"], passes_left=cr["passes_left"],
        failed=cr["failed"], act_x=act_x, act_v=act_v, n_seg=state.n_seg + appended,
        tail_starts=starts[tail], tail_accels=accels[tail], tail_vels=vels[tail], tail_poss=poss[tail],
        rod_back=appended + _TAIL - 1 - cr["j"], act_back=appended + _TAIL - 1 - cr["act_j"], period=k + 1)
    failed = advanced.failed | (advanced.written != base + ph.spp + 1)
    landings = state.landings + cr["landed"]
    ended = (k + 1 >= state.steps) | ((ph.landings > 0) & (landings >= ph.landings))
    advanced = advanced._replace(
        sum_x=cr["sum_x"], sum_v=cr["sum_v"], sum_xa=cr["sum_xa"], sum_va=cr["sum_va"], max_x=cr["max_x"],
        apex=cr["apex"], landings=landings, x_end=cr["last_x"], v_end=cr["last_v"], done=ended | failed,
        failed=failed)
    row = _outcome_row(advanced, ph)
    reward = jnp.where(failed, jnp.nan, _period_reward(advanced, ph, row))
    advanced = advanced._replace(episode_return=jnp.where(failed, jnp.nan, state.episode_return + reward))
    # An episode already over stays as it was (an env stepped past its end, or a vmapped batch's lane).
    advanced = jax.tree_util.tree_map(lambda new, old: jnp.where(state.done, old, new), advanced, state)
    return advanced, jnp.where(state.done, 0.0, reward), advanced.done


def outcomes(state: EnvState, params) -> jax.Array:
    """The episode's outcomes so far (physics.outcomes.NAMES' order and units; physics.rollout.outcome_row):
    NaN for a failed simulation."""
    return _outcome_row(state, _Physics.of(params))


def with_rod_design(params, rod, model, *, min_substeps: int, static_start: bool):
    """The rollout parameter array ``params`` (physics.rollout.model_params of ``model``, a
    ModelParams) on another rod design ``rod`` (ROD_DESIGN's values: N/m and the damping ratio;
    traced or not), computed as the host computes them: the spring constant, the damping
    coefficient (Design.damping_coefficient), the contact sub-steps (physics.stepping.substeps, at
    least ``min_substeps``) and, with ``static_start``, the rod's start on its static compression
    (ModelParams.static_compression, the stop capping it). Bit for bit the host's array (tested)."""
    spring_k, zeta = rod
    m = float(model.total_mass)
    limit = float(model.compression_limit)
    damping = 2.0 * zeta * jnp.sqrt(spring_k * m)
    stiffness = spring_k + 3.0 * float(model.spring_cubic) * limit * limit
    rate = jnp.sqrt(stiffness / m) + damping / m
    n_sub = jnp.maximum(min_substeps, jnp.ceil(float(model.sample_interval) * rate / _STEP_RATE))
    params = jnp.asarray(params).at[_core.P_ALPHA].set(spring_k).at[_core.P_C].set(damping)
    params = params.at[_core.P_N_SUB].set(n_sub)
    if static_start:
        safe = jnp.where(spring_k == 0.0, 1.0, spring_k)
        static = jnp.where(spring_k == 0.0, 0.0, -m * float(model.gravity) / safe)
        params = params.at[_core.P_X0].set(jnp.maximum(static, -limit))
    return params


def run_episode(params, commands, actuator_start):
    """A whole command sequence (m/s^2, one per period; its length the horizon) from the actuator
    at rest at ``actuator_start`` (m): (the return in the reward's unit, the outcomes, NAMES'
    order), as physics.rollout.run_episode / rollout_batch give them. An episode ended by its
    landings ignores the commands after its end."""
    commands = jnp.asarray(commands, _F)
    state = reset(params, actuator_start, commands.shape[0])

    def period(state, command):
        state, reward, _ = step(state, params, command)
        return state, reward

    state, _ = lax.scan(period, state, commands)
    return state.episode_return, outcomes(state, params)


#: The outcomes' names, in the order of :func:`outcomes`' vector.
OUTCOME_NAMES = NAMES
