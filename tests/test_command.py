import math

import numpy as np
import pytest

from pogo_cli.config import schema
from pogo_cli.errors import UsageError
from pogo_cli.physics.command import JumpCommand

from presets import COMMAND, MODEL, command, model

REF = MODEL
PAUSE = 0.75 / 11.13


def test_reference_impulse_sequence_is_bang_bang():
    cmd = JumpCommand.build(REF, COMMAND)
    t1 = math.sqrt(0.008 / 63.2)
    assert t1 == pytest.approx(0.0112509, abs=1e-7)
    expected = [0, t1, 2 * t1, 2 * t1 + PAUSE, 3 * t1 + PAUSE, 4 * t1 + PAUSE]
    np.testing.assert_allclose(cmd.impulse_times, expected, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(cmd.impulse_amplitudes, [-1, 2, -1, 1, -2, 1])
    assert cmd.accel_max == 63.2


def test_acceleration_switches_just_after_each_impulse():
    cmd = JumpCommand.build(REF, COMMAND)
    t1 = cmd.impulse_times[1]
    assert cmd.acceleration(0.0) == 0.0
    assert cmd.acceleration(1e-9) == -63.2
    assert cmd.acceleration(t1) == -63.2
    assert cmd.acceleration(t1 + 1e-9) == 63.2
    assert cmd.acceleration(cmd.end_time + 1e-9) == 0.0


@pytest.mark.parametrize("preset", [MODEL, model(gravity=9.81, actuator_max_accel=10.0,
                                                                actuator_max_velocity=1.0)])
def test_moves_reach_the_strokes_and_end_at_rest(preset):
    cmd = JumpCommand.build(preset, COMMAND)
    down_end = cmd.impulse_times[2]
    up_end = cmd.impulse_times[5]
    assert cmd.position(down_end) == pytest.approx(-0.008, abs=1e-15)
    assert cmd.velocity(down_end) == pytest.approx(0.0, abs=1e-14)
    assert cmd.position(up_end) == pytest.approx(0.0, abs=1e-15)
    assert cmd.velocity(up_end) == pytest.approx(0.0, abs=1e-14)
    # Pause: at rest at the bottom of the stroke.
    assert cmd.position(down_end + 0.5 * PAUSE) == pytest.approx(-0.008, abs=1e-15)
    assert cmd.velocity(down_end + 0.5 * PAUSE) == pytest.approx(0.0, abs=1e-14)


def test_analytic_motion_matches_integrated_acceleration():
    # A grid that contains every switch integrates the piecewise-constant
    # acceleration exactly (velocity piecewise linear, trapezoids exact for it).
    cmd = JumpCommand.build(REF, COMMAND)
    t = np.union1d(np.linspace(0.0, 0.2, 20_001), cmd.impulse_times)
    dt = np.diff(t)
    acc_mid = cmd.acceleration(0.5 * (t[1:] + t[:-1]))
    vel = np.concatenate([[0.0], np.cumsum(acc_mid * dt)])
    pos = np.concatenate([[0.0], np.cumsum(0.5 * (vel[1:] + vel[:-1]) * dt)])
    np.testing.assert_allclose(vel, cmd.velocity(t), rtol=0, atol=1e-12)
    np.testing.assert_allclose(pos, cmd.position(t), rtol=0, atol=1e-14)


def test_peak_speed_of_the_reference_move_is_below_the_limit():
    cmd = JumpCommand.build(REF, COMMAND)
    t1 = cmd.impulse_times[1]
    assert cmd.velocity(t1) == pytest.approx(-63.2 * math.sqrt(0.008 / 63.2), rel=1e-12)
    assert cmd.velocity(t1) == pytest.approx(-0.7111, abs=1e-4)
    t = np.linspace(0, cmd.end_time, 20001)
    assert np.abs(cmd.velocity(t)).max() <= abs(cmd.velocity(t1)) < 2.0


def test_bang_coast_bang_when_the_velocity_limit_is_reached():
    params = model(actuator_max_velocity=0.5)
    cmd = JumpCommand.build(params, COMMAND)
    ta = 0.5 / 63.2
    tc = 0.008 / 0.5 - ta
    np.testing.assert_allclose(cmd.impulse_times[:4], [0, ta, ta + tc, 2 * ta + tc], atol=1e-15)
    np.testing.assert_array_equal(cmd.impulse_amplitudes, [-1, 1, 1, -1, 1, -1, -1, 1])
    t = np.linspace(0, cmd.end_time, 200001)
    assert np.abs(cmd.velocity(t)).max() == pytest.approx(0.5, rel=1e-12)
    assert cmd.position(2 * ta + tc) == pytest.approx(-0.008, abs=1e-15)
    assert cmd.position(cmd.end_time) == pytest.approx(0.0, abs=1e-15)


def test_zero_pause_merges_the_middle_impulses():
    cmd = JumpCommand.build(REF, command(pause=0.0))
    np.testing.assert_array_equal(cmd.impulse_amplitudes, [-1, 2, -2, 1])  # -1 and +1 cancel at 2 t1
    assert cmd.position(cmd.end_time) == pytest.approx(0.0, abs=1e-15)


def test_idle_command_has_no_impulses():
    cmd = JumpCommand.build(REF, command(stroke_down=0.0, stroke_up=0.0))
    assert cmd.impulse_times.size == 0
    assert np.all(cmd.acceleration(np.linspace(0, 1, 11)) == 0.0)


def test_step_components_sum_to_the_command():
    cmd = JumpCommand.build(REF, COMMAND)
    t = np.linspace(0, 0.15, 3001)
    np.testing.assert_allclose(cmd.step_response_components(t).sum(axis=0), cmd.acceleration(t),
                               atol=1e-12)


@pytest.mark.parametrize("key,value", [("stroke_down", -0.001), ("pause", float("nan")),
                                       ("stroke_up", float("inf")), ("pause", "0.1")])
def test_bad_command_values_name_the_key(key, value):
    values = dict(vars(COMMAND), **{key: value})
    with pytest.raises(UsageError, match=f"^command.{key}: "):
        schema.validate_section(schema.CommandConfig, values, "command")


@pytest.mark.parametrize("key,value", [("rod_mass", 0.0), ("actuator_mass", -1.0),
                                       ("gravity", float("nan")), ("actuator_max_accel", float("inf")),
                                       ("duration", 0.0), ("compression_limit", -0.008),
                                       ("spring_cubic", -1.0), ("rod_mass", "0.175"),
                                       ("duration", 1e308), ("sample_interval", 1e-320)])
def test_bad_model_values_name_the_key(key, value):
    values = dict(vars(MODEL), **{key: value})
    with pytest.raises(UsageError, match=f"^model.{key}: "):
        schema.validate_section(schema.ModelConfig, values, "model")


def test_unknown_model_key_is_named():
    with pytest.raises(UsageError, match="^model.mass: unknown config key$"):
        schema.validate_section(schema.ModelConfig, dict(vars(MODEL), mass=1.0), "model")


def test_string_model_value_is_rejected():
    with pytest.raises(UsageError, match="^model.gravity: expected a number, got 'fast'$"):
        schema.validate_section(schema.ModelConfig, dict(vars(MODEL), gravity="fast"), "model")


def test_missing_model_key_is_named():
    values = dict(vars(MODEL))
    del values["gravity"]
    with pytest.raises(UsageError, match="^model.gravity: missing"):
        schema.validate_section(schema.ModelConfig, values, "model")
