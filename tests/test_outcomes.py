"""Every outcome of a simulation (physics.outcomes) against scipy with the same equations.

The reference, scipy_reference.simulate_converged_outcomes, integrates the
actuator energy as a third ODE state with DOP853 at rtol 1e-12 on pieces where
the power keeps its sign. Measured agreement on the designs below (this
machine): max height <= 6e-11 m, energy <= 2e-10 J, peak power <= 7e-9 W,
max compression <= 1e-12 m, command energy to round-off. The tolerances are
about ten times those: the kernel's error is RK4's, O(h^4) at the paper's step.
"""

import importlib.util
import math
import subprocess
import sys
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from pogo_cli.physics.outcomes import NAMES, OUTCOMES, SUM_NAMES, UNITS, Outcomes
from pogo_cli.physics.params import Design
from pogo_cli.physics.scipy_reference import command_energy_closed_form, simulate_converged_outcomes
from pogo_cli.physics.simulator import Simulator, simulate_designs, simulate_outcomes

from presets import COMMAND, MODEL, command, model

CODESIGN = command(pause=0.0533, stroke_down=0.008, stroke_up=0.008)
# A co-designed command where the actuator's power changes sign during contact
# while the actuator moves: RK4's own weights would integrate that kink 3e-6 J
# off; the kernel's quadratic rule for such steps keeps it at 1e-10 J.
KINKED = command(pause=0.1952, stroke_down=0.00638, stroke_up=0.00304)

CASES = {
    "nominal": (COMMAND, 5760.0, 0.01),
    "narrow optimum": (COMMAND, 3605.0, 0.0),
    "stiff": (COMMAND, 11520.0, 0.0),
    "damped": (COMMAND, 576.0, 0.1425),
    "co-design": (CODESIGN, 11520.0, 0.0),
    "kinked power": (KINKED, 8216.73, 0.01225),
}

TOLERANCE = {
    "max_height": 1e-9,        # m
    "apex_time": 0.0,          # s: the same sample
    "energy": 1e-9,            # J
    "peak_power": 1e-7,        # W
    "max_compression": 1e-10,  # m
    "command_energy": 1e-12,   # J
    "sum_x": 1e-7,             # m, over 1001 samples
    "sum_xdot": 1e-7,          # m/s
    "sum_xa": 1e-12,           # m: analytic in both
    "sum_xadot": 1e-12,        # m/s
}

# The broad optimum grazes the compression stop: about 5 nm deep for about
# 18 us, at -1.1 mm/s. The reference's events catch it; the simulator's
# 0.1 ms step (and scipy_reference.simulate_converged) steps over it, so the
# two solve slightly different jumps (1.6e-7 m in height). With
# min_substeps >= 80 the simulator catches it too and matches the reference to
# 1e-12. Here the outcomes are compared with that difference allowed for.
GRAZING = (COMMAND, 3535.0, 0.0075)
GRAZING_TOLERANCE = dict(TOLERANCE, max_height=5e-7, energy=5e-7, peak_power=1e-6,
                         sum_x=2e-4, sum_xdot=2e-4)


@lru_cache(maxsize=None)
def _simulator(cmd):
    return Simulator(MODEL, cmd)


@lru_cache(maxsize=None)
def _reference(cmd, k, z):
    return simulate_converged_outcomes(Design(k, z), MODEL, cmd)


def _differences(cmd, k, z):
    got = _simulator(cmd).simulate(Design(k, z)).outcomes
    ref = _reference(cmd, k, z)
    return {name: abs(got[name] - ref[name]) for name in NAMES}


# -- the outcomes module ------------------------------------------------------------------------


#: The outcomes stored data, presets and the JSON contract name since release 0.5, with their units:
#: each must keep its name and unit (a new outcome may come anywhere after them).
RELEASED = {"max_height": "m", "apex_time": "s", "energy": "J", "peak_power": "W", "max_compression": "m",
            "command_energy": "J", "sum_x": "m", "sum_xdot": "m/s", "sum_xa": "m", "sum_xadot": "m/s"}


def test_names_units_and_columns():
    # The columns are the registry's rows, in order (the kernels write them so).
    assert NAMES == tuple(name for name, _, _ in OUTCOMES) and len(set(NAMES)) == len(NAMES)
    assert UNITS == {name: unit for name, unit, _ in OUTCOMES}
    assert all(name.isidentifier() and unit and meaning for name, unit, meaning in OUTCOMES)
    assert {name: UNITS.get(name) for name in RELEASED} == RELEASED
    assert NAMES[0] == "max_height"  # the column heights and the stored height read
    assert SUM_NAMES == ("sum_x", "sum_xdot", "sum_xa", "sum_xadot")  # eq. 4's, the observation's order


def test_every_outcome_has_a_tolerance_against_scipy():
    # A new outcome (docs/architecture.md, "Add an outcome") is compared with the scipy reference
    # too: give it a tolerance here, in its unit.
    assert set(TOLERANCE) == set(NAMES)


def test_outcomes_container():
    values = np.arange(2 * len(NAMES), dtype=float).reshape(2, len(NAMES))
    out = Outcomes(values)
    sum_x = NAMES.index("sum_x")
    assert len(out) == 2
    np.testing.assert_array_equal(out["energy"], values[:, NAMES.index("energy")])
    np.testing.assert_array_equal(out.heights, values[:, 0])
    np.testing.assert_array_equal(out.sums, values[:, [NAMES.index(name) for name in SUM_NAMES]])
    assert out.row(1) == dict(zip(NAMES, values[1].tolist()))
    assert all(type(v) is float for v in out.row(0).values())
    np.testing.assert_array_equal(out.take([1]).values, values[1:])
    np.testing.assert_array_equal(Outcomes.stack([out, out.take(0)]).values,
                                  np.vstack([values, values[:1]]))
    assert len(Outcomes.stack([])) == 0
    with pytest.raises(KeyError, match="unknown outcome 'height'; valid: max_height, apex_time"):
        out["height"]
    with pytest.raises(ValueError, match=rf"\(n, {len(NAMES)}\)"):
        Outcomes(np.zeros((2, 3)))
    out.sums[:] = -1.0  # a copy: the sums of eq. 4 cannot be changed through it
    assert out.values[0, sum_x] == float(sum_x)


# -- against scipy ------------------------------------------------------------------------------


@pytest.mark.parametrize("case", list(CASES))
def test_every_outcome_matches_scipy(case):
    cmd, k, z = CASES[case]
    diffs = _differences(cmd, k, z)
    bad = {n: d for n, d in diffs.items() if not d <= TOLERANCE[n]}
    assert not bad, f"{case}: {bad}"


def test_the_broad_optimum_matches_scipy_but_for_its_grazing_stop_contact():
    diffs = _differences(*GRAZING)
    bad = {n: d for n, d in diffs.items() if not d <= GRAZING_TOLERANCE[n]}
    assert not bad, bad
    # The difference is the graze, not the outcomes: a step fine enough to see it agrees.
    cmd, k, z = GRAZING
    fine = Simulator(MODEL, cmd, min_substeps=80).simulate(Design(k, z)).outcomes
    ref = _reference(*GRAZING)
    for name in ("max_height", "energy", "peak_power", "max_compression"):
        assert abs(fine[name] - ref[name]) <= TOLERANCE[name], name


def test_the_paper_designs_energy_and_power():
    nominal = _simulator(COMMAND).simulate(Design(5760.0, 0.01)).outcomes
    # SPEC: roughly 0.36-0.52 J over the paper's and the co-design spaces.
    assert 0.36 <= nominal["energy"] <= 0.52
    assert nominal["energy"] == pytest.approx(0.4140956384, abs=1e-9)
    assert nominal["peak_power"] == pytest.approx(40.17649044, abs=1e-7)
    assert nominal["apex_time"] == pytest.approx(0.394, abs=1e-15)


# -- properties ---------------------------------------------------------------------------------


def test_command_energy_is_the_commands_alone():
    rng = np.random.default_rng(7)
    ks, zs = rng.uniform(0.0, 11520.0, 40), rng.uniform(0.0, 0.1425, 40)
    for cmd in (COMMAND, CODESIGN, KINKED):
        values = _simulator(cmd).evaluate_outcomes(ks, zs)["command_energy"]
        assert np.all(values == values[0])  # the same bits for every design
        assert values[0] == pytest.approx(command_energy_closed_form(MODEL, cmd), rel=1e-14)
    # Bang-bang strokes: m_a A (Delta_1 + Delta_2).
    bang = MODEL.actuator_mass * MODEL.actuator_max_accel * 0.016
    assert _simulator(COMMAND).evaluate_outcomes([5760.0], [0.01])["command_energy"][0] == \
        pytest.approx(bang, rel=1e-14)
    # Bang-coast-bang (the velocity limit reached): m_a V^2 per move.
    slow = model(actuator_max_velocity=0.5)
    value = Simulator(slow, COMMAND).simulate(Design(5760.0, 0.01)).outcomes["command_energy"]
    assert value == pytest.approx(2.0 * slow.actuator_mass * 0.5 ** 2, rel=1e-12)


def test_energy_depends_on_the_design():
    energies = [_simulator(cmd).simulate(Design(k, z)).outcomes["energy"] for cmd, k, z in
                [CASES["nominal"], CASES["narrow optimum"], CASES["stiff"], CASES["damped"], GRAZING]]
    assert len(set(energies)) == len(energies)
    assert max(energies) - min(energies) > 0.05  # J: far beyond any integration error


def test_an_idle_actuator_does_no_work_and_the_rod_sags_as_energy_says():
    idle = Simulator(MODEL, command(stroke_down=0.0, stroke_up=0.0))
    m_t, g, beta = MODEL.total_mass, MODEL.gravity, MODEL.spring_cubic
    for k in (5760.0, 11520.0):
        out = idle.simulate(Design(k, 0.0)).outcomes
        assert out["energy"] == 0.0 and out["peak_power"] == 0.0 and out["command_energy"] == 0.0
        # Undamped, from rest at x = 0: the lowest point X has m_t g X = k X^2 / 2 + beta X^4 / 4.
        roots = np.roots([beta / 4.0, 0.0, k / 2.0, -m_t * g])
        depth = min(r.real for r in roots if abs(r.imag) < 1e-12 and r.real > 0)
        assert out["max_compression"] == pytest.approx(depth, abs=1e-10)


def test_max_compression_is_zero_without_contact_and_the_stop_at_most():
    sim = _simulator(COMMAND)
    out = sim.evaluate_outcomes([0.0, 576.0, 5760.0, 11520.0], [0.0, 0.1425, 0.01, 0.0])
    assert np.all(out["max_compression"] <= MODEL.compression_limit)
    # No gravity, no command: the rod never leaves x = 0 and never compresses.
    still = Simulator(model(gravity=0.0), command(stroke_down=0.0, stroke_up=0.0))
    assert still.simulate(Design(5760.0, 0.01)).outcomes["max_compression"] == 0.0


def test_apex_time_is_the_first_sample_of_the_max_height():
    for cmd, k, z in CASES.values():
        jump = _simulator(cmd).simulate(Design(k, z))
        assert jump.outcomes["apex_time"] == np.argmax(jump.x) / 1000  # 0.413 s, not 0.41300000000000003
        assert jump.outcomes["apex_time"] == pytest.approx(jump.t[np.argmax(jump.x)], abs=1e-15)
        assert jump.outcomes["max_height"] == jump.max_height


# -- one design, many designs -------------------------------------------------------------------


def test_single_and_batch_agree_to_the_last_bit():
    rng = np.random.default_rng(11)
    ks, zs = rng.uniform(0.0, 11520.0, 25), rng.uniform(0.0, 0.1425, 25)
    for cmd in (COMMAND, CODESIGN, KINKED):
        sim = _simulator(cmd)
        batch = sim.evaluate_outcomes(ks, zs)
        for i, (k, z) in enumerate(zip(ks, zs)):
            jump = sim.simulate(Design(k, z))
            np.testing.assert_array_equal(jump.outcome_values, batch.values[i])
            assert list(jump.outcomes) == list(NAMES)
            np.testing.assert_array_equal(batch.sums[i], jump.sums)


def test_heights_and_sums_are_the_outcomes_columns():
    rng = np.random.default_rng(3)
    ks, zs = rng.uniform(0.0, 11520.0, 20), rng.uniform(0.0, 0.02, 20)
    sim = _simulator(COMMAND)
    heights, sums = sim.evaluate(ks, zs)
    out = sim.evaluate_outcomes(ks, zs)
    np.testing.assert_array_equal(heights, out.heights)
    np.testing.assert_array_equal(sums, out.sums)
    # Mixed commands: simulate_outcomes groups as simulate_designs does.
    cmds = [COMMAND, CODESIGN, KINKED, COMMAND] * 5
    models = [model(spring_k=k, zeta=z) for k, z in zip(ks, zs)]
    mixed = simulate_outcomes(models, cmds)
    h, s = simulate_designs(models, cmds)
    np.testing.assert_array_equal(h, mixed.heights)
    np.testing.assert_array_equal(s, mixed.sums)
    for i, (k, z, cmd) in enumerate(zip(ks, zs, cmds)):
        np.testing.assert_array_equal(mixed.values[i], _simulator(cmd).simulate(Design(k, z)).outcome_values)


def test_a_design_without_a_result_gets_a_row_of_nan():
    sim = _simulator(COMMAND)
    out = sim.evaluate_outcomes([math.nan, 5760.0], [0.0, 0.01])
    assert np.isnan(out.values[0]).all() and np.isfinite(out.values[1]).all()
    heights, sums = sim.evaluate([math.nan], [0.0])
    # As before the outcomes: the actuator's sums do not depend on the design.
    assert np.isnan(heights[0]) and np.isnan(sums[0, :2]).all() and np.isfinite(sums[0, 2:]).all()


# -- the rod is the height-only simulator's, bit for bit -----------------------------------------


def _height_only_simulator(tmp_path):
    repo = Path(__file__).resolve().parent.parent
    if str(repo) not in sys.path:  # `pytest` without `python -m` leaves the repo off the path
        sys.path.insert(0, str(repo))
    from benchmarks.bench_simulator import HEIGHT_ONLY_COMMIT

    try:
        source = subprocess.run(["git", "show", f"{HEIGHT_ONLY_COMMIT}:pogo_cli/physics/simulator.py"],
                                cwd=repo, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip(f"no git history with {HEIGHT_ONLY_COMMIT[:7]}")
    path = tmp_path / "height_only_simulator.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location("height_only_simulator", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
    finally:
        del sys.modules[spec.name]
    return module


def test_the_rods_motion_is_the_height_only_simulators(tmp_path):
    old = _height_only_simulator(tmp_path)
    rng = np.random.default_rng(5)
    ks = np.concatenate([[0.0, 576.0, 3535.0, 3605.0, 5760.0, 11520.0, 1e5, 1e6],
                         rng.uniform(0.0, 11520.0, 30)])
    zs = np.concatenate([[0.0, 0.1425, 0.0075, 0.0, 0.01, 0.0, 0.0, 10.0], rng.uniform(0.0, 0.1425, 30)])
    for cmd in (COMMAND, CODESIGN):
        new_sim, old_sim = _simulator(cmd), old.Simulator(MODEL, cmd)
        h_new, s_new = new_sim.evaluate(ks, zs)
        h_old, s_old = old_sim.evaluate(ks, zs)
        # The one change since: a rod that only grazes the stop (it turns inside a contact step
        # whose ends are both above it) now meets it (issue 25; tests/test_grazing.py). Those
        # designs differ, and only those; each of them is now scipy's.
        changed = np.flatnonzero(h_new != h_old)
        grazing = {(3535.0, 0.0075)} if cmd is COMMAND else set()
        assert {(ks[i], zs[i]) for i in changed} == grazing
        for i in changed:
            reference = simulate_converged_outcomes(Design(ks[i], zs[i]), MODEL, cmd)
            assert h_new[i] == pytest.approx(reference["max_height"], abs=1e-10)
            assert abs(h_old[i] - reference["max_height"]) > 1e-7
        same = np.setdiff1d(np.arange(ks.size), changed)
        np.testing.assert_array_equal(h_new[same], h_old[same])
        np.testing.assert_array_equal(s_new[same], s_old[same])
        for k, z in zip(ks[:8], zs[:8]):
            if (k, z) in grazing:
                continue
            a, b = new_sim.simulate(Design(k, z)), old_sim.simulate(Design(k, z))
            np.testing.assert_array_equal(a.x, b.x)
            np.testing.assert_array_equal(a.xdot, b.xdot)
