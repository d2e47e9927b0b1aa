"""One rollout core for the control task: the limit rule, the rod, the landings and the step rewards.

A control episode is a sequence of periods. Each period (:func:`advance_period`)
applies the command through the actuator's limit rule (physics.actuator: the
exact segments of that period), advances the rod with the design simulator's
resumable step (``simulator.advance_rod``) to the period's end, writing the
period's 1 ms samples, counts the landings in it, adds the samples to the
outcome sums and gives the period's reward. Everything an episode needs is
carried in one float64 state array (the rod's state first, then the entries
below), so the same kernel serves

* ``ControlEnv.step``: one period per call, the same cost at every step;
* ``ControlTask.rollout`` / ``pogo simulate --actions``: :func:`run_episode`,
  the periods of a whole command sequence in one call;
* the trajectory search's batch (:func:`rollout_batch`): many sequences, one
  state each, on all threads;

and env, replay and search agree bit for bit by construction. An episode
ended by its landings ends right after the landing period: its outcomes are
the state's at that period's end (:func:`outcome_row`), with no simulation
of a shortened horizon (the rod's step gives the bits of one simulation to
that time, so nothing changes by it; tests/test_rollout_core.py).

The paper's fixed command (its switches off the control grid) is an episode
too: its segments are given at the start (``fixed_segments``), and the
periods only step the rod.

Imports nothing from pogo_cli.tasks.control (this is the physics layer): the
control task builds the parameter array (:func:`make_params`).
"""

from __future__ import annotations

import numpy as np

from pogo_cli.physics import actuator, jit
from pogo_cli.physics import simulator as sim
from pogo_cli.physics.outcomes import NAMES

#: ``range`` while the kernels run as Python; numba.prange once compiled.
prange = range
jit.compiled_name(globals(), "prange", lambda: __import__("numba").prange)

#: The control task's rewards (control.reward; core.rewards.CONTROL_REWARDS, which states each
#: one's meaning and unit, names the same in the same order); a reward's kernel code is its
#: index here. Physics imports nothing above it, so the names are written here and checked
#: equal there by a test.
REWARDS = ("max_height", "step_height", "efficiency", "apex")
#: Kernel code of each reward.
REWARD_CODES = {name: code for code, name in enumerate(REWARDS)}
#: The max height (m) at the episode's last period, 0 before.
REWARD_MAX_HEIGHT = REWARD_CODES["max_height"]
#: The rod height (m) at every period's end.
REWARD_STEP_HEIGHT = REWARD_CODES["step_height"]
#: The max height per joule of actuator energy (m/J) at the last period (0 for no energy).
REWARD_EFFICIENCY = REWARD_CODES["efficiency"]
#: The max height or the ballistic apex of the flight the episode ends in (m), at the last period.
REWARD_APEX = REWARD_CODES["apex"]

# -- the parameter array ----------------------------------------------------

#: Spring constant alpha (N/m), damping coefficient c (N s/m), m_t (kg), m_a / m_t, m_a (kg),
#: gravity (m/s^2), cubic spring beta (N/m^3), compression limit (m).
P_ALPHA, P_C, P_TOTAL_MASS, P_MASS_RATIO, P_ACTUATOR_MASS, P_GRAVITY, P_BETA, P_LIMIT = range(8)
#: Sample interval (s), contact steps per sample, samples per control period.
P_DT, P_N_SUB, P_SPP = 8, 9, 10
#: The actuator's limits: A (m/s^2), V (m/s), its travel [low, high] (m).
P_ACCEL_MAX, P_VELOCITY_MAX, P_LOW, P_HIGH = 11, 12, 13, 14
#: The rod's start: x0 (m), v0 (m/s).
P_X0, P_V0 = 15, 16
#: The reward's code (REWARD_CODES) and the landings that end an episode (0: none).
P_REWARD, P_LANDINGS = 17, 18
#: Length of the parameter array.
PARAMS_SIZE = 19

# -- the episode state: the rod's state (simulator.ROD_*), then these -----------

_ROD = sim.ROD_STATE_SIZE
#: The actuator's position (m) and velocity (m/s) at the end of the periods done.
ACT_X = _ROD
ACT_V = _ROD + 1
#: Segments in the segment buffers.
N_SEG = _ROD + 2
#: Periods done, and the episode's periods (its horizon).
PERIOD = _ROD + 3
STEPS = _ROD + 4
#: Landings so far (a sample above the ground followed by one on it).
LANDINGS = _ROD + 5
#: The step rewards summed left to right (NaN once the simulation failed).
RETURN = _ROD + 6
#: 1 once the episode has ended (its horizon, its landings, or a failure: simulator.ROD_FAILED).
DONE = _ROD + 7
#: 1 when the segments were given at the start (the fixed command); the commands are then ignored.
FIXED_SEGMENTS = _ROD + 8
#: The segment the actuator's last sample fell in.
ACT_SEG = _ROD + 9
#: Max x over the samples (m) and the index of its first sample.
MAX_X = _ROD + 10
APEX = _ROD + 11
#: eq. 4's sums over the samples so far, left to right: x (m), xdot (m/s), x_a (m), xdot_a (m/s).
SUM_X = _ROD + 12
SUM_V = _ROD + 13
SUM_XA = _ROD + 14
SUM_VA = _ROD + 15
#: The rod's last sample: x (m), xdot (m/s).
X_END = _ROD + 16
V_END = _ROD + 17
#: Length of the episode state.
STATE_SIZE = _ROD + 18


def make_params(*, spring_k, damping, total_mass, actuator_mass, gravity, spring_cubic, compression_limit,
                sample_interval, n_sub, samples_per_step, accel_max, velocity_max, travel_low, travel_high,
                x0, v0, reward, landings) -> np.ndarray:
    """The parameter array (PARAMS_SIZE floats) of a control task, in SI units: spring_k N/m,
    damping N s/m, masses kg, gravity m/s^2, spring_cubic N/m^3, compression_limit m,
    sample_interval s, accel_max m/s^2, velocity_max m/s, the travel m, x0 m, v0 m/s; ``reward``
    a name of REWARDS; ``landings`` None for none."""
    params = np.empty(PARAMS_SIZE)
    params[P_ALPHA] = spring_k
    params[P_C] = damping
    params[P_TOTAL_MASS] = total_mass
    params[P_MASS_RATIO] = actuator_mass / total_mass  # as Simulator's: the same bits
    params[P_ACTUATOR_MASS] = actuator_mass
    params[P_GRAVITY] = gravity
    params[P_BETA] = spring_cubic
    params[P_LIMIT] = compression_limit
    params[P_DT] = sample_interval
    params[P_N_SUB] = n_sub
    params[P_SPP] = samples_per_step
    params[P_ACCEL_MAX] = accel_max
    params[P_VELOCITY_MAX] = velocity_max
    params[P_LOW] = travel_low
    params[P_HIGH] = travel_high
    params[P_X0] = x0
    params[P_V0] = v0
    params[P_REWARD] = REWARD_CODES[reward]
    params[P_LANDINGS] = 0 if landings is None else landings
    return params


def model_params(model, *, n_sub, samples_per_step, travel_low, travel_high, x0, v0, reward,
                 landings) -> np.ndarray:
    """:func:`make_params` with the rod, the masses, the spring, the actuator's limits and the grid
    taken from ``model`` (a physics.params.ModelParams); the rest as there."""
    return make_params(spring_k=float(model.spring_k), damping=model.damping_coefficient,
                       total_mass=model.total_mass, actuator_mass=float(model.actuator_mass),
                       gravity=model.gravity, spring_cubic=model.spring_cubic,
                       compression_limit=model.compression_limit, sample_interval=model.sample_interval,
                       n_sub=n_sub, samples_per_step=samples_per_step,
                       accel_max=float(model.actuator_max_accel), velocity_max=float(model.actuator_max_velocity),
                       travel_low=travel_low, travel_high=travel_high, x0=x0, v0=v0, reward=reward,
                       landings=landings)


def segment_buffers(steps: int) -> np.ndarray:
    """An empty (4, n) segment buffer for ``steps`` periods of commands: rows are the segments'
    starts (s), accelerations (m/s^2), and the actuator's velocity (m/s) and position (m) at each
    start."""
    return np.empty((4, steps * actuator.MAX_PHASES + 1))


@jit.kernel(cache=True)
def ballistic_apex(x_end, v_end, gravity):
    """The height (m) a rod in flight at ``x_end`` > 0 m, rising at ``v_end`` > 0 m/s, reaches
    with the actuator at rest (a parabola under ``gravity`` m/s^2); ``x_end`` otherwise (on the
    ground or falling: no flight left to count)."""
    if x_end > 0.0 and v_end > 0.0 and gravity > 0.0:
        return x_end + v_end * v_end / (2.0 * gravity)
    return x_end


@jit.kernel(cache=True)
def start_episode(state, params, actuator_start, steps, fixed_segments):
    """Put ``state`` (STATE_SIZE floats) at the start of an episode of ``steps`` periods: the rod
    at (params' x0 m, v0 m/s), the actuator at rest at ``actuator_start`` (m). ``fixed_segments``:
    0 for commands through the limit rule, else the number of segments already in the buffers
    (a fixed command, whose actuator state then goes unused)."""
    spp = int(params[P_SPP])
    sim.start_rod(state, params[P_X0], params[P_V0], steps * spp + 1, int(params[P_N_SUB]))
    state[ACT_X] = actuator_start
    state[ACT_V] = 0.0
    state[N_SEG] = fixed_segments
    state[PERIOD] = 0.0
    state[STEPS] = steps
    state[LANDINGS] = 0.0
    state[RETURN] = 0.0
    state[DONE] = 1.0 if steps <= 0 else 0.0
    state[FIXED_SEGMENTS] = 1.0 if fixed_segments > 0 else 0.0
    state[ACT_SEG] = 0.0
    state[MAX_X] = -np.inf
    state[APEX] = 0.0
    state[SUM_X] = 0.0
    state[SUM_V] = 0.0
    state[SUM_XA] = 0.0
    state[SUM_VA] = 0.0
    state[X_END] = params[P_X0]
    state[V_END] = params[P_V0]


@jit.kernel(cache=True)
def outcome_row(state, params, row):
    """Write the episode's outcomes so far (physics.outcomes' order and units) to ``row``,
    ``state`` left as it is; a row of NaN for a failed simulation or a NaN state. The same
    bits as the design simulator's row of one simulation to the same time."""
    dt = params[P_DT]
    written, energy, peak, compression, cmd_energy = sim.rod_outcomes(
        state, params[P_ALPHA], params[P_C], params[P_TOTAL_MASS], params[P_MASS_RATIO],
        params[P_ACTUATOR_MASS], params[P_GRAVITY], params[P_BETA], params[P_LIMIT], dt,
        int(params[P_N_SUB]))
    if state[sim.ROD_FAILED] != 0.0 or written != int(state[PERIOD]) * int(params[P_SPP]) + 1:
        row[:] = np.nan
        return
    row[0] = state[MAX_X]
    # The sample's time as a person writes it (simulator._outcome_row's rounding).
    row[1] = np.round(state[APEX] * dt, 12)
    row[2] = energy
    row[3] = peak
    row[4] = compression
    row[5] = cmd_energy
    row[6] = state[SUM_X]
    row[7] = state[SUM_V]
    row[8] = state[SUM_XA]
    row[9] = state[SUM_VA]
    for i in range(row.shape[0]):
        if np.isnan(row[i]):
            row[:] = np.nan
            break


@jit.kernel(cache=True)
def period_reward(state, params, row):
    """The reward (its unit, REWARDS) of the period just done, given whether it ended the episode
    (``state[DONE]``) and, if so, the episode's outcomes in ``row``."""
    code = int(params[P_REWARD])
    if code == REWARD_STEP_HEIGHT:
        return state[X_END]
    if state[DONE] == 0.0:
        return 0.0
    if code == REWARD_EFFICIENCY:
        # As rewards.Reward("efficiency"): a command that spends no energy lifts nothing.
        return row[0] / row[2] if row[2] > 0.0 else 0.0
    if code == REWARD_APEX:
        return max(row[0], ballistic_apex(state[X_END], state[V_END], params[P_GRAVITY])) + 0.0
    return row[0] + 0.0  # as rewards.Reward("height"): -0.0 becomes 0.0


@jit.kernel(cache=True)
def _period(state, params, segs, command, out_x, out_v, row):
    """:func:`advance_period` with the period's samples written to ``out_x`` / ``out_v``."""
    k = int(state[PERIOD])
    spp = int(params[P_SPP])
    dt = params[P_DT]
    base = k * spp
    # The period's start and end: the sample grid's own times (ControlTask.step_start).
    start = base * dt
    stop = (base + spp) * dt
    n_seg = int(state[N_SEG])
    starts = segs[0]
    accels = segs[1]
    if state[FIXED_SEGMENTS] == 0.0:
        n_seg, position, velocity = actuator.advance_actuator(
            state[ACT_X], state[ACT_V], command, start, stop - start, params[P_ACCEL_MAX],
            params[P_VELOCITY_MAX], params[P_LOW], params[P_HIGH], starts, accels, segs[2], segs[3],
            n_seg)
        state[ACT_X] = position
        state[ACT_V] = velocity
        state[N_SEG] = n_seg
    # The window starts with the last period's end sample (the landing count reads it).
    out_x[0] = state[X_END]
    out_v[0] = state[V_END]
    ok = sim.advance_rod(state, stop, params[P_ALPHA], params[P_C], params[P_TOTAL_MASS],
                         params[P_MASS_RATIO], params[P_GRAVITY], params[P_BETA], params[P_LIMIT],
                         starts, accels, n_seg, dt, int(params[P_N_SUB]), out_x, out_v, base)
    state[PERIOD] = k + 1
    if not ok or int(state[sim.ROD_WRITTEN]) != base + spp + 1:
        # Every sample is written unless the event loop stopped making progress: a fault.
        state[sim.ROD_FAILED] = 1.0
        state[DONE] = 1.0
        state[RETURN] = np.nan
        row[:] = np.nan
        return np.nan
    # The samples' sums and max, left to right as the design simulator's (sample 0 once).
    sum_x = state[SUM_X]
    sum_v = state[SUM_V]
    sum_xa = state[SUM_XA]
    sum_va = state[SUM_VA]
    max_x = state[MAX_X]
    apex = state[APEX]
    j = int(state[ACT_SEG])
    vels = segs[2]
    poss = segs[3]
    for i in range(0 if k == 0 else 1, spp + 1):
        x = out_x[i]
        sum_x += x
        sum_v += out_v[i]
        if x > max_x:  # the first of tied maxima, as np.argmax
            max_x = x
            apex = base + i
        j, x_a, v_a = sim._actuator_at(starts, accels, vels, poss, n_seg, j, (base + i) * dt)
        sum_xa += x_a
        sum_va += v_a
    landed = 0
    for i in range(spp):
        if out_x[i] > 0.0 and out_x[i + 1] <= 0.0:
            landed += 1
    state[SUM_X] = sum_x
    state[SUM_V] = sum_v
    state[SUM_XA] = sum_xa
    state[SUM_VA] = sum_va
    state[MAX_X] = max_x
    state[APEX] = apex
    state[ACT_SEG] = j
    state[LANDINGS] += landed
    state[X_END] = out_x[spp]
    state[V_END] = out_v[spp]
    landings = int(params[P_LANDINGS])
    if k + 1 >= int(state[STEPS]) or (landings > 0 and state[LANDINGS] >= landings):
        state[DONE] = 1.0
        outcome_row(state, params, row)
    reward = period_reward(state, params, row)
    state[RETURN] += reward
    return reward


@jit.kernel(cache=True)
def advance_period(state, params, segs, command, window, row):
    """Run the episode in ``state`` (:func:`start_episode`) through its next control period.

    ``command``: the commanded actuator acceleration (m/s^2), held for the period and passed
    through the limit rule (ignored for a fixed command); ``segs`` the episode's segment buffer
    (:func:`segment_buffers`); ``window`` a (2, samples_per_step + 1) array that gets the
    period's samples of x (m) and xdot (m/s), its first column the last period's end. Returns
    the period's reward (REWARDS' unit; NaN if the simulation failed). Once the episode ends
    (``state[DONE]``: its horizon or its landings) ``row`` gets its outcomes. The work is one
    period's, whatever the period's index.
    """
    return _period(state, params, segs, command, window[0], window[1], row)


@jit.kernel(cache=True)
def run_episode(state, params, segs, commands, out_x, out_v, rewards, row):
    """Run the episode in ``state`` (:func:`start_episode`) to its end: ``commands[k]`` (m/s^2) in
    period k, every sample to ``out_x`` (m) / ``out_v`` (m/s) (steps * samples_per_step + 1 of
    them), each period's reward to ``rewards``, the outcomes to ``row``. Returns the periods run
    (fewer than the horizon after the landings or a failure)."""
    spp = int(params[P_SPP])
    steps = int(state[STEPS])
    for k in range(steps):
        lo = k * spp
        rewards[k] = _period(state, params, segs, commands[k], out_x[lo:lo + spp + 1],
                             out_v[lo:lo + spp + 1], row)
        if state[DONE] != 0.0:
            return k + 1
    return steps


@jit.kernel(cache=True)
def _rollout_rows(counter, params, commands, actuator_start, out_returns, out_rows):
    """One thread's share of :func:`rollout_batch`: sequences claimed until none are left."""
    steps = commands.shape[1]
    spp = int(params[P_SPP])
    state = np.empty(STATE_SIZE)
    segs = np.empty((4, steps * actuator.MAX_PHASES + 1))
    window = np.empty((2, spp + 1))
    i = sim._claim(counter)
    while i < commands.shape[0]:
        start_episode(state, params, actuator_start, steps, 0)
        for k in range(steps):
            _period(state, params, segs, commands[i, k], window[0], window[1], out_rows[i])
            if state[DONE] != 0.0:
                break
        out_returns[i] = state[RETURN]
        i = sim._claim(counter)


@jit.kernel(cache=True, parallel=True)
def rollout_batch(params, commands, actuator_start, out_returns, out_rows, workers):
    """Returns (the reward's unit) and outcomes (rows of ``out_rows``, physics.outcomes' order)
    of every command sequence (rows of ``commands``, m/s^2 per period) from the actuator at rest
    at ``actuator_start`` (m), on ``workers`` threads taking the sequences one at a time; a
    failed simulation gives NaN. Each row is :func:`run_episode`'s, bit for bit."""
    counter = np.zeros(1, np.int64)
    for _ in prange(max(1, min(workers, commands.shape[0]))):
        _rollout_rows(counter, params, commands, actuator_start, out_returns, out_rows)


@jit.kernel(cache=True)
def rollout_batch_serial(params, commands, actuator_start, out_returns, out_rows, workers=1):
    """:func:`rollout_batch` on the calling thread (the same bits); ``workers`` is ignored."""
    _rollout_rows(np.zeros(1, np.int64), params, commands, actuator_start, out_returns, out_rows)


@jit.kernel(cache=True)
def advance_envs(states, params, segs, commands, windows, rows, rewards):
    """:func:`advance_period` of many episodes in one call, env i by its own row of each array:
    ``states`` (n, STATE_SIZE), ``params`` (n, PARAMS_SIZE; envs may simulate other designs),
    ``segs`` (n, 4, m) segment buffers, ``commands`` (n,) m/s^2, ``windows`` (n, 2, spp + 1),
    ``rows`` (n, outcomes) written where an episode ended, ``rewards`` (n,) the periods'
    rewards. An env whose episode has ended (``state[DONE]``) is left as it is, reward 0. Each
    env's bits are those of advance_period on it alone (one env at a time, in index order)."""
    for i in range(states.shape[0]):
        if states[i, DONE] != 0.0:
            rewards[i] = 0.0
            continue
        rewards[i] = advance_period(states[i], params[i], segs[i], commands[i], windows[i], rows[i])


def outcome_values(state: np.ndarray, params: np.ndarray) -> np.ndarray:
    """The outcomes so far of the episode in ``state``, as a new row (physics.outcomes' order)."""
    row = np.empty(len(NAMES))
    outcome_row(state, params, row)
    return row
