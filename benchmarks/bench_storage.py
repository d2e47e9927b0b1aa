"""Storage against release 0.4.0: file size, one seed's write_seed and `pogo report --all` (limit 1.3x each).

Builds bench_reports' database (4 experiments x 100 seeds x 1000 episodes,
synthetic learning curves, plus 201 x 201 sweeps of both spaces) twice, in
the same run: once with release 0.4.0's code (a60ca9f, one wide row per
episode in ``episodes``), checked out as a temporary git worktree, and once
with today's (chunked float64 arrays in ``episode_values``). Today's seeds
also carry every outcome of every episode (``SeedResult.outcomes``, 10 per
episode), as today's pogo stores them; 0.4.0 had no such field. Each build
and each report runs in a fresh process with PYTHONPATH set to its own tree.
Compared: the .db file's size, the median time of one ``Store.write_seed``
(1000 episodes), and `pogo report --all` as a user runs it (the best of two,
old and new alternating).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.bench_reports import EPISODES, SEEDS

RELEASE = "0.4.0"
RELEASE_COMMIT = "a60ca9f"
LIMIT = 1.3
REPO_ROOT = Path(__file__).resolve().parent.parent
_MARK = "BENCH_STORAGE_JSON "

# Run as `python -c _BUILD TREE DB WITH_OUTCOMES SEEDS EPISODES` with PYTHONPATH=TREE:
# bench_reports' _build, with every write_seed timed. The rng stream of the
# shared fields is bench_reports' (seed 0); the extra outcomes of today's seeds
# come from a second generator, so both builds store the same k, zeta, height,
# reward and sums.
_BUILD = r'''
import json, os, statistics, sys, time
from datetime import datetime, timezone

tree, db, with_outcomes = os.path.realpath(sys.argv[1]), sys.argv[2], sys.argv[3] == "1"
SEEDS, EPISODES = int(sys.argv[4]), int(sys.argv[5])

import pogo_cli
where = os.path.realpath(pogo_cli.__file__)
if not where.startswith(tree + os.sep):
    raise SystemExit(f"bench_storage: imported pogo_cli from {where}, not from {tree}")

import numpy as np
from pogo_cli.experiments.spec import build_run_spec
from pogo_cli.core.results import SeedResult
from pogo_cli.physics.params import ROD_DESIGN
from pogo_cli.store import Store
from pogo_cli.experiments.sweep import run_sweep, sweep_spec

if with_outcomes:
    from pogo_cli.physics.outcomes import NAMES
    expected = ("max_height", "apex_time", "energy", "peak_power", "max_compression", "command_energy",
                "sum_x", "sum_xdot", "sum_xa", "sum_xadot")
    if tuple(NAMES) != expected:
        raise SystemExit(f"bench_storage: outcome names changed: {NAMES}")

start_build = time.perf_counter()
store = Store.open(db)
rng = np.random.default_rng(0)
extra = np.random.default_rng(1)
now = datetime.now(timezone.utc)
writes = []
experiments = 0
for space in ("narrow", "broad"):
    for reward in ("height", "target"):
        spec = build_run_spec([f"space={space}", f"reward={reward}"])
        record = store.open_experiment(spec)
        experiments += 1
        for seed in list(spec.seeds)[:SEEDS]:
            decay = np.exp(-np.arange(EPISODES) / 150.0)
            k = 3600 + 4000 * decay * rng.standard_normal(EPISODES)
            z = np.abs(0.01 * decay * rng.standard_normal(EPISODES))
            h = 0.116 - 0.02 * decay * rng.random(EPISODES)
            sums = np.column_stack([h * 500, h * 400, np.full(EPISODES, -0.719), np.full(EPISODES, 0.007)])
            if with_outcomes:
                outcomes = np.column_stack([
                    h,                                                    # max_height
                    0.4 + 0.02 * decay * extra.standard_normal(EPISODES),  # apex_time
                    0.4 + 0.05 * extra.standard_normal(EPISODES),          # energy
                    45.0 + 3.0 * extra.standard_normal(EPISODES),          # peak_power
                    0.008 * extra.random(EPISODES),                        # max_compression
                    np.full(EPISODES, 1.0142336),                          # command_energy
                    sums,                                                  # sum_x .. sum_xadot
                ])
                result = SeedResult(seed, ROD_DESIGN, np.column_stack([k, z]), h, h.copy(), sums, now, now, 1.0,
                                    outcomes=outcomes)
            else:
                result = SeedResult(seed, ROD_DESIGN, np.column_stack([k, z]), h, h.copy(), sums, now, now, 1.0)
            start = time.perf_counter()
            stored = store.write_seed(record.id, result)
            writes.append(time.perf_counter() - start)
            if not stored:
                raise SystemExit(f"bench_storage: seed {seed} of {spec.name} was already stored")
seeds_s = time.perf_counter() - start_build
start = time.perf_counter()
for space in ("narrow", "broad"):
    run_sweep(sweep_spec([f"space={space}"], 201), store)
sweep_s = (time.perf_counter() - start) / 2
store.close()
print("''' + _MARK + r'''" + json.dumps({
    "pogo_cli": where, "version": pogo_cli.__version__, "experiments": experiments, "seeds": len(writes),
    "write_median_ms": 1000 * statistics.median(writes), "write_mean_ms": 1000 * statistics.mean(writes),
    "write_min_ms": 1000 * min(writes), "write_max_ms": 1000 * max(writes),
    "seeds_s": seeds_s, "sweep_s": sweep_s, "build_s": time.perf_counter() - start_build}), flush=True)
'''

_WHERE = r'''
import os, sys
import pogo_cli
where = os.path.realpath(pogo_cli.__file__)
tree = os.path.realpath(sys.argv[1])
if not where.startswith(tree + os.sep):
    raise SystemExit(f"bench_storage: imported pogo_cli from {where}, not from {tree}")
print(pogo_cli.__version__)
'''


def _git(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["git", "-C", str(REPO_ROOT), *args], capture_output=True, text=True)


def _add_worktree(path: Path) -> None:
    if shutil.which("git") is None:
        raise RuntimeError(f"bench_storage needs git to check out release {RELEASE} ({RELEASE_COMMIT}); "
                           "git is not on PATH")
    if _git("rev-parse", "--git-dir").returncode != 0:
        raise RuntimeError(f"bench_storage needs the git history of {REPO_ROOT} to check out release "
                           f"{RELEASE}; it is not a git repository")
    if _git("rev-parse", "--verify", "--quiet", f"{RELEASE_COMMIT}^{{commit}}").returncode != 0:
        raise RuntimeError(f"release {RELEASE}'s commit {RELEASE_COMMIT} is not in {REPO_ROOT}'s history "
                           "(a shallow clone? fetch with --unshallow)")
    done = _git("worktree", "add", "--detach", str(path), RELEASE_COMMIT)
    if done.returncode != 0:
        raise RuntimeError(f"git worktree add of {RELEASE_COMMIT} failed: {done.stderr.strip()}")


def _remove_worktree(path: Path) -> None:
    _git("worktree", "remove", "--force", str(path))
    _git("worktree", "prune")


def _env(tree: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("POGO_")}
    env["PYTHONPATH"] = str(tree)
    env["POGO_DEBUG"] = "1"  # a traceback, not one line, if a build or a report fails
    return env


def _run(args: list[str], tree: Path, cwd: str, what: str) -> subprocess.CompletedProcess:
    done = subprocess.run(args, cwd=cwd, env=_env(tree), capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{what} exited with {done.returncode}:\n{done.stderr[-6000:]}")
    return done


def _build(tree: Path, db: str, with_outcomes: bool, cwd: str, what: str) -> dict:
    done = _run([sys.executable, "-c", _BUILD, str(tree), db, "1" if with_outcomes else "0", str(SEEDS),
                 str(EPISODES)], tree, cwd, f"building the database with {what}")
    lines = [line for line in done.stdout.splitlines() if line.startswith(_MARK)]
    if not lines:
        raise RuntimeError(f"building the database with {what} printed no figures:\n{done.stdout[-3000:]}")
    figures = json.loads(lines[-1][len(_MARK):])
    size = 0
    for suffix in ("", "-wal", "-journal"):
        if os.path.exists(db + suffix):
            size += os.path.getsize(db + suffix)
    figures["size_bytes"] = size
    figures["wal_left"] = os.path.exists(db + "-wal")
    return figures


def _report(module: str, tree: Path, db: str, out: str, cwd: str, what: str) -> tuple[float, int]:
    start = time.perf_counter()
    _run([sys.executable, "-m", module, "report", "--all", "--db", db, "--out", out], tree, cwd,
         f"pogo report --all with {what}")
    elapsed = time.perf_counter() - start
    return elapsed, len(os.listdir(out))


#: SQL a user runs on the views (sqlite3, plain): one seed's heights, each run's learned
#: design, the mean height per episode over every run.
VIEW_QUERIES = (
    "SELECT episode, spring_k, zeta, height FROM v_episodes WHERE run_id = 7 ORDER BY episode",
    "SELECT experiment, seed, spring_k, height FROM v_learned_designs",
    "SELECT experiment_id, episode, avg(height) FROM v_episodes GROUP BY experiment_id, episode",
)
VIEW_LABELS = ("one seed's episodes", "v_learned_designs", "mean height per episode")


def _time_query(db: str, sql: str) -> float:
    import sqlite3

    conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        start = time.perf_counter()
        conn.execute(sql).fetchall()
        return time.perf_counter() - start
    finally:
        conn.close()


def run() -> dict:
    total_start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bench-storage-") as tmp:
        old_tree = Path(tmp) / f"pogo-{RELEASE}"
        new_tree = REPO_ROOT
        cwd = os.path.join(tmp, "cwd")
        os.mkdir(cwd)
        _add_worktree(old_tree)
        try:
            old_name, new_name = f"{RELEASE} ({RELEASE_COMMIT})", "today (working tree)"
            old_version = _run([sys.executable, "-c", _WHERE, str(old_tree)], old_tree, cwd,
                               f"importing {old_name}").stdout.strip()
            new_version = _run([sys.executable, "-c", _WHERE, str(new_tree)], new_tree, cwd,
                               f"importing {new_name}").stdout.strip()
            old_db, new_db = os.path.join(tmp, "old.db"), os.path.join(tmp, "new.db")
            print(f"building with {old_name} (pogo {old_version}) ...", flush=True)
            old = _build(old_tree, old_db, False, cwd, old_name)
            print(f"  {old['seeds']} seeds stored in {old['seeds_s']:.1f} s, sweeps {old['sweep_s']:.1f} s each",
                  flush=True)
            print(f"building with {new_name} (pogo {new_version}) ...", flush=True)
            new = _build(new_tree, new_db, True, cwd, new_name)
            print(f"  {new['seeds']} seeds stored in {new['seeds_s']:.1f} s, sweeps {new['sweep_s']:.1f} s each",
                  flush=True)
            # 0.4.0 ran its CLI as `python -m pogo_cli.cli.main` (its console script, pogo_cli.cli.main:main);
            # today's console script is pogo_cli.entry:main.
            reports = {"old": [], "new": []}
            files = {"old": set(), "new": set()}
            for attempt in (1, 2):
                for key, module, tree, db, name in (("old", "pogo_cli.cli.main", old_tree, old_db, old_name),
                                                     ("new", "pogo_cli.entry", new_tree, new_db, new_name)):
                    out = os.path.join(tmp, f"figs-{key}-{attempt}")
                    elapsed, count = _report(module, tree, db, out, cwd, name)
                    print(f"  pogo report --all, {name}, try {attempt}: {elapsed:.2f} s ({count} files)",
                          flush=True)
                    reports[key].append(elapsed)
                    files[key].add(count)
            # SQL through the views with the standard library's sqlite3 (no pogo code): 0.4.0
            # reads table columns, today the views decode each value in SQL.
            queries = {"old": [], "new": []}
            for key, db in (("old", old_db), ("new", new_db)):
                for sql in VIEW_QUERIES:
                    queries[key].append(_time_query(db, sql))
        finally:
            _remove_worktree(old_tree)
    total_s = time.perf_counter() - total_start

    rows = [
        ("file size (MB)", old["size_bytes"] / 1e6, new["size_bytes"] / 1e6, "{:10.1f}"),
        ("write_seed, median (ms)", old["write_median_ms"], new["write_median_ms"], "{:10.1f}"),
        ("write_seed, mean (ms)", old["write_mean_ms"], new["write_mean_ms"], "{:10.1f}"),
        ("report --all, best of 2 (s)", min(reports["old"]), min(reports["new"]), "{:10.2f}"),
    ]
    rows += [(f"sql: {label} (s)", before, now, "{:10.2f}")
             for label, before, now in zip(VIEW_LABELS, queries["old"], queries["new"])]
    limited = {"file size (MB)", "write_seed, median (ms)", "report --all, best of 2 (s)"}
    print(f"database: {old['experiments']} experiments x {SEEDS} seeds x {EPISODES} episodes "
          f"+ two 201 x 201 sweeps; today's seeds also store 10 outcomes per episode")
    print(f"{'quantity':<30}{RELEASE:>10}{'today':>10}{'ratio':>8}  limit")
    within = {}
    for name, before, now, fmt in rows:
        ratio = now / before
        if name in limited:
            within[name] = ratio <= LIMIT
            verdict = f"{LIMIT}x  {'ok' if within[name] else 'OVER'}"
        else:
            verdict = "(not limited)"
        print(f"{name:<30}{fmt.format(before)}{fmt.format(now)}{ratio:8.2f}  {verdict}")
    print(f"report files: {RELEASE} {sorted(files['old'])}, today {sorted(files['new'])}; "
          f"all report tries (s): {RELEASE} {[round(t, 2) for t in reports['old']]}, "
          f"today {[round(t, 2) for t in reports['new']]}")
    print(f"benchmark wall time: {total_s:.0f} s")
    return {
        "size_bytes": {"old": old["size_bytes"], "new": new["size_bytes"]},
        "size_ratio": new["size_bytes"] / old["size_bytes"],
        "write_median_ms": {"old": old["write_median_ms"], "new": new["write_median_ms"]},
        "write_mean_ms": {"old": old["write_mean_ms"], "new": new["write_mean_ms"]},
        "write_ratio": new["write_median_ms"] / old["write_median_ms"],
        "report_s": {"old": min(reports["old"]), "new": min(reports["new"])},
        "report_tries_s": reports,
        "report_ratio": min(reports["new"]) / min(reports["old"]),
        "report_files": {k: sorted(v) for k, v in files.items()},
        "view_queries_s": queries,
        "within_limit": all(within.values()),
        "limit": LIMIT,
        "builds": {"old": old, "new": new},
        "total_s": total_s,
    }


if __name__ == "__main__":
    run()
