"""Issue 25, section 9: reports and views that said something untrue.

The controllers table names its regret's unit; a database of only controller or co-design runs
is described as such; a stale optimum skips what it judges and `report --all` goes on; learned
designs are the design task's; the views decode every double and read a damaged chunk as NULL,
and pogo's readers refuse one with a line naming its run (SQLite and PostgreSQL).
"""

from __future__ import annotations

import math
import shutil
import sqlite3
import struct
from pathlib import Path

import numpy as np
import pytest
from sqlalchemy import text

from pogo_cli.errors import RuntimeFault
from pogo_cli.store import Store, migrate
from pogo_cli.store.db import make_engine, resolve_url

import fixture_db
from clihelp import run_cli

ASSETS = Path(__file__).parent / "assets"
RUN_ALL = "pogo run -m space=narrow,broad reward=height,target"


#: A PPO rollout that fits the hand-made controller's 3 episodes of 100 steps (pogo refuses one
#: that would never update).
FITS = ("agent.n_steps=200", "agent.batch_size=50")


def _controllers_db(path, *overrides) -> str:
    store = Store.open(str(path))
    try:
        fixture_db.add_controller(store, *FITS, *overrides)
    finally:
        store.close()
    return str(path)


# -- the controllers table's units -------------------------------------------------------

@pytest.mark.parametrize("reward,unit", [("max_height", "m"), ("height", "m summed over periods")])
def test_the_controllers_regret_is_in_the_rewards_unit_and_names_it(tmp_path, capsys, reward, unit):
    db = _controllers_db(tmp_path / "c.db", f"control.reward={reward}")
    code, out, err = run_cli(capsys, "report", "--table", "controllers", "--format", "json", "--db", db)
    assert code == 0, err
    import json

    (row,) = json.loads(out)
    with sqlite3.connect(db) as conn:
        returns = [r for (r,) in conn.execute("SELECT value FROM recommendation_values WHERE kind = 'objective' "
                                              "ORDER BY run_id")]
        (optimum,) = conn.execute("SELECT value FROM optima").fetchone()
        rewards = {run: [v for (v,) in conn.execute(
            "SELECT value FROM v_rollout_values WHERE run_id = ? AND kind = 'period' AND name = 'reward' "
            "ORDER BY idx", (run,))] for run in (1, 2)}
        ends = {run: [v for (v,) in conn.execute(
            "SELECT value FROM v_rollout_values WHERE run_id = ? AND kind = 'sample' AND name = 'x' "
            "AND idx % 10 = 0 AND idx > 0 ORDER BY idx", (run,))] for run in (1, 2)}
    if reward == "height":  # each period's reward is the rod height at its end: the return is their sum
        for run in (1, 2):
            assert rewards[run] == ends[run] and len(rewards[run]) == 100
    regret = [optimum - r for r in returns]
    assert row["regret_unit"] == unit
    assert row["regret_mean"] == pytest.approx(np.mean(regret), rel=1e-12)
    assert row["relative_regret_median"] == pytest.approx(np.median(regret) / optimum, rel=1e-12)
    code, out, err = run_cli(capsys, "report", "--table", "controllers", "--format", "csv", "--db", db)
    header = out.splitlines()[0].split(",")
    assert header[header.index("regret_std") + 1] == "regret_unit"


# -- what a database of only controller or co-design runs holds ---------------------------

def test_design_reports_on_a_database_of_controllers_say_what_it_holds(tmp_path, capsys):
    db = _controllers_db(tmp_path / "c.db")
    why = (f"no finished design-task runs in the database, only 1 controller experiment (--table "
           f"controllers); run `{RUN_ALL}`")
    for args, name in ((("--table", "learners"), "learners"), (("--table", "learned-params"), "learned-params"),
                       (("--figure", "variables-vs-episode"), "variables-vs-episode")):
        code, out, err = run_cli(capsys, "report", *args, "--out", str(tmp_path / "f"), "--db", db)
        assert (code, out, err) == (1, "", f"pogo: error: {name}: {why}\n")


def test_a_design_database_without_td3_runs_says_of_the_design_task(tmp_path, capsys):
    from pogo_cli.experiments.spec import build_run_spec

    store = Store.open(str(tmp_path / "r.db"))
    try:
        fixture_db.add_controller(store, *FITS)
        spec = build_run_spec(["agent=random", "seeds.count=1", "episodes=2"])
        record = store.open_experiment(spec)
        from test_episode_values import _result

        store.write_seed(record.id, _result(spec.seeds[0], np.array([0.05, 0.06])))
    finally:
        store.close()
    code, out, err = run_cli(capsys, "report", "--table", "learned-params", "--db", str(tmp_path / "r.db"))
    assert (code, out, err) == (1, "", "pogo: error: learned-params: no finished TD3 runs of the design task in "
                                       f"the database; run `{RUN_ALL}`\n")


# -- a stale optimum ---------------------------------------------------------------------

def test_report_all_skips_what_a_stale_optimum_judges_and_goes_on(tmp_path, capsys):
    db = _controllers_db(tmp_path / "c.db", "control.reward=height")
    with sqlite3.connect(db) as conn:
        conn.execute("UPDATE optima SET value = -1.0")
    out_dir = tmp_path / "all"
    code, out, err = run_cli(capsys, "report", "--all", "--out", str(out_dir), "--db", db)
    assert code == 1
    stale = ("control-pogo-height-ppo: seed 7671's rollout return {:.9g} beats the stored trajectory optimum -1: "
             "the ground truth is not optimal; run `pogo optimum task=control control.reward=height --refresh`")
    with sqlite3.connect(db) as conn:
        best = max(r for (r,) in conn.execute("SELECT value FROM recommendation_values WHERE kind = 'objective'"))
    line = stale.format(best)
    lines = err.splitlines()
    assert f"skipped table controllers: {line}" in lines
    assert f"skipped figure control-learning-curves: {line}" in lines
    assert f"skipped figure control-trajectories: {line}" in lines
    assert f"skipped table budget: {line}" in lines
    assert lines[-1] == ("pogo: error: report --all: skipped table controllers, table budget, figure "
                         "control-learning-curves, figure control-trajectories, figure regret-vs-budget: a stored "
                         "result beats its stored optimum; refresh it with the command named above")
    # Everything else was still written, and its paths printed.
    written = {Path(p).name for p in out.splitlines()}
    assert {"model-params.csv", "jump-command.png", "stutter-jump.pdf"} <= written
    assert not any(name.startswith("controllers") or name.startswith("control-") for name in written)
    assert written == {p.name for p in out_dir.iterdir()}


def test_the_refresh_command_composes_the_experiments_task(tmp_path):
    from pogo_cli.config.loader import load
    from pogo_cli.reports import build

    db = _controllers_db(tmp_path / "c.db", "control.reward=height", "model.spring_k=3605.29", "model.zeta=0")
    store = Store.open_existing(db)
    try:
        data = build.ReportData(load([]), store)
        (exp,) = data.controller_cases("controllers")
    finally:
        store.close()
    assert exp.refresh == ("pogo optimum task=control model.spring_k=3605.29 model.zeta=0.0 "
                           "control.reward=height --refresh")


# -- learned designs are designs -----------------------------------------------------------

def test_learned_designs_leave_controllers_out(db_url):
    from pogo_cli.data import load_learned_designs

    store = fixture_db.build(db_url)
    try:
        fixture_db.add_controller(store, *FITS)
        with store.engine.connect() as conn:
            view = conn.execute(text("SELECT experiment_id, seed, episode, spring_k FROM v_learned_designs "
                                     "ORDER BY experiment_id, run_id")).all()
    finally:
        store.close()
    # The three design experiments' 3 seeds each, at their last episode; not the controller's 2.
    from pogo_cli.experiments.spec import build_run_spec

    seeds = build_run_spec(["seeds.count=3"]).seeds
    expected = [(exp, seed, fixture_db.EPISODES - 1, k) for exp, last in enumerate(fixture_db.LAST.values(), start=1)
                for seed, (k, _, _) in zip(seeds, last)]
    assert sorted(tuple(r) for r in view) == sorted(expected)
    learned = load_learned_designs(db_url)
    assert sorted(zip(learned.experiment_id, learned.seed, learned.episode, learned.spring_k)) == sorted(expected)


def test_a_release_database_upgrades_to_the_new_views(tmp_path):
    db = tmp_path / "pogo-0.7.0.db"
    shutil.copy(ASSETS / "pogo-0.7.0.db", db)
    with sqlite3.connect(db) as conn:
        before = sorted(conn.execute("SELECT * FROM v_episode_values").fetchall())
        rollout = sorted(conn.execute("SELECT * FROM v_rollout_values").fetchall())
        episodes = sorted(conn.execute("SELECT * FROM v_episodes").fetchall(), key=repr)
    engine = make_engine(resolve_url(str(db)))
    try:
        migrate.upgrade(engine)
    finally:
        engine.dispose()
    with sqlite3.connect(db) as conn:
        assert sorted(conn.execute("SELECT * FROM v_episode_values").fetchall()) == before
        assert sorted(conn.execute("SELECT * FROM v_rollout_values").fetchall()) == rollout
        assert sorted(conn.execute("SELECT * FROM v_episodes").fetchall(), key=repr) == episodes
        learned = conn.execute("SELECT experiment, seed, episode FROM v_learned_designs").fetchall()
    assert learned == [("narrow-height-td3", 1042, 3)]  # not the controller's two seeds


# -- every double decodes; a damaged chunk is one line --------------------------------------

def _seed_with(db_url: str, data: dict[str, bytes]):
    """A one-seed design experiment of 3 episodes whose stored outcomes ``data`` are replaced
    by these bytes (written as a broken tool or disk would leave them)."""
    from test_episode_values import _store_seed

    store, exp = _store_seed(db_url, np.array([1.0, 2.0, 3.0]))
    with store.engine.begin() as conn:
        for name, blob in data.items():
            conn.execute(text("UPDATE episode_values SET data = :d WHERE kind = 'outcome' AND name = :n"),
                         {"d": blob, "n": name})
    return store


def test_the_views_decode_infinities_and_read_nan_as_null(db_url):
    store = _seed_with(db_url, {"max_height": struct.pack(">4d", -math.inf, math.inf, math.nan, -0.5)})
    try:
        with store.engine.connect() as conn:
            long = conn.execute(text("SELECT episode, value FROM v_episode_values WHERE kind = 'outcome' "
                                     "AND name = 'max_height' ORDER BY episode")).all()
            old = conn.execute(text("SELECT episode, height FROM episodes ORDER BY episode")).all()
            last = conn.execute(text("SELECT episode, height FROM v_learned_designs")).all()
        frame = store.episode_values(kinds=["outcome"], names=["max_height"])
    finally:
        store.close()
    assert [tuple(r) for r in long] == [(0, -math.inf), (1, math.inf), (2, None), (3, -0.5)]
    assert [tuple(r) for r in old] == [(0, -math.inf), (1, math.inf), (2, None), (3, -0.5)]
    assert [tuple(r) for r in last] == [(3, -0.5)]
    # pogo's numpy reader gives the same doubles (NaN for the NULL).
    assert frame.value.tolist()[:2] == [-math.inf, math.inf] and math.isnan(frame.value.iloc[2])


def test_a_damaged_chunk_reads_as_null_in_sql_and_is_one_line_in_pogo(db_url, capsys, tmp_path):
    # 13 bytes: one value and 5 bytes of another. Its rows stay (one per started 8 bytes), each NULL.
    store = _seed_with(db_url, {"energy": struct.pack(">2d", 0.25, 0.5)[:13]})
    try:
        with store.engine.connect() as conn:
            long = conn.execute(text("SELECT episode, value FROM v_episode_values WHERE kind = 'outcome' "
                                     "AND name = 'energy' ORDER BY episode")).all()
            energy = conn.execute(text("SELECT episode, height, energy FROM episodes ORDER BY episode")).all()
        run_id = int(store.finished_runs().run_id.iloc[0])
        why = (f"run {run_id}: the stored outcome 'energy' from episode 0 is 13 bytes, not whole float64 values "
               "(8 bytes each, at most 64): the database is damaged; restore a copy")
        with pytest.raises(RuntimeFault) as info:
            store.episode_values()
        assert str(info.value) == why
    finally:
        store.close()
    assert [tuple(r) for r in long] == [(0, None), (1, None)]
    assert [tuple(r) for r in energy] == [(0, 1.0, None), (1, 2.0, None), (2, 3.0, None)]
    from pogo_cli.data import load_episodes

    with pytest.raises(RuntimeFault, match="^run .* is 13 bytes"):
        load_episodes(db_url)
    code, out, err = run_cli(capsys, "report", "--table", "learned-designs", "--db", db_url)
    assert (code, out, err) == (1, "", f"pogo: error: {why}\n")


def test_a_chunk_of_more_than_64_values_is_damaged(tmp_path):
    store = _seed_with(str(tmp_path / "long.db"), {"max_height": struct.pack(">65d", *range(65))})
    try:
        with store.engine.connect() as conn:
            values = conn.execute(text("SELECT value FROM v_episode_values WHERE kind = 'outcome' "
                                       "AND name = 'max_height'")).scalars().all()
        with pytest.raises(RuntimeFault, match="is 520 bytes, not whole float64 values"):
            store.episodes()
    finally:
        store.close()
    assert values == [None] * 64
