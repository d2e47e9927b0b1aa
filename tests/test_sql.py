import json
import re
from pathlib import Path

import pytest

import fixture_db
from clihelp import assert_usage_error, run_cli

REPO = Path(__file__).resolve().parent.parent
#: The README and the docs pages, whose `pogo sql "..."` examples must run.
DOCS = [REPO / "README.md", *sorted((REPO / "docs").rglob("*.md"))]


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    path = tmp_path_factory.mktemp("sql") / "fixture.db"
    store = fixture_db.build(path)
    fixture_db.add_controller(store)  # v_rollout_values (an example in docs/usage/sql.md)
    store.close()
    return path


def test_select_as_text_csv_and_json(db, capsys):
    query = "SELECT experiment, seed, spring_k FROM v_learned_designs WHERE space = 'narrow' ORDER BY experiment, seed"
    code, out, err = run_cli(capsys, "sql", query, "--db", str(db))
    assert code == 0 and err == ""
    assert out == ("experiment         seed  spring_k\n"
                   "narrow-height-td3   163      3640\n"
                   "narrow-height-td3  1042      3600\n"
                   "narrow-height-td3  7671      3620\n"
                   "narrow-target-td3   163      9000\n"
                   "narrow-target-td3  1042      7000\n"
                   "narrow-target-td3  7671      8000\n")
    _, out, _ = run_cli(capsys, "sql", query, "--format", "csv", "--db", str(db))
    assert out.splitlines()[:2] == ["experiment,seed,spring_k", "narrow-height-td3,163,3640.0"]
    _, out, _ = run_cli(capsys, "sql", query, "--format", "json", "--db", str(db))
    assert json.loads(out)[0] == {"experiment": "narrow-height-td3", "seed": 163, "spring_k": 3640.0}


def test_allowed_read_forms(db, capsys):
    for query in ("WITH RECURSIVE n(i) AS (SELECT 1 UNION ALL SELECT i + 1 FROM n WHERE i < 3) SELECT sum(i) FROM n",
                  "PRAGMA table_info(episodes)",
                  "SELECT count(*) FROM episodes;",
                  "select max(height) from v_episodes -- a comment"):
        code, out, err = run_cli(capsys, "sql", query, "--db", str(db))
        assert code == 0, (query, err)


@pytest.mark.parametrize("query,refused", [
    ("INSERT INTO runs (experiment_id, seed, status, started_at) VALUES (1, 5, 'x', '2026')", "INSERT"),
    ("UPDATE episodes SET height = 1", "UPDATE"),
    ("DELETE FROM episodes", "DELETE"),
    ("  -- a comment\n /* and another */ delete from episodes", "DELETE"),
    ("WITH x AS (SELECT 1) DELETE FROM episodes", "DELETE"),
    ("WITH x AS (SELECT 1) UPDATE runs SET seed = 1", "UPDATE"),
    ("REPLACE INTO sweeps (id) VALUES (9)", "REPLACE"),
    ("CREATE TABLE t (x)", "CREATE TABLE"),
    ("CREATE TEMP VIEW v AS SELECT 1", "CREATE TEMP VIEW"),
    ("CREATE UNIQUE INDEX i ON runs (seed)", "CREATE UNIQUE INDEX"),
    ("CREATE VIRTUAL TABLE t USING fts5(x)", "CREATE VIRTUAL TABLE"),
    ("CREATE TRIGGER t AFTER INSERT ON runs BEGIN SELECT 1; END", "CREATE TRIGGER"),
    ("DROP VIEW v_episodes", "DROP VIEW"),
    ("DROP TABLE runs", "DROP TABLE"),
    ("drop index if exists x", "DROP INDEX"),
    ("ALTER TABLE runs ADD COLUMN y", "ALTER TABLE"),
    ("ATTACH DATABASE '{tmp}/other.db' AS other", "ATTACH"),
    ("DETACH other", "DETACH"),
    ("VACUUM INTO '{tmp}/copy.db'", "VACUUM INTO"),
    ("VACUUM", "VACUUM"),
    ("REINDEX", "REINDEX"),
    ("ANALYZE", "ANALYZE"),
    ("PRAGMA journal_mode = DELETE", "PRAGMA journal_mode"),
    ("PRAGMA user_version = 7", "PRAGMA user_version"),
    ("PRAGMA writable_schema = ON", "PRAGMA writable_schema"),
    ("SELECT load_extension('/tmp/evil.so')", "load_extension()"),
    ("BEGIN IMMEDIATE", "BEGIN"),
    ("SAVEPOINT s", "SAVEPOINT"),
])
def test_a_refusal_names_the_statement_refused(db, capsys, tmp_path, query, refused):
    before = db.read_bytes()
    err = assert_usage_error(capsys, "sql", query.format(tmp=tmp_path), "--db", str(db))
    assert err == f"pogo: error: refused: {refused} is not allowed (pogo sql is read-only)\n"
    assert db.read_bytes() == before
    assert list(tmp_path.iterdir()) == []
    assert sorted(p.name for p in db.parent.iterdir()) == [db.name]  # no -wal, no -shm


def test_table_valued_pragma_functions_read(db, capsys):
    code, out, err = run_cli(capsys, "sql", "SELECT name, type FROM pragma_table_info('episode_values') "
                             "ORDER BY cid", "--db", str(db))
    assert (code, err) == (0, "")
    assert out == ("name           type\nrun_id         INTEGER\nkind           VARCHAR(20)\n"
                   "name           VARCHAR(100)\nfirst_episode  INTEGER\ndata           BLOB\n")
    code, out, _ = run_cli(capsys, "sql", "SELECT count(*) AS n FROM pragma_index_list('runs')", "--db", str(db))
    assert (code, out) == (0, "n\n1\n")


@pytest.mark.parametrize("query,contains", [
    ("SELECT 1; DELETE FROM episodes", "multiple statements"),
    ("SELECT 1; SELECT 2", "multiple statements"),
    ("SELEKT 1", "SQL error: near \"SELEKT\": syntax error"),
    ("SELECT nope FROM runs", "SQL error: no such column: nope"),
    ("   ", "empty query"),
])
def test_refused_forms_leave_the_database_unchanged(db, capsys, tmp_path, query, contains):
    before = db.read_bytes()
    assert_usage_error(capsys, "sql", query.format(tmp=tmp_path), "--db", str(db), contains=contains)
    assert db.read_bytes() == before
    assert list(tmp_path.iterdir()) == []  # no ATTACH / VACUUM INTO file appeared


def test_runaway_query_is_stopped(db, capsys):
    query = "WITH RECURSIVE n(i) AS (SELECT 1 UNION ALL SELECT i + 1 FROM n) SELECT count(*) FROM n"
    code, out, err = run_cli(capsys, "sql", query, "--timeout", "0.3", "--db", str(db))
    assert (code, out) == (1, "")
    assert err == "pogo: error: query stopped after the 0.3 s time limit (--timeout)\n"


def test_missing_and_foreign_files(capsys, tmp_path):
    assert_usage_error(capsys, "sql", "SELECT 1", "--db", str(tmp_path / "none.db"), contains="no such database file")
    assert not (tmp_path / "none.db").exists()
    text = tmp_path / "t.db"
    text.write_text("not sqlite")
    assert_usage_error(capsys, "sql", "SELECT 1", "--db", str(text), contains="not an SQLite database")
    assert_usage_error(capsys, "sql", "SELECT 1", "--timeout", "0", contains="--timeout")


def test_readme_and_docs_example_queries_run(db, capsys):
    queries = [query for page in DOCS
               for query in re.findall(r'^pogo sql "(.+)"$', page.read_text(), flags=re.M)]
    assert len(queries) >= 8
    for query in queries:
        code, out, err = run_cli(capsys, "sql", query, "--db", str(db))
        assert code == 0, (query, err)
        assert len(out.splitlines()) >= 2, query
