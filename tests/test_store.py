import sqlite3

import pytest
from sqlalchemy import inspect

from pogo_cli.store import Store, migrate
from pogo_cli.store.db import make_engine, resolve_url
from pogo_cli.store.models import Base

from clihelp import run_cli

HEAD = migrate.head_revision()
RUN = ("run", "seeds.count=1", "episodes=5", "--quiet")


def _fresh(path):
    store = Store.open(str(path))
    store.close()
    return path


def test_new_database_is_created_at_head_with_views_and_wal(tmp_path):
    path = _fresh(tmp_path / "new.db")
    conn = sqlite3.connect(path)
    names = {r[0]: r[1] for r in conn.execute("SELECT name, type FROM sqlite_master")}
    assert conn.execute("SELECT version_num FROM pogo_schema_version").fetchone() == (HEAD,)
    # WAL while pogo writes; a closed store hands the file back in rollback-journal
    # mode, so that it can be read from a read-only folder.
    assert conn.execute("PRAGMA journal_mode").fetchone() == ("delete",)
    for table in ("experiments", "runs", "episode_values", "recommendation_values", "sweeps", "sweep_points"):
        assert names[table] == "table"
    # 0.4's tables are views of episode_values / recommendation_values since 0.5.
    for view in ("episodes", "episode_designs", "recommendations", "recommendation_designs", "v_episodes",
                 "v_learned_designs", "v_design_values", "v_recommendations", "v_episode_values"):
        assert names[view] == "view", view
    assert "alembic_version" not in names


def test_models_match_the_migrated_schema(tmp_path):
    engine = make_engine(resolve_url(str(_fresh(tmp_path / "m.db"))))
    insp = inspect(engine)
    for table in Base.metadata.sorted_tables:
        reflected = {c["name"] for c in insp.get_columns(table.name)}
        assert reflected == {c.name for c in table.columns}, table.name
        assert set(insp.get_pk_constraint(table.name)["constrained_columns"]) == {
            c.name for c in table.primary_key.columns}
    engine.dispose()


def test_view_columns(tmp_path):
    conn = sqlite3.connect(_fresh(tmp_path / "v.db"))
    cols = [r[1] for r in conn.execute("PRAGMA table_info(v_episodes)")]
    assert cols == ["experiment_id", "experiment", "space", "reward_name", "agent", "run_id", "seed",
                    "episode", "spring_k", "zeta", "height", "reward", "sum_x", "sum_xdot", "sum_xa",
                    "sum_xadot", "apex_time", "energy", "peak_power", "max_compression", "command_energy"]
    assert [r[1] for r in conn.execute("PRAGMA table_info(v_learned_designs)")] == cols


def test_db_path_precedence(monkeypatch, tmp_path):
    monkeypatch.delenv("POGO_DB", raising=False)
    monkeypatch.chdir(tmp_path)
    assert resolve_url(None) == f"sqlite:///{tmp_path}/results/pogo.db"
    monkeypatch.setenv("POGO_DB", str(tmp_path / "env.db"))
    assert resolve_url(None) == f"sqlite:///{tmp_path}/env.db"
    assert resolve_url(str(tmp_path / "flag.db")) == f"sqlite:///{tmp_path}/flag.db"
    assert resolve_url("sqlite:///:memory:") == "sqlite:///:memory:"


def test_db_current_on_a_missing_file_creates_nothing(capsys, tmp_path):
    path = tmp_path / "none.db"
    code, out, _ = run_cli(capsys, "db", "current", "--db", str(path))
    assert code == 0 and out == f"none (no pogo schema in {path}; head is {HEAD})\n"
    assert not path.exists()


def test_old_revision_is_refused_until_upgraded(capsys, tmp_path):
    path = tmp_path / "old.db"
    engine = make_engine(resolve_url(str(path)))
    migrate.upgrade(engine, "0001_initial")
    engine.dispose()
    conn = sqlite3.connect(path)
    conn.execute("INSERT INTO experiments (name, space, reward, agent, config_hash, config, created_at, "
                 "pogo_version, versions) VALUES ('old', 'narrow', 'height', 'td3', 'abc', '{}', "
                 "'2026-01-01', '0.0.1', '{}')")
    conn.commit()
    conn.close()
    before = path.read_bytes()
    code, out, err = run_cli(capsys, *RUN, "--db", str(path))
    assert code == 1 and out == ""
    assert err == (f"pogo: error: {path}: database schema is at revision 0001_initial, this pogo "
                   f"needs {HEAD}; run `pogo db upgrade` first\n")
    assert path.read_bytes() == before
    assert run_cli(capsys, "db", "current", "--db", str(path))[1] == (
        f"0001_initial (head is {HEAD}: run `pogo db upgrade`)\n")
    assert run_cli(capsys, "db", "upgrade", "--db", str(path))[:2] == (0, f"upgraded 0001_initial -> {HEAD} (head)\n")
    assert run_cli(capsys, "db", "current", "--db", str(path))[1] == f"{HEAD} (head)\n"
    assert run_cli(capsys, "db", "upgrade", "--db", str(path))[1] == f"already at {HEAD} (head)\n"
    conn = sqlite3.connect(path)
    assert conn.execute("SELECT name, config_hash FROM experiments").fetchall() == [("old", "abc")]
    assert conn.execute("SELECT count(*) FROM sweeps").fetchone() == (0,)


def test_database_from_a_newer_pogo_is_refused_untouched(capsys, tmp_path):
    path = _fresh(tmp_path / "newer.db")
    conn = sqlite3.connect(path)
    conn.execute("PRAGMA journal_mode=DELETE")
    conn.execute("UPDATE pogo_schema_version SET version_num = '0099_future'")
    conn.commit()
    conn.close()
    before = path.read_bytes()
    for args in (RUN, ("db", "upgrade")):
        code, out, err = run_cli(capsys, *args, "--db", str(path))
        assert code == 1 and out == ""
        assert err == (f"pogo: error: {path}: database schema revision 0099_future is from a newer "
                       "pogo; upgrade pogo to use it (the file was left unchanged)\n")
    assert run_cli(capsys, "db", "current", "--db", str(path))[1] == (
        f"0099_future (unknown to this pogo {HEAD}: from a newer pogo)\n")
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["newer.db"]


@pytest.mark.parametrize("content", [b"hello, this is not a database\n" * 10, b"\x00" * 4096])
def test_a_file_that_is_not_sqlite_is_refused_untouched(capsys, tmp_path, content):
    path = tmp_path / "notes.db"
    path.write_bytes(content)
    for args in (RUN, ("db", "upgrade"), ("db", "current")):
        code, out, err = run_cli(capsys, *args, "--db", str(path))
        assert (code, out, err) == (2, "", f"pogo: error: {path}: not an SQLite database\n")
    assert path.read_bytes() == content
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.db"]


def test_a_foreign_sqlite_database_is_refused_untouched(capsys, tmp_path):
    path = tmp_path / "other.db"
    conn = sqlite3.connect(path)
    conn.execute("CREATE TABLE invoices (id INTEGER PRIMARY KEY, total REAL)")
    conn.commit()
    conn.close()
    before = path.read_bytes()
    code, out, err = run_cli(capsys, *RUN, "--db", str(path))
    assert code == 2
    assert err == f"pogo: error: {path}: not a pogo database (it has tables but no pogo_schema_version)\n"
    assert path.read_bytes() == before


def test_unwritable_database_directory_is_one_line(capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, out, err = run_cli(capsys, *RUN, "--db", str(blocker / "sub" / "x.db"))
    assert (code, out) == (1, "")
    assert err == f"pogo: error: {blocker / 'sub'}: cannot create the database directory (Not a directory)\n"
