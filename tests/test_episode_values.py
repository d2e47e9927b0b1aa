"""Episodes stored as chunked float64 arrays (migration 0007), read back bit for bit.

The views decode the bytes in SQL (SQLite: byte lookups and integer
arithmetic; PostgreSQL: ``pogo_f64``); ``Store`` decodes them with numpy.
Both must give back exactly the doubles written, on both databases, for
every finite double: zeros, subnormals, the extremes, any sign.
"""

from __future__ import annotations

import sqlite3
import struct
from datetime import datetime, timezone

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sqlalchemy import text

from pogo_cli.core.results import SeedResult
from pogo_cli.experiments.spec import build_run_spec
from pogo_cli.physics.outcomes import NAMES as OUTCOME_NAMES
from pogo_cli.store import Store
from pogo_cli.store.models import EPISODES_PER_CHUNK

NOW = datetime(2026, 12, 16, tzinfo=timezone.utc)
SPECIAL = [0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 2.225073858507201e-308, 1.7976931348623157e308,
           -1.7976931348623157e308, 1.0, -1.0, 0.1, 1 / 3, 2.0**-1022, 2.0**1023, 123456789.123456789,
           -0.007128785412789385]


def _bits(values) -> list[bytes]:
    return [struct.pack(">d", float(v)) for v in values]


def _result(seed: int, values: np.ndarray) -> SeedResult:
    """A seed whose every stored quantity is ``values`` shifted (n episodes)."""
    outcomes = np.column_stack([np.roll(values, j) for j in range(len(OUTCOME_NAMES))])
    sums = outcomes[:, [OUTCOME_NAMES.index(s) for s in ("sum_x", "sum_xdot", "sum_xa", "sum_xadot")]]
    height = outcomes[:, OUTCOME_NAMES.index("max_height")]
    return SeedResult(seed, ("spring_k", "zeta"), np.column_stack([np.roll(values, -1), np.roll(values, -2)]),
                      height, np.roll(values, -3), sums,
                      NOW, NOW, 1.0, outcomes=outcomes)


def _store_seed(url: str, values: np.ndarray, seed: int = 1) -> tuple[Store, int]:
    spec = build_run_spec(["agent=random", "seeds.count=1", f"episodes={len(values)}"])
    store = Store.open(url)
    record = store.open_experiment(spec)
    assert store.write_seed(record.id, _result(seed, values))
    return store, record.id


def _view_values(store: Store, name: str) -> list[float]:
    with store.engine.connect() as conn:
        return list(conn.execute(text("SELECT value FROM v_episode_values WHERE kind = 'outcome' "
                                      "AND name = :n ORDER BY episode"), {"n": name}).scalars())


def test_every_kind_of_double_reads_back_bit_for_bit(db_url):
    values = np.array(SPECIAL * 10)  # 150 episodes: chunks of 64, 64 and 22
    store, _ = _store_seed(db_url, values)
    try:
        name = OUTCOME_NAMES[0]
        assert _bits(_view_values(store, name)) == _bits(values)
        long = store.episode_values(kinds=["outcome"], names=[name])
        assert long.episode.tolist() == list(range(150))
        assert _bits(long.value) == _bits(values)
        with store.engine.connect() as conn:
            chunks = conn.execute(text("SELECT first_episode, length(data) FROM episode_values "
                                       "WHERE name = :n ORDER BY first_episode"), {"n": name}).all()
            # Old names, old columns: the episodes view of 0.4 reads the same doubles.
            heights = conn.execute(text("SELECT height FROM episodes ORDER BY episode")).scalars().all()
            last = conn.execute(text("SELECT episode FROM v_learned_designs")).scalars().all()
        assert [tuple(c) for c in chunks] == [(0, 512), (64, 512), (128, 176)]
        assert _bits(heights) == _bits(np.roll(values, OUTCOME_NAMES.index("max_height")))
        assert last == [149]
    finally:
        store.close()


@pytest.mark.slow  # 40 databases: about 11 s
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.floats(allow_nan=False, allow_infinity=False, width=64), min_size=1, max_size=140))
def test_any_finite_doubles_read_back_through_the_sqlite_view(tmp_path_factory, values):
    path = tmp_path_factory.mktemp("h") / "h.db"
    store, _ = _store_seed(str(path), np.array(values, dtype=float))
    store.close()
    # A plain sqlite3 connection: the view needs no pogo code to decode.
    with sqlite3.connect(path) as conn:
        read = [v for (v,) in conn.execute("SELECT value FROM v_episode_values WHERE kind = 'outcome' "
                                           "AND name = ? ORDER BY episode", (OUTCOME_NAMES[0],))]
    # -0.0 is stored as written and reads back as a zero (SQLite keeps no sign of zero).
    assert _bits(np.where(np.array(read) == 0.0, 0.0, read)) == _bits(np.where(np.array(values) == 0.0, 0.0, values))


def test_chunks_hold_at_most_the_views_positions(tmp_path):
    store, _ = _store_seed(str(tmp_path / "c.db"), np.arange(EPISODES_PER_CHUNK * 2 + 1, dtype=float))
    try:
        with store.engine.connect() as conn:
            positions = conn.execute(text("SELECT count(*), max(position) FROM chunk_positions")).one()
            longest = conn.execute(text("SELECT max(length(data)) FROM episode_values")).scalar_one()
            rows = conn.execute(text("SELECT count(*) FROM v_episodes")).scalar_one()
        assert tuple(positions) == (EPISODES_PER_CHUNK, EPISODES_PER_CHUNK - 1)
        assert longest == 8 * EPISODES_PER_CHUNK and rows == 2 * EPISODES_PER_CHUNK + 1
    finally:
        store.close()


def test_store_frames_equal_the_views(tmp_path):
    """Store.episodes / design_values / learned_designs (numpy) against the SQL views."""
    store, exp_id = _store_seed(str(tmp_path / "f.db"), np.random.default_rng(3).normal(size=90) * 1e3)
    try:
        with store.engine.connect() as conn:
            view = {c: list(v) for c, v in zip(
                ("run_id", "episode", "spring_k", "zeta", "height", "reward", "energy"),
                zip(*conn.execute(text("SELECT run_id, episode, spring_k, zeta, height, reward, energy "
                                       "FROM v_episodes ORDER BY run_id, episode")).all()))}
            learned = conn.execute(text("SELECT episode, spring_k, height FROM v_learned_designs")).all()
            designs = conn.execute(text("SELECT episode, variable, value FROM v_design_values "
                                        "ORDER BY episode, position")).all()
        frame = store.episodes([exp_id])
        for column, values in view.items():
            assert _bits(frame[column]) == _bits(values), column
        mine = store.learned_designs([exp_id])
        assert [tuple(r) for r in mine[["episode", "spring_k", "height"]].itertuples(index=False)] == learned
        long = store.design_values([exp_id])
        assert [tuple(r) for r in long[["episode", "variable", "value"]].itertuples(index=False)] == designs
    finally:
        store.close()


def test_a_quantity_that_was_not_recorded_is_null(tmp_path):
    """Seeds without outcomes (stored by 0.4 and upgraded, or by hand) show NULL energy."""
    spec = build_run_spec(["agent=random", "seeds.count=1", "episodes=3"])
    store = Store.open(str(tmp_path / "n.db"))
    try:
        record = store.open_experiment(spec)
        h = np.array([0.1, 0.2, 0.3])
        store.write_seed(record.id, SeedResult(1, ("spring_k", "zeta"), np.column_stack([h * 1e4, h / 10]),
                                               h, h, np.ones((3, 4)), NOW, NOW, 1.0))
        with store.engine.connect() as conn:
            rows = conn.execute(text("SELECT height, energy, sum_x FROM v_episodes ORDER BY episode")).all()
        assert [tuple(r) for r in rows] == [(0.1, None, 1.0), (0.2, None, 1.0), (0.3, None, 1.0)]
        assert np.isnan(store.episodes([record.id]).energy).all()
    finally:
        store.close()


@pytest.mark.parametrize("values", [[np.inf], [np.nan]])
def test_non_finite_values_are_refused(tmp_path, values):
    from pogo_cli.errors import RuntimeFault

    with pytest.raises(RuntimeFault, match="non-finite"):
        _store_seed(str(tmp_path / "x.db"), np.array(values * 3))


def test_an_upgrade_that_fails_leaves_the_database_as_it_was(tmp_path, capsys):
    """SQLite DDL runs inside the upgrade's one transaction: nothing of a failed 0007 remains."""
    import shutil
    from pathlib import Path

    from clihelp import run_cli

    db = tmp_path / "old.db"
    shutil.copy(Path(__file__).parent / "assets" / "pogo-0.4.0.db", db)
    with sqlite3.connect(db) as conn:  # a value no migration can read (edited by hand)
        conn.execute("UPDATE episodes SET sum_x = 'n/a' WHERE run_id = 5 AND episode = 5")
    schema = lambda: sorted(sqlite3.connect(db).execute("SELECT type, name, sql FROM sqlite_master").fetchall())  # noqa: E731
    before = schema()
    code, out, err = run_cli(capsys, "db", "upgrade", "--db", str(db))
    assert (code, out) == (1, "")
    assert err == (f"pogo: error: sqlite:///{db}: the upgrade failed (ValueError: could not convert string "
                   "to float: 'n/a'); the database was left as it was\n")
    assert schema() == before
    with sqlite3.connect(db) as conn:
        assert conn.execute("SELECT version_num FROM pogo_schema_version").fetchone() == ("0006_postgresql",)
        conn.execute("UPDATE episodes SET sum_x = 1.5 WHERE run_id = 5 AND episode = 5")
    assert run_cli(capsys, "db", "upgrade", "--db", str(db))[:2] == (0, "upgraded 0006_postgresql -> "
                                                                         "0010_view_decoding (head)\n")


def test_a_variable_named_spring_k_that_sets_another_key_is_not_the_spring(tmp_path, capsys):
    from clihelp import run_cli

    db = str(tmp_path / "rod.db")
    code, _, err = run_cli(capsys, "run", "space=spring", "space.spring_k.target=model.rod_mass",
                           "space.spring_k.low=0.1", "space.spring_k.high=0.3", "space.spring_k.unit=kg",
                           "agent=random", "seeds.count=1", "episodes=3", "n_jobs=1", "--quiet", "--db", db)
    assert code == 0, err
    with sqlite3.connect(db) as conn:
        view = [r[0] for r in conn.execute("SELECT spring_k FROM v_episodes ORDER BY episode")]
        learned = conn.execute("SELECT spring_k FROM v_learned_designs").fetchall()
    store = Store.open_existing(db)
    try:
        frame = store.episodes()
    finally:
        store.close()
    assert view == [5760.0] * 3 == frame.spring_k.tolist()  # the model's nominal spring constant
    assert learned == [(5760.0,)]
