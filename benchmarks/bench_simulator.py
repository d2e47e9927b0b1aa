"""Simulator speed: pogo's event-aware numba simulator against scipy's solve_ivp.

Baseline: the original approach, one solve_ivp call per design with a Python
right-hand side (RK45, rtol 1e-6, max_step 1 ms), same equations, same run.
The outcomes' cost (energy, peak power, ... beside the height) is measured
against the height-only simulator of HEIGHT_ONLY_COMMIT, compiled in the same
run from git history.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import tempfile
from pathlib import Path

import numba
import numpy as np

from benchmarks.timing import best_of
from pogo_cli.config.loader import physics_preset
from pogo_cli.physics.params import Design
from pogo_cli.physics.scipy_reference import simulate_converged, simulate_naive
from pogo_cli.physics.simulator import Simulator

#: The last commit whose simulator computed the height and sums only (release
#: 0.4.1): the baseline of the row "outcomes: per-design cost against height-only".
#: Pinned, so the row keeps measuring the same thing once the outcomes are committed.
HEIGHT_ONLY_COMMIT = "3068399bcb0e02e3e46fb426f2f708c6726925a4"


def _load_height_only(directory: Path):
    """HEIGHT_ONLY_COMMIT's simulator module, imported from ``directory``; None without git history."""
    root = Path(__file__).resolve().parents[1]
    try:
        source = subprocess.run(["git", "show", f"{HEIGHT_ONLY_COMMIT}:pogo_cli/physics/simulator.py"],
                                cwd=root, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    path = directory / "height_only_simulator.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location("height_only_simulator", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def _outcome_cost(model, command, sim, designs, ks, zs) -> dict:
    """Per-design time of every outcome against the height-only simulator, both timed here, now."""
    with tempfile.TemporaryDirectory(prefix="pogo-bench-") as tmp:
        module = _load_height_only(Path(tmp))
        if module is None:
            print(f"outcomes: per-design cost against height-only: skipped (no git history with "
                  f"{HEIGHT_ONLY_COMMIT[:7]})")
            return {}
        old = module.Simulator(model, command)
        old.simulate(designs[0])
        old.evaluate(ks[:4], zs[:4])
        sim.evaluate_outcomes(ks[:4], zs[:4])
        max_threads = numba.config.NUMBA_NUM_THREADS
        rows = {}
        # (label, numba threads, height-only call, every-outcome call, designs per call)
        single = ([old.simulate(d) for d in designs], [sim.simulate(d) for d in designs])
        cases = [("single", None, lambda: [old.simulate(d) for d in designs],
                  lambda: [sim.simulate(d) for d in designs], len(designs)),
                 ("batch1", 1, lambda: old.evaluate(ks, zs), lambda: sim.evaluate_outcomes(ks, zs),
                  len(ks)),
                 ("batch2", min(2, max_threads), lambda: old.evaluate(ks, zs),
                  lambda: sim.evaluate_outcomes(ks, zs), len(ks))]
        # Same designs, same heights: the baseline simulates the same jumps.
        assert all(a.max_height == b.max_height for a, b in zip(*single))
        for label, threads, height_only, every, count in cases:
            if threads is not None:
                numba.set_num_threads(threads)
            # Alternate the two so a change in the machine's load hits both alike.
            t_old = t_new = float("inf")
            for _ in range(2):
                t_old = min(t_old, best_of(height_only))
                t_new = min(t_new, best_of(every))
            rows[label] = (t_new / count, t_old / count)
        numba.set_num_threads(max_threads)
    results = {}
    for label, (new, old_t) in rows.items():
        print(f"outcomes: per-design cost against height-only ({HEIGHT_ONLY_COMMIT[:7]}), {label:6s} "
              f"{new * 1e6:7.1f} us vs {old_t * 1e6:7.1f} us: {new / old_t:5.2f}x")
        results[f"outcomes_{label}_ratio"] = new / old_t
    return results


def run() -> dict:
    model, command = physics_preset()
    sim = Simulator(model, command)
    rng = np.random.default_rng(0)
    n = 4000
    ks = rng.uniform(0.0, 11520.0, n)
    zs = rng.uniform(0.0, 0.1425, n)
    designs = [Design(k, z) for k, z in zip(ks[:2000], zs[:2000])]
    sim.simulate(designs[0])
    sim.evaluate(ks[:4], zs[:4])

    single = best_of(lambda: [sim.simulate(d) for d in designs]) / len(designs)
    max_threads = numba.config.NUMBA_NUM_THREADS
    numba.set_num_threads(1)
    batch1 = best_of(lambda: sim.evaluate(ks, zs)) / n
    numba.set_num_threads(min(2, max_threads))
    batch2 = best_of(lambda: sim.evaluate(ks, zs)) / n
    grid_k, grid_z = np.meshgrid(np.linspace(0, 11520, 201), np.linspace(0, 0.02, 201))
    sweep = best_of(lambda: sim.evaluate(grid_k.ravel(), grid_z.ravel()), repeats=2)
    numba.set_num_threads(max_threads)

    # The edges of the accepted range: the contact step shrinks with stiffness and
    # damping (physics.stepping), so these cost more per design, boundedly.
    edges = {}
    for label, k, z in (("k 1e5 N/m, zeta 0", 1e5, 0.0), ("k 1e6 N/m, zeta 0", 1e6, 0.0),
                        ("k 1e6 N/m, zeta 10 (the stiffest)", 1e6, 10.0)):
        sim.simulate(Design(k, z))
        edges[label] = best_of(lambda: sim.simulate(Design(k, z)), repeats=5)
    naive_designs = designs[:6]
    naive = best_of(lambda: [simulate_naive(d, model, command) for d in naive_designs], repeats=1) / len(naive_designs)
    converged = best_of(lambda: [simulate_converged(d, model, command) for d in naive_designs],
                        repeats=1) / len(naive_designs)

    results = {
        "single_us": single * 1e6,
        "batch1_per_s": 1 / batch1,
        "batch2_per_s": 1 / batch2,
        "sweep_201_s": sweep,
        "naive_us": naive * 1e6,
        "converged_us": converged * 1e6,
    }
    print(f"pogo simulate(), one design, 1 core:        {single * 1e6:9.1f} us/design")
    print(f"pogo batch, 1 core:                         {batch1 * 1e6:9.1f} us/design  {1 / batch1:9.0f} designs/s")
    print(f"pogo batch, 2 cores:                        {batch2 * 1e6:9.1f} us/design  {1 / batch2:9.0f} designs/s"
          f"  ({batch1 / batch2:.2f}x the 1-core rate)")
    print(f"201 x 201 sweep (40,401 designs), 2 cores:  {sweep:9.2f} s")
    print(f"baseline scipy solve_ivp (RK45, rtol 1e-6): {naive * 1e6:9.0f} us/design")
    print(f"scipy with events (DOP853, rtol 1e-12):     {converged * 1e6:9.0f} us/design")
    print(f"ratio baseline / pogo single design:        {naive / single:9.0f}x")
    print(f"ratio baseline / pogo batch on 2 cores:     {naive / batch2:9.0f}x")
    for label, seconds in edges.items():
        print(f"edge of the range, {label + ':':26s}{seconds * 1e6:9.0f} us/design "
              f"({seconds / single:.0f}x a paper design)")
        results[f"edge {label}"] = seconds * 1e6
    results.update(_outcome_cost(model, command, sim, designs[:1000], ks, zs))
    return results


if __name__ == "__main__":
    run()
