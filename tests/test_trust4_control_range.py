"""Issue 25, section 5: the control task resolves every design of the accepted range.

The failure was not the range: a switch of the actuator's trajectory one rounding below a sample
time (the actuator reaching the end of its travel exactly at a period's end, computed as
0.049999999999999996 s) made the simulator's contact step pass over that sample. It was left NaN
(a NaN reward and max height, exit 0 or "non-finite"), or the episode stopped one sample short
("stopped at sample 50 of 51"), at any stiffness where the rod is in contact then (3162 N/m
included). The kernel now steps back onto a grid point that floor(t / h) + 1 passed over. The step
budget over control.horizon is the one limit, checked before anything runs.
"""

import json

import numpy as np
import pytest

from pogo_cli.config.loader import load
from pogo_cli.experiments.spec import build_run_spec
from pogo_cli.physics import simulator as sim
from pogo_cli.physics.params import Design
from pogo_cli.physics.scipy_reference import simulate_converged_segments
from pogo_cli.tasks.control.task import ControlTask

from clihelp import assert_usage_error, run_cli

FAIL = [63.2, -63.2, 63.2, 63.2, 63.2]


def _task(spring_k, zeta, *overrides):
    return ControlTask.from_config(load(list(overrides), replay=True), Design(spring_k, zeta))


def _against_scipy(task, rollout):
    x, _ = simulate_converged_segments(task.design, task.model, rollout.segment_starts, rollout.segment_accels,
                                       n_samples=rollout.x.size)[:2]
    return float(np.max(np.abs(x - rollout.x)))


def test_the_issues_trajectory_simulates_every_sample_as_scipy_does():
    task = _task(38222.61, 0.01225)
    short = task.rollout(FAIL)  # ended at the switch: "stopped at sample 50 of 51"
    assert short.x.size == 51 and not np.isnan(short.x).any()
    assert _against_scipy(task, short) < 1e-8
    whole = task.rollout(FAIL + [0.0] * 95)  # went on: sample 50 was NaN, and so the max height
    assert not np.isnan(whole.x).any() and np.isfinite(whole.outcomes["max_height"])
    assert _against_scipy(task, whole) < 1e-8
    assert whole.segment_starts[-1] == 0.049999999999999996  # the switch itself is as computed


@pytest.mark.parametrize("spring_k, zeta, sign", [
    (3162.2776601683795, 10.0, "-+---------+--+++++-++++++--+++++-+--++---++----+--+-+-++--++++++-+++----+++-++-+-"
                               "++++++--+++---+--+"),
    (177827.94100389228, 10.0, "---+---+--+--+-++-+-++--+--+--++++-+++++++---+-+++++-++---+--++-----+-++--+-+-+"
                               "++--++--+++-++++--+++"),
])
def test_bang_bang_commands_that_lost_a_sample_simulate_as_scipy_does(spring_k, zeta, sign):
    # Two of the 17 failures of a scan over 18 stiffnesses (100 to 1e6 N/m), 5 damping ratios
    # (0 to 10) and 83 commands (the issue's at 63 amplitudes, 20 random +-A sequences); with the
    # kernel's fix, none of the 7470 fails.
    task = _task(spring_k, zeta)
    rollout = task.rollout([63.2 if c == "+" else -63.2 for c in sign])
    assert not np.isnan(rollout.x).any() and np.isfinite(rollout.episode_return)
    assert _against_scipy(task, rollout) < 1e-8


@pytest.mark.parametrize("n_sub", [10, 12, 14, 40])
def test_a_switch_one_ulp_before_a_sample_leaves_no_sample_unwritten(n_sub):
    # The kernel itself, in contact (the rod on its static compression) with a switch a rounding
    # below each of several samples: every sample is written, and equal to the same run with the
    # switch exactly on the sample (the two differ by 1e-17 s of a constant acceleration).
    dt, k, m = 0.001, 5760.0, 1.178
    x0 = -m * 9.80665 / k
    for sample in (3, 50, 77):
        t_switch = sample * dt
        below = np.nextafter(t_switch, 0.0)
        out = []
        for start in (below, t_switch):
            xs, vs = np.full((2, 101), np.nan)
            written = sim.simulate_rod_outcomes_from(x0, 0.0, k, 0.0, m, 0.1, 0.1178, 9.80665, 0.0, 0.008,
                                                     np.array([0.0, start]), np.array([0.0, 5.0]), dt, n_sub,
                                                     xs, vs)[0]
            assert written == 101 and not np.isnan(xs).any()
            out.append(xs)
        np.testing.assert_allclose(out[0], out[1], rtol=0, atol=1e-15)


def test_the_issues_replay_exits_0(capsys, tmp_path):
    path = tmp_path / "fail.csv"
    path.write_text("accel\n" + "\n".join(str(v) for v in FAIL + [0.0] * 95) + "\n")
    code, out, err = run_cli(capsys, "simulate", "--actions", str(path), "--spring-k", "38222.61",
                             "--zeta", "0.01225", "--format", "json")
    assert (code, err) == (0, "")
    task = _task(38222.61, 0.01225)
    rollout = task.rollout(FAIL + [0.0] * 95)
    x = simulate_converged_segments(task.design, task.model, rollout.segment_starts, rollout.segment_accels,
                                    n_samples=rollout.x.size)[0]
    assert abs(json.loads(out)["max_height"] - float(np.max(x))) < 1e-8


# The step budget's boundary: at 1e6 N/m over control.horizon = 20 s, zeta 4.92 needs exactly
# 10,000,000 RK4 steps (500 per 1 ms sample), zeta 4.93 needs 10,020,000.
INSIDE, OUTSIDE = "4.92", "4.93"
LONG = ("control.horizon=20", "control.dt=1.0")


def test_simulate_actions_at_the_budgets_boundary(capsys, tmp_path):
    path = tmp_path / "rest.csv"
    path.write_text("accel\n" + "0\n" * 20)
    code, out, err = run_cli(capsys, "simulate", "--actions", str(path), "--spring-k", "1e6", "--zeta", INSIDE,
                             *LONG, "--format", "json")
    assert (code, err) == (0, "") and json.loads(out)["max_height"] == 0.0  # stays on the ground
    assert_usage_error(capsys, "simulate", "--actions", str(path), "--spring-k", "1e6", "--zeta", OUTSIDE, *LONG,
                       contains="control.horizon: 1e+06 N/m with zeta 4.93 over 20 s needs 10,020,000 integration "
                                "steps per episode, over the simulator's budget of 10,000,000")


def test_run_task_control_at_the_budgets_boundary(capsys, tmp_path):
    design = ("model.spring_k=1e6", f"model.zeta={INSIDE}")
    assert build_run_spec(["task=control", *design, *LONG]).task.model.zeta == 4.92
    db = tmp_path / "never.db"
    assert_usage_error(capsys, "run", "task=control", "model.spring_k=1e6", f"model.zeta={OUTSIDE}", *LONG,
                       "--db", str(db), contains="control.horizon: 1e+06 N/m with zeta 4.93 over 20 s")
    assert not db.exists()  # refused before anything runs


def test_a_codesign_spaces_bounds_at_the_budgets_boundary(capsys, tmp_path):
    space = ("space.spring_k.high=1e6",)
    spec = build_run_spec(["task=control", "codesign=as-action", *space, f"space.zeta.high={INSIDE}", *LONG])
    assert spec.kind.summary == "joint"  # a co-design experiment
    db = tmp_path / "never.db"
    assert_usage_error(capsys, "run", "task=control", "codesign=as-action", *space, f"space.zeta.high={OUTSIDE}",
                       *LONG, "--db", str(db),
                       contains="space.spring_k.high: 1e+06 N/m with zeta 4.93 over control.horizon 20 s needs "
                                "10,020,000 integration steps per episode, over the simulator's budget of "
                                "10,000,000; lower space.spring_k.high, space.zeta.high or control.horizon")
    assert not db.exists()
