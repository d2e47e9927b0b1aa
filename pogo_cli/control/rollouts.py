"""Many open-loop rollouts in one kernel call: what the trajectory optimum searches with.

:func:`rollout_returns` runs, for every row of a command matrix, exactly what
``ControlTask.rollout`` does (the limit rule, the trajectory simulation, the
landing count, the step rewards summed left to right), in parallel, and gives
each row's return and outcomes: the same bits (tests/test_control_truth.py).
"""

from __future__ import annotations

import numpy as np

from pogo_cli.control import actuator
from pogo_cli.physics import jit
from pogo_cli.physics import simulator as sim
from pogo_cli.physics.outcomes import NAMES

#: Reward codes of the kernel (ControlSettings.reward).
REWARD_CODES = {"max_height": 0, "height": 1, "efficiency": 2, "apex": 3}

#: Designs (here: rollouts) a batch runs on the calling thread below this size.
SERIAL_BATCH = sim.SERIAL_BATCH

prange = range
jit.compiled_name(globals(), "prange", lambda: __import__("numba").prange)


@jit.kernel(cache=True)
def ballistic_apex(x_end, v_end, gravity):
    """The height (m) a rod in flight at ``x_end`` > 0 m, rising at ``v_end`` > 0 m/s, reaches
    with the actuator at rest (a parabola under ``gravity`` m/s^2); ``x_end`` otherwise (on the
    ground or falling: no flight left to count)."""
    if x_end > 0.0 and v_end > 0.0 and gravity > 0.0:
        return x_end + v_end * v_end / (2.0 * gravity)
    return x_end


@jit.kernel(cache=True)
def _one_rollout(commands, period_starts, actuator_start, accel_max, velocity_max, low, high, x0, v0,
                 alpha, c, total_mass, mass_ratio, actuator_mass, gravity, beta, limit, dt, n_sub, spp,
                 reward, landings, row):
    """One row of :func:`rollout_returns`: its return (NaN if the simulation failed); ``row`` gets
    its outcomes."""
    steps = commands.shape[0]
    n_buf = steps * actuator.MAX_PHASES + 1
    starts = np.empty(n_buf)
    accels = np.empty(n_buf)
    vels = np.empty(n_buf)
    poss = np.empty(n_buf)
    n_seg, _, _ = actuator.applied_segments(commands, period_starts, actuator_start, accel_max,
                                            velocity_max, low, high, starts, accels, vels, poss)
    n_samples = steps * spp + 1
    xs = np.empty(n_samples)
    vs = np.empty(n_samples)
    written = sim.simulate_trajectory(x0, v0, alpha, c, total_mass, mass_ratio, actuator_mass, gravity,
                                      beta, limit, starts[:n_seg], accels[:n_seg], vels[:n_seg],
                                      poss[:n_seg], dt, n_sub, xs, vs, row)
    if written != n_samples:
        row[:] = np.nan
        return np.nan
    end = steps
    if landings > 0:
        count = 0
        for k in range(steps):
            for i in range(k * spp, (k + 1) * spp):
                if xs[i] > 0.0 and xs[i + 1] <= 0.0:
                    count += 1
            if count >= landings:
                end = k + 1
                break
        if end < steps:
            m = 0
            while m < n_seg and starts[m] < period_starts[end]:
                m += 1
            n_samples = end * spp + 1
            written = sim.simulate_trajectory(x0, v0, alpha, c, total_mass, mass_ratio, actuator_mass,
                                              gravity, beta, limit, starts[:m], accels[:m], vels[:m],
                                              poss[:m], dt, n_sub, xs[:n_samples], vs[:n_samples], row)
            if written != n_samples:
                row[:] = np.nan
                return np.nan
    if reward == 1:
        total = 0.0
        for k in range(end):
            total += xs[(k + 1) * spp]
        return total
    if reward == 2:
        return row[0] / row[2] if row[2] > 0.0 else 0.0
    if reward == 3:  # as ControlTask.step_reward's apex
        return max(row[0], ballistic_apex(xs[end * spp], vs[end * spp], gravity)) + 0.0
    return row[0] + 0.0  # as Reward("height"): -0.0 becomes 0.0


@jit.kernel(cache=True, parallel=True)
def rollout_returns(commands, period_starts, actuator_start, accel_max, velocity_max, low, high, x0, v0,
                    alpha, c, total_mass, mass_ratio, actuator_mass, gravity, beta, limit, dt, n_sub, spp,
                    reward, landings, out_returns, out_rows):
    """Returns (the reward's unit) and outcomes (rows of ``out_rows``, physics.outcomes' order) of
    every command sequence (rows of ``commands``, m/s^2 per period), in parallel.

    Units as physics.simulator.simulate_trajectory; ``reward`` a REWARD_CODES
    value; ``landings`` 0 for none.
    """
    for i in prange(commands.shape[0]):
        out_returns[i] = _one_rollout(commands[i], period_starts, actuator_start, accel_max, velocity_max,
                                      low, high, x0, v0, alpha, c, total_mass, mass_ratio, actuator_mass,
                                      gravity, beta, limit, dt, n_sub, spp, reward, landings, out_rows[i])


@jit.kernel(cache=True)
def rollout_returns_serial(commands, period_starts, actuator_start, accel_max, velocity_max, low, high,
                           x0, v0, alpha, c, total_mass, mass_ratio, actuator_mass, gravity, beta, limit,
                           dt, n_sub, spp, reward, landings, out_returns, out_rows):
    """:func:`rollout_returns` on the calling thread (the same bits)."""
    for i in range(commands.shape[0]):
        out_returns[i] = _one_rollout(commands[i], period_starts, actuator_start, accel_max, velocity_max,
                                      low, high, x0, v0, alpha, c, total_mass, mass_ratio, actuator_mass,
                                      gravity, beta, limit, dt, n_sub, spp, reward, landings, out_rows[i])


def evaluate_sequences(task, commands) -> tuple[np.ndarray, np.ndarray]:
    """(returns, outcome rows) of command sequences ((n, steps) m/s^2, clipped to [-A, A]) from the
    evaluation start: what ``task.rollout(row).episode_return`` and ``.outcome_values`` give."""
    from pogo_cli.physics.params import Design

    commands = np.clip(np.ascontiguousarray(commands, dtype=np.float64), -task.accel_max, task.accel_max)
    if commands.ndim != 2 or commands.shape[1] != task.steps:
        raise ValueError(f"commands must be (n, {task.steps}), got {commands.shape}")
    n = commands.shape[0]
    p = task.model
    c = Design(p.spring_k, p.zeta).damping_coefficient(p)
    n_sub = sim.stepping.substeps(float(p.spring_k), c, p.total_mass, p.spring_cubic, p.compression_limit,
                                  p.sample_interval, task.min_substeps)
    parallel = jit.use_for(n, n * n_sub * task.steps * task.samples_per_step) and n > SERIAL_BATCH
    x0, v0 = task.rod_start
    returns = np.empty(n)
    rows = np.empty((n, len(NAMES)))
    kernel = rollout_returns if parallel else rollout_returns_serial
    if parallel:
        sim.parallel_threads()
    kernel(commands, task.period_starts(task.steps), float(task.settings.actuator_start), task.accel_max,
           task.velocity_max, task.travel_low, 0.0, float(x0), float(v0), float(p.spring_k), c, p.total_mass,
           p.actuator_mass / p.total_mass, float(p.actuator_mass), p.gravity, p.spring_cubic,
           p.compression_limit, p.sample_interval, n_sub, task.samples_per_step,
           REWARD_CODES[task.settings.reward], task.settings.landings or 0, returns, rows)
    return returns, rows
