"""One kernel call for co-designed commands: per-design cost, the optimiser's loop, and behaviour under load.

Baseline (same run): pogo 0.5's path, kept callable. A space that sets
command keys built a JumpCommand and a Simulator per design and made one
kernel call each (``DesignProblem.evaluate_per_design``); the fixed-command
batch split its designs statically across the threads
(``evaluate_outcomes_static``), and OpenMP's threads spun while they waited.
Since OpenMP reads its wait policy once, when it starts, each path is
measured in a fresh process of its own; figures are per design (us), and
"loaded" runs the same batches while one other CPU-bound process runs.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np

#: Designs per call in the optimiser's loop: differential evolution's population (popsize 20 x 5).
POPULATION = 100

#: Generations of the one differential-evolution start timed (``pogo optimum`` runs up to 300, 4 starts):
#: enough for the evaluation loop's cost, short enough for the 0.5 path under load.
OPTIMUM_GENERATIONS = 50


def _use_old_path() -> None:
    """Put pogo 0.5's evaluation path back in this process (before any kernel runs)."""
    import numba

    from pogo_cli.physics import simulator
    from pogo_cli.physics.command import JumpCommand
    from pogo_cli.tasks.design.problem import DesignProblem

    def simulator_05(self, params, command, min_substeps=simulator.DEFAULT_SUBSTEPS):
        # 0.5's Simulator: JumpCommand.build and numpy samples (the same bits as the compiled builder).
        self.params, self.command_params, self.min_substeps = params, command, int(min_substeps)
        jump_command = self.__dict__["command"] = JumpCommand.build(params, command)
        self.t = np.arange(params.n_samples) * params.sample_interval
        self.x_a, self.xdot_a = jump_command.position(self.t), jump_command.velocity(self.t)
        self.actuator_sums = (simulator.sequential_sum(self.x_a), simulator.sequential_sum(self.xdot_a))
        self._actuator_sums = np.array(self.actuator_sums, dtype=np.float64)
        self._seg_starts = np.ascontiguousarray(jump_command.segment_starts, dtype=np.float64)
        self._seg_accels = np.ascontiguousarray(jump_command.segment_accels, dtype=np.float64)

    simulator.Simulator.__init__ = simulator_05
    DesignProblem.evaluate = DesignProblem.evaluate_per_design
    simulator.evaluate_outcomes_batch = lambda *args: simulator.evaluate_outcomes_static(*args[:-1])
    simulator.SERIAL_BATCH = 0
    simulator.parallel_threads = numba.get_num_threads  # OpenMP starts with its default (spinning) policy


def _per_design(problem, designs, batch: int, repeats: int = 3) -> float:
    """Least time (us) per design of evaluating ``designs`` ``batch`` at a time."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        for i in range(0, len(designs), batch):
            problem.evaluate(designs[i:i + batch])
        best = min(best, time.perf_counter() - start)
    return best / len(designs) * 1e6


def _child(mode: str) -> dict:
    if mode == "old":
        _use_old_path()
    from pogo_cli.config.loader import load_problem
    from pogo_cli.tasks.design.truth import find_optimum

    rng = np.random.default_rng(0)
    codesign, narrow = load_problem(["space=codesign"]), load_problem(["space=narrow"])
    c_designs = codesign.space.to_designs(rng.uniform(-1, 1, (500, codesign.space.dim)))
    n_designs = narrow.space.to_designs(rng.uniform(-1, 1, (4000, narrow.space.dim)))
    codesign.evaluate(c_designs[:4])
    narrow.evaluate(n_designs[:4])
    cases = {"codesign, one call of 500": (codesign, c_designs, len(c_designs)),
             f"codesign, calls of {POPULATION}": (codesign, c_designs, POPULATION),
             "narrow, one call of 4000": (narrow, n_designs, len(n_designs)),
             f"narrow, calls of {POPULATION}": (narrow, n_designs[:1000], POPULATION)}
    result = {"idle": {label: _per_design(*case) for label, case in cases.items()}}
    burner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.3)
        result["loaded"] = {label: _per_design(*case) for label, case in cases.items()}
    finally:
        burner.terminate()
        burner.wait()
    start = time.perf_counter()
    found = find_optimum(codesign, starts=1, maxiter=OPTIMUM_GENERATIONS)
    result["optimum"] = {"seconds": time.perf_counter() - start, "evaluations": found.evaluations,
                         "height": found.height}
    return result


def _measure(mode: str) -> dict:
    done = subprocess.run([sys.executable, "-m", "benchmarks.bench_kernel", "--child", mode],
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def run() -> dict:
    from pogo_cli.tasks.design.truth import STARTS

    old, new = _measure("old"), _measure("new")
    results = {}
    print("us per design (least of 3); 'alone' still shares the CPUs with whatever else runs")
    for label in old["idle"]:
        o, n = old["idle"][label], new["idle"][label]
        print(f"  {label + ':':30s} 0.5 path {o:8.1f}   one call {n:8.1f}   ({o / n:5.2f}x faster)")
        results[f"{label}, old us"] = o
        results[f"{label}, new us"] = n
    print("loaded / alone, one other CPU-bound process running (goal <= 2.5):")
    for label in old["idle"]:
        ro = old["loaded"][label] / old["idle"][label]
        rn = new["loaded"][label] / new["idle"][label]
        print(f"  {label + ':':30s} 0.5 path {ro:5.2f}x   now {rn:5.2f}x")
        results[f"{label}, old loaded ratio"] = ro
        results[f"{label}, new loaded ratio"] = rn
    oo, no = old["optimum"], new["optimum"]
    assert oo["height"] == no["height"] and oo["evaluations"] == no["evaluations"]  # the same search
    print(f"pogo optimum space=codesign's search, one of its {STARTS} starts cut to {OPTIMUM_GENERATIONS} "
          f"generations ({no['evaluations']} evaluations): 0.5 path {oo['seconds']:.2f} s, now {no['seconds']:.2f} s "
          f"({oo['seconds'] / no['seconds']:.2f}x faster; {no['seconds'] / no['evaluations'] * 1e6:.1f} us "
          f"per evaluation)")
    results["optimum start, old s"] = oo["seconds"]
    results["optimum start, new s"] = no["seconds"]
    return results


if __name__ == "__main__":
    if sys.argv[1:2] == ["--child"]:
        print(json.dumps(_child(sys.argv[2])))
    else:
        run()
