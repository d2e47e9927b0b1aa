"""Event-aware simulator of the pogo stick (paper eq. 1-2 with SPEC.md's stop semantics).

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

The kernels are compiled with numba and cached on disk, so only the very first
call after installation pays for compilation.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numba import njit, prange

from pogo_cli.physics import stepping
from pogo_cli.physics.command import CommandParams, JumpCommand
from pogo_cli.physics.params import Design, ModelParams
from pogo_cli.physics.stepping import DEFAULT_SUBSTEPS

FLIGHT = 0
CONTACT = 1
STOP = 2

#: The contact step rule (physics.stepping), compiled for the batch kernel.
_substeps = njit(cache=True)(stepping.substeps)


class SimulationError(RuntimeError):
    """A design whose simulation did not complete (an event loop that made no progress)."""


@njit(cache=True, inline="always")
def _contact_accel(x, v, alpha, beta, c, inv_m, force):
    return -(alpha * x + beta * x * x * x + c * v) * inv_m + force


@njit(cache=True, inline="always")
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


@njit(cache=True)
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


@njit(cache=True, inline="always")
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


@njit(cache=True)
def simulate_rod(alpha, c, total_mass, mass_ratio, gravity, beta, limit,
                 seg_starts, seg_accels, dt, n_sub, out_x, out_v):
    """Fill ``out_x`` (m) and ``out_v`` (m/s) with the rod's state at t = k dt.

    alpha in N/m, c in N s/m, masses in kg, gravity in m/s^2, beta in N/m^3,
    limit (compression limit) in m, segment starts in s, accelerations in m/s^2,
    dt in s. The simulation ends at the last sample, (len(out_x) - 1) dt.
    Returns the number of samples written (len(out_x) on success; fewer if
    the event loop stopped making progress, which callers treat as failure).
    """
    n_samples = out_x.shape[0]
    # Every loop pass advances to a grid point, a command switch or an event;
    # a bounded number of passes keeps a pathological design from running on.
    passes_left = 4 * (n_samples - 1) * n_sub + 100_000
    inv_m = 1.0 / total_mass
    h = dt / n_sub
    t_final = (n_samples - 1) * dt
    n_seg = seg_starts.shape[0]
    t = 0.0
    x = 0.0
    v = 0.0
    out_x[0] = 0.0
    out_v[0] = 0.0
    k_next = 1
    written = 1
    for j in range(n_seg):
        if seg_starts[j] >= t_final:
            break
        te = t_final
        if j + 1 < n_seg and seg_starts[j + 1] < t_final:
            te = seg_starts[j + 1]
        force = -mass_ratio * seg_accels[j] - gravity
        regime = _classify(x, v, force, alpha, beta, c, inv_m, limit)
        while t < te:
            passes_left -= 1
            if passes_left < 0:
                return written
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
                while k_next < n_samples and k_next * dt <= t_end:
                    ts = k_next * dt - t
                    out_x[k_next] = x + v * ts + 0.5 * a * ts * ts
                    out_v[k_next] = v + a * ts
                    k_next += 1
                    written += 1
                te_tau = t_end - t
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
                            tau = np.log1p(-v / v_inf) * total_mass / c
                    elif drive > 0.0:
                        tau = -v * total_mass / drive
                leaving = t + tau < te
                t_end = t + tau if leaving else te
                while k_next < n_samples and k_next * dt <= t_end:
                    ts = k_next * dt - t
                    out_x[k_next] = -limit
                    if not moving:
                        out_v[k_next] = v
                    elif c > 0.0:
                        v_inf = drive / c
                        out_v[k_next] = v_inf + (v - v_inf) * np.exp(-c * inv_m * ts)
                    else:
                        out_v[k_next] = v + drive * inv_m * ts
                    k_next += 1
                    written += 1
                te_tau = t_end - t
                if leaving:
                    v = 0.0
                elif moving:
                    if c > 0.0:
                        v_inf = drive / c
                        v = v_inf + (v - v_inf) * np.exp(-c * inv_m * te_tau)
                    else:
                        v = v + drive * inv_m * te_tau
                x = -limit
                t = t_end
            else:
                i_next = np.int64(np.floor(t / h)) + 1
                target = (i_next // n_sub) * dt + (i_next % n_sub) * h
                if target <= t:
                    i_next += 1
                    target = (i_next // n_sub) * dt + (i_next % n_sub) * h
                on_grid = True
                if target >= te:
                    on_grid = target == te
                    target = te
                step = target - t
                x1, v1 = _rk4(x, v, step, alpha, beta, c, inv_m, force)
                if x1 > 0.0:
                    tau = _locate_crossing(x, v, step, 0.0, alpha, beta, c, inv_m, force)
                    _, v = _rk4(x, v, tau, alpha, beta, c, inv_m, force)
                    x = 0.0
                    t = t + tau
                elif x1 <= -limit:
                    tau = _locate_crossing(x, v, step, -limit, alpha, beta, c, inv_m, force)
                    _, v = _rk4(x, v, tau, alpha, beta, c, inv_m, force)
                    x = -limit
                    t = t + tau
                else:
                    x = x1
                    v = v1
                    t = target
                    if on_grid and i_next % n_sub == 0:
                        k = i_next // n_sub
                        if k < n_samples:
                            out_x[k] = x
                            out_v[k] = v
                            if k >= k_next:
                                written += k - k_next + 1
                                k_next = k + 1
                    continue
            regime = _classify(x, v, force, alpha, beta, c, inv_m, limit)
    return written


@njit(cache=True)
def sequential_sum(values):
    """Left-to-right sum, so single and batch evaluations agree to the last bit."""
    total = 0.0
    for i in range(values.shape[0]):
        total += values[i]
    return total


@njit(cache=True, parallel=True)
def evaluate_batch(alphas, zetas, total_mass, mass_ratio, gravity, beta, limit,
                   seg_starts, seg_accels, dt, min_sub, n_samples, heights, sums_x, sums_v):
    """Max height (m) and the rod's sums of x (m) and xdot (m/s) for many designs, in parallel.

    Each design gets its own contact step (physics.stepping); a design whose
    simulation does not complete gets NaN.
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


@dataclass(frozen=True)
class Jump:
    """One simulated jump, sampled every ``sample_interval``.

    ``t`` in s; ``x`` rod height in m; ``xdot`` in m/s; ``x_a`` actuator position
    in m; ``xdot_a`` in m/s. ``max_height`` (m) is the max of x over the samples;
    ``sums`` are eq. 4's sums over the samples in the order (x, xdot, x_a, xdot_a).
    """

    design: Design
    t: np.ndarray
    x: np.ndarray
    xdot: np.ndarray
    x_a: np.ndarray
    xdot_a: np.ndarray

    @property
    def max_height(self) -> float:
        return float(self.x.max())

    @property
    def sums(self) -> np.ndarray:
        return np.array([sequential_sum(a) for a in (self.x, self.xdot, self.x_a, self.xdot_a)])


class Simulator:
    """Simulates designs for one model preset and jump command.

    The command and the actuator's sampled motion do not depend on the design,
    so they are built once here and reused for every design.
    """

    def __init__(self, params: ModelParams, command: CommandParams,
                 min_substeps: int = DEFAULT_SUBSTEPS):
        self.params = params
        self.command_params = command
        self.command = JumpCommand.build(self.params, self.command_params)
        self.min_substeps = int(min_substeps)
        p = self.params
        self.t = np.arange(p.n_samples) * p.sample_interval
        self.x_a = self.command.position(self.t)
        self.xdot_a = self.command.velocity(self.t)
        self.actuator_sums = (sequential_sum(self.x_a), sequential_sum(self.xdot_a))
        self._seg_starts = np.ascontiguousarray(self.command.segment_starts, dtype=np.float64)
        self._seg_accels = np.ascontiguousarray(self.command.segment_accels, dtype=np.float64)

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
        """Simulate one design for ``params.duration`` seconds; SimulationError if it cannot finish."""
        p = self.params
        xs = np.full(p.n_samples, np.nan)
        vs = np.full(p.n_samples, np.nan)
        m_t, ratio, g, beta, limit = self._physics_args()
        written = simulate_rod(float(design.spring_k), design.damping_coefficient(p), m_t, ratio, g,
                               beta, limit, self._seg_starts, self._seg_accels, p.sample_interval,
                               self.substeps(design), xs, vs)
        if written != p.n_samples:
            raise SimulationError(f"spring_k {design.spring_k!r} N/m, zeta {design.zeta!r}: the "
                                  f"simulation stopped at sample {written} of {p.n_samples}")
        return Jump(design, self.t, xs, vs, self.x_a, self.xdot_a)

    def evaluate(self, spring_k, zeta) -> tuple[np.ndarray, np.ndarray]:
        """Max heights (m) and sums (n x 4) for arrays of spring constants (N/m) and damping ratios.

        Runs on all numba threads; validates nothing beyond shape, so callers
        check the designs first (``validate_designs``).
        """
        alphas = np.ascontiguousarray(spring_k, dtype=np.float64).ravel()
        zetas = np.ascontiguousarray(zeta, dtype=np.float64).ravel()
        if alphas.shape != zetas.shape:
            raise ValueError("spring_k and zeta must have the same length")
        n = alphas.shape[0]
        heights = np.empty(n)
        sums_x = np.empty(n)
        sums_v = np.empty(n)
        m_t, ratio, g, beta, limit = self._physics_args()
        p = self.params
        evaluate_batch(alphas, zetas, m_t, ratio, g, beta, limit, self._seg_starts,
                       self._seg_accels, p.sample_interval, self.min_substeps, p.n_samples,
                       heights, sums_x, sums_v)
        sums = np.empty((n, 4))
        sums[:, 0] = sums_x
        sums[:, 1] = sums_v
        sums[:, 2] = self.actuator_sums[0]
        sums[:, 3] = self.actuator_sums[1]
        return heights, sums


def simulate_designs(models, commands, min_substeps: int = DEFAULT_SUBSTEPS) -> tuple[np.ndarray, np.ndarray]:
    """Max heights (m) and sums (n x 4) of designs that may differ in any model or command parameter.

    ``models`` and ``commands`` are sequences of ModelParams and CommandParams,
    one pair per design. Designs that share everything but the spring constant
    and damping ratio share one command and one parallel batch call; the
    others get a command each. NaN marks a design whose simulation did not finish.
    """
    n = len(models)
    if len(commands) != n:
        raise ValueError("one command per model")
    heights = np.empty(n)
    sums = np.empty((n, 4))
    groups: dict[tuple, list[int]] = {}
    for i, (model, command) in enumerate(zip(models, commands)):
        key = (replace(model, spring_k=0.0, zeta=0.0), command)
        groups.setdefault(key, []).append(i)
    for (model, command), rows in groups.items():
        index = np.array(rows)
        sim = Simulator(model, command, min_substeps)
        ks = np.array([models[i].spring_k for i in rows])
        zs = np.array([models[i].zeta for i in rows])
        heights[index], sums[index] = sim.evaluate(ks, zs)
    return heights, sums
