"""The control task (issue 17): the actuator's limit rule, ControlTask, ControlEnv, `simulate --actions`.

Physics against scipy with the same zero-order hold; the limit rule at its
edges and, for random command sequences, its invariants (hypothesis); the env
against the one-call rollout, bit for bit.
"""

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pogo_cli.config.loader import load
from pogo_cli.physics import actuator
from pogo_cli.physics.params import Design
from pogo_cli.physics.scipy_reference import simulate_converged_segments
from pogo_cli.tasks.control.env import ControlEnv
from pogo_cli.tasks.control.task import ControlTask

from clihelp import assert_simulate_text, assert_usage_error, run_cli

A, V, LOW, HIGH = 63.2, 2.0, -0.008, 0.0


def _task(*overrides, design=None):
    return ControlTask.from_config(load(list(overrides)), design)


def _segments(commands, position=0.0, accel_max=A, velocity_max=V, low=LOW, high=HIGH, period=0.01):
    """The applied segments of a command sequence: (starts, accels, velocities, positions), end state."""
    commands = np.asarray(commands, dtype=float)
    buffers = [np.empty(len(commands) * actuator.MAX_PHASES + 1) for _ in range(4)]
    starts = np.arange(len(commands) + 1) * period
    n, p, w = actuator.applied_segments(commands, starts, position, accel_max, velocity_max, low, high,
                                        *buffers)
    return tuple(b[:n] for b in buffers), (p, w)


def _motion(segments, t):
    """x_a (m) and xdot_a (m/s) at times t from the segments (exact: piecewise-constant acceleration)."""
    starts, accels, vels, poss = segments
    j = np.clip(np.searchsorted(starts, t, "right") - 1, 0, len(starts) - 1)
    tau = t - starts[j]
    return poss[j] + vels[j] * tau + 0.5 * accels[j] * tau * tau, vels[j] + accels[j] * tau


# -- the limit rule at its edges --------------------------------------------

def test_full_downward_command_brakes_onto_the_bottom_and_rests_there():
    (starts, accels, vels, poss), (p, w) = _segments([-A] * 5)
    # -A until the braking envelope, +A (braking) until rest exactly at the bottom, then 0.
    assert accels.tolist() == [-A, A, 0.0]
    half = math.sqrt(0.008 / A)  # half the travel at -A, half braking: x = -0.004 at the switch
    assert starts[1] == pytest.approx(half, rel=1e-12) and starts[2] == pytest.approx(2 * half, rel=1e-12)
    assert (p, w) == (LOW, 0.0)
    assert poss[2] == LOW and vels[2] == 0.0


def test_the_speed_limit_makes_the_actuator_coast_at_V_and_then_brake_onto_the_end():
    # A long travel: u = +A from the bottom reaches V, coasts, then brakes onto the top.
    (starts, accels, vels, poss), (p, w) = _segments([A] * 100, position=-1.0, low=-1.0)
    assert accels.tolist() == [A, 0.0, -A, 0.0]
    assert vels[1] == V  # put exactly on the limit
    assert starts[1] == pytest.approx(V / A, rel=1e-12)
    # The coast ends where the envelope starts: x = high - V^2 / (2A).
    assert poss[2] == pytest.approx(-V * V / (2 * A), abs=1e-15)
    assert (p, w) == (HIGH, 0.0)


def test_at_rest_at_an_end_a_command_into_it_does_nothing_and_one_away_moves():
    (_, accels, _, _), (p, w) = _segments([A, A])
    assert accels.tolist() == [0.0] and (p, w) == (HIGH, 0.0)
    (_, accels, _, _), (p, w) = _segments([-A, -A, -A], position=LOW)
    assert accels.tolist() == [0.0] and (p, w) == (LOW, 0.0)
    (_, accels, _, _), _ = _segments([A / 2], position=LOW)
    assert accels.tolist() == [A / 2]


def test_commands_beyond_A_are_clipped():
    (_, accels, _, _), _ = _segments([-10 * A], position=-0.004)
    assert accels[0] == -A


def test_on_the_envelope_a_weaker_brake_is_overridden_by_A():
    # Moving up at exactly the envelope's speed: the rule brakes at A whatever u says.
    w = math.sqrt(2 * A * 0.002)
    assert actuator.applied_acceleration(-0.002, w, 0.0, A, V, LOW, HIGH) == -A
    assert actuator.applied_acceleration(-0.002, w, A, A, V, LOW, HIGH) == -A
    assert actuator.applied_acceleration(-0.002, -w, 0.0, A, V, LOW, HIGH) == 0.0  # moving away: free
    # Just inside the envelope (beyond the tolerance) the command applies.
    assert actuator.applied_acceleration(-0.002 - 1e-9, w, 5.0, A, V, LOW, HIGH) == 5.0


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-2 * A, 2 * A, allow_nan=False), min_size=1, max_size=40),
       st.floats(LOW, HIGH))
def test_random_commands_never_leave_the_travel_exceed_V_or_A(commands, start):
    segments, (p, w) = _segments(commands, position=start)
    starts, accels, vels, poss = segments
    assert np.all(np.abs(accels) <= A)
    t = np.linspace(0.0, 0.01 * len(commands), 20 * len(commands) + 1)
    x_a, xdot_a = _motion(segments, t)
    assert np.all(x_a >= LOW - 1e-12) and np.all(x_a <= HIGH + 1e-12)
    assert np.all(np.abs(xdot_a) <= V * (1 + 1e-12))
    # The braking envelope holds at every switch: the actuator can always stop before an end.
    up, down = vels > 0, vels < 0
    assert np.all(poss[up] + vels[up] ** 2 / (2 * A) <= HIGH + 1e-9)
    assert np.all(poss[down] - vels[down] ** 2 / (2 * A) >= LOW - 1e-9)
    # Continuity: each segment starts where the previous one's motion ends.
    if len(starts) > 1:
        dt = np.diff(starts)
        assert np.allclose(poss[:-1] + vels[:-1] * dt + 0.5 * accels[:-1] * dt * dt, poss[1:], atol=1e-12)
        assert np.allclose(vels[:-1] + accels[:-1] * dt, vels[1:], atol=1e-12)
    assert LOW <= p <= HIGH and abs(w) <= V


# -- physics against scipy with the same zero-order hold --------------------

def _inside_commands(task, amplitude):
    """Blocks of four periods (-a, +a, +a, -a), a drawn per block from [0, amplitude]: each block
    returns the actuator to its start at rest, having swung a dt^2 below it, far from every limit."""
    a = np.random.default_rng(4).uniform(0.0, amplitude, task.steps // 4 + 1)
    return (np.repeat(a, 4) * np.tile([-1.0, 1.0, 1.0, -1.0], a.shape[0]))[:task.steps]


@pytest.mark.parametrize("overrides, design, amplitude, hops", [
    (("control.actuator_start=-0.002",), Design(5760.0, 0.01), 40.0, True),
    (("control.actuator_start=-0.002",), Design(3605.0, 0.0), 40.0, True),
    # The authors' settings: a linear spring, from the static compression, A = 10 m/s^2.
    (("control=crawlab", "control.landings=null"), Design(5760.0, 0.01), 8.0, False),
])
def test_commands_inside_the_limits_match_scipy_with_the_same_zero_order_hold(overrides, design, amplitude,
                                                                              hops):
    task = _task(*overrides, design=design)
    commands = _inside_commands(task, amplitude)
    rollout = task.rollout(commands)
    n = rollout.steps
    # Inside the limits the rule applies every command as it is (a repeated one extends its segment).
    periods = task.period_starts(n)[:-1]
    assert np.isin(rollout.segment_starts, periods).all()
    index = np.searchsorted(rollout.segment_starts, periods, "right") - 1
    assert np.array_equal(rollout.segment_accels[index], commands[:n])
    x0, v0 = task.rod_start
    xs, vs = simulate_converged_segments(design, task.model, rollout.segment_starts, rollout.segment_accels,
                                         x0=x0, v0=v0, n_samples=rollout.x.shape[0])
    assert np.max(np.abs(rollout.x - xs)) < 1e-8
    assert np.max(np.abs(rollout.xdot - vs)) < 1e-6
    # Where it hops, lift-off, touchdown and the stop are exercised.
    assert (rollout.outcomes["max_height"] > 0.0) == hops


def test_crawlab_starts_on_the_static_compression_and_stays_there_without_a_command():
    task = _task("control=crawlab", "control.landings=null")
    p = task.model
    x0, v0 = task.rod_start
    assert x0 == -p.total_mass * p.gravity / p.spring_k and v0 == 0.0
    rollout = task.rollout(np.zeros(task.steps))
    assert np.max(np.abs(rollout.x - x0)) < 1e-12 and rollout.outcomes["max_height"] == x0


# -- the env and the rollout are one simulation -----------------------------

@pytest.mark.parametrize("overrides", [(), ("control=crawlab",), ("control.reward=height",),
                                       ("control.reward=efficiency",)])
def test_env_steps_give_the_rollouts_bits(overrides):
    task = _task(*overrides)
    rng = np.random.default_rng(5)
    actions = rng.uniform(-1, 1, task.steps)
    env = ControlEnv(task)
    env.reset(seed=0)
    rewards, k = [], 0
    while True:
        _, reward, terminated, truncated, info = env.step([actions[k]])
        rewards.append(reward)
        k += 1
        assert not truncated
        if terminated:
            break
    rollout = task.rollout(actions * task.accel_max)
    assert rollout.steps == k
    assert rewards == rollout.rewards.tolist()
    assert info["outcomes"] == rollout.outcomes
    assert info["x"] == rollout.x[-1] and info["xdot"] == rollout.xdot[-1]


def test_a_prefix_of_the_episode_is_the_same_simulation():
    task = _task()
    commands = np.random.default_rng(1).uniform(-A, A, task.steps)
    whole = task.rollout(commands)
    half = task.rollout(commands[:50])
    assert np.array_equal(half.x, whole.x[:half.x.shape[0]])
    assert np.array_equal(half.xdot, whole.xdot[:half.x.shape[0]])


def test_the_episode_ends_after_the_landings_and_the_return_sums_the_heights():
    task = _task("control=crawlab")
    env = ControlEnv(task)
    env.reset(seed=0)
    total, steps = 0.0, 0
    # Pumping at about the rod's natural period: two hops within the 400 periods.
    commands = np.tile(np.r_[-np.ones(5), np.ones(5)], 40)
    while True:
        _, reward, terminated, _, info = env.step([commands[steps]])
        total += reward
        steps += 1
        if terminated:
            break
    assert info["landings"] == 2 and steps < task.steps
    rollout = task.rollout(commands * task.accel_max)
    assert rollout.steps == steps and rollout.episode_return == total
    spp = task.samples_per_step
    assert rollout.rewards.tolist() == [float(rollout.x[(k + 1) * spp]) for k in range(steps)]
    with pytest.raises(RuntimeError, match="reset"):
        env.step([0.0])


def test_max_height_and_efficiency_rewards_come_at_the_end_from_the_outcomes():
    commands = np.random.default_rng(2).uniform(-A, A, 100)
    height = _task().rollout(commands)
    assert np.all(height.rewards[:-1] == 0.0) and height.rewards[-1] == height.outcomes["max_height"]
    efficiency = _task("control.reward=efficiency").rollout(commands)
    assert efficiency.rewards[-1] == height.outcomes["max_height"] / height.outcomes["energy"]


@pytest.mark.parametrize("overrides", [(), ("control=crawlab",), ("control.observe_design=true",)])
def test_the_env_passes_gymnasiums_and_sb3s_checkers(overrides):
    from gymnasium.utils.env_checker import check_env as gymnasium_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    task = _task(*overrides)
    bounds = ((0.0, 11520.0), (0.0, 0.02)) if task.settings.observe_design else None
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check(ControlEnv(task, design_bounds=bounds), warn=True)
    gymnasium_check(ControlEnv(task, design_bounds=bounds), skip_render_check=True)


def test_observations_are_normalised_and_can_carry_the_design():
    task = _task("control.observe_design=true", design=Design(5760.0, 0.01))
    env = ControlEnv(task, design_bounds=((0.0, 11520.0), (0.0, 0.02)))
    obs, _ = env.reset(seed=0)
    assert obs.tolist() == [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0]  # at rest, actuator at the top
    obs, *_ = env.step([-1.0])
    assert obs[4] == np.float32(0.01) and obs[3] < 0.0 and obs[5:].tolist() == [0.0, 0.0]


def test_training_starts_are_drawn_from_the_seed_and_evaluation_starts_are_fixed():
    task = _task("control=crawlab")
    starts = [ControlEnv(task, training=True).reset(seed=s)[1]["actuator_start"] for s in (0, 0, 1)]
    assert starts[0] == starts[1] != starts[2] and all(-0.008 <= s <= 0.0 for s in starts)
    assert ControlEnv(task).reset(seed=3)[1]["actuator_start"] == -0.004


def test_control_settings_the_grid_cannot_honour_are_refused(capsys):
    from pogo_cli.errors import UsageError

    with pytest.raises(UsageError, match="control.dt: 0.0015 s is not a whole number"):
        _task("control.dt=0.0015")
    with pytest.raises(UsageError, match="control.horizon: 0.995 s is not a whole number"):
        _task("control.horizon=0.995")
    assert_usage_error(capsys, "config", "show", "control.actuator_start=-0.01", contains="actuator_start")


# -- pogo simulate --actions ------------------------------------------------

def _actions_file(tmp_path, values, header="accel"):
    path = tmp_path / "actions.csv"
    path.write_text(header + "\n" + "".join(f"{v!r}\n" for v in values))
    return path


def test_simulate_actions_prints_the_rollouts_outcomes_with_the_design_keys(capsys, tmp_path):
    commands = np.random.default_rng(3).uniform(-A, A, 100).tolist()
    path = _actions_file(tmp_path, commands)
    code, out, err = run_cli(capsys, "simulate", "--actions", str(path), "--spring-k", "3605",
                             "--zeta", "0", "--format", "json")
    assert (code, err) == (0, "")
    data = json.loads(out)
    code, design_out, _ = run_cli(capsys, "simulate", "--spring-k", "3605", "--zeta", "0", "--format", "json")
    assert list(data) == list(json.loads(design_out))
    outcomes = _task(design=Design(3605.0, 0.0)).rollout(commands).outcomes
    assert data["max_height"] == outcomes["max_height"] and data["energy"] == outcomes["energy"]
    assert data["sums"] == [outcomes[n] for n in ("sum_x", "sum_xdot", "sum_xa", "sum_xadot")]


def test_simulate_actions_text_output_is_exact(capsys, tmp_path):
    commands = [-A] * 3 + [A] * 3 + [0.0] * 4 + [A] * 4 + [-A] * 4 + [0.0] * 82
    code, out, _ = run_cli(capsys, "simulate", "--actions", str(_actions_file(tmp_path, commands)))
    assert code == 0
    # The golden values; the lines, their order and padding follow the registry (physics.outcomes).
    assert_simulate_text(out, {
        "spring_k": "5760 N/m",
        "zeta": "0.01",
        "max_height": "0.0139807569 m",
        "sum_x": "5.65866638 m",
        "sum_xdot": "-0.448018978 m/s",
        "sum_xa": "-7.03399198 m",
        "sum_xadot": "-7.99602217 m/s",
        "apex_time": "0.162 s",
        "energy": "0.211601785 J",
        "peak_power": "6.69598238 W",
        "max_compression": "0.00414247508 m",
        "command_energy": "1.5213504 J"})


@pytest.mark.parametrize("content, message", [
    ("acc\n1\n", "no column accel in the header (acc)"),
    ("accel\n1\nabc\n", "line 3: accel 'abc' is not a number"),
    ("accel\nnan\n", "line 2: accel 'nan' is not finite"),
    ("accel\n", "no commands"),
    ("", "the actions file is empty"),
    ("accel,accel\n1,2\n", "the column accel appears 2 times"),
    ("accel,x\n1\n", "line 2 has 1 fields, the header 2"),
    ("accel\n" + "0\n" * 101, "101 commands, but control.horizon 1.0 s / control.dt 0.01 s is 100 periods: "
                             "the horizon needs 100 commands, one per period"),
    ("accel\n" + "0\n" * 99, "99 commands, but control.horizon 1.0 s / control.dt 0.01 s is 100 periods: "
                            "the horizon needs 100 commands, one per period"),
    ("accel\n1\n", "1 command, but control.horizon 1.0 s / control.dt 0.01 s is 100 periods: "
                   "the horizon needs 100 commands, one per period"),
    ("accel\n1_000\n", "line 2: accel '1_000' is not a number"),
    ("accel\n0\n\u0661\n", "line 3: accel '\u0661' is not a number"),
    ("accel\n0\n\"1\n", "line 3: not a valid CSV row (a quote opened here is never closed)"),
    ("accel\n\"1\n2\n", "line 2: not a valid CSV row (a quote opened here is never closed)"),
    ("accel\n0\n\"1\"x\n", "line 3: not a valid CSV row (',' expected after '\"')"),
    ("accel,note\n0,\"a\nb\"\n1,x,y\n", "line 4 has 3 fields, the header 2"),
    ("accel\n" + "1" * 200_000 + "\n", "line 2: not a valid CSV row (field larger than field limit (131072))"),
    ("\x1b[31maccel2\n1\n", "no column accel in the header (\\x1b[31maccel2)"),
])
def test_bad_actions_files_get_one_line_and_exit_2(capsys, tmp_path, content, message):
    path = tmp_path / "actions.csv"
    path.write_text(content)
    assert_usage_error(capsys, "simulate", "--actions", str(path), contains=message)


def test_actions_with_designs_or_half_a_design_are_usage_errors(capsys, tmp_path):
    path = _actions_file(tmp_path, [0.0])
    assert_usage_error(capsys, "simulate", "--actions", str(path), "--designs", str(path),
                       contains="--actions cannot be combined with --designs")
    assert_usage_error(capsys, "simulate", "--actions", str(path), "--zeta", "0",
                       contains="give both --spring-k and --zeta, or neither")
    assert_usage_error(capsys, "simulate", "--actions", str(tmp_path / "missing.csv"),
                       contains="cannot read actions file")


def test_actions_files_a_user_saves_oddly_still_read(capsys, tmp_path):
    path = tmp_path / "odd.csv"
    path.write_bytes(b"\n\n\xef\xbb\xbfaccel,note\r\n-63.2,down\r\n\r\n63.2,up\r\n" + b"0,\"rest,\r\nstill\"\r\n" * 98)
    code, out, err = run_cli(capsys, "simulate", "--actions", str(path), "--format", "json")
    assert code == 0, err
    expected = _task().rollout([-63.2, 63.2] + [0.0] * 98).outcomes["max_height"]
    assert json.loads(out)["max_height"] == expected
    utf16 = tmp_path / "utf16.csv"
    utf16.write_bytes("accel\n1\n".encode("utf-16"))
    assert_usage_error(capsys, "simulate", "--actions", str(utf16), contains="save it as UTF-8 (CSV columns accel)")


def test_a_device_or_pipe_is_read_only_up_to_the_limit(capsys):
    assert_usage_error(capsys, "simulate", "--actions", "/dev/zero", contains="over the 16 MiB limit")


def test_a_replay_uses_the_models_design_and_control_refuses_sections_it_never_reads(capsys, tmp_path):
    commands = [-A, A] + [0.0] * 98
    path = _actions_file(tmp_path, commands)
    code, out, err = run_cli(capsys, "simulate", "--actions", str(path), "model.spring_k=3605", "model.zeta=0",
                             "--format", "json")
    assert code == 0, err
    assert json.loads(out)["max_height"] == _task(design=Design(3605.0, 0.0)).rollout(commands).outcomes["max_height"]
    for override, why in (("reward=target", "its reward is control.reward"),
                          ("space=broad", "its design is model.spring_k and model.zeta"),
                          ("env.observation=series", "its env is ControlEnv (control.*)")):
        assert_usage_error(capsys, "run", "task=control", override, "--db", str(tmp_path / "never.db"),
                           contains=f"not used by task=control ({why}); drop it")
    assert not (tmp_path / "never.db").exists()


def test_a_horizon_over_the_simulators_step_budget_is_refused(capsys, tmp_path):
    path = _actions_file(tmp_path, [0.0])
    assert_usage_error(capsys, "simulate", "--actions", str(path), "--spring-k", "1e6", "--zeta", "10",
                       "control.horizon=100", contains="control.horizon: 1e+06 N/m with zeta 10 over 100 s needs "
                       "96,800,000 integration steps per episode")
