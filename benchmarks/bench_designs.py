"""Design spaces as data: per-design cost of 2-variable spaces against the direct simulator path.

Baseline (same run): ``Simulator.simulate`` / ``Simulator.evaluate`` on
(spring_k, zeta), the path every design took before spaces became data. The
2-variable spaces must stay within 1.5x of it; the co-design space builds a
command per design and is reported beside them.
"""

from __future__ import annotations

import numpy as np

from benchmarks.timing import best_of
from pogo_cli.experiments.spec import build_run_spec
from pogo_cli.physics.params import Design
from pogo_cli.physics.simulator import Simulator, simulate_designs
from pogo_cli.tasks.design.env import make_env


def run() -> dict:
    rng = np.random.default_rng(0)
    results = {}
    narrow = build_run_spec(["space=narrow"])
    sim = Simulator(narrow.model, narrow.command)
    actions = rng.uniform(-1, 1, (1000, 2)).astype(np.float32)
    designs = narrow.space.to_designs(actions)
    sim.simulate(Design(*designs[0]))
    direct = best_of(lambda: [sim.simulate(Design(k, z)) for k, z in designs]) / len(designs)
    env = make_env(narrow)
    env.step(actions[0])
    through_env = best_of(lambda: [env.step(a) for a in actions]) / len(actions)

    many = narrow.space.to_designs(rng.uniform(-1, 1, (8000, 2)))
    sim.evaluate(many[:4, 0], many[:4, 1])
    batch_direct = best_of(lambda: sim.evaluate(many[:, 0], many[:, 1])) / len(many)
    pairs = [narrow.space.apply(narrow.model, narrow.command, d) for d in many]
    models, commands = [m for m, _ in pairs], [c for _, c in pairs]
    batch_data = best_of(lambda: simulate_designs(models, commands)) / len(many)

    codesign = build_run_spec(["space=codesign"])
    c_actions = rng.uniform(-1, 1, (1000, 5)).astype(np.float32)
    c_env = make_env(codesign)
    c_env.step(c_actions[0])
    c_through_env = best_of(lambda: [c_env.step(a) for a in c_actions]) / len(c_actions)
    c_designs = codesign.space.to_designs(c_actions)
    c_pairs = [codesign.space.apply(codesign.model, codesign.command, d) for d in c_designs]
    c_batch = best_of(lambda: simulate_designs([m for m, _ in c_pairs], [c for _, c in c_pairs])) / len(c_pairs)

    rows = [
        ("2 variables, Simulator.simulate (baseline)", direct, None),
        ("2 variables, DesignEnv.step (one episode)", through_env, through_env / direct),
        ("2 variables, Simulator.evaluate batch (baseline)", batch_direct, None),
        ("2 variables, simulate_designs batch", batch_data, batch_data / batch_direct),
        ("5 variables (codesign), DesignEnv.step", c_through_env, c_through_env / direct),
        ("5 variables (codesign), simulate_designs batch", c_batch, c_batch / batch_direct),
    ]
    for label, seconds, ratio in rows:
        extra = f"  ({ratio:.2f}x its baseline)" if ratio is not None else ""
        print(f"{label + ':':52s}{seconds * 1e6:8.1f} us/design{extra}")
        results[label] = seconds * 1e6
    return results
