"""One kernel call for designs with their own command: the same bits as one Simulator per design.

The reference is pogo 0.5's path, kept as ``simulate_outcomes_grouped`` /
``DesignProblem.evaluate_per_design``: a JumpCommand and a Simulator per
distinct command, one batch call each. Every comparison is exact
(np.array_equal, NaN rows equal).
"""

import math
import os
import subprocess
import sys
from dataclasses import replace

import numba
import numpy as np
import pytest

from pogo_cli.config.loader import load_problem
from pogo_cli.physics import simulator as S
from pogo_cli.physics.command import CommandParams, JumpCommand
from pogo_cli.physics.outcomes import NAMES

from presets import COMMAND, MODEL

# Every model key a design may set (not the grid), with ranges that include
# coasting moves (a low velocity limit) and stiff, damped and soft rods.
MODEL_RANGES = {"spring_k": (0.0, 11520.0), "zeta": (0.0, 0.05), "rod_mass": (0.05, 0.5),
                "actuator_mass": (0.3, 2.0), "gravity": (1.0, 10.0), "spring_cubic": (0.0, 1e8),
                "compression_limit": (0.004, 0.02), "actuator_max_accel": (10.0, 200.0),
                "actuator_max_velocity": (0.05, 3.0)}
COMMAND_RANGES = {"stroke_down": (0.0, 0.02), "stroke_up": (0.0, 0.02), "pause": (0.0, 0.5)}


def _random_parameters(n, seed):
    """n (model, command) pairs over MODEL_RANGES and COMMAND_RANGES, with exact zeros and ties mixed in."""
    rng = np.random.default_rng(seed)
    pairs = []
    for i in range(n):
        m = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in MODEL_RANGES.items()}
        c = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in COMMAND_RANGES.items()}
        if i % 7 == 0:
            c["pause"] = 0.0  # the up move starts where the down move ends: merged impulses
        if i % 11 == 0:
            c["stroke_down"] = 0.0
        if i % 13 == 0:
            c["stroke_up"] = 0.0
        if i % 17 == 0:
            c["stroke_down"] = c["stroke_up"] = 0.0  # no command at all
        if i % 19 == 0:  # exactly at the bang-bang / bang-coast-bang boundary
            c["stroke_down"] = m["actuator_max_velocity"] ** 2 / m["actuator_max_accel"]
        pairs.append((replace(MODEL, **m), CommandParams(**c)))
    return pairs


def _reference_motion(model, command):
    """JumpCommand's own samples of x_a and xdot_a (numpy), and their sums."""
    jump_command = JumpCommand.build(model, command)
    t = np.arange(model.n_samples) * model.sample_interval
    x_a, xdot_a = jump_command.position(t), jump_command.velocity(t)
    return jump_command, x_a, xdot_a, (S.sequential_sum(x_a), S.sequential_sum(xdot_a))


def _segments(model, command):
    starts, accels, vels, poss = (np.empty(S.COMMAND_MAX_SEGMENTS) for _ in range(4))
    count = S.command_segments(command.stroke_down, command.stroke_up, command.pause,
                               model.actuator_max_accel, model.actuator_max_velocity,
                               starts, accels, vels, poss)
    return count, starts, accels, vels, poss


@pytest.mark.parametrize("strokes", [
    (0.008, 0.008, 0.0673854447439353), (0.0, 0.0, 0.3), (0.0, 0.005, 0.0), (0.005, 0.0, 0.0),
    (0.008, 0.008, 0.0), (1e-30, 0.008, 0.0), (0.008, 1e-30, 1e-13), (0.9, 0.4, 2.0),
    (2.0 ** 2 / 63.2, 2.0 ** 2 / 63.2, 0.0),
])
def test_the_batch_builder_makes_jump_commands_segments_bit_for_bit(strokes):
    down, up, pause = strokes
    command = CommandParams(down, up, pause)
    reference, x_a, xdot_a, reference_sums = _reference_motion(MODEL, command)
    count, starts, accels, vels, poss = _segments(MODEL, command)
    assert np.array_equal(starts[:count], reference.segment_starts)
    assert np.array_equal(accels[:count], reference.segment_accels)
    assert np.array_equal(vels[:count], reference.segment_velocities)
    assert np.array_equal(poss[:count], reference.segment_positions)
    sums = S.sampled_actuator_sums(starts, accels, vels, poss, count, MODEL.n_samples, MODEL.sample_interval)
    assert sums == reference_sums
    # The Simulator's samples (the compiled builder) are JumpCommand's.
    sim = S.Simulator(MODEL, command)
    assert np.array_equal(sim.x_a, x_a) and np.array_equal(sim.xdot_a, xdot_a)
    assert sim.actuator_sums == reference_sums
    assert np.array_equal(sim._seg_starts, reference.segment_starts)
    assert np.array_equal(sim._seg_accels, reference.segment_accels)


def test_random_commands_and_actuator_limits_build_the_same_segments_and_sums():
    pairs = _random_parameters(400, seed=1)
    commands = np.array([[c.stroke_down, c.stroke_up, c.pause, m.actuator_max_accel, m.actuator_max_velocity]
                         for m, c in pairs])
    offsets, starts, accels, sums = S.command_segments_batch(commands, MODEL.n_samples, MODEL.sample_interval)
    coasting = 0
    for i, (model, command) in enumerate(pairs):
        reference, x_a, xdot_a, reference_sums = _reference_motion(model, command)
        assert np.array_equal(starts[offsets[i]:offsets[i + 1]], reference.segment_starts)
        assert np.array_equal(accels[offsets[i]:offsets[i + 1]], reference.segment_accels)
        assert tuple(sums[i]) == reference_sums
        sim = S.Simulator(model, command)
        assert np.array_equal(sim.x_a, x_a) and np.array_equal(sim.xdot_a, xdot_a)
        assert np.array_equal(sim._seg_starts, reference.segment_starts)
        assert np.array_equal(sim._seg_accels, reference.segment_accels)
        a, v = model.actuator_max_accel, model.actuator_max_velocity
        coasting += any(s > 0 and a * math.sqrt(s / a) > v for s in (command.stroke_down, command.stroke_up))
    assert offsets[-1] == len(starts) and np.all(np.diff(offsets) >= 1)
    assert 50 < coasting < len(pairs)  # both kinds of move are covered


def test_one_call_gives_the_per_design_paths_outcomes_for_every_model_and_command_key():
    pairs = _random_parameters(300, seed=2)
    models, commands = [m for m, _ in pairs], [c for _, c in pairs]
    new = S.simulate_outcomes(models, commands)
    old = S.simulate_outcomes_grouped(models, commands)
    assert np.array_equal(new.values, old.values, equal_nan=True)
    assert np.isfinite(new.values).all()
    heights, sums = S.simulate_designs(models, commands)
    assert np.array_equal(heights, new.heights)
    for i in (0, 17, 150):
        assert tuple(sums[i, 2:]) == S.Simulator(models[i], commands[i]).actuator_sums


def test_the_codesign_space_evaluates_as_before_bit_for_bit():
    problem = load_problem(["space=codesign"])
    rng = np.random.default_rng(5)
    designs = problem.space.to_designs(rng.uniform(-1, 1, size=(400, problem.space.dim)))
    # Corners of the box: zero strokes, zero pause, the stiffest spring without damping.
    corners = problem.space.to_designs(rng.choice([-1.0, 1.0], size=(40, problem.space.dim)))
    designs = np.concatenate([designs, corners])
    for design in designs[::8]:  # their commands are JumpCommand's
        model, command = problem.parameters(design)
        reference, x_a, _, _ = _reference_motion(model, command)
        sim = S.Simulator(model, command)
        assert np.array_equal(sim._seg_starts, reference.segment_starts) and np.array_equal(sim.x_a, x_a)
    new = problem.evaluate(designs)
    assert np.array_equal(new.values, problem.evaluate_per_design(designs).values)
    # The order of the designs and the number of threads change nothing.
    order = rng.permutation(len(designs))
    assert np.array_equal(problem.evaluate(designs[order]).values, new.values[order])
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        assert np.array_equal(problem.evaluate(designs).values, new.values)
    finally:
        numba.set_num_threads(threads)


def test_one_design_agrees_with_the_batch_and_with_its_simulated_jump():
    problem = load_problem(["space=codesign"])
    rng = np.random.default_rng(6)
    designs = problem.space.to_designs(rng.uniform(-1, 1, size=(12, problem.space.dim)))
    batch = problem.evaluate(designs)
    for i, design in enumerate(designs):
        assert np.array_equal(problem.evaluate(design).values[0], batch.values[i])  # the serial kernel
        jump = problem.simulate(design)
        assert np.array_equal(jump.outcome_values, batch.values[i])
        assert np.array_equal(jump.sums, batch.sums[i])
    # Two designs (the serial kernel) and three (the threads) give the same rows.
    assert np.array_equal(problem.evaluate(designs[:2]).values, batch.values[:2])
    assert np.array_equal(problem.evaluate(designs[:3]).values, batch.values[:3])


def test_designs_whose_simulation_fails_get_rows_of_nan_in_both_paths():
    pairs = _random_parameters(40, seed=3)
    bad = {3: dict(spring_k=-1.0), 10: dict(zeta=float("nan")), 11: dict(spring_k=float("nan")),
           25: dict(rod_mass=float("nan"))}
    models = [replace(m, **bad.get(i, {})) for i, (m, _) in enumerate(pairs)]
    commands = [c for _, c in pairs]
    new = S.simulate_outcomes(models, commands)
    old = S.simulate_outcomes_grouped(models, commands)
    assert np.array_equal(new.values, old.values, equal_nan=True)
    failed = np.isnan(new.values).all(axis=1)
    assert failed.tolist() == [i in bad for i in range(len(models))]
    assert np.isfinite(new.values[~failed]).all()
    # A failed design keeps its actuator sums (they do not depend on the rod), as before.
    heights, sums = S.simulate_designs(models, commands)
    assert np.isnan(heights[3]) and tuple(sums[3, 2:]) == S.Simulator(models[3], commands[3]).actuator_sums


def test_the_fixed_command_batch_schedules_dynamically_with_the_same_bits():
    sim = S.Simulator(MODEL, COMMAND)
    rng = np.random.default_rng(7)
    ks, zs = rng.uniform(0, 11520, 500), rng.uniform(0, 0.02, 500)
    ks[[4, 9]] = -1.0  # rows of NaN
    new = sim.evaluate_outcomes(ks, zs).values
    static = np.empty((len(ks), len(NAMES)))
    m_t, ratio, g, beta, limit = sim._physics_args()
    S.evaluate_outcomes_static(ks, zs, m_t, ratio, MODEL.actuator_mass, g, beta, limit, sim._seg_starts,
                               sim._seg_accels, MODEL.sample_interval, sim.min_substeps, MODEL.n_samples,
                               sim._actuator_sums, static)
    assert np.array_equal(new, static, equal_nan=True)
    assert np.isnan(new[[4, 9]]).all() and np.isfinite(np.delete(new, [4, 9], axis=0)).all()
    assert np.array_equal(sim.evaluate_outcomes(ks[:2], zs[:2]).values, new[:2], equal_nan=True)
    for k, z, row in zip(ks[:5], zs[:5], new):
        if k > 0:
            assert np.array_equal(sim.simulate(S.Design(k, z)).outcome_values, row)


def test_threads_start_with_a_passive_openmp_and_leave_the_environment_alone():
    before = os.environ.get("OMP_WAIT_POLICY")
    assert S.parallel_threads() == numba.get_num_threads()
    assert os.environ.get("OMP_WAIT_POLICY") == before


def test_loading_the_kernels_does_not_import_scipy_and_other_numba_code_still_finds_blas():
    script = (
        "import sys\n"
        "from pogo_cli.config.loader import load_problem\n"
        "from pogo_cli.physics import jit\n"
        "jit.compile_kernels()  # three designs alone would run as Python, without numba\n"
        "problem = load_problem(['space=codesign'])\n"
        "problem.evaluate(problem.space.to_designs([[0.1] * 5, [0.2] * 5, [0.3] * 5]))\n"
        "assert 'scipy.linalg' not in sys.modules, 'scipy.linalg was imported'\n"
        "import numba.np.arraymath as arraymath\n"
        "import importlib.util\n"
        "assert arraymath._HAVE_BLAS == (importlib.util.find_spec('scipy.linalg.cython_blas') is not None)\n"
        "import numba, numpy as np\n"
        "f = numba.njit(lambda a: (np.dot(a, a), np.convolve(a, a)))\n"
        "dot, conv = f(np.arange(3.0))\n"
        "assert dot == 5.0 and conv.tolist() == [0.0, 0.0, 1.0, 4.0, 4.0]\n"
        "print('ok')\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr[-2000:]
