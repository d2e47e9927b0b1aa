"""The simulator against converged solutions: the shared reference table and scipy."""

import numpy as np
import pytest

from pogo_cli.config import schema
from pogo_cli.config.loader import compose, validate
from pogo_cli.errors import UsageError
from pogo_cli.physics.params import Design
from pogo_cli.physics.scipy_reference import simulate_converged
from pogo_cli.physics.simulator import Simulator

from presets import COMMAND, MODEL, PAPER_TABLE, command

SIM = Simulator(MODEL, COMMAND)
SPACES = {"narrow": ((0.0, 11520.0), (0.0, 0.02)), "broad": ((576.0, 10944.0), (0.0075, 0.1425))}


def _designs(space, n, seed):
    (k_lo, k_hi), (z_lo, z_hi) = SPACES[space]
    rng = np.random.default_rng(seed)
    corners = [(k, z) for k in (k_lo, k_hi) for z in (z_lo, z_hi)]
    return corners + list(zip(rng.uniform(k_lo, k_hi, n), rng.uniform(z_lo, z_hi, n)))


def test_sampling_grid():
    jump = SIM.simulate(Design(5760.0, 0.01))
    assert jump.t.shape == (1001,)
    assert jump.t[0] == 0.0 and jump.t[-1] == pytest.approx(1.0, abs=1e-15)
    assert not np.isnan(jump.x).any() and not np.isnan(jump.xdot).any()
    assert jump.x[0] == 0.0 and jump.xdot[0] == 0.0


def test_matches_the_reference_table(reference_rows):
    for row in reference_rows:
        jump = SIM.simulate(Design(row["spring_k"], row["zeta"]))
        assert jump.max_height == pytest.approx(row["height_converged"], abs=1e-7)
        sums = jump.sums
        assert sums[0] == pytest.approx(row["sum_x"], rel=1e-6)
        assert sums[1] == pytest.approx(row["sum_xdot"], rel=1e-6)
        # The actuator's motion is analytic here; the reference integrated it
        # numerically, which leaves it ~1e-5 off on the small xdot_a sum.
        assert sums[2] == pytest.approx(row["sum_xa"], abs=1e-5)
        assert sums[3] == pytest.approx(row["sum_xadot"], abs=1e-5)


def test_agrees_with_the_original_solver_only_to_its_own_error(reference_rows):
    diffs = [abs(SIM.simulate(Design(r["spring_k"], r["zeta"])).max_height - r["height_original"])
             for r in reference_rows]
    assert max(diffs) < 1e-3
    assert max(diffs) > 1e-5  # the original's solver error is real; we do not reproduce it


@pytest.mark.parametrize("space", ["narrow", "broad"])
def test_matches_scipy_with_events_across_the_space(space):
    for k, z in _designs(space, 8, seed=len(space)):
        design = Design(k, z)
        jump = SIM.simulate(design)
        x_ref, v_ref = simulate_converged(design, MODEL, COMMAND)
        assert jump.max_height == pytest.approx(x_ref.max(), abs=1e-8), design
        np.testing.assert_allclose(jump.x, x_ref, rtol=0, atol=1e-8, err_msg=str(design))
        np.testing.assert_allclose(jump.xdot, v_ref, rtol=0, atol=1e-6, err_msg=str(design))


def test_matches_scipy_for_the_paper_table_preset():
    params = PAPER_TABLE
    sim = Simulator(params, COMMAND)
    for design in (Design(5760.0, 0.01), Design(1000.0, 0.1)):
        x_ref, _ = simulate_converged(design, params, COMMAND)
        np.testing.assert_allclose(sim.simulate(design).x, x_ref, rtol=0, atol=1e-8)
    assert sim.simulate(Design(5760.0, 0.01)).max_height == pytest.approx(0.018, abs=5e-4)


def test_converges_with_step_refinement():
    design = Design(3600.0, 0.0075)
    heights = [Simulator(MODEL, COMMAND, min_substeps=n).simulate(design).max_height for n in (5, 10, 20, 40)]
    errors = np.abs(np.diff(heights))
    assert errors[0] > errors[1] > errors[2]  # RK4: ~16x per halving
    assert errors[1] < 1e-9


def test_idle_actuator_without_damping_never_rises_above_the_start():
    idle = Simulator(MODEL, command(stroke_down=0.0, stroke_up=0.0))
    for k in (0.0, 576.0, 5760.0, 11520.0):
        jump = idle.simulate(Design(k, 0.0))
        assert jump.x.max() <= 1e-12
        assert jump.x.min() < -5e-4  # it does sag and oscillate on the spring


def test_compression_stop_dwells_then_releases():
    # A very soft spring reaches the stop during the second move's push.
    jump = SIM.simulate(Design(0.0, 0.0))
    at_stop = np.flatnonzero(jump.x == -0.008)
    assert at_stop.size >= 5
    run = at_stop[: np.argmax(np.diff(at_stop) > 1) + 1] if np.any(np.diff(at_stop) > 1) else at_stop
    assert run.size >= 5 and np.all(np.diff(run) == 1)
    v = jump.xdot[run]
    assert np.all(v <= 0.0)
    assert np.all(np.diff(v) >= 0.0)  # dv/dt = max(a, 0): never decelerates at the stop
    assert jump.x.min() == -0.008  # never below the stop
    after = run[-1] + 1
    assert jump.x[after] > -0.008 and jump.x[after + 5] > jump.x[after]


def test_batch_evaluation_is_bitwise_equal_to_single_designs():
    designs = _designs("broad", 30, seed=3)
    ks, zs = np.array(designs).T
    heights, sums = SIM.evaluate(ks, zs)
    for i, (k, z) in enumerate(designs):
        jump = SIM.simulate(Design(k, z))
        assert heights[i] == jump.max_height
        np.testing.assert_array_equal(sums[i], jump.sums)


@pytest.mark.parametrize("k,z,key", [(float("nan"), 0.0, "spring_k"), (1.0, float("inf"), "zeta"),
                                     (-1.0, 0.0, "spring_k"), (1.0, -0.1, "zeta"),
                                     (1.0e7, 0.0, "spring_k"), (1.0, 11.0, "zeta"), ("1", 0.0, "spring_k")])
def test_bad_designs_are_refused(k, z, key):
    cfg = validate(compose([]))
    with pytest.raises(UsageError, match=f"^{key}: "):
        schema.validate_design(k, z, cfg.model)
