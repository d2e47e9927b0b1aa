"""Simulator speed: pogo's event-aware numba simulator against scipy's solve_ivp.

Baseline: the original approach, one solve_ivp call per design with a Python
right-hand side (RK45, rtol 1e-6, max_step 1 ms), same equations, same run.
"""

from __future__ import annotations

import numba
import numpy as np

from benchmarks.timing import best_of
from pogo_cli.config import physics_preset
from pogo_cli.physics.params import Design
from pogo_cli.physics.scipy_reference import simulate_converged, simulate_naive
from pogo_cli.physics.simulator import Simulator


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
    converged = best_of(lambda: [simulate_converged(d, model, command) for d in naive_designs], repeats=1) / len(naive_designs)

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
    return results


if __name__ == "__main__":
    run()
