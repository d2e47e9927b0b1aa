"""Event-aware simulator of the pogo stick (paper eq. 1-2 with the original's stop semantics, docs/study.md).

The rod's motion has three regimes, and only one of them needs numerical
integration:

* flight (x > 0): the spring and damper carry no force, so the rod's
  acceleration ``F = -(m_a/m_t) xddot_a - g`` is constant between command
  switches and the motion is an exact parabola;
* stop (x = -L, the compression limit): dx/dt = max(v, 0) = 0 and
  dv/dt = max(a, 0) with a linear in v, so v follows an exact exponential;
* contact (-L < x <= 0): the Duffing-type equation
  ``m_t a = -(alpha x + beta x^3 + c v) + m_t F`` is integrated with classical
  RK4 on a fixed grid that contains every 1 ms sample time.

The command's switching instants end segments exactly, and the transitions
between regimes (x = 0, x = -L, v = 0 at the stop) are located as events, so
no step ever straddles a discontinuity of the right-hand side. That is what
makes the result converge at the method's full order (tests compare it with
scipy's ``solve_ivp`` at rtol 1e-12).

Every simulation also yields the named outcomes of physics.outcomes (energy,
peak power, compression, ...). They are accumulated alongside the rod's
motion without touching it: the rod's samples, heights and sums are bit for
bit what the height-only kernel gave (commit 3068399, release 0.4.1; the
benchmark and tests/test_outcomes.py compare with it). The
actuator force on its mass is ``F_a = m_a (xddot + xddot_a + g)`` and its
power ``P = F_a xdot_a``; per regime:

* flight: F_a = m_a (m_l / m_t) xddot_a is constant per segment and xdot_a
  linear, so |P| integrates in closed form (split where P changes sign);
* contact: the energy is one more RK4 state, E' = |P|, evaluated from the
  accepted step's own stages (a step in which P changes sign integrates a
  quadratic through the step's power instead, so the kink costs no order);
* stop: xddot = max(a, 0) decays as an exact exponential, and |P| is
  integrated by Gauss-Legendre on pieces no longer than the contact step,
  split where F_a or xdot_a changes sign.

Designs with commands of their own (a space that sets command keys) are one
kernel call too: a compiled copy of JumpCommand.build (the same bits) makes
every design's command, passed to the kernel as ragged segments. The threads
of a batch take its designs one at a time, so a thread that another process
starves of CPU holds nobody up.

The kernels are compiled with numba and cached on disk, so only the very first
call after installation pays for compilation.
"""

from __future__ import annotations

import importlib.util
import math
import os
import sys
import threading
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from functools import cached_property
from pathlib import Path

import numpy as np

from pogo_cli.physics import command as command_module
from pogo_cli.physics import jit, stepping
from pogo_cli.physics.command import CommandParams, JumpCommand
from pogo_cli.physics.outcomes import NAMES, Outcomes
from pogo_cli.physics.params import Design, ModelParams
from pogo_cli.physics.stepping import DEFAULT_SUBSTEPS


def _load_numba_arraymath_without_scipy() -> None:
    """Import numba.np.arraymath without its BLAS probe importing scipy.linalg (0.2-0.3 s).

    numba's CPU target imports arraymath before the first kernel runs, even
    one loaded from the cache, and arraymath's import-time ``_check_blas()``
    imports scipy.linalg only to set ``_HAVE_BLAS``. pogo's kernels use no
    BLAS (no np.dot, no linalg in nopython code), so the probe is refused
    scipy here (on this thread, for this one import), and the flag is then
    set from whether scipy's cython_blas module is installed: what the probe
    would have found. The flag is read only when np.convolve / np.correlate
    are compiled; np.dot and numba's linalg check for BLAS themselves when
    compiled, so other numba code behaves as before.
    """
    if "numba.np.arraymath" in sys.modules or "scipy.linalg" in sys.modules:
        return  # loaded already, or the probe costs nothing
    thread = threading.get_ident()
    refused = {"scipy", "scipy.linalg", "scipy.linalg.cython_blas"}

    class _RefuseScipy:
        def find_spec(self, name, path=None, target=None):
            if name in refused and threading.get_ident() == thread:
                raise ModuleNotFoundError(f"{name}: not imported while numba loads (pogo)", name=name)
            return None

    finder = _RefuseScipy()
    sys.meta_path.insert(0, finder)
    try:
        # numba only here, before the first kernel compiles: the Python tier never imports it (physics.jit).
        from numba.np import arraymath
    except ImportError:  # a numba that needs scipy elsewhere on import: let it have it
        arraymath = None
    finally:
        sys.meta_path.remove(finder)
    if arraymath is None or not hasattr(arraymath, "_HAVE_BLAS"):
        # numba only before the first kernel compiles, as above.
        from numba.np import arraymath  # noqa: F401  (as numba would have, scipy and all)
        return
    spec = importlib.util.find_spec("scipy")  # finds the package without importing it
    locations = (spec.submodule_search_locations or []) if spec is not None else []
    arraymath._HAVE_BLAS = any(any((Path(p) / "linalg").glob("cython_blas.*")) for p in locations)


jit.before_compile(_load_numba_arraymath_without_scipy)

#: ``range`` while the kernels run as Python; numba.prange once compiled.
prange = range
jit.compiled_name(globals(), "prange", lambda: __import__("numba").prange)

FLIGHT = 0
CONTACT = 1
STOP = 2

#: Batches of at most this many designs run on the calling thread: waking the
#: other threads costs about a design's simulation when the CPUs are free, and
#: far more when other processes keep them busy.
SERIAL_BATCH = 2

#: The contact step rule (physics.stepping), compiled for the batch kernel.
_substeps = stepping.substeps
jit.compiled_name(globals(), "_substeps",
                  lambda: __import__("numba").njit(cache=True)(stepping.substeps))


class SimulationError(RuntimeError):
    """A design whose simulation did not complete (an event loop that made no progress)."""


@jit.kernel(cache=True, inline="always")
def _contact_accel(x, v, alpha, beta, c, inv_m, force):
    return -(alpha * x + beta * x * x * x + c * v) * inv_m + force


@jit.kernel(cache=True, inline="always")
def _rk4(x, v, h, alpha, beta, c, inv_m, force):
    a1 = _contact_accel(x, v, alpha, beta, c, inv_m, force)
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
    return x_new, v_new


@jit.kernel(cache=True)
def _locate_crossing(x0, v0, h_full, level, alpha, beta, c, inv_m, force):
    """Step length in (0, h_full] at which the RK4 step from (x0, v0) reaches x = level.

    Safeguarded Newton on the step length, using the step's own end velocity
    as dx/dh; the bracket keeps it from leaving the interval.
    """
    lo = 0.0
    hi = h_full
    f_lo = x0 - level
    # Linear guess from the two ends.
    x_hi, _ = _rk4(x0, v0, h_full, alpha, beta, c, inv_m, force)
    f_hi = x_hi - level
    if f_hi == 0.0:
        return h_full
    tau = h_full * f_lo / (f_lo - f_hi)
    for _ in range(60):
        if not (lo < tau < hi):
            tau = 0.5 * (lo + hi)
        x1, v1 = _rk4(x0, v0, tau, alpha, beta, c, inv_m, force)
        f = x1 - level
        if f == 0.0:
            return tau
        if (f > 0.0) == (f_lo > 0.0):
            lo = tau
        else:
            hi = tau
        if hi - lo <= 1e-15 * h_full:
            break
        tau = tau - f / v1 if v1 != 0.0 else 0.5 * (lo + hi)
    # hi is on the crossed side, so the located state never lands short of the event.
    return hi


@jit.kernel(cache=True)
def _grazing_step(x0, v0, h_full, limit, alpha, beta, c, inv_m, force):
    """Step length (s) at which the RK4 step from (x0, v0 < 0) turns at or below the stop; 0 if it does not.

    Called for a step whose ends are both above x = -limit while the rod turns
    inside it (v0 < 0 <= v at h_full). The turning point is where the step's
    velocity crosses zero (bisection on the step length: v rises through the
    step, as the contact acceleration there is positive); if the height there
    is at or below -limit, the returned length brackets the crossing of the
    stop, [0, length], for :func:`_locate_crossing`.
    """
    lo = 0.0
    hi = h_full
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if not (lo < mid < hi):
            break
        _, v_mid = _rk4(x0, v0, mid, alpha, beta, c, inv_m, force)
        if v_mid < 0.0:
            lo = mid
        else:
            hi = mid
    # The lowest point lies in [lo, hi], a few ulps wide: the lower of its two ends.
    x_lo, _ = _rk4(x0, v0, lo, alpha, beta, c, inv_m, force)
    x_hi, _ = _rk4(x0, v0, hi, alpha, beta, c, inv_m, force)
    if x_hi <= -limit:
        return hi
    if x_lo <= -limit and lo > 0.0:
        return lo
    return 0.0


@jit.kernel(cache=True, inline="always")
def _classify(x, v, force, alpha, beta, c, inv_m, limit):
    if x > 0.0:
        return FLIGHT
    if x == 0.0:
        # Spring and damper forces are both zero at x = 0, v = 0: the rod leaves
        # the ground exactly when the free acceleration points up.
        if v > 0.0 or (v == 0.0 and force > 0.0):
            return FLIGHT
        return CONTACT
    if x <= -limit:
        if v > 0.0:
            return CONTACT
        if v == 0.0 and _contact_accel(-limit, 0.0, alpha, beta, c, inv_m, force) > 0.0:
            return CONTACT
        return STOP
    return CONTACT


@jit.kernel(cache=True, inline="always")
def _abs_linear_integral(p0, p1, length):
    """Integral of |p| over ``length`` where p runs linearly from p0 to p1 (exact)."""
    if p0 * p1 >= 0.0:
        return 0.5 * length * abs(p0 + p1)
    # One sign change inside: two triangles.
    return 0.5 * length * (p0 * p0 + p1 * p1) / (abs(p0) + abs(p1))


@jit.kernel(cache=True)
def _abs_quadratic_integral(p0, pm, p1):
    """Integral over u in [0, 1] of |q(u)|, q the quadratic with q(0), q(1/2), q(1) = p0, pm, p1.

    Exact for the quadratic: it splits at q's roots inside (0, 1). Used only on
    the few contact steps in which the power changes sign, where RK4's own
    weights would integrate a kink and lose their order.
    """
    b = 4.0 * pm - 3.0 * p0 - p1
    c2 = 2.0 * (p0 + p1) - 4.0 * pm
    r_a = 2.0  # 2.0: no root in (0, 1)
    r_b = 2.0
    if c2 == 0.0:
        if b != 0.0:
            r_a = -p0 / b
    else:
        disc = b * b - 4.0 * c2 * p0
        if disc > 0.0:
            # The cancellation-free pair of roots.
            s = np.sqrt(disc)
            qq = -0.5 * (b + s) if b >= 0.0 else -0.5 * (b - s)
            r_a = qq / c2
            if qq != 0.0:
                r_b = p0 / qq
    u_lo = min(r_a, r_b)
    u_hi = max(r_a, r_b)
    total = 0.0
    g_prev = 0.0
    if 0.0 < u_lo < 1.0:
        g_prev = u_lo * (p0 + u_lo * (0.5 * b + u_lo * c2 / 3.0))
        total += abs(g_prev)
    if 0.0 < u_hi < 1.0:
        g = u_hi * (p0 + u_hi * (0.5 * b + u_hi * c2 / 3.0))
        total += abs(g - g_prev)
        g_prev = g
    return total + abs(p0 + 0.5 * b + c2 / 3.0 - g_prev)


@jit.kernel(cache=True, inline="always")
def _rk4_carried(x, v, a1, h, alpha, beta, c, inv_m, force):
    """The RK4 step of ``_rk4`` (same arithmetic, so the same bits) with a1 given.

    ``a1`` is the acceleration at (x, v), carried from the previous step's end,
    so an accepted step still costs four evaluations. Returns the new state,
    the acceleration there and the stage accelerations a2, a3, a4 (m/s^2).
    """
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


@jit.kernel(cache=True, inline="always")
def _step_power(a1, a2, a3, a4, a_end, va, h, acc, lift):
    """The actuator's power over one RK4 step, per kg of actuator.

    E' = |P| is one more RK4 state whose stages are the rod's: with P_i =
    (a_i + lift) xdot_a(t_i), the step's integral is |sum w_i P_i| h / 6 while
    P keeps its sign. xdot_a is linear (va at the start, slope acc), which
    folds the weighted sum into the rod's own sum a1 + 2 a2 + 2 a3 + a4.
    Returns that integral (J/kg) and P at the start, middle and end (W/kg);
    (a2 + a3) / 2 is the midpoint acceleration to O(h^3).
    """
    d = 0.5 * h * acc
    va_mid = va + d
    work = abs(va_mid * (a1 + 2.0 * a2 + 2.0 * a3 + a4 + 6.0 * lift) + d * (a4 - a1)) * (h / 6.0)
    p_start = (a1 + lift) * va
    p_mid = (0.5 * (a2 + a3) + lift) * va_mid
    p_end = (a_end + lift) * (va + h * acc)
    return work, p_start, p_mid, p_end


#: Below this power (W/kg) a sign change is not worth integrating exactly: the
#: error left is at most this times the step (1e-13 J/kg at the paper's 0.1 ms).
#: It keeps the round-off residue of xdot_a after a move (~1e-16 m/s, so ~1e-14
#: W/kg) off the exact path.
_NEGLIGIBLE_POWER = 1e-9


@jit.kernel(cache=True)
def _kink_work(p_start, p_mid, p_end, h, work):
    """Integral (J/kg) of |P| over a step of ``h`` s in which P changes sign.

    RK4's weights would integrate the kink in |P| with an O(h^2) error; the
    quadratic through the step's power is exact to O(h^4) there. ``work`` is
    the RK4 value, kept when the power is negligible.
    """
    if max(abs(p_start), abs(p_end)) < _NEGLIGIBLE_POWER:
        return work
    return _abs_quadratic_integral(p_start, p_mid, p_end) * h


@jit.kernel(cache=True, inline="always")
def _vertex(p0, pm, p1):
    """Largest |q| inside (0, 1), q the quadratic through (0, p0), (1/2, pm), (1, p1); 0 if none."""
    b = 4.0 * pm - 3.0 * p0 - p1
    c2 = 2.0 * (p0 + p1) - 4.0 * pm
    # q' = b + 2 c2 u changes sign inside exactly when q has an extremum there.
    if b * (b + 2.0 * c2) < 0.0:
        return abs(p0 - 0.25 * b * b / c2)
    return 0.0


@jit.kernel(cache=True, inline="always")
def _dip(x0, v0, a0, x1, v1, a1):
    """Lowest x (m) of a step in which v turns from negative to non-negative.

    Taylor from the end with the smaller |v|: the minimum is within |v| / a of
    it, and the jerk there is small (v ~ 0), so the error is O(h^3 * c a / m).
    """
    if -v0 <= v1:
        return x0 - v0 * v0 / (2.0 * a0) if a0 > 0.0 else x0
    return x1 - v1 * v1 / (2.0 * a1) if a1 > 0.0 else x1


# Gauss-Legendre, 3 points on [0, 1]: exact to degree 5.
_GL_U0 = 0.5 - 0.5 * np.sqrt(0.6)
_GL_U2 = 0.5 + 0.5 * np.sqrt(0.6)
_GL_W_OUTER = 5.0 / 18.0
_GL_W_INNER = 8.0 / 18.0


@jit.kernel(cache=True)
def _stop_power_piece(u0, u1, a0, rate, lift, va0, acc, h):
    """Integral (J/kg) and largest node value (W/kg) of P/m_a = (a0 e^(-rate u) + lift)(va0 + acc u).

    Over [u0, u1] (s), on which P keeps its sign, by 3-point Gauss-Legendre on
    pieces no longer than ``h``.
    """
    length = u1 - u0
    if length <= 0.0:
        return 0.0, 0.0
    n = max(1, int(np.ceil(length / h)))
    width = length / n
    total = 0.0
    top = 0.0
    for i in range(n):
        base = u0 + i * width
        s = 0.0
        for node, weight in ((_GL_U0, _GL_W_OUTER), (0.5, _GL_W_INNER), (_GL_U2, _GL_W_OUTER)):
            u = base + node * width
            p = (a0 * math.exp(-rate * u) + lift) * (va0 + acc * u)
            s += weight * p
            top = max(top, abs(p))
        total += s * width
    return abs(total), top


@jit.kernel(cache=True)
def _stop_power(a0, rate, lift, va0, acc, length, h):
    """Integral (J/kg) and max (W/kg) of |P|/m_a over ``length`` s at the stop.

    There xddot = a0 e^(-rate u) (m/s^2; rate = c / m_t in 1/s, 0 for an
    undamped or resting rod), so F_a / m_a = xddot + lift and P / m_a =
    (xddot + lift) (va0 + acc u). Pieces are split where either factor changes sign.
    """
    end_p0 = (a0 + lift) * va0
    if rate == 0.0:
        # F_a is constant: P is linear in u.
        end_p1 = (a0 + lift) * (va0 + acc * length)
        return _abs_linear_integral(end_p0, end_p1, length), max(abs(end_p0), abs(end_p1))
    end_p1 = (a0 * math.exp(-rate * length) + lift) * (va0 + acc * length)
    s1 = length
    s2 = length
    if acc != 0.0:
        root = -va0 / acc
        if 0.0 < root < length:
            s1 = root
    if lift < 0.0 and a0 > -lift:
        root = math.log(a0 / -lift) / rate
        if 0.0 < root < length:
            s2 = root
    lo = min(s1, s2)
    hi = max(s1, s2)
    w1, t1 = _stop_power_piece(0.0, lo, a0, rate, lift, va0, acc, h)
    w2, t2 = _stop_power_piece(lo, hi, a0, rate, lift, va0, acc, h)
    w3, t3 = _stop_power_piece(hi, length, a0, rate, lift, va0, acc, h)
    top = max(max(abs(end_p0), abs(end_p1)), max(t1, max(t2, t3)))
    return w1 + w2 + w3, top


@jit.kernel(cache=True)
def simulate_rod_outcomes(alpha, c, total_mass, mass_ratio, actuator_mass, gravity, beta, limit,
                          seg_starts, seg_accels, dt, n_sub, out_x, out_v):
    """Fill ``out_x`` (m) and ``out_v`` (m/s) with the rod's state at t = k dt; return outcomes.

    Arguments as :func:`simulate_rod`, plus ``actuator_mass`` (m_a, kg; the
    caller's mass_ratio is m_a / m_t). Returns (written, energy in J, peak
    power in W, max compression in m, command energy in J): ``written`` is the
    number of samples written (len(out_x) on success; fewer if the event loop
    stopped making progress, which callers treat as failure, the rest then
    meaningless). See the module docstring for how each outcome is integrated.
    The rod starts at rest at x = 0 (:func:`simulate_rod_outcomes_from` takes any start).
    """
    return simulate_rod_outcomes_from(0.0, 0.0, alpha, c, total_mass, mass_ratio, actuator_mass,
                                      gravity, beta, limit, seg_starts, seg_accels, dt, n_sub,
                                      out_x, out_v)


# -- the resumable step ---------------------------------------------------
#
# The rod's simulation is a state carried between calls: :func:`advance_rod`
# takes it to a stop time, writing the samples it passes, and can be called
# again for the next stretch (a controller's next period); :func:`rod_outcomes`
# reads the outcomes so far off it without changing it. A design's simulation
# is one call with the stop at its last sample (:func:`simulate_rod_outcomes_from`).
#
# Stopping never changes the result: a flight or stop piece that is still under
# way at the stop time is left under way (its start is kept, the samples up to
# the stop are written from it, and its energy is added when it ends, or by
# rod_outcomes up to the stop), so the closed forms are always evaluated from the
# piece's own start; contact steps land on the stop time anyway (it is a sample
# time, a point of the contact grid), and the segment's command work is added
# when the segment ends. A run stopped and resumed any number of times gives
# the bits of one call to the last stop (tests/test_rollout_core.py).
#
# The state is one float64 array (integers and flags stored exactly as floats),
# so it can be copied, carried by an env, stacked for a batch of envs and ported
# to array libraries as it is.

#: s: start of the flight or stop piece under way, else the time reached.
ROD_T = 0
#: m, m/s: the rod's height and velocity at ROD_T.
ROD_X = 1
ROD_V = 2
#: s: the stop time of the last call; samples are written up to it.
ROD_T_REACHED = 3
#: FLIGHT, CONTACT or STOP: the regime of the piece at ROD_T.
ROD_REGIME = 4
#: Index (into the caller's segment arrays) of the segment under way, and 1 once it has begun.
ROD_SEG = 5
ROD_ENTERED = 6
#: That segment's start (s), acceleration (m/s^2) and xdot_a at its start (m/s).
ROD_SEG_START = 7
ROD_SEG_ACCEL = 8
ROD_VA_SEG = 9
#: Contact acceleration at (x, v) (m/s^2), valid while ROD_A_KNOWN is 1.
ROD_A_CUR = 10
ROD_A_KNOWN = 11
#: 1 while ROD_T is contact-grid point (ROD_G_Q samples + ROD_G_R steps).
ROD_ON_INDEX = 12
ROD_G_Q = 13
ROD_G_R = 14
#: Outcome accumulators per kg of actuator (m_a applied by rod_outcomes): integral of |P| / m_a
#: over the finished pieces (J/kg), max |P| / m_a (W/kg).
ROD_WORK = 15
ROD_PEAK = 16
#: 6 entries: P / m_a (W/kg) at the start, middle and end of the contact step that set the peak,
#: then of the step after it (zeros: none); ROD_ARMED is 1 while the step after is awaited.
ROD_AROUND = 17
ROD_ARMED = 23
#: m: min x so far.
ROD_LOW = 24
#: J/kg: integral of |xddot_a xdot_a| over the finished segments.
ROD_CMD_WORK = 25
#: Samples written (from sample 0), and the index of the next one.
ROD_WRITTEN = 26
ROD_K_NEXT = 27
#: Loop passes left before the run counts as stuck; 1 once it has (ROD_FAILED).
ROD_PASSES_LEFT = 28
ROD_FAILED = 29
#: Length of the rod state.
ROD_STATE_SIZE = 30


@jit.kernel(cache=True)
def start_rod(state, x0, v0, n_samples, n_sub):
    """Put ``state`` (ROD_STATE_SIZE floats) at the start of a run: the rod at x0 (m, -limit <= x0)
    and v0 (m/s) at t = 0, the actuator at rest, sample 0 counted as written (the caller writes
    it), and a budget of loop passes for ``n_samples`` samples of ``n_sub`` contact steps."""
    state[:] = 0.0
    state[ROD_X] = x0
    state[ROD_V] = v0
    # The max compression counts the start: a rod that starts compressed has at least -x0.
    state[ROD_LOW] = min(0.0, x0)
    state[ROD_WRITTEN] = 1
    state[ROD_K_NEXT] = 1
    # Every loop pass advances to a grid point, a command switch, an event or a stop;
    # a bounded number of passes keeps a pathological design from running on.
    state[ROD_PASSES_LEFT] = 4 * (n_samples - 1) * n_sub + 100_000


@jit.kernel(cache=True)
def advance_rod(state, t_stop, alpha, c, total_mass, mass_ratio, gravity, beta, limit, seg_starts,
                seg_accels, n_seg, dt, n_sub, out_x, out_v, base):
    """Advance the rod state ``state`` (:func:`start_rod`) to ``t_stop`` (s, a sample time).

    alpha in N/m, c in N s/m, total_mass in kg, mass_ratio m_a / m_t, gravity in m/s^2, beta in
    N/m^3, limit (the compression limit) in m, dt (the sample interval) in s, n_sub contact steps
    per sample. The actuator's acceleration is piecewise constant: the first ``n_seg`` segments
    of ``seg_starts`` (s) and ``seg_accels`` (m/s^2); a later call may be given more of them, as
    long as the ones already passed stay. Sample k (t = k dt) is written to ``out_x[k - base]``
    (m) and ``out_v[k - base]`` (m/s): the window must hold every sample after the last stop up
    to ``t_stop``. Returns False once the run has failed (the event loop stopped making progress;
    ``state[ROD_WRITTEN]`` then counts the samples written, and the rest is meaningless).
    """
    inv_m = 1.0 / total_mass
    h = dt / n_sub
    k_end = base + out_x.shape[0]
    t = float(state[ROD_T])
    x = float(state[ROD_X])
    v = float(state[ROD_V])
    regime = int(state[ROD_REGIME])
    j = int(state[ROD_SEG])
    entered = bool(state[ROD_ENTERED] != 0.0)
    va_seg = float(state[ROD_VA_SEG])
    a_cur = float(state[ROD_A_CUR])
    a_known = bool(state[ROD_A_KNOWN] != 0.0)
    on_index = bool(state[ROD_ON_INDEX] != 0.0)
    g_q = int(state[ROD_G_Q])
    g_r = int(state[ROD_G_R])
    work = float(state[ROD_WORK])
    peak = float(state[ROD_PEAK])
    around = state[ROD_AROUND:ROD_AROUND + 6]  # a view: written in place
    armed = bool(state[ROD_ARMED] != 0.0)
    low = float(state[ROD_LOW])
    cmd_work = float(state[ROD_CMD_WORK])
    written = int(state[ROD_WRITTEN])
    k_next = int(state[ROD_K_NEXT])
    passes_left = int(state[ROD_PASSES_LEFT])
    failed = bool(state[ROD_FAILED] != 0.0)
    while not failed and j < n_seg:
        seg_start = seg_starts[j]
        if not entered and seg_start >= t_stop:
            break  # the next segment starts at or after the stop: the next call begins it
        # The segment ends inside this call (te), or runs on to the stop and maybe past it.
        ends = j + 1 < n_seg and seg_starts[j + 1] < t_stop
        te = seg_starts[j + 1] if ends else t_stop
        force = -mass_ratio * seg_accels[j] - gravity
        acc = seg_accels[j]
        lift = acc + gravity
        if not entered:
            a_known = False
            regime = _classify(x, v, force, alpha, beta, c, inv_m, limit)
            entered = True
        while t < te:
            passes_left -= 1
            if passes_left < 0:
                failed = True
                break
            if regime == FLIGHT:
                a = force
                tau = np.inf
                disc = v * v - 2.0 * a * x
                if a < 0.0:
                    s = np.sqrt(disc)
                    tau = 2.0 * x / (s - v) if v <= 0.0 else (v + s) / (-a)
                elif a > 0.0:
                    if v < 0.0 and disc >= 0.0:
                        tau = 2.0 * x / (np.sqrt(disc) - v)
                elif v < 0.0:
                    tau = -x / v
                landing = t + tau < te
                t_end = t + tau if landing else te
                while k_next < k_end and k_next * dt <= t_end:
                    ts = k_next * dt - t
                    out_x[k_next - base] = x + v * ts + 0.5 * a * ts * ts
                    out_v[k_next - base] = v + a * ts
                    k_next += 1
                    written += 1
                if not landing and not ends:
                    break  # the parabola runs on past the stop: kept under way from its start
                te_tau = t_end - t
                # F_a / m_a = a + lift is constant and xdot_a linear: P is linear.
                p0 = (a + lift) * (va_seg + acc * (t - seg_start))
                p1 = (a + lift) * (va_seg + acc * (t_end - seg_start))
                work += _abs_linear_integral(p0, p1, te_tau)
                peak = max(peak, max(abs(p0), abs(p1)))
                if landing:
                    x = 0.0
                else:
                    x = x + v * te_tau + 0.5 * a * te_tau * te_tau
                v = v + a * te_tau
                t = t_end
            elif regime == STOP:
                drive = alpha * limit + beta * limit * limit * limit + total_mass * force
                tau = np.inf
                moving = drive - c * v > 0.0
                if moving:
                    if c > 0.0:
                        v_inf = drive / c
                        if v_inf > 0.0:
                            tau = math.log1p(-v / v_inf) * total_mass / c
                    elif drive > 0.0:
                        tau = -v * total_mass / drive
                leaving = t + tau < te
                t_end = t + tau if leaving else te
                while k_next < k_end and k_next * dt <= t_end:
                    ts = k_next * dt - t
                    out_x[k_next - base] = -limit
                    if not moving:
                        out_v[k_next - base] = v
                    elif c > 0.0:
                        v_inf = drive / c
                        out_v[k_next - base] = v_inf + (v - v_inf) * math.exp(-c * inv_m * ts)
                    else:
                        out_v[k_next - base] = v + drive * inv_m * ts
                    k_next += 1
                    written += 1
                low = -limit
                if not leaving and not ends:
                    break  # resting on the stop past the stop time: kept under way from its start
                te_tau = t_end - t
                # xddot = max(a, 0): a0 e^(-c t / m_t) while moving (exact), else 0.
                xdd0 = 0.0
                rate = 0.0
                if moving:
                    xdd0 = (drive - c * v) * inv_m
                    rate = c * inv_m
                w, top = _stop_power(xdd0, rate, lift, va_seg + acc * (t - seg_start), acc,
                                     te_tau, h)
                work += w
                peak = max(peak, top)
                if leaving:
                    v = 0.0
                elif moving:
                    if c > 0.0:
                        v_inf = drive / c
                        v = v_inf + (v - v_inf) * math.exp(-c * inv_m * te_tau)
                    else:
                        v = v + drive * inv_m * te_tau
                x = -limit
                t = t_end
            else:
                if not a_known:
                    # A contact piece starts (after an event or a switch): the
                    # right-hand limit of the power is a candidate for the peak.
                    a_cur = _contact_accel(x, v, alpha, beta, c, inv_m, force)
                    peak = max(peak, abs((a_cur + lift) * (va_seg + acc * (t - seg_start))))
                    a_known = True
                if on_index:
                    # t is grid point (g_q, g_r) after a plain step: the next one
                    # is the one the floor below would find, without a division.
                    g_r += 1
                    if g_r == n_sub:
                        g_r = 0
                        g_q += 1
                else:
                    i_next = np.int64(np.floor(t / h)) + 1
                    target = (i_next // n_sub) * dt + (i_next % n_sub) * h
                    if target <= t:
                        i_next += 1
                    else:
                        # t / h can round up past a grid point that lies just after t (a switch
                        # one ulp before a sample): step back, or that sample is never written.
                        while i_next > 0 and ((i_next - 1) // n_sub) * dt + ((i_next - 1) % n_sub) * h > t:
                            i_next -= 1
                    g_q = i_next // n_sub
                    g_r = i_next % n_sub
                target = g_q * dt + g_r * h
                on_grid = True
                if target >= te:
                    on_grid = target == te
                    target = te
                step = target - t
                va_t = va_seg + acc * (t - seg_start)
                x1, v1, a1, a2, a3, a4 = _rk4_carried(x, v, a_cur, step, alpha, beta, c, inv_m, force)
                # A step that ends above the stop can still have touched it on the way: the rod
                # turns (v from < 0 to >= 0) inside the step. Such a grazing contact is located
                # on the step's own path like any other crossing.
                graze = 0.0
                if (v < 0.0 <= v1 and x1 > -limit
                        and min(x, x1) - max(-v, v1) * step <= -limit):
                    graze = _grazing_step(x, v, step, limit, alpha, beta, c, inv_m, force)
                if x1 > 0.0 or x1 <= -limit or graze > 0.0:
                    level = -limit if graze > 0.0 or x1 <= -limit else 0.0
                    if graze > 0.0:
                        tau = _locate_crossing(x, v, graze, level, alpha, beta, c, inv_m, force)
                    else:
                        tau = _locate_crossing(x, v, step, level, alpha, beta, c, inv_m, force)
                    x1, v1, a1, a2, a3, a4 = _rk4_carried(x, v, a_cur, tau, alpha, beta, c, inv_m,
                                                          force)
                    w, p_start, p_mid, p_end = _step_power(a_cur, a2, a3, a4, a1, va_t, tau, acc, lift)
                    if (p_start < 0.0) != (p_end < 0.0):
                        w = _kink_work(p_start, p_mid, p_end, tau, w)
                    work += w
                    peak = max(peak, max(abs(p_end), _vertex(p_start, p_mid, p_end)))
                    if level == 0.0 and v < 0.0 <= v1:
                        low = min(low, _dip(x, v, a_cur, x1, v1, a1))
                    low = min(low, level)
                    v = v1
                    x = level
                    t = t + tau
                else:
                    w, p_start, p_mid, p_end = _step_power(a_cur, a2, a3, a4, a1, va_t, step, acc,
                                                           lift)
                    if (p_start < 0.0) != (p_end < 0.0):
                        w = _kink_work(p_start, p_mid, p_end, step, w)
                    work += w
                    # The peak over step ends; the steps around the last new
                    # maximum are kept so the interior maximum can be refined.
                    if abs(p_end) > peak:
                        peak = abs(p_end)
                        around[0] = p_start
                        around[1] = p_mid
                        around[2] = p_end
                        around[3] = 0.0
                        around[4] = 0.0
                        around[5] = 0.0
                        armed = True
                    elif armed:
                        around[3] = p_start
                        around[4] = p_mid
                        around[5] = p_end
                        armed = False
                    low = min(low, x1)
                    if v < 0.0 <= v1:
                        low = min(low, _dip(x, v, a_cur, x1, v1, a1))
                    x = x1
                    v = v1
                    a_cur = a1
                    t = target
                    on_index = on_grid
                    if on_grid and g_r == 0:
                        k = g_q
                        if k < k_end:
                            out_x[k - base] = x
                            out_v[k - base] = v
                            if k >= k_next:
                                written += k - k_next + 1
                                k_next = k + 1
                    continue
            # The next step belongs to another piece: nothing to refine there.
            armed = False
            on_index = False
            a_known = False
            regime = _classify(x, v, force, alpha, beta, c, inv_m, limit)
        if failed or not ends:
            break  # stopped inside segment j (the stop time, or a failure)
        # Segment j is over: its command work, exact (xddot_a constant, xdot_a linear).
        cmd_work += _abs_linear_integral(acc * va_seg, acc * (va_seg + acc * (te - seg_start)),
                                         te - seg_start)
        # As JumpCommand's segment_velocities: xdot_a is continuous across switches.
        va_seg = va_seg + acc * (seg_starts[j + 1] - seg_starts[j])
        j += 1
        entered = False
    state[ROD_T] = t
    state[ROD_X] = x
    state[ROD_V] = v
    state[ROD_T_REACHED] = t_stop
    state[ROD_REGIME] = regime
    state[ROD_SEG] = j
    state[ROD_ENTERED] = 1.0 if entered else 0.0
    if entered:
        state[ROD_SEG_START] = seg_starts[j]
        state[ROD_SEG_ACCEL] = seg_accels[j]
    state[ROD_VA_SEG] = va_seg
    state[ROD_A_CUR] = a_cur
    state[ROD_A_KNOWN] = 1.0 if a_known else 0.0
    state[ROD_ON_INDEX] = 1.0 if on_index else 0.0
    state[ROD_G_Q] = g_q
    state[ROD_G_R] = g_r
    state[ROD_WORK] = work
    state[ROD_PEAK] = peak
    state[ROD_ARMED] = 1.0 if armed else 0.0
    state[ROD_LOW] = low
    state[ROD_CMD_WORK] = cmd_work
    state[ROD_WRITTEN] = written
    state[ROD_K_NEXT] = k_next
    state[ROD_PASSES_LEFT] = passes_left
    state[ROD_FAILED] = 1.0 if failed else 0.0
    return not failed


@jit.kernel(cache=True)
def rod_outcomes(state, alpha, c, total_mass, mass_ratio, actuator_mass, gravity, beta, limit, dt,
                 n_sub):
    """The outcomes of the run in ``state`` up to its last stop, ``state`` left as it is.

    Units as :func:`advance_rod`, actuator_mass (m_a) in kg. Returns (written, energy in J,
    peak power in W, max compression in m, command energy in J); NaN for a failed run. The
    piece and the segment under way count up to the stop; the peak is refined at the vertex of
    the steps around it; the compression is capped by the stop (the dip estimate never goes
    below it).
    """
    written = int(state[ROD_WRITTEN])
    if state[ROD_FAILED] != 0.0:
        return written, np.nan, np.nan, np.nan, np.nan
    work = float(state[ROD_WORK])
    peak = float(state[ROD_PEAK])
    low = float(state[ROD_LOW])
    cmd_work = float(state[ROD_CMD_WORK])
    if state[ROD_ENTERED] != 0.0:
        t = float(state[ROD_T])
        t_end = float(state[ROD_T_REACHED])
        seg_start = float(state[ROD_SEG_START])
        acc = float(state[ROD_SEG_ACCEL])
        va_seg = float(state[ROD_VA_SEG])
        lift = acc + gravity
        cmd_work += _abs_linear_integral(acc * va_seg, acc * (va_seg + acc * (t_end - seg_start)),
                                         t_end - seg_start)
        if t < t_end:
            # A flight or stop piece under way since t: what advance_rod adds when it ends, to t_end.
            force = -mass_ratio * acc - gravity
            te_tau = t_end - t
            if int(state[ROD_REGIME]) == FLIGHT:
                a = force
                p0 = (a + lift) * (va_seg + acc * (t - seg_start))
                p1 = (a + lift) * (va_seg + acc * (t_end - seg_start))
                work += _abs_linear_integral(p0, p1, te_tau)
                peak = max(peak, max(abs(p0), abs(p1)))
            else:
                v = float(state[ROD_V])
                inv_m = 1.0 / total_mass
                drive = alpha * limit + beta * limit * limit * limit + total_mass * force
                xdd0 = 0.0
                rate = 0.0
                if drive - c * v > 0.0:
                    xdd0 = (drive - c * v) * inv_m
                    rate = c * inv_m
                w, top = _stop_power(xdd0, rate, lift, va_seg + acc * (t - seg_start), acc,
                                     te_tau, dt / n_sub)
                work += w
                peak = max(peak, top)
    a = ROD_AROUND
    peak = max(peak, max(_vertex(state[a], state[a + 1], state[a + 2]),
                         _vertex(state[a + 3], state[a + 4], state[a + 5])))
    return (written, actuator_mass * work, actuator_mass * peak, 0.0 - max(low, -limit),
            actuator_mass * cmd_work)


@jit.kernel(cache=True)
def simulate_rod_outcomes_from(x0, v0, alpha, c, total_mass, mass_ratio, actuator_mass, gravity, beta,
                               limit, seg_starts, seg_accels, dt, n_sub, out_x, out_v):
    """:func:`simulate_rod_outcomes` from the rod state x0 (m, -limit <= x0) and v0 (m/s) at t = 0.

    The actuator starts at rest (its velocity integrates the segments from 0).
    The max compression counts the start: a rod that starts compressed has at
    least -x0. One :func:`advance_rod` to the last sample, then :func:`rod_outcomes`.
    """
    n_samples = out_x.shape[0]
    state = np.empty(ROD_STATE_SIZE)
    start_rod(state, x0, v0, n_samples, n_sub)
    out_x[0] = x0
    out_v[0] = v0
    advance_rod(state, (n_samples - 1) * dt, alpha, c, total_mass, mass_ratio, gravity, beta, limit,
                seg_starts, seg_accels, seg_starts.shape[0], dt, n_sub, out_x, out_v, 0)
    return rod_outcomes(state, alpha, c, total_mass, mass_ratio, actuator_mass, gravity, beta, limit,
                        dt, n_sub)


@jit.kernel(cache=True)
def simulate_rod(alpha, c, total_mass, mass_ratio, gravity, beta, limit,
                 seg_starts, seg_accels, dt, n_sub, out_x, out_v):
    """Fill ``out_x`` (m) and ``out_v`` (m/s) with the rod's state at t = k dt.

    alpha in N/m, c in N s/m, masses in kg, gravity in m/s^2, beta in N/m^3,
    limit (compression limit) in m, segment starts in s, accelerations in m/s^2,
    dt in s. The simulation ends at the last sample, (len(out_x) - 1) dt.
    Returns the number of samples written (len(out_x) on success; fewer if
    the event loop stopped making progress, which callers treat as failure).
    The samples are :func:`simulate_rod_outcomes`' (one integrator).
    """
    result = simulate_rod_outcomes(alpha, c, total_mass, mass_ratio, mass_ratio * total_mass,
                                   gravity, beta, limit, seg_starts, seg_accels, dt, n_sub,
                                   out_x, out_v)
    return result[0]


@jit.kernel(cache=True)
def sequential_sum(values):
    """Left-to-right sum, so single and batch evaluations agree to the last bit."""
    total = 0.0
    for i in range(values.shape[0]):
        total += values[i]
    return total


@jit.kernel(cache=True)
def simulate_design(alpha, c, total_mass, mass_ratio, actuator_mass, gravity, beta, limit,
                    seg_starts, seg_accels, dt, n_sub, actuator_sums, out_x, out_v, row):
    """Simulate one design into ``out_x``/``out_v`` and write its outcomes (physics.outcomes) to ``row``.

    Units as :func:`simulate_rod_outcomes`; ``actuator_sums`` holds eq. 4's sums
    of the sampled x_a (m) and xdot_a (m/s), which do not depend on the design.
    A design whose simulation does not finish, or whose state became NaN,
    gets a row of NaN. Both the single and the batch path call this, so they
    agree to the last bit.
    Returns the number of samples written.
    """
    written, energy, peak, compression, cmd_energy = simulate_rod_outcomes(
        alpha, c, total_mass, mass_ratio, actuator_mass, gravity, beta, limit, seg_starts, seg_accels,
        dt, n_sub, out_x, out_v)
    return _outcome_row(written, energy, peak, compression, cmd_energy, dt, actuator_sums[0],
                        actuator_sums[1], out_x, out_v, row)


@jit.kernel(cache=True)
def _outcome_row(written, energy, peak, compression, cmd_energy, dt, actuator_sum_x, actuator_sum_v,
                 out_x, out_v, row):
    """Write a simulation's outcomes (physics.outcomes' order) to ``row``; returns ``written``."""
    if written != out_x.shape[0]:
        row[:] = np.nan
        return written
    apex = np.argmax(out_x)  # the first of tied maxima
    row[0] = out_x[apex]
    # The sample's time as a person writes it: 0.413 s, not 413 * 0.001 = 0.41300000000000003
    # (12 decimals: far below any sample interval the schema accepts, 1e-5 s).
    row[1] = np.round(apex * dt, 12)
    row[2] = energy
    row[3] = peak
    row[4] = compression
    row[5] = cmd_energy
    row[6] = sequential_sum(out_x)
    row[7] = sequential_sum(out_v)
    row[8] = actuator_sum_x
    row[9] = actuator_sum_v
    # A state that became NaN (a NaN design) ran to the end without a result:
    # no outcome of it means anything.
    for i in range(row.shape[0]):
        if np.isnan(row[i]):
            row[:] = np.nan
            break
    return written


@jit.kernel(cache=True, parallel=True)
def evaluate_batch(alphas, zetas, total_mass, mass_ratio, gravity, beta, limit,
                   seg_starts, seg_accels, dt, min_sub, n_samples, heights, sums_x, sums_v):
    """Max height (m) and the rod's sums of x (m) and xdot (m/s) for many designs, in parallel.

    Each design gets its own contact step (physics.stepping); a design whose
    simulation does not complete gets NaN. (pogo itself uses
    :func:`evaluate_outcomes_batch`; this keeps the older interface.)
    """
    for i in prange(alphas.shape[0]):
        xs = np.empty(n_samples)
        vs = np.empty(n_samples)
        c = 2.0 * zetas[i] * np.sqrt(alphas[i] * total_mass)
        n_sub = _substeps(alphas[i], c, total_mass, beta, limit, dt, min_sub)
        written = simulate_rod(alphas[i], c, total_mass, mass_ratio, gravity, beta, limit,
                               seg_starts, seg_accels, dt, n_sub, xs, vs)
        if written != n_samples:
            heights[i] = np.nan
            sums_x[i] = np.nan
            sums_v[i] = np.nan
            continue
        heights[i] = xs.max()
        sums_x[i] = sequential_sum(xs)
        sums_v[i] = sequential_sum(vs)


# -- dynamic scheduling -----------------------------------------------------
#
# prange hands each thread one fixed share of the iterations (omp: a static
# schedule; numba.set_parallel_chunksize only rebalances on TBB), so a thread
# the OS starves of CPU (another process on the same cores) holds the whole
# batch up. Instead, each thread runs one worker that claims designs one at a
# time from a shared counter: a starved thread simply claims fewer.


_threads_started = False


def parallel_threads() -> int:
    """The threads a parallel kernel runs on (numba.get_num_threads()), started on first use.

    numba's OpenMP layer starts GNU OpenMP, whose threads by default spin for a
    while whenever they wait (for work, or for each other at a kernel's end).
    Sharing the CPUs with other busy processes, that spinning takes the CPU
    from the threads with work: a batch of 100 co-designs took 3x as long on
    two threads as on one. So OpenMP is started with its passive wait policy
    (sleep at once), unless OMP_WAIT_POLICY is set already; the variable is
    read once, when numba loads OpenMP here, and is put back at once, so no
    other library or child process sees it. Other threading layers (tbb,
    workqueue) ignore it.
    """
    global _threads_started
    jit.compile_kernels()
    # numba once the kernels are compiled: the Python tier never imports it (physics.jit).
    import numba

    if not _threads_started:
        set_here = "OMP_WAIT_POLICY" not in os.environ
        if set_here:
            os.environ["OMP_WAIT_POLICY"] = "PASSIVE"
        try:
            numba.get_num_threads()  # launches numba's threading layer (and OpenMP with it)
        finally:
            if set_here:
                os.environ.pop("OMP_WAIT_POLICY", None)
        _threads_started = True
    return numba.get_num_threads()


def _claim(counter):
    """Atomically ``counter[0] += 1``; returns the old value (the index this thread now owns).

    This is the Python tier's; compiled, it is :func:`_claim_intrinsic`'s atomic add.
    """
    index = int(counter[0])
    counter[0] = index + 1
    return index


def _claim_intrinsic():
    """numba's ``_claim``: one atomic add on the counter's memory."""
    # llvmlite and numba only when the kernels compile: the Python tier never imports them (physics.jit).
    from llvmlite import ir
    from numba.core import types
    from numba.extending import intrinsic

    @intrinsic
    def _claim(typingctx, counter):
        if not (isinstance(counter, types.Array) and counter.ndim == 1 and counter.dtype == types.int64):
            return None
        sig = types.int64(counter)

        def codegen(context, builder, signature, args):
            array = context.make_array(signature.args[0])(context, builder, args[0])
            one = ir.Constant(ir.IntType(64), 1)
            # monotonic: the counter only hands out distinct indices; the parallel
            # region's closing barrier orders the rows' writes.
            return builder.atomic_rmw("add", array.data, one, "monotonic")

        return sig, codegen

    return _claim


jit.compiled_name(globals(), "_claim", _claim_intrinsic)


@jit.kernel(cache=True)
def _fixed_command_rows(counter, alphas, zetas, total_mass, mass_ratio, actuator_mass, gravity, beta,
                        limit, seg_starts, seg_accels, dt, min_sub, n_samples, actuator_sums, out):
    """One thread's share of :func:`evaluate_outcomes_batch`: designs claimed until none are left."""
    xs = np.empty(n_samples)
    vs = np.empty(n_samples)
    i = _claim(counter)
    while i < alphas.shape[0]:
        c = 2.0 * zetas[i] * np.sqrt(alphas[i] * total_mass)
        n_sub = _substeps(alphas[i], c, total_mass, beta, limit, dt, min_sub)
        # xs and vs are reused: a finished simulation writes every sample, a
        # failed one leaves a row of NaN and its samples unread.
        simulate_design(alphas[i], c, total_mass, mass_ratio, actuator_mass, gravity, beta, limit,
                        seg_starts, seg_accels, dt, n_sub, actuator_sums, xs, vs, out[i])
        i = _claim(counter)


@jit.kernel(cache=True, parallel=True)
def evaluate_outcomes_batch(alphas, zetas, total_mass, mass_ratio, actuator_mass, gravity, beta, limit,
                            seg_starts, seg_accels, dt, min_sub, n_samples, actuator_sums, out, workers):
    """Every outcome (rows of ``out``, columns in physics.outcomes' order) for many designs, in parallel.

    alphas in N/m, zetas dimensionless; other units as :func:`simulate_design`.
    Each design gets its own contact step (physics.stepping); a design whose
    simulation does not complete gets a row of NaN. ``workers`` threads
    (numba.get_num_threads(); it is an argument because a kernel that reads it
    cannot be cached) take the designs one at a time (see "dynamic scheduling").
    """
    counter = np.zeros(1, np.int64)
    for _ in prange(max(1, min(workers, alphas.shape[0]))):
        _fixed_command_rows(counter, alphas, zetas, total_mass, mass_ratio, actuator_mass, gravity,
                            beta, limit, seg_starts, seg_accels, dt, min_sub, n_samples,
                            actuator_sums, out)


@jit.kernel(cache=True)
def evaluate_outcomes_serial(alphas, zetas, total_mass, mass_ratio, actuator_mass, gravity, beta, limit,
                             seg_starts, seg_accels, dt, min_sub, n_samples, actuator_sums, out,
                             workers=1):
    """:func:`evaluate_outcomes_batch` on the calling thread (same rows, same bits): for a few designs,
    where starting the other threads would cost more than they save. ``workers`` is ignored."""
    _fixed_command_rows(np.zeros(1, np.int64), alphas, zetas, total_mass, mass_ratio, actuator_mass,
                        gravity, beta, limit, seg_starts, seg_accels, dt, min_sub, n_samples,
                        actuator_sums, out)


@jit.kernel(cache=True, parallel=True)
def evaluate_outcomes_static(alphas, zetas, total_mass, mass_ratio, actuator_mass, gravity, beta, limit,
                             seg_starts, seg_accels, dt, min_sub, n_samples, actuator_sums, out):
    """The fixed-command batch as it was before dynamic scheduling (release 0.5): prange's static
    split of the designs. Same rows, same bits; kept as the benchmarks' baseline."""
    for i in prange(alphas.shape[0]):
        xs = np.empty(n_samples)
        vs = np.empty(n_samples)
        c = 2.0 * zetas[i] * np.sqrt(alphas[i] * total_mass)
        n_sub = _substeps(alphas[i], c, total_mass, beta, limit, dt, min_sub)
        simulate_design(alphas[i], c, total_mass, mass_ratio, actuator_mass, gravity, beta, limit,
                        seg_starts, seg_accels, dt, n_sub, actuator_sums, xs, vs, out[i])


# -- one kernel call for designs with their own commands ------------------

#: Most segments a stutter command has: the start, then at most four impulses
#: per move (JumpCommand.build).
COMMAND_MAX_SEGMENTS = 9

#: Columns of the per-design model array of :func:`evaluate_segments_batch`.
MODEL_COLUMNS = ("spring_k", "zeta", "total_mass", "mass_ratio", "actuator_mass", "gravity",
                 "spring_cubic", "compression_limit")

#: Columns of the per-design command array of :func:`command_segments_batch`.
COMMAND_COLUMNS = ("stroke_down", "stroke_up", "pause", "actuator_max_accel", "actuator_max_velocity")

_MERGE_TOLERANCE_S = command_module._MERGE_TOLERANCE_S


@jit.kernel(cache=True)
def _move_into(stroke, direction, accel_max, vel_max, start, times, amps, n):
    """Write one move's impulses at ``times[n:]``/``amps[n:]`` (s from ``start``; units of A).

    command._move_impulses, same arithmetic: returns the new count and the
    move's length (s).
    """
    if stroke == 0.0:
        return n, 0.0
    t_acc = np.sqrt(stroke / accel_max)
    if accel_max * t_acc <= vel_max:
        times[n] = start + 0.0
        times[n + 1] = start + t_acc
        times[n + 2] = start + 2.0 * t_acc
        amps[n] = direction
        amps[n + 1] = -2.0 * direction
        amps[n + 2] = direction
        return n + 3, 2.0 * t_acc
    t_acc = vel_max / accel_max
    t_coast = stroke / vel_max - t_acc
    times[n] = start + 0.0
    times[n + 1] = start + t_acc
    times[n + 2] = start + (t_acc + t_coast)
    times[n + 3] = start + (2.0 * t_acc + t_coast)
    amps[n] = direction
    amps[n + 1] = -direction
    amps[n + 2] = -direction
    amps[n + 3] = direction
    return n + 4, 2.0 * t_acc + t_coast


@jit.kernel(cache=True)
def command_segments(stroke_down, stroke_up, pause, accel_max, vel_max, starts, accels, vels, poss):
    """The stutter command's segments, as ``JumpCommand.build`` makes them, bit for bit.

    Strokes in m, pause in s, actuator limits in m/s^2 and m/s. Writes the
    segments' start times (s), accelerations (m/s^2) and the actuator's
    velocity (m/s) and position (m) at each start into the first entries of
    the four arrays (at least COMMAND_MAX_SEGMENTS long); returns how many.
    """
    times = np.empty(8)
    amps = np.empty(8)
    n, down_len = _move_into(stroke_down, -1.0, accel_max, vel_max, 0.0, times, amps, 0)
    n, _ = _move_into(stroke_up, 1.0, accel_max, vel_max, down_len + pause, times, amps, n)
    # Impulses within the tolerance of the previous kept one are one impulse.
    m = 0
    for k in range(n):
        if m > 0 and abs(times[k] - times[m - 1]) <= _MERGE_TOLERANCE_S:
            amps[m - 1] += amps[k]
        else:
            times[m] = times[k]
            amps[m] = amps[k]
            m += 1
    kept = 0
    for k in range(m):
        if amps[k] != 0.0:
            times[kept] = times[k]
            amps[kept] = amps[k]
            kept += 1
    # Segments start at 0 and at each impulse (np.unique drops a second 0);
    # the amplitudes are small integers, so the running level is exact, as
    # JumpCommand's sums are.
    s = 0
    if kept == 0 or times[0] != 0.0:
        starts[0] = 0.0
        accels[0] = accel_max * 0.0
        s = 1
    level = 0.0
    for k in range(kept):
        level += amps[k]
        starts[s] = times[k]
        accels[s] = accel_max * (level if abs(level) >= 1e-9 else 0.0)
        s += 1
    vels[0] = 0.0
    poss[0] = 0.0
    for i in range(1, s):
        dt = starts[i] - starts[i - 1]
        vels[i] = vels[i - 1] + accels[i - 1] * dt
        poss[i] = poss[i - 1] + vels[i - 1] * dt + 0.5 * accels[i - 1] * dt * dt
    return s


@jit.kernel(cache=True, inline="always")
def _actuator_at(starts, accels, vels, poss, n_seg, j, t):
    """(segment, x_a in m, xdot_a in m/s) at t (s) >= the segment ``j`` of an earlier t.

    JumpCommand.position / velocity, the same arithmetic: a sample at a switch
    time belongs to the segment before it (searchsorted side="left").
    """
    while j + 1 < n_seg and starts[j + 1] < t:
        j += 1
    tau = t - starts[j]
    if tau < 0.0:
        tau = 0.0
    return j, poss[j] + vels[j] * tau + 0.5 * accels[j] * tau * tau, vels[j] + accels[j] * tau


@jit.kernel(cache=True)
def sampled_actuator_sums(starts, accels, vels, poss, n_seg, n_samples, dt):
    """Eq. 4's sums of the sampled x_a (m) and xdot_a (m/s) at t = k dt (s), k < n_samples.

    The samples of :func:`sample_actuator`, summed left to right as
    :func:`sequential_sum` does: the same bits.
    """
    sum_x = 0.0
    sum_v = 0.0
    j = 0
    for k in range(n_samples):
        j, x_a, v_a = _actuator_at(starts, accels, vels, poss, n_seg, j, k * dt)
        sum_x += x_a
        sum_v += v_a
    return sum_x, sum_v


@jit.kernel(cache=True)
def sample_actuator(starts, accels, vels, poss, n_seg, dt, out_x, out_v):
    """Fill ``out_x`` (m) and ``out_v`` (m/s) with x_a and xdot_a at t = k dt (s).

    The same bits as JumpCommand.position / velocity at ``np.arange(n) * dt``.
    """
    j = 0
    for k in range(out_x.shape[0]):
        j, out_x[k], out_v[k] = _actuator_at(starts, accels, vels, poss, n_seg, j, k * dt)


@jit.kernel(cache=True)
def simulate_trajectory(x0, v0, alpha, c, total_mass, mass_ratio, actuator_mass, gravity, beta, limit,
                        seg_starts, seg_accels, seg_vels, seg_poss, dt, n_sub, out_x, out_v, row):
    """Simulate the rod under any actuator trajectory; samples to ``out_x``/``out_v``, outcomes to ``row``.

    The trajectory is piecewise-constant acceleration: segments from
    ``seg_starts`` (s) with ``seg_accels`` (m/s^2), and the actuator's
    velocity (m/s) and position (m) at each start (continuous: a controller's
    applied command, physics.actuator). The rod starts at (x0 m, v0 m/s),
    the actuator at rest; the run ends at (len(out_x) - 1) dt. Units and
    outcomes as :func:`simulate_design` (the same integrator and outcome
    code); returns the number of samples written.
    """
    n_seg = seg_starts.shape[0]
    sum_xa, sum_va = sampled_actuator_sums(seg_starts, seg_accels, seg_vels, seg_poss, n_seg,
                                           out_x.shape[0], dt)
    written, energy, peak, compression, cmd_energy = simulate_rod_outcomes_from(
        x0, v0, alpha, c, total_mass, mass_ratio, actuator_mass, gravity, beta, limit, seg_starts,
        seg_accels, dt, n_sub, out_x, out_v)
    return _outcome_row(written, energy, peak, compression, cmd_energy, dt, sum_xa, sum_va, out_x,
                        out_v, row)


@jit.kernel(cache=True)
def command_segments_batch(commands, n_samples, dt):
    """Every design's command as ragged segments, and its actuator sums.

    ``commands`` is (n, 5), columns COMMAND_COLUMNS (m, m, s, m/s^2, m/s).
    Returns (offsets (n + 1,), starts (s), accelerations (m/s^2), sums (n, 2)
    of x_a in m and xdot_a in m/s over n_samples samples dt s apart): design
    i's segments are ``starts[offsets[i]:offsets[i + 1]]``.
    """
    n = commands.shape[0]
    offsets = np.zeros(n + 1, np.int64)
    starts = np.empty(n * COMMAND_MAX_SEGMENTS)
    accels = np.empty(n * COMMAND_MAX_SEGMENTS)
    sums = np.empty((n, 2))
    vels = np.empty(COMMAND_MAX_SEGMENTS)
    poss = np.empty(COMMAND_MAX_SEGMENTS)
    for i in range(n):
        o = offsets[i]
        seg_s = starts[o:o + COMMAND_MAX_SEGMENTS]
        seg_a = accels[o:o + COMMAND_MAX_SEGMENTS]
        count = command_segments(commands[i, 0], commands[i, 1], commands[i, 2], commands[i, 3],
                                 commands[i, 4], seg_s, seg_a, vels, poss)
        sums[i, 0], sums[i, 1] = sampled_actuator_sums(seg_s, seg_a, vels, poss, count, n_samples, dt)
        offsets[i + 1] = o + count
    end = offsets[n]
    return offsets, starts[:end], accels[:end], sums


@jit.kernel(cache=True)
def _segment_rows(counter, models, offsets, seg_starts, seg_accels, actuator_sums, dt, min_sub,
                  n_samples, out):
    """One thread's share of :func:`evaluate_segments_batch`: designs claimed until none are left."""
    xs = np.empty(n_samples)
    vs = np.empty(n_samples)
    i = _claim(counter)
    while i < models.shape[0]:
        alpha = models[i, 0]
        total_mass = models[i, 2]
        beta = models[i, 6]
        limit = models[i, 7]
        c = 2.0 * models[i, 1] * np.sqrt(alpha * total_mass)
        n_sub = _substeps(alpha, c, total_mass, beta, limit, dt, min_sub)
        lo = offsets[i]
        hi = offsets[i + 1]
        simulate_design(alpha, c, total_mass, models[i, 3], models[i, 4], models[i, 5], beta, limit,
                        seg_starts[lo:hi], seg_accels[lo:hi], dt, n_sub, actuator_sums[i], xs, vs,
                        out[i])
        i = _claim(counter)


@jit.kernel(cache=True, parallel=True)
def evaluate_segments_batch(models, offsets, seg_starts, seg_accels, actuator_sums, dt, min_sub,
                            n_samples, out, workers):
    """Every outcome for designs that each have their own model and command, in parallel.

    ``models`` is (n, 8), columns MODEL_COLUMNS: alpha (N/m), zeta, m_t (kg),
    m_a / m_t, m_a (kg), gravity (m/s^2), beta (N/m^3), compression limit (m).
    Design i's command is ``seg_starts[offsets[i]:offsets[i + 1]]`` (s) with
    ``seg_accels`` (m/s^2); ``actuator_sums`` (n, 2) its eq. 4 sums of x_a (m)
    and xdot_a (m/s). dt (s), min_sub and n_samples are shared. Rows of
    ``out`` as :func:`evaluate_outcomes_batch` (the same bits as one Simulator
    per design); a design whose simulation does not complete gets NaN.
    ``workers`` as there.
    """
    counter = np.zeros(1, np.int64)
    for _ in prange(max(1, min(workers, models.shape[0]))):
        _segment_rows(counter, models, offsets, seg_starts, seg_accels, actuator_sums, dt, min_sub,
                      n_samples, out)


@jit.kernel(cache=True)
def evaluate_segments_serial(models, offsets, seg_starts, seg_accels, actuator_sums, dt, min_sub,
                             n_samples, out, workers=1):
    """:func:`evaluate_segments_batch` on the calling thread (same rows, same bits); ``workers`` is ignored."""
    _segment_rows(np.zeros(1, np.int64), models, offsets, seg_starts, seg_accels, actuator_sums, dt,
                  min_sub, n_samples, out)


@dataclass(frozen=True)
class Jump:
    """One simulated jump, sampled every ``sample_interval``.

    ``t`` in s; ``x`` rod height in m; ``xdot`` in m/s; ``x_a`` actuator position
    in m; ``xdot_a`` in m/s. ``max_height`` (m) is the max of x over the samples;
    ``sums`` are eq. 4's sums over the samples in the order (x, xdot, x_a, xdot_a).
    ``outcome_values`` is the design's row of outcomes (physics.outcomes, in
    NAMES' order), the same bits as the batch evaluation gives; ``outcomes``
    names them.
    """

    design: Design
    t: np.ndarray
    x: np.ndarray
    xdot: np.ndarray
    x_a: np.ndarray
    xdot_a: np.ndarray
    outcome_values: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def max_height(self) -> float:
        return float(self.x.max())

    @property
    def sums(self) -> np.ndarray:
        return np.array([sequential_sum(a) for a in (self.x, self.xdot, self.x_a, self.xdot_a)])

    @property
    def outcomes(self) -> dict[str, float]:
        """Every outcome of this jump, name -> value in its unit (physics.outcomes.UNITS)."""
        if self.outcome_values is None:
            raise ValueError("this Jump was built without outcomes (Simulator.simulate adds them)")
        return {name: float(value) for name, value in zip(NAMES, self.outcome_values)}


class Simulator:
    """Simulates designs for one model preset and jump command.

    The command and the actuator's sampled motion do not depend on the design,
    so they are built once here and reused for every design.
    """

    def __init__(self, params: ModelParams, command: CommandParams,
                 min_substeps: int = DEFAULT_SUBSTEPS):
        self.params = params
        self.command_params = command
        self.min_substeps = int(min_substeps)
        p = self.params
        # The compiled builder: JumpCommand.build's segments and JumpCommand's
        # samples to the last bit (tests/test_codesign_kernel.py), at a tenth of its cost.
        starts, accels, vels, poss = np.empty((4, COMMAND_MAX_SEGMENTS))
        count = command_segments(float(command.stroke_down), float(command.stroke_up),
                                 float(command.pause), float(p.actuator_max_accel),
                                 float(p.actuator_max_velocity), starts, accels, vels, poss)
        self.t = np.arange(p.n_samples) * p.sample_interval
        self.x_a, self.xdot_a = np.empty((2, p.n_samples))
        sample_actuator(starts, accels, vels, poss, count, float(p.sample_interval), self.x_a,
                        self.xdot_a)
        self.actuator_sums = (sequential_sum(self.x_a), sequential_sum(self.xdot_a))
        self._actuator_sums = np.array(self.actuator_sums, dtype=np.float64)
        self._seg_starts = starts[:count].copy()
        self._seg_accels = accels[:count].copy()

    @cached_property
    def command(self) -> JumpCommand:
        """The jump command (impulses and segments), built when first asked for."""
        return JumpCommand.build(self.params, self.command_params)

    def _physics_args(self):
        p = self.params
        return (p.total_mass, p.actuator_mass / p.total_mass, p.gravity, p.spring_cubic,
                p.compression_limit)

    def substeps(self, design: Design) -> int:
        """RK4 contact steps per sample interval for ``design`` (physics.stepping)."""
        p = self.params
        return stepping.substeps(float(design.spring_k), design.damping_coefficient(p), p.total_mass,
                                 p.spring_cubic, p.compression_limit, p.sample_interval,
                                 self.min_substeps)

    def simulate(self, design: Design) -> Jump:
        """Simulate one design for ``params.duration`` seconds; SimulationError if it cannot finish.

        The Jump carries the time series and every outcome (``Jump.outcomes``).
        """
        p = self.params
        jit.use_for(1, self.substeps(design) * (p.n_samples - 1))
        # One allocation for both series (this call's cost is mostly allocation
        # and dispatch); the kernel fills every entry of ``row``.
        xs, vs = np.full((2, p.n_samples), np.nan)
        row = np.empty(len(NAMES))
        m_t, ratio, g, beta, limit = self._physics_args()
        written = simulate_design(float(design.spring_k), design.damping_coefficient(p), m_t, ratio,
                                  float(p.actuator_mass), g, beta, limit, self._seg_starts,
                                  self._seg_accels, p.sample_interval, self.substeps(design),
                                  self._actuator_sums, xs, vs, row)
        if written != p.n_samples:
            raise SimulationError(f"spring_k {design.spring_k!r} N/m, zeta {design.zeta!r}: the "
                                  f"simulation stopped at sample {written} of {p.n_samples}")
        return Jump(design, self.t, xs, vs, self.x_a, self.xdot_a, row)

    def evaluate_outcomes(self, spring_k, zeta) -> Outcomes:
        """Every outcome for arrays of spring constants (N/m) and damping ratios, one row each.

        Runs on all numba threads (a batch of SERIAL_BATCH or fewer: on this
        one); validates nothing beyond shape, so callers check the designs
        first (``validate_designs``). A design whose simulation does not
        finish gets a row of NaN.
        """
        alphas = np.ascontiguousarray(spring_k, dtype=np.float64).ravel()
        zetas = np.ascontiguousarray(zeta, dtype=np.float64).ravel()
        if alphas.shape != zetas.shape:
            raise ValueError("spring_k and zeta must have the same length")
        values = np.empty((alphas.shape[0], len(NAMES)))
        m_t, ratio, g, beta, limit = self._physics_args()
        p = self.params
        parallel = jit.use_for(alphas.shape[0], self._batch_steps(alphas, zetas)) and alphas.shape[0] > SERIAL_BATCH
        kernel = evaluate_outcomes_batch if parallel else evaluate_outcomes_serial
        kernel(alphas, zetas, m_t, ratio, float(p.actuator_mass), g, beta, limit, self._seg_starts,
               self._seg_accels, p.sample_interval, self.min_substeps, p.n_samples,
               self._actuator_sums, values, parallel_threads() if parallel else 1)
        return Outcomes(values)

    def _batch_steps(self, alphas, zetas) -> int:
        """RK4 contact steps a batch needs at most (only counted for the Python tier's few designs)."""
        if alphas.shape[0] > jit.INTERPRETED_DESIGNS or jit.is_compiled():
            return 0
        return sum(self.substeps(Design(float(k), float(z))) for k, z in zip(alphas, zetas)) \
            * (self.params.n_samples - 1)

    def evaluate(self, spring_k, zeta) -> tuple[np.ndarray, np.ndarray]:
        """Max heights (m) and sums (n x 4) for arrays of spring constants (N/m) and damping ratios.

        The height and sum columns of :meth:`evaluate_outcomes`. As before, a
        design whose simulation does not finish has NaN height and rod sums but
        keeps the actuator's sums (they do not depend on the design).
        """
        return _heights_and_sums(self.evaluate_outcomes(spring_k, zeta), self.actuator_sums)


def _heights_and_sums(outcomes: Outcomes, actuator_sums) -> tuple[np.ndarray, np.ndarray]:
    sums = outcomes.sums
    sums[:, 2] = actuator_sums[0]
    sums[:, 3] = actuator_sums[1]
    return outcomes.heights.copy(), sums


def _design_groups(models, commands) -> dict[tuple, list[int]]:
    """Rows of the designs that share everything but the spring constant and damping ratio."""
    if len(commands) != len(models):
        raise ValueError("one command per model")
    groups: dict[tuple, list[int]] = {}
    for i, (model, command) in enumerate(zip(models, commands)):
        key = (replace(model, spring_k=0.0, zeta=0.0), command)
        groups.setdefault(key, []).append(i)
    return groups


def simulate_outcomes_grouped(models, commands, min_substeps: int = DEFAULT_SUBSTEPS) -> Outcomes:
    """:func:`simulate_outcomes` as it was (pogo 0.5): one Simulator and one batch call per distinct
    command. The same rows, bit for bit; kept as the reference of tests and benchmarks."""
    values = np.empty((len(models), len(NAMES)))
    for (model, command), rows in _design_groups(models, commands).items():
        index = np.array(rows)
        sim = Simulator(model, command, min_substeps)
        ks = np.array([models[i].spring_k for i in rows], dtype=np.float64)
        zs = np.array([models[i].zeta for i in rows], dtype=np.float64)
        values[index] = sim.evaluate_outcomes(ks, zs).values
    return Outcomes(values)


_MODEL_KEYS = tuple(f.name for f in fields(ModelParams))
_COMMAND_KEYS = tuple(f.name for f in fields(CommandParams))
#: The simulation grid: shared by every design of one kernel call.
_GRID_KEYS = ("duration", "sample_interval")


def _columns(model: ModelParams, command: CommandParams, varied: Mapping[str, np.ndarray], n: int):
    """The kernel's (n, 8) model and (n, 5) command arrays: ``varied``'s values, else the nominal ones."""
    unknown = set(varied) - {f"model.{k}" for k in _MODEL_KEYS if k not in _GRID_KEYS} \
        - {f"command.{k}" for k in _COMMAND_KEYS}
    if unknown:
        raise ValueError(f"cannot vary {', '.join(sorted(unknown))} per design")

    def column(section: str, nominal):
        def get(key: str) -> np.ndarray | float:
            values = varied.get(f"{section}.{key}")
            if values is None:
                return float(getattr(nominal, key))
            values = np.asarray(values, dtype=np.float64).ravel()
            if values.shape != (n,):
                raise ValueError(f"{section}.{key}: {values.shape[0]} values for {n} designs")
            return values
        return get

    m, c = column("model", model), column("command", command)
    actuator_mass = m("actuator_mass")
    # ModelParams.total_mass and Simulator's mass ratio, elementwise: the same operations, the same bits.
    total_mass = m("rod_mass") + actuator_mass
    models = np.empty((n, len(MODEL_COLUMNS)))
    for j, values in enumerate((m("spring_k"), m("zeta"), total_mass, actuator_mass / total_mass,
                                actuator_mass, m("gravity"), m("spring_cubic"),
                                m("compression_limit"))):
        models[:, j] = values
    commands = np.empty((n, len(COMMAND_COLUMNS)))
    for j, values in enumerate((c("stroke_down"), c("stroke_up"), c("pause"), m("actuator_max_accel"),
                                m("actuator_max_velocity"))):
        commands[:, j] = values
    return models, commands


def evaluate_varied(model: ModelParams, command: CommandParams, varied: Mapping[str, np.ndarray],
                    min_substeps: int = DEFAULT_SUBSTEPS, *,
                    with_actuator_sums: bool = False):
    """Every outcome of designs that vary any model or command key about ``model`` and ``command``.

    ``varied`` maps ``"model.<key>"`` / ``"command.<key>"`` to one value per
    design (the key's unit; not the grid keys duration and sample_interval);
    every other key keeps its value in ``model`` / ``command``. Each design
    gets its own command (JumpCommand.build, bit for bit), and all of them
    are simulated in one kernel call: the rows are the bits one Simulator per
    design gives. A row of NaN marks a design whose simulation did not
    finish. With ``with_actuator_sums`` also returns the (n, 2) sums of x_a
    (m) and xdot_a (m/s), which every design has, finished or not.
    """
    n = len(next(iter(varied.values()))) if varied else 0
    models, commands = _columns(model, command, varied, n)
    dt, n_samples = float(model.sample_interval), model.n_samples
    steps = 0
    if n <= jit.INTERPRETED_DESIGNS and not jit.is_compiled():
        steps = (n_samples - 1) * sum(
            stepping.substeps(row[0], stepping.damping_coefficient(row[0], row[1], row[2]), row[2], row[6], row[7],
                              dt, int(min_substeps)) for row in models.tolist())
    parallel = jit.use_for(n, steps) and n > SERIAL_BATCH
    offsets, starts, accels, sums = command_segments_batch(commands, n_samples, dt)
    values = np.empty((n, len(NAMES)))
    kernel = evaluate_segments_batch if parallel else evaluate_segments_serial
    kernel(models, offsets, starts, accels, sums, dt, int(min_substeps), n_samples, values,
           parallel_threads() if parallel else 1)
    return (Outcomes(values), sums) if with_actuator_sums else Outcomes(values)


def _varied_groups(models, commands):
    """(nominal model, nominal command, varied columns, rows) per simulation grid of the designs."""
    if len(commands) != len(models):
        raise ValueError("one command per model")
    grids: dict[tuple, list[int]] = {}
    for i, model in enumerate(models):
        grids.setdefault((model.duration, model.sample_interval), []).append(i)
    for rows in grids.values():
        varied = {f"model.{key}": np.array([models[i].__dict__[key] for i in rows], dtype=np.float64)
                  for key in _MODEL_KEYS if key not in _GRID_KEYS}
        varied.update({f"command.{key}": np.array([commands[i].__dict__[key] for i in rows],
                                                   dtype=np.float64) for key in _COMMAND_KEYS})
        yield models[rows[0]], commands[rows[0]], varied, np.array(rows)


def simulate_outcomes(models, commands, min_substeps: int = DEFAULT_SUBSTEPS) -> Outcomes:
    """Every outcome of designs that may differ in any model or command parameter, one row each.

    ``models`` and ``commands`` are sequences of ModelParams and CommandParams,
    one pair per design. All designs on one simulation grid (duration,
    sample interval) are one kernel call (:func:`evaluate_varied`). A row of
    NaN marks a design whose simulation did not finish.
    """
    values = np.empty((len(models), len(NAMES)))
    for model, command, varied, rows in _varied_groups(models, commands):
        values[rows] = evaluate_varied(model, command, varied, min_substeps).values
    return Outcomes(values)


def simulate_designs(models, commands, min_substeps: int = DEFAULT_SUBSTEPS) -> tuple[np.ndarray, np.ndarray]:
    """Max heights (m) and sums (n x 4) of designs that may differ in any model or command parameter.

    The height and sum columns of :func:`simulate_outcomes` (same kernel call).
    NaN marks a design whose simulation did not finish (its actuator sums stay, as before).
    """
    n = len(models)
    heights = np.empty(n)
    sums = np.empty((n, 4))
    for model, command, varied, rows in _varied_groups(models, commands):
        outcomes, actuator = evaluate_varied(model, command, varied, min_substeps,
                                             with_actuator_sums=True)
        heights[rows], sums[rows] = _heights_and_sums(outcomes, (actuator[:, 0], actuator[:, 1]))
    return heights, sums
