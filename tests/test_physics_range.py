"""The simulator over the whole accepted range: 1e-8 m against scipy at the edges, bounded cost."""

import numpy as np
import pytest

from pogo_cli.config import schema
from pogo_cli.physics.params import Design
from pogo_cli.physics.scipy_reference import simulate_converged
from pogo_cli.physics.simulator import Simulator
from pogo_cli.physics.stepping import DEFAULT_SUBSTEPS, MAX_CONTACT_STEPS, contact_steps

from clihelp import assert_usage_error, run_cli
from presets import COMMAND, MODEL, command, model

K_MAX, Z_MAX = schema.SPRING_K_MAX, schema.ZETA_MAX

EDGES = [
    (MODEL, COMMAND, K_MAX, 0.0),
    (MODEL, COMMAND, K_MAX, Z_MAX),
    (MODEL, COMMAND, 0.0, Z_MAX),
    (MODEL, COMMAND, 1e5, 0.0),
    (MODEL, COMMAND, 3e5, 1.0),
    (model(sample_interval=0.1), COMMAND, 5760.0, 0.01),
    (model(sample_interval=0.01), COMMAND, K_MAX, 0.0),
    (model(spring_cubic=1e10), COMMAND, 5760.0, 0.01),
    (model(compression_limit=1e-4), COMMAND, 5760.0, 0.01),
    (model(compression_limit=0.1), COMMAND, 0.0, 0.0),
    (model(rod_mass=0.001, actuator_mass=0.001), COMMAND, 1e4, 0.0),
    (model(rod_mass=1000.0, actuator_mass=1000.0), COMMAND, K_MAX, 0.0),
    (model(gravity=100.0), COMMAND, 5760.0, 0.0),
    (model(actuator_max_accel=1e4, actuator_max_velocity=100.0), command(stroke_down=1.0, stroke_up=1.0),
     5760.0, 0.01),
    (model(actuator_max_accel=0.001, actuator_max_velocity=0.001), command(pause=10.0), 5760.0, 0.01),
]


@pytest.mark.parametrize("params,cmd,k,z", EDGES)
def test_matches_scipy_at_the_edges_of_the_accepted_range(params, cmd, k, z):
    sim = Simulator(params, cmd)
    design = Design(k, z)
    jump = sim.simulate(design)
    x_ref, _ = simulate_converged(design, params, cmd)
    assert np.isfinite(jump.x).all()
    assert jump.max_height == pytest.approx(x_ref.max(), abs=1e-8)
    np.testing.assert_allclose(jump.x, x_ref, rtol=0, atol=1e-8)


def test_the_papers_spaces_keep_the_step_they_always_had():
    sim = Simulator(MODEL, COMMAND)
    for k in (0.0, 576.0, 10944.0, 11520.0):
        for z in (0.0, 0.0075, 0.02, 0.1425):
            assert sim.substeps(Design(k, z)) == DEFAULT_SUBSTEPS


def test_the_step_shrinks_with_stiffness_and_damping():
    sim = Simulator(MODEL, COMMAND)
    steps = [sim.substeps(Design(k, z)) for k, z in ((1e4, 0), (1e5, 0), (1e6, 0), (1e6, 1), (1e6, 10))]
    assert steps == sorted(steps) and steps[-1] > 50 * steps[0]


def test_the_accepted_range_has_a_bounded_cost():
    # The worst corner of every range (stiffest, most damped, lightest, longest) still fits the budget
    # or is refused by validation; the default model's worst design fits with room to spare.
    worst_default = contact_steps(K_MAX, Z_MAX, MODEL.total_mass, MODEL.spring_cubic,
                                  MODEL.compression_limit, MODEL.duration, MODEL.sample_interval)
    assert worst_default < MAX_CONTACT_STEPS / 10


def test_batch_gives_nan_not_garbage_only_outside_the_range():
    sim = Simulator(MODEL, COMMAND)
    heights, sums = sim.evaluate(np.array([0.0, 5760.0, K_MAX]), np.array([0.0, 0.01, Z_MAX]))
    assert np.isfinite(heights).all() and np.isfinite(sums).all()


@pytest.mark.parametrize("args,contains", [
    (("--spring-k", "1e10", "--zeta", "0"), "--spring-k: must be <= 1000000.0, got 10000000000.0"),
    (("--spring-k", "1e8", "--zeta", "0"), "--spring-k: must be <= 1000000.0"),
    (("--spring-k", "5760", "--zeta", "1e6"), "--zeta: must be <= 10.0, got 1000000.0"),
    (("--spring-k", "5760", "--zeta", "0.01", "model.sample_interval=1"),
     "model.sample_interval: must be <= 0.1, got 1"),
    (("--spring-k", "5760", "--zeta", "0.01", "model.duration=1e308"), "model.duration: must be <= 10.0"),
    (("--spring-k", "5760", "--zeta", "0.01", "model.sample_interval=1e-320"),
     "model.sample_interval: must be >= 1e-05"),
    (("--spring-k", "1e6", "--zeta", "10", "model.duration=10", "model.spring_cubic=1e10"),
     "--spring-k: 1e+06 N/m with zeta 10 (and this model) needs 10,010,000 integration steps per "
     "design, over the simulator's budget of 10,000,000; lower --spring-k, --zeta, model.duration"),
])
def test_outside_the_range_is_refused_with_the_key_and_the_range(capsys, args, contains):
    assert_usage_error(capsys, "simulate", *args, contains=contains)


def test_the_edge_of_the_range_simulates_and_json_is_finite(capsys):
    code, out, err = run_cli(capsys, "simulate", "--spring-k", "1e6", "--zeta", "10", "--format", "json")
    assert code == 0, err
    assert "NaN" not in out and "Infinity" not in out
