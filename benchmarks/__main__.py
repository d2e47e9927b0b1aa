"""Run every benchmark (or those named) and print their figures.

Each benchmark measures its baseline in the same run and prints the ratio, so
the numbers compare like with like on whatever machine runs them.
"""

from __future__ import annotations

import importlib
import sys

BENCHMARKS = ["bench_simulator", "bench_designs", "bench_kernel", "bench_td3", "bench_training", "bench_reports",
              "bench_html", "bench_samplers", "bench_launchers", "bench_storage", "bench_startup", "bench_control",
              "bench_codesign", "bench_jax_env", "bench_vector", "bench_jax_codesign", "bench_authors"]


def main(argv: list[str]) -> None:
    names = argv or BENCHMARKS
    for name in names:
        module = importlib.import_module(f"benchmarks.{name if name.startswith('bench_') else 'bench_' + name}")
        print(f"== {module.__name__.split('.')[-1]}: {module.__doc__.strip().splitlines()[0]}", flush=True)
        module.run()
        print(flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
