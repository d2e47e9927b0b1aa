"""Start-up and I/O: `pogo simulate` as a whole process (one design, 40,000 from a CSV) and `pogo --help`.

Each command runs as a subprocess, best of a few runs, with its own config
cache (warmed by the first run). Baselines, all measured in this run: the
scipy reference simulator (one solve_ivp per design, benchmarks/bench_simulator's
baseline) for the 40,000 designs, goal >= 3000x; the bare interpreter for
``--help``; the same one-design command with the config cache off (Hydra
composes, as before the cache) and the simulator's start alone (numba's import
and loading of the compiled kernels, one design simulated), to show how much of
a whole process is the simulator's (one design runs in the kernels' Python tier,
physics.jit; numba's start is measured beside it).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from pogo_cli.config.loader import physics_preset
from pogo_cli.physics.params import Design
from pogo_cli.physics.scipy_reference import simulate_naive

N_DESIGNS = 40_000
ROOT = Path(__file__).resolve().parents[1]
POGO = [sys.executable, "-m", "pogo_cli.entry"]


def _wall(args: list[str], env: dict, repeats: int) -> float:
    """Best wall time (s) of ``repeats`` runs of a subprocess, output discarded; it must succeed."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run(args, env=env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, check=True)
        best = min(best, time.perf_counter() - start)
    return best


def run() -> dict:
    model, command = physics_preset([])
    rng = np.random.default_rng(0)
    ks, zs = rng.uniform(0, 11520, N_DESIGNS).tolist(), rng.uniform(0, 0.02, N_DESIGNS).tolist()
    scipy_designs = [Design(k, z) for k, z in zip(ks[:5], zs[:5])]
    simulate_naive(scipy_designs[0], model, command)
    start = time.perf_counter()
    for design in scipy_designs:
        simulate_naive(design, model, command)
    scipy_per_design = (time.perf_counter() - start) / len(scipy_designs)

    with tempfile.TemporaryDirectory(prefix="pogo-bench-startup-") as tmp:
        designs = Path(tmp) / "designs.csv"
        designs.write_text("spring_k,zeta\n" + "".join(f"{k!r},{z!r}\n" for k, z in zip(ks, zs)))
        env = dict(os.environ, POGO_CACHE_DIR=str(Path(tmp) / "cache"))
        no_cache = dict(env, POGO_CACHE_DIR="")
        one = [*POGO, "simulate", "--spring-k", "3600", "--zeta", "0.0075"]
        many = [*POGO, "simulate", "--designs", str(designs), "--format", "csv"]
        # numba's share: a process that builds the parameters and simulates one design, less one
        # that only builds them (numpy and pogo's dataclasses).
        params = ("from pogo_cli.physics.command import CommandParams; from pogo_cli.physics.params import "
                  f"Design, ModelParams; m = ModelParams(**{asdict(model)!r}); "
                  f"c = CommandParams(**{asdict(command)!r})")
        sim_start = [sys.executable, "-c", params + "; from pogo_cli.physics.simulator import Simulator; "
                     "Simulator(m, c).simulate(Design(3600.0, 0.0075))"]
        # The same with numba's tier forced: what one design cost before the Python tier.
        numba_start = [sys.executable, "-c", params + "; from pogo_cli.physics import jit; "
                       "jit.compile_kernels(); from pogo_cli.physics.simulator import Simulator; "
                       "Simulator(m, c).simulate(Design(3600.0, 0.0075))"]
        _wall(one, env, 1)  # the config cache and numba's cache filled: what a user's second command sees
        interpreter = _wall([sys.executable, "-c", "pass"], env, 5)
        params_only = _wall([sys.executable, "-c", params], env, 3)
        help_s = _wall([*POGO, "--help"], env, 5)
        one_s = _wall(one, env, 5)
        one_hydra = _wall(one, no_cache, 3)
        simulator_start = _wall(sim_start, env, 3)
        compiled_start = _wall(numba_start, env, 3)
        many_s = _wall(many, env, 3)

    scipy_total = scipy_per_design * N_DESIGNS
    ratio = scipy_total / many_s
    print(f"scipy solve_ivp (baseline), per design:        {scipy_per_design * 1e3:8.1f} ms"
          f"  ({scipy_total:.0f} s for {N_DESIGNS:,})")
    print(f"pogo simulate --designs ({N_DESIGNS:,}), process:  {many_s:8.3f} s"
          f"  ({ratio:.0f}x the scipy baseline; goal >= 3000x)")
    print(f"pogo simulate, one design, process:            {one_s:8.3f} s"
          f"  (goal <= 0.6 s; {one_hydra / one_s:.2f}x faster than with Hydra composing: {one_hydra:.3f} s)")
    python_tier_s = simulator_start - params_only
    numba_s = compiled_start - params_only
    print(f"  of which the simulator (Python tier):        {python_tier_s:8.3f} s  ({python_tier_s / one_s:.0%} of the"
          f" process; numba's tier would start in {numba_s:.3f} s)")
    print(f"pogo --help, process:                          {help_s:8.3f} s"
          f"  ({help_s / interpreter:.1f}x a bare interpreter: {interpreter:.3f} s)")
    return {"scipy_per_design_ms": scipy_per_design * 1e3, "designs_40k_s": many_s, "ratio_vs_scipy": ratio,
            "one_design_s": one_s, "one_design_hydra_s": one_hydra, "python_tier_s": python_tier_s,
            "numba_start_s": numba_s,
            "help_s": help_s, "interpreter_s": interpreter}


if __name__ == "__main__":
    run()
