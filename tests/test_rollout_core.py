"""One rollout core per robot (issue 26): physics.rollout's period step against the old re-simulation.

The design kernel is one call of the resumable rod step (simulator.advance_rod)
to its last sample; the control task's env, replay and batch search all run
physics.rollout's period kernel. Here:

* the design batch (``evaluate_outcomes_batch``) against the core's episode of
  the same design and fixed command, on 10,000 random designs of the narrow and
  broad spaces;
* the core against the old approach (the whole horizon simulated in one call by
  ``simulate_trajectory``, and simulated again up to the landing period when an
  episode ends by its landings), on 1,000 random command sequences per preset;
* env steps, ``ControlTask.rollout`` and the batch kernel bit for bit, including
  episodes ended by landings, grazing contacts and commands that reach the stop;
* an env step's work is one period's at every step index (loop passes and samples
  counted on the carried state; the timing is benchmarks/bench_control.py's).
"""

import numpy as np
import pytest

from pogo_cli.config.loader import load
from pogo_cli.physics import actuator, jit, simulator, stepping
from pogo_cli.physics import rollout as core
from pogo_cli.physics.outcomes import NAMES
from pogo_cli.physics.params import Design
from pogo_cli.physics.simulator import Simulator
from pogo_cli.tasks.control.env import ControlEnv
from pogo_cli.tasks.control.rollouts import evaluate_sequences
from pogo_cli.tasks.control.task import ControlTask

from presets import COMMAND, MODEL

#: Agreement asked of the core and the old approach: 1e-12 m for heights, 1e-12 relative otherwise.
TOLERANCE = 1e-12


@pytest.fixture(scope="module", autouse=True)
def compiled():
    jit.compile_kernels()  # thousands of episodes: numba's tier (both tiers give the same bits)


def _task(*overrides, design=None):
    return ControlTask.from_config(load(["task=control", *overrides]), design)


def _close(new: np.ndarray, old: np.ndarray) -> float:
    """Largest difference of two outcome rows, in the tolerance's terms (m for the heights and
    sums of heights, relative to the magnitude for the rest; NaN only with NaN)."""
    assert np.array_equal(np.isnan(new), np.isnan(old))
    scale = np.maximum(np.abs(old), 1.0)
    for name in ("max_height", "max_compression", "sum_x"):
        scale[..., NAMES.index(name)] = 1.0
    return float(np.nanmax(np.abs(new - old) / scale, initial=0.0))


# -- the old approach: the whole horizon in one call, simulated again when the landings end it ----

def _resimulated(task: ControlTask, commands: np.ndarray):
    """(returns, outcome rows, periods) of command sequences by the approach the rollout core
    replaces: the segments of every period, the rod over the whole horizon in one
    ``simulate_trajectory`` call, the landings counted on its samples, and, when they end the
    episode early, the shortened horizon simulated again."""
    p = task.model
    c = Design(p.spring_k, p.zeta).damping_coefficient(p)
    physics = (float(p.spring_k), c, p.total_mass, p.actuator_mass / p.total_mass, float(p.actuator_mass),
               p.gravity, p.spring_cubic, p.compression_limit)
    x0, v0 = task.rod_start
    spp, steps = task.samples_per_step, task.steps
    starts = task.period_starts(steps)
    returns, rows, periods = np.empty(len(commands)), np.empty((len(commands), len(NAMES))), []
    for i, sequence in enumerate(np.clip(commands, -task.accel_max, task.accel_max)):
        buffers = [np.empty(steps * actuator.MAX_PHASES + 1) for _ in range(4)]
        n_seg, _, _ = actuator.applied_segments(sequence, starts, float(task.settings.actuator_start),
                                                task.accel_max, task.velocity_max, task.travel_low, 0.0,
                                                *buffers)

        def simulate(n_seg, end):
            xs, vs = np.full((2, end * spp + 1), np.nan)
            row = np.empty(len(NAMES))
            simulator.simulate_trajectory(float(x0), float(v0), *physics,
                                          *(b[:n_seg] for b in buffers),  # noqa: B023 (called in this pass)
                                          p.sample_interval, task.n_sub, xs, vs, row)
            return xs, vs, row

        end = steps
        xs, vs, row = simulate(n_seg, end)
        if task.settings.landings is not None:
            count = 0
            for k in range(steps):
                count += task.landed(xs, k)
                if count >= task.settings.landings:
                    end = k + 1
                    break
            if end < steps:
                xs, vs, row = simulate(int(np.searchsorted(buffers[0][:n_seg], starts[end], "left")), end)
        total = 0.0
        for k in range(end):
            total += task.step_reward(xs[(k + 1) * spp], k + 1 == end, row, vs[(k + 1) * spp])
        returns[i], rows[i] = total, row
        periods.append(end)
    return returns, rows, periods


def _sequences(task: ControlTask, n: int, seed: int) -> np.ndarray:
    """Random command sequences (m/s^2) of four kinds: uniform in [-1.2 A, 1.2 A] (clipped: full
    commands into the travel's ends), bang-bang, pumping at a random period (hops, landings,
    the compression stop) and small dithers about zero (the rod grazing the ground)."""
    rng = np.random.default_rng(seed)
    steps, a = task.steps, task.accel_max
    out = np.empty((n, steps))
    for i in range(n):
        kind = i % 4
        if kind == 0:
            out[i] = rng.uniform(-1.2, 1.2, steps) * a
        elif kind == 1:
            out[i] = rng.choice([-a, a], steps)
        elif kind == 2:
            half = int(rng.integers(2, 9))
            phase = int(rng.integers(0, 2 * half))
            out[i] = np.where(((np.arange(steps) + phase) // half) % 2 == 0, -a, a) * rng.uniform(0.5, 1.0)
        else:
            out[i] = rng.normal(0.0, 0.05, steps) * a
    return out


@pytest.mark.parametrize("overrides", [(), ("control=crawlab",)])
def test_the_core_agrees_with_the_old_resimulation_on_1000_random_sequences(overrides):
    task = _task(*overrides)
    commands = _sequences(task, 1000, seed=26)
    returns, rows = evaluate_sequences(task, commands)
    old_returns, old_rows, periods = _resimulated(task, commands)
    assert not np.isnan(rows).any()
    difference = _close(rows, old_rows)
    assert difference <= TOLERANCE, difference
    assert np.abs(returns - old_returns).max() <= TOLERANCE * np.maximum(np.abs(old_returns), 1.0).max()
    # Measured: 0, every row and return the same bits (test_the_core_gives_the_old_resimulations_bits).
    assert np.array_equal(rows, old_rows) and np.array_equal(returns, old_returns)
    # What the sequences exercised: flights and landings, and the compression stop.
    assert (rows[:, NAMES.index("max_height")] > 0.0).any()
    assert (rows[:, NAMES.index("max_compression")] == task.model.compression_limit).any() or \
        task.settings.name == "crawlab"
    if task.settings.landings is not None:
        assert sum(end < task.steps for end in periods) >= 100  # episodes ended by their landings


def test_the_core_gives_the_old_resimulations_bits():
    # Stronger than the tolerance asked: stopping the rod's step at every period's end and going
    # on changes nothing, so the core is the old approach to the last bit, for every reward.
    for task in (_task("control=crawlab", "control.reward=apex"), _task("control.reward=efficiency"),
                 _task("control.reward=height"), _task("control=crawlab", "control.landings=1")):
        commands = _sequences(task, 40, seed=7)
        returns, rows = evaluate_sequences(task, commands)
        old_returns, old_rows, _ = _resimulated(task, commands)
        assert np.array_equal(rows, old_rows) and np.array_equal(returns, old_returns)


# -- the design task shares the core ------------------------------------------

def _core_design_rows(task: ControlTask, ks: np.ndarray, zs: np.ndarray) -> np.ndarray:
    """The core's episode of the stutter command for each design (spring_k N/m, zeta), one row each."""
    segs = np.empty((4, simulator.COMMAND_MAX_SEGMENTS))
    n_seg = simulator.command_segments(float(COMMAND.stroke_down), float(COMMAND.stroke_up), float(COMMAND.pause),
                                       task.accel_max, task.velocity_max, *segs)
    params = task.rollout_params.copy()
    p = task.model
    spp, steps = task.samples_per_step, task.steps
    state = np.empty(core.STATE_SIZE)
    samples = np.empty((2, steps * spp + 1))
    rewards = np.empty(steps)
    rows = np.empty((len(ks), len(NAMES)))
    for i, (k, z) in enumerate(zip(ks.tolist(), zs.tolist())):
        c = 2.0 * z * np.sqrt(k * p.total_mass)
        params[core.P_ALPHA], params[core.P_C] = k, c
        params[core.P_N_SUB] = stepping.substeps(k, c, p.total_mass, p.spring_cubic, p.compression_limit,
                                                 p.sample_interval, task.min_substeps)
        core.start_episode(state, params, 0.0, steps, n_seg)
        core.run_episode(state, params, segs, np.zeros(steps), samples[0], samples[1], rewards, rows[i])
    return rows


@pytest.mark.parametrize("space", ["narrow", "broad"])
def test_the_design_batch_is_the_cores_episode_of_the_stutter_on_10000_designs(space):
    cfg = load([f"space={space}"])
    bounds = [(v.low, v.high) for v in (cfg.space.spring_k, cfg.space.zeta)]
    rng = np.random.default_rng(2026)
    ks = rng.uniform(*bounds[0], 5000)
    zs = rng.uniform(*bounds[1], 5000)
    task = _task()  # control=pogo: the paper's model, horizon and rod start, the 1 ms grid
    assert task.model == MODEL and task.steps * task.samples_per_step + 1 == MODEL.n_samples
    batch = Simulator(MODEL, COMMAND).evaluate_outcomes(ks, zs).values
    rows = _core_design_rows(task, ks, zs)
    assert not np.isnan(batch).any()
    assert _close(rows, batch) <= TOLERANCE
    assert np.array_equal(rows, batch)  # in fact the same bits: one step, stopped and resumed


def test_the_stutter_rollout_is_the_design_simulators_jump():
    task = _task()
    rollout = task.stutter_rollout(COMMAND)
    jump = Simulator(MODEL, COMMAND).simulate(task.design)
    assert np.array_equal(rollout.outcome_values, jump.outcome_values)
    assert np.array_equal(rollout.x, jump.x) and np.array_equal(rollout.x_a, jump.x_a)


# -- env, replay and batch: one kernel ------------------------------------------

def _env_episode(task: ControlTask, commands: np.ndarray):
    env = ControlEnv(task)
    env.reset(seed=0)
    rewards = []
    for u in commands / task.accel_max:
        _, reward, terminated, truncated, info = env.step(np.array([u]))
        assert not truncated
        rewards.append(reward)
        if terminated:
            return rewards, info
    raise AssertionError("the episode did not end")


def _grazing_commands(task: ControlTask) -> np.ndarray:
    """A hop whose landing only just reaches the stop, or only just misses it: small pushes after a
    full one, bisected on the scale of the second push until the compression is within 1 % of
    the limit (the grazing contacts of tests/test_grazing.py, through the limit rule)."""
    base = np.zeros(task.steps)
    base[:4] = -task.accel_max
    base[4:8] = task.accel_max
    lo, hi = 0.0, 1.0
    limit = task.model.compression_limit
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        trial = base.copy()
        trial[30:34] = -mid * task.accel_max
        if task.rollout(trial).outcomes["max_compression"] >= limit:
            hi = mid
        else:
            lo = mid
    trial = base.copy()
    trial[30:34] = -lo * task.accel_max
    return trial


@pytest.mark.parametrize("overrides", [(), ("control=crawlab",), ("control=crawlab", "control.reward=apex"),
                                       ("control.reward=efficiency",), ("control.reward=height",)])
def test_env_steps_replay_and_batch_are_one_kernel(overrides):
    task = _task(*overrides)
    commands = list(_sequences(task, 8, seed=11))
    commands.append(np.tile(np.r_[-np.ones(5), np.ones(5)], task.steps // 10) * task.accel_max)  # pumping
    commands.append(np.full(task.steps, -task.accel_max))  # into the bottom of the travel, and the stop
    commands.append(_grazing_commands(task))
    commands = np.array(commands)
    returns, rows = evaluate_sequences(task, commands)
    ended_early = 0
    for i, sequence in enumerate(commands):
        rollout = task.rollout(sequence)
        rewards, info = _env_episode(task, sequence)
        assert rewards == rollout.rewards.tolist()
        assert info["episode_return"] == rollout.episode_return == returns[i]
        assert info["episode_steps"] == rollout.steps
        assert list(info["outcomes"].values()) == rollout.outcome_values.tolist() == rows[i].tolist()
        assert info["x"] == rollout.x[-1] and info["xdot"] == rollout.xdot[-1]
        ended_early += rollout.steps < task.steps
    if task.settings.landings is not None:
        assert ended_early > 0


def test_a_landing_ends_the_episode_with_the_state_at_that_periods_end():
    task = _task("control=crawlab")
    commands = np.tile(np.r_[-np.ones(5), np.ones(5)], 40) * task.accel_max
    rollout = task.rollout(commands)
    assert rollout.steps < task.steps and rollout.x.shape[0] == rollout.steps * task.samples_per_step + 1
    # The same outcomes as a horizon of exactly those periods with landings off.
    short = _task("control=crawlab", "control.landings=null", f"control.horizon={rollout.steps * 0.01}")
    assert np.array_equal(short.rollout(commands[:rollout.steps]).outcome_values, rollout.outcome_values)


def test_partial_episodes_read_the_outcomes_off_the_state_without_changing_it():
    task = _task("control=crawlab", "control.landings=null")
    commands = _sequences(task, 1, seed=3)[0]
    env = ControlEnv(task)
    env.reset(seed=0)
    for k in range(150):
        env.step(np.array([commands[k] / task.accel_max]))
    first = env.partial_episode()
    assert env.partial_episode() == first  # reading does not finish the piece under way
    prefix = task.rollout(commands[:150])
    assert list(first["outcomes"].values()) == prefix.outcome_values.tolist()
    assert first["episode_steps"] == 150 and first["episode_return"] == prefix.episode_return
    for k in range(150, task.steps):
        env.step(np.array([commands[k] / task.accel_max]))
    assert env.partial_episode() is None


# -- an env step's work does not grow with its index ----------------------------

def test_an_env_step_does_one_periods_work_at_every_index():
    task = _task("control=crawlab", "control.landings=null")  # 400 steps
    rng = np.random.default_rng(4)
    env = ControlEnv(task)
    env.reset(seed=0)
    state = env._state  # the carried state: its counters say what each step did
    spp = task.samples_per_step
    bound = 4 * spp * task.n_sub + 2 * actuator.MAX_PHASES + 4  # contact steps, events and switches
    passes, samples = [], []
    for _ in range(task.steps):
        before = state[simulator.ROD_PASSES_LEFT], state[simulator.ROD_WRITTEN]
        env.step(rng.uniform(-1, 1, 1))
        passes.append(before[0] - state[simulator.ROD_PASSES_LEFT])
        samples.append(state[simulator.ROD_WRITTEN] - before[1])
    # Each step writes its own period's samples (into a window of that size) and no more, and
    # integrates only its own period: the loop passes are bounded by one period's.
    assert samples == [spp] * task.steps
    assert env._window.shape == (2, spp + 1)
    assert max(passes) <= bound and min(passes) >= 1
