"""Grazing contacts with the compression stop (issue 25, item 2).

A rod that only grazes the stop turns inside one contact step, with both of
the step's ends above x = -L. The simulator must find that contact as it finds
a hard impact; so must the scipy reference (solve_ivp checks events only at
its step ends too). The grazes here are built exactly: a linear undamped
spring under a constant force is a cosine, so its lowest point, and where it
falls inside the 0.1 ms contact step, are chosen.
"""

import math
from dataclasses import replace

import numpy as np
import pytest

from pogo_cli.physics import simulator as sim
from pogo_cli.physics.params import Design
from pogo_cli.physics.scipy_reference import simulate_converged_outcomes, simulate_converged_segments
from pogo_cli.physics.simulator import Simulator

from presets import COMMAND, MODEL

LINEAR = replace(MODEL, spring_cubic=0.0)
K = 5760.0
N_SAMPLES = 101  # 0.1 s: one graze, then the rod's rebound from the stop
N_SUB = 10


def _graze(depth, phase):
    """Start (x0 m, v0 m/s) of an undamped rod, no command, whose lowest point is ``depth`` m below
    the stop (negative: above it), reached at ``phase`` of the fourth contact step after 0.5 ms."""
    m, g, L = LINEAR.total_mass, LINEAR.gravity, LINEAR.compression_limit
    h = LINEAR.sample_interval / N_SUB
    x_eq = -m * g / K
    omega = math.sqrt(K / m)
    t_low = 0.0005 + (3.0 + phase) * h
    radius = x_eq + L + depth
    return x_eq - radius * math.cos(omega * t_low), -radius * omega * math.sin(omega * t_low)


def _kernel(x0, v0):
    m = LINEAR.total_mass
    out_x, out_v = np.empty((2, N_SAMPLES))
    result = sim.simulate_rod_outcomes_from(
        x0, v0, K, 0.0, m, LINEAR.actuator_mass / m, LINEAR.actuator_mass, LINEAR.gravity, 0.0,
        LINEAR.compression_limit, np.array([0.0]), np.array([0.0]), LINEAR.sample_interval, N_SUB,
        out_x, out_v)
    assert result[0] == N_SAMPLES
    return out_x, out_v, result[3]


@pytest.mark.parametrize("phase", [0.1, 0.5, 0.9])
@pytest.mark.parametrize("depth", [1e-11, 1e-10, 1e-9, 1e-8, 1e-7, 1e-6])
def test_a_grazing_contact_with_the_stop_matches_scipy_at_every_depth(depth, phase):
    x0, v0 = _graze(depth, phase)
    x, v, compression = _kernel(x0, v0)
    x_ref, v_ref = simulate_converged_segments(Design(K, 0.0), LINEAR, [0.0], np.array([0.0]), x0=x0,
                                               v0=v0, n_samples=N_SAMPLES)
    # Missing the contact leaves the rod about 5 x depth off (5e-11 m at the shallowest graze).
    np.testing.assert_allclose(x, x_ref, rtol=0, atol=2e-12)
    np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-9)
    assert compression == LINEAR.compression_limit
    # The stop held the rod: some sample sits on it, or the graze was shorter than a sample.
    assert x.min() >= -LINEAR.compression_limit


@pytest.mark.parametrize("depth", [-1e-9, -1e-7])
def test_a_turn_just_above_the_stop_is_no_contact(depth):
    x0, v0 = _graze(depth, 0.5)
    x, v, compression = _kernel(x0, v0)
    x_ref, _ = simulate_converged_segments(Design(K, 0.0), LINEAR, [0.0], np.array([0.0]), x0=x0, v0=v0,
                                           n_samples=N_SAMPLES)
    np.testing.assert_allclose(x, x_ref, rtol=0, atol=2e-12)
    assert compression == pytest.approx(LINEAR.compression_limit + depth, abs=1e-12)
    assert x.min() > -LINEAR.compression_limit


def test_the_stutter_design_that_grazes_the_stop_matches_scipy():
    # At 3535 N/m, zeta 0.0075 the stutter's rod touches the stop for about 18 us, 5 nm deep;
    # 0.8.0 missed that contact and jumped 1.6e-7 m too high.
    design = Design(3535.0, 0.0075)
    jump = Simulator(MODEL, COMMAND).simulate(design)
    reference = simulate_converged_outcomes(design, MODEL, COMMAND)
    np.testing.assert_allclose(jump.x, reference["x"], rtol=0, atol=1e-10)
    assert jump.max_height == pytest.approx(reference["max_height"], abs=1e-10)
    assert jump.outcomes["energy"] == pytest.approx(reference["energy"], rel=1e-9)
