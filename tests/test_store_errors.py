"""A database error on any write is one line (a RuntimeFault, exit 1) naming what could not be
stored, and nothing of it is stored: every row stored before stays as it was.

The database refuses through a trigger (root ignores file modes, so a read-only file
would not do) or a dropped table, made beside pogo on a raw connection.
"""

from __future__ import annotations

import sqlite3
from datetime import datetime, timezone

import numpy as np
import pytest
from sqlalchemy import text

from pogo_cli.config.loader import load_problem as load_problem
from pogo_cli.core.results import SeedResult
from pogo_cli.errors import RuntimeFault
from pogo_cli.experiments.spec import build_run_spec
from pogo_cli.experiments.sweep import sweep_spec
from pogo_cli.store import Store
from pogo_cli.tasks.design.truth import optimum

from clihelp import run_cli

REFUSAL = "no writes here"


def _result(seed: int, episodes: int = 3) -> SeedResult:
    t = datetime(2026, 1, 1, tzinfo=timezone.utc)
    return SeedResult(seed, ("spring_k", "zeta"), np.tile([3600.0, 0.0], (episodes, 1)), np.full(episodes, 0.1),
                      np.full(episodes, 0.1), np.zeros((episodes, 4)), t, t, 1.0)


def _optimum(value: float, space: str = "narrow"):
    return optimum(load_problem([f"space={space}"]), {"spring_k": 6000.0, "zeta": 0.01}, 0.1, value, "test", 10, 0.5)


def _refuse(path, table: str, event: str = "INSERT") -> None:
    """From now on, SQLite refuses every ``event`` on ``table``."""
    with sqlite3.connect(path) as conn:
        conn.execute(f"CREATE TRIGGER refuse_{table}_{event.lower()} BEFORE {event} ON {table} "
                     f"BEGIN SELECT RAISE(ABORT, '{REFUSAL}'); END")


def _tables(path) -> dict[str, list]:
    """Every row of every table (the whole stored content)."""
    with sqlite3.connect(path) as conn:
        names = [r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name")]
        return {n: sorted(conn.execute(f"SELECT * FROM {n}").fetchall(), key=repr) for n in names}


@pytest.fixture
def stored(tmp_path):
    """A database holding one experiment with one seed, one sweep and one optimum; its Store."""
    path = tmp_path / "pogo.db"
    store = Store.open(str(path))
    record = store.open_experiment(build_run_spec(["seeds.count=1", "episodes=3"]))
    assert store.write_seed(record.id, _result(1042))
    small = sweep_spec(["space=narrow"], 2)
    store.write_sweep(small, [0.0, 1.0, 0.0, 1.0], [0.0, 0.0, 1.0, 1.0], [0.1, 0.2, 0.3, 0.4], 0.1)
    store.write_truth(_optimum(0.5))
    yield path, store, record
    store.close()


def test_every_write_is_one_line_naming_it_and_stores_nothing(stored):
    path, store, record = stored
    narrow = load_problem(["space=narrow"])
    writes = [
        ("experiments", "INSERT", lambda: store.open_experiment(build_run_spec(["space=broad", "episodes=3"])),
         "experiment broad-height-td3: could not be stored (IntegrityError: no writes here); "
         "nothing of it was stored"),
        ("runs", "INSERT", lambda: store.write_seed(record.id, _result(7671)),
         "seed 7671: could not be stored (IntegrityError: no writes here); nothing of this seed was stored"),
        ("sweeps", "INSERT", lambda: store.write_sweep(sweep_spec(["space=narrow"], 3), [0.0] * 9, [0.0] * 9,
                                                       [0.1] * 9, 0.1),
         "sweep of space narrow at resolution 3: could not be stored (IntegrityError: no writes here); "
         "nothing of it was stored"),
        ("optima", "INSERT", lambda: store.write_truth(_optimum(0.5, "broad")),
         "optimum of space broad (reward height): could not be stored (IntegrityError: no writes here); "
         "nothing of it was stored"),
        ("optima", "UPDATE", lambda: store.write_truth(_optimum(0.9), replace=True),
         "better optimum of space narrow (reward height): could not be stored (IntegrityError: no writes "
         "here); nothing of it was stored; the stored optimum is kept"),
    ]
    before = _tables(path)
    for table, event, write, message in writes:
        _refuse(path, table, event)
        with pytest.raises(RuntimeFault) as info:
            write()
        assert str(info.value) == message
        assert _tables(path) == before, table
    assert store.find_truth("optimum", narrow.config_hash).value == 0.5


@pytest.mark.parametrize("table,write,message", [
    # The first rows of the write land, the last ones fail: all of them are rolled back.
    ("experiment_variables", lambda store, record: store.open_experiment(build_run_spec(["space=broad"])),
     "experiment broad-height-td3: could not be stored (OperationalError: no such table: "
     "experiment_variables); nothing of it was stored"),
    ("episode_values", lambda store, record: store.write_seed(record.id, _result(7671)),
     "seed 7671: could not be stored (OperationalError: no such table: episode_values); "
     "nothing of this seed was stored"),
    ("sweep_points", lambda store, record: store.write_sweep(sweep_spec(["space=narrow"], 3), [0.0] * 9,
                                                             [0.0] * 9, [0.1] * 9, 0.1),
     "sweep of space narrow at resolution 3: could not be stored (OperationalError: no such table: "
     "sweep_points); nothing of it was stored"),
])
def test_a_write_that_fails_halfway_leaves_nothing_of_it(stored, table, write, message):
    path, store, record = stored
    with sqlite3.connect(path) as conn:
        conn.execute("PRAGMA foreign_keys = OFF")
        conn.execute("DROP VIEW IF EXISTS v_design_values")
        conn.execute(f"DROP TABLE {table}")
    before = _tables(path)
    with pytest.raises(RuntimeFault) as info:
        write(store, record)
    assert str(info.value) == message
    assert _tables(path) == before


def test_a_postgresql_error_on_a_write_is_one_line_and_stores_nothing(pg_url):
    store = Store.open(pg_url)
    try:
        with store.engine.begin() as conn:
            conn.execute(text("CREATE FUNCTION refuse() RETURNS trigger LANGUAGE plpgsql AS "
                              f"$$ BEGIN RAISE EXCEPTION '{REFUSAL}'; END $$"))
            conn.execute(text("CREATE TRIGGER refuse BEFORE INSERT ON sweep_points "
                              "FOR EACH ROW EXECUTE FUNCTION refuse()"))
        spec = sweep_spec(["space=narrow"], 2)
        with pytest.raises(RuntimeFault) as info:
            store.write_sweep(spec, [0.0, 1.0, 0.0, 1.0], [0.0, 0.0, 1.0, 1.0], [0.1, 0.2, 0.3, 0.4], 0.1)
        # Only the first line of PostgreSQL's message (not its CONTEXT: ... line).
        assert str(info.value) == ("sweep of space narrow at resolution 2: could not be stored "
                                   "(ProgrammingError: no writes here); nothing of it was stored")
        with store.engine.connect() as conn:
            assert conn.execute(text("SELECT count(*) FROM sweeps")).scalar() == 0  # the sweep row too
            conn.execute(text("DROP TRIGGER refuse ON sweep_points"))
            conn.commit()
        # The store is still usable: the same write now lands.
        sweep_id = store.write_sweep(spec, [0.0, 1.0, 0.0, 1.0], [0.0, 0.0, 1.0, 1.0], [0.1, 0.2, 0.3, 0.4], 0.1)
        assert store.find_sweep(spec.config_hash)[0] == sweep_id
    finally:
        store.close()


# -- the CLI: one line, exit 1 -----------------------------------------------------------

def _one_line_fault(capsys, *args) -> str:
    code, out, err = run_cli(capsys, *args)
    assert (code, out) == (1, ""), (code, out, err)
    assert err.count("\n") == 1 and err.startswith("pogo: error: ") and "internal error" not in err, err
    return err


def test_pogo_sweep_that_cannot_be_stored(capsys, stored):
    path, store, _ = stored
    _refuse(path, "sweep_points")
    before = _tables(path)
    err = _one_line_fault(capsys, "sweep", "--resolution", "5", "--db", str(path))
    assert err == ("pogo: error: sweep of space narrow at resolution 5: could not be stored (IntegrityError: "
                   "no writes here); nothing of it was stored\n")
    assert _tables(path) == before


def test_pogo_optimum_that_cannot_be_stored(capsys, stored, monkeypatch):
    import pogo_cli.tasks.design.truth

    path, store, _ = stored
    monkeypatch.setattr(pogo_cli.tasks.design.truth, "find_optimum",
                        lambda spec, **_: _optimum(0.9, spec.space.name))  # no search
    _refuse(path, "optima")
    before = _tables(path)
    err = _one_line_fault(capsys, "optimum", "space=broad", "--db", str(path))
    assert err == ("pogo: error: optimum of space broad (reward height): could not be stored (IntegrityError: "
                   "no writes here); nothing of it was stored\n")
    _refuse(path, "optima", "UPDATE")
    err = _one_line_fault(capsys, "optimum", "--refresh", "--db", str(path))
    assert err == ("pogo: error: better optimum of space narrow (reward height): could not be stored "
                   "(IntegrityError: no writes here); nothing of it was stored; the stored optimum is kept\n")
    assert _tables(path) == before


def test_an_experiment_created_meanwhile_by_another_pogo_is_opened_not_refused(db_url, monkeypatch):
    """Another pogo creates the experiment between this one's look-up and its insert."""
    spec = build_run_spec(["seeds.count=1", "episodes=3"])
    first, second = Store.open(db_url), Store.open(db_url)
    try:
        record = first.open_experiment(spec)
        assert first.write_seed(record.id, _result(1042))
        looked_up = []
        original = Store._experiment_row

        def late(conn, config_hash):  # the first look-up misses the other pogo's row
            looked_up.append(config_hash)
            return None if len(looked_up) == 1 else original(conn, config_hash)

        monkeypatch.setattr(Store, "_experiment_row", staticmethod(late))
        again = second.open_experiment(spec)
        assert len(looked_up) == 2
        assert (again.id, again.name, again.finished_seeds, again.created) == (
            record.id, record.name, frozenset({1042}), False)
        assert first.experiment_variables().shape[0] == 2  # the variables were not stored twice
    finally:
        first.close()
        second.close()
