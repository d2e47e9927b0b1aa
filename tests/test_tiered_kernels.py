"""The kernels' two tiers (physics.jit): plain Python first, numba after, with the same bits.

The Python tier runs in a subprocess that never loads numba (the tier
threshold raised past every design it simulates); this process compares its
rows with the compiled kernels', exactly (np.array_equal, NaN rows equal).
"""

import json
import subprocess
import sys

import numpy as np
import pytest

from pogo_cli.config.loader import load_problem
from pogo_cli.physics import jit
from pogo_cli.physics import simulator as S
from pogo_cli.physics.params import Design

from presets import COMMAND, MODEL

N_FIXED = 24
N_CODESIGN = 8


def _fixed_designs():
    """Spring constants (N/m) and damping ratios: random ones over the broad space, and edges
    (no spring, no damping, a stiff rod on the stop, a design that cannot finish)."""
    rng = np.random.default_rng(7)
    ks = rng.uniform(0.0, 11520.0, N_FIXED)
    zs = rng.uniform(0.0, 0.02, N_FIXED)
    ks[:4] = [0.0, 5760.0, 3605.0, 11520.0]
    zs[:4] = [0.0, 0.01, 0.0, 0.02]
    return ks, zs


_PYTHON_TIER = r"""
import json, sys
import numpy as np
from pogo_cli.physics import jit
jit.INTERPRETED_DESIGNS = jit.INTERPRETED_STEPS = 10 ** 9
from presets import COMMAND, MODEL
from pogo_cli.config.loader import load_problem
from pogo_cli.physics import simulator as S
from pogo_cli.physics.params import Design
ks, zs = np.array(json.loads(sys.argv[1])), np.array(json.loads(sys.argv[2]))
sim = S.Simulator(MODEL, COMMAND)
batch = sim.evaluate_outcomes(ks, zs).values
jump = sim.simulate(Design(float(ks[1]), float(zs[1])))
problem = load_problem(["space=codesign"])
unit = np.random.default_rng(3).uniform(0.0, 1.0, (int(sys.argv[3]), problem.space.dim))
codesign = problem.evaluate(problem.space.to_designs(unit)).values
from pogo_cli.config.loader import load
from pogo_cli.tasks.control.rollouts import evaluate_sequences
from pogo_cli.tasks.control.task import ControlTask
task = ControlTask.from_config(load(["task=control", "control=crawlab"]))
commands = np.random.default_rng(5).uniform(-1.5, 1.5, (3, task.steps)) * task.accel_max
rollout = task.rollout(commands[0])
returns, rows = evaluate_sequences(task, commands)
assert "numba" not in sys.modules, "the Python tier imported numba"
np.savez(sys.argv[4], batch=batch, x=jump.x, xdot=jump.xdot, row=jump.outcome_values,
         codesign=codesign, unit=unit, control_x=rollout.x, control_row=rollout.outcome_values,
         control_commands=commands, control_returns=returns, control_rows=rows)
"""


@pytest.fixture(scope="module")
def python_tier(tmp_path_factory):
    ks, zs = _fixed_designs()
    out = tmp_path_factory.mktemp("tier") / "python.npz"
    done = subprocess.run([sys.executable, "-c", _PYTHON_TIER, json.dumps(ks.tolist()),
                           json.dumps(zs.tolist()), str(N_CODESIGN), str(out)],
                          capture_output=True, text=True, timeout=600,
                          cwd=str(__import__("pathlib").Path(__file__).parent))
    assert done.returncode == 0, done.stderr[-3000:]
    return np.load(out)


def test_the_python_tier_gives_the_compiled_kernels_bits(python_tier):
    jit.compile_kernels()
    ks, zs = _fixed_designs()
    sim = S.Simulator(MODEL, COMMAND)
    assert np.array_equal(sim.evaluate_outcomes(ks, zs).values, python_tier["batch"], equal_nan=True)
    jump = sim.simulate(Design(float(ks[1]), float(zs[1])))
    assert np.array_equal(jump.x, python_tier["x"]) and np.array_equal(jump.xdot, python_tier["xdot"])
    assert np.array_equal(jump.outcome_values, python_tier["row"])
    problem = load_problem(["space=codesign"])
    codesign = problem.evaluate(problem.space.to_designs(python_tier["unit"])).values
    assert np.array_equal(codesign, python_tier["codesign"], equal_nan=True)
    # The control task's kernels (the limit rule, the trajectory, the batch rollouts) too.
    from pogo_cli.config.loader import load
    from pogo_cli.tasks.control.rollouts import evaluate_sequences
    from pogo_cli.tasks.control.task import ControlTask

    task = ControlTask.from_config(load(["task=control", "control=crawlab"]))
    rollout = task.rollout(python_tier["control_commands"][0])
    assert np.array_equal(rollout.x, python_tier["control_x"])
    assert np.array_equal(rollout.outcome_values, python_tier["control_row"])
    returns, rows = evaluate_sequences(task, python_tier["control_commands"])
    assert np.array_equal(returns, python_tier["control_returns"]) and np.array_equal(rows, python_tier["control_rows"])


def test_a_process_switches_to_numba_once_its_designs_pass_the_threshold():
    script = (
        "import sys\n"
        "import numpy as np\n"
        "from presets import COMMAND, MODEL\n"
        "from pogo_cli.physics import jit, simulator as S\n"
        "from pogo_cli.physics.params import Design\n"
        "sim = S.Simulator(MODEL, COMMAND)\n"
        "for k in np.linspace(1000, 9000, jit.INTERPRETED_DESIGNS):\n"
        "    sim.simulate(Design(float(k), 0.01))\n"
        "assert not jit.is_compiled() and 'numba' not in sys.modules\n"
        "sim.evaluate_outcomes([5760.0], [0.01])\n"  # one more design: past the threshold
        "assert jit.is_compiled() and 'numba' in sys.modules\n"
        "import numba\n"
        "assert isinstance(S.simulate_design, numba.core.dispatcher.Dispatcher)\n"
        "assert isinstance(S.prange, type(numba.prange)) or S.prange is numba.prange\n"
        "print('ok')\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600,
                          cwd=str(__import__("pathlib").Path(__file__).parent))
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr[-3000:]


def test_a_batch_larger_than_the_threshold_runs_compiled_at_once():
    script = (
        "import sys\n"
        "from presets import COMMAND, MODEL\n"
        "from pogo_cli.physics import jit, simulator as S\n"
        "n = jit.INTERPRETED_DESIGNS + 1\n"
        "S.Simulator(MODEL, COMMAND).evaluate_outcomes([5760.0] * n, [0.01] * n)\n"
        "assert jit.is_compiled()\n"
        "print('ok')\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600,
                          cwd=str(__import__("pathlib").Path(__file__).parent))
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr[-3000:]


def test_a_stand_in_bound_before_the_switch_is_kept():
    # benchmarks/bench_kernel.py replaces a kernel by a lambda; compiling must not wrap it.
    namespace = {"__name__": "stand_in"}
    exec("def f(x):\n    return x + 1\n", namespace)
    jit.kernel(cache=False)(namespace["f"])
    namespace["f"] = stand_in = lambda x: x
    try:
        jit.compile_kernels()
        assert namespace["f"] is stand_in
    finally:
        jit._KERNELS[:] = [entry for entry in jit._KERNELS if entry[0] is not namespace]


def test_a_module_imported_after_the_switch_gets_compiled_kernels():
    script = (
        "from pogo_cli.physics import jit\n"
        "jit.compile_kernels()\n"
        "import numba\n"
        "from pogo_cli.physics import simulator as S\n"  # imported after the switch
        "assert isinstance(S.simulate_design, numba.core.dispatcher.Dispatcher)\n"
        "assert S.prange is numba.prange and not hasattr(S._claim, '__code__')\n"
        "print('ok')\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr[-3000:]


def test_one_stiff_design_is_worth_numbas_start_on_its_own():
    # 1e6 N/m with zeta 10 needs about 970,000 RK4 steps: seconds as Python, 20 ms compiled.
    script = (
        "from presets import COMMAND, MODEL\n"
        "from pogo_cli.physics import jit, simulator as S\n"
        "from pogo_cli.physics.params import Design\n"
        "S.Simulator(MODEL, COMMAND).simulate(Design(5760.0, 0.01))\n"
        "assert not jit.is_compiled()\n"
        "S.Simulator(MODEL, COMMAND).simulate(Design(1e6, 10.0))\n"
        "assert jit.is_compiled()\n"
        "print('ok')\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600,
                          cwd=str(__import__("pathlib").Path(__file__).parent))
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr[-3000:]
