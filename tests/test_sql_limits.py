"""`pogo sql`'s values and limits on both databases (issue 14, section 5 and JSON columns).

BLOBs, infinities and JSON columns in every format, the result-size bound,
data-modifying statements inside WITH named as such, and PostgreSQL
functions that act outside the query refused by name.
"""

import json
import subprocess
import sys
import time

import pytest

from pogo_cli.config.loader import load_problem as load_problem
from pogo_cli.store import readonly
from pogo_cli.tasks.design.truth import optimum

import fixture_db
from clihelp import assert_usage_error, run_cli

POGO = [sys.executable, "-m", "pogo_cli.cli.main"]
READ_ONLY = " is not allowed (pogo sql is read-only)\n"


def _build(url):
    store = fixture_db.build(url)
    store.write_truth(optimum(load_problem(["space=narrow"]), {"spring_k": 3605.0, "zeta": 0.0}, 0.1168, 0.1168,
                              "hand", 10, 0.5))
    store.close()
    return url


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    return str(_build(tmp_path_factory.mktemp("sql_limits") / "fixture.db"))


@pytest.fixture
def pg_db(pg_url):
    return _build(pg_url)


def _sql(capsys, db, query, *args):
    code, out, err = run_cli(capsys, "sql", query, "--db", db, *args)
    assert (code, err) == (0, ""), err
    return out


BLOB_TEXT = "b          empty\n<3 bytes>  <0 bytes>\n"
BLOB_CSV = "b,empty\nX'0102FF',X''\n"
BLOB_JSON = [{"b": {"$base64": True, "encoded": "AQL/"}, "empty": {"$base64": True, "encoded": ""}}]


def test_a_blob_prints_in_every_format(db, capsys):
    query = "SELECT x'0102ff' AS b, zeroblob(0) AS empty"
    assert _sql(capsys, db, query) == BLOB_TEXT
    assert _sql(capsys, db, query, "--format", "csv") == BLOB_CSV
    assert json.loads(_sql(capsys, db, query, "--format", "json")) == BLOB_JSON


def test_bytea_prints_as_a_blob_does(pg_url, capsys):
    query = "SELECT '\\x0102ff'::bytea AS b, ''::bytea AS empty"
    assert _sql(capsys, pg_url, query) == BLOB_TEXT
    assert _sql(capsys, pg_url, query, "--format", "csv") == BLOB_CSV
    assert json.loads(_sql(capsys, pg_url, query, "--format", "json")) == BLOB_JSON


def test_infinities_are_not_null(db, capsys):
    query = "SELECT 1e999 AS pinf, -1e999 AS ninf, NULL AS none, 0.5 AS half"
    assert _sql(capsys, db, query) == "pinf  ninf  none  half\n inf  -inf         0.5\n"
    assert _sql(capsys, db, query, "--format", "csv") == "pinf,ninf,none,half\ninf,-inf,,0.5\n"
    assert _sql(capsys, db, query, "--format", "json") == (
        '[\n  {\n    "pinf": "Infinity",\n    "ninf": "-Infinity",\n    "none": null,\n    "half": 0.5\n  }\n]\n')


def test_infinities_and_nan_on_postgresql(pg_url, capsys):
    query = ("SELECT 'Infinity'::float8 AS pinf, '-Infinity'::float8 AS ninf, 'NaN'::float8 AS nan, "
             "NULL::float8 AS none, 'NaN'::numeric AS num_nan, 2.50::numeric AS num, 7::numeric AS whole")
    assert _sql(capsys, pg_url, query) == ("pinf  ninf  nan  none  num_nan   num  whole\n"
                                            " inf  -inf  nan            nan  2.50      7\n")
    assert _sql(capsys, pg_url, query, "--format", "csv") == ("pinf,ninf,nan,none,num_nan,num,whole\n"
                                                               "inf,-inf,nan,,nan,2.50,7\n")
    assert json.loads(_sql(capsys, pg_url, query, "--format", "json")) == [
        {"pinf": "Infinity", "ninf": "-Infinity", "nan": "NaN", "none": None, "num_nan": "NaN", "num": 2.5,
         "whole": 7}]


def test_other_commands_keep_non_finite_values_blank():
    from pogo_cli.output import render_rows

    assert render_rows(["a", "b"], [(float("inf"), float("nan"))], "csv") == "a,b\n,\n"
    assert json.loads(render_rows(["a"], [(float("-inf"),)], "json")) == [{"a": None}]


# -- the result-size bound ---------------------------------------------------

def test_a_result_past_the_bound_stops_with_one_line(db, capsys, monkeypatch):
    # 40,000 bytes: SQLite's length limit also bounds the schema's rows it reads, and the
    # episodes view's definition is about 19 kB.
    monkeypatch.setattr(readonly, "MAX_RESULT_BYTES", 40_000)
    code, out, err = run_cli(capsys, "sql", "SELECT * FROM episodes a, episodes b", "--db", db)
    assert (code, out) == (1, "")
    assert err == "pogo: error: result is larger than 40000 bytes; add a LIMIT or select fewer columns\n"
    code, out, err = run_cli(capsys, "sql", "SELECT zeroblob(80000)", "--db", db)
    assert (code, out) == (1, "")
    assert err == ("pogo: error: a value is larger than 40000 bytes, the most a result may hold; "
                   "select a part of it, e.g. with substr()\n")
    assert _sql(capsys, db, "SELECT count(*) AS n FROM episodes") == " n\n45\n"  # small results still come
    monkeypatch.setattr(readonly, "MAX_RESULT_BYTES", 2 * 2**20)
    code, _, err = run_cli(capsys, "sql", "SELECT zeroblob(3000000)", "--db", db)
    assert (code, err) == (1, "pogo: error: a value is larger than 2 MiB, the most a result may hold; "
                              "select a part of it, e.g. with substr()\n")


def test_a_huge_zeroblob_is_refused_quickly_and_small(db, tmp_path):
    # The child's own peak memory, VmHWM of its address space: a forked child's
    # ru_maxrss would start at this (large) test process's size.
    peak_file = tmp_path / "peak"
    # main(argv) ends with sys.exit, so the finally runs (the console script leaves by os._exit).
    wrapper = ("from pogo_cli.cli.main import main\n"
               "try:\n"
               f"    main(['sql', 'SELECT zeroblob(200000000)', '--db', {str(db)!r}])\n"
               "finally:\n"
               "    peak = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0]\n"
               f"    open({str(peak_file)!r}, 'w').write(peak.split()[1])\n")
    started = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", wrapper], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1 and proc.stdout == ""
    assert proc.stderr == ("pogo: error: a value is larger than 64 MiB, the most a result may hold; "
                           "select a part of it, e.g. with substr()\n")
    assert time.monotonic() - started < 30
    assert int(peak_file.read_text()) < 300_000  # KiB: the 200 MB value is never made


def test_the_bound_holds_on_postgresql_and_cancels_the_query(pg_url, capsys, monkeypatch):
    monkeypatch.setattr(readonly, "MAX_RESULT_BYTES", 100_000)
    started = time.monotonic()
    code, out, err = run_cli(capsys, "sql", "SELECT g, repeat('x', 100) AS pad FROM generate_series(1, 100000000) g",
                             "--db", pg_url, "--timeout", "60")
    assert (code, out) == (1, "")
    assert err == "pogo: error: result is larger than 100000 bytes; add a LIMIT or select fewer columns\n"
    assert time.monotonic() - started < 20  # stopped, not run to its end
    code, _, err = run_cli(capsys, "sql", "SELECT repeat('x', 200000) AS big", "--db", pg_url)
    assert (code, err) == (1, "pogo: error: result is larger than 100000 bytes; add a LIMIT or select fewer columns\n")
    assert _sql(capsys, pg_url, "SELECT count(*) AS n FROM generate_series(1, 1000)") == "   n\n1000\n"


def test_no_rows_still_name_the_columns_on_both(db, pg_db, capsys):
    for url in (db, pg_db):
        assert _sql(capsys, url, "SELECT id, seed FROM runs WHERE seed < 0") == "id  seed\n"
        assert _sql(capsys, url, "SELECT id, seed FROM runs WHERE seed < 0", "--format", "csv") == "id,seed\n"
        assert _sql(capsys, url, "SELECT id FROM runs WHERE seed < 0", "--format", "json") == "[]\n"
    assert _sql(capsys, pg_db, "EXPLAIN SELECT 1").startswith("QUERY PLAN\nResult  (cost=")


# -- data-modifying statements inside WITH -----------------------------------

WITH_REFUSALS = [
    ("WITH gone AS (DELETE FROM runs RETURNING 1) SELECT * FROM gone", "DELETE inside WITH"),
    ("with a as (select 1), b as (update runs set seed = 1 returning seed) select * from b", "UPDATE inside WITH"),
    ("WITH n AS MATERIALIZED (INSERT INTO sweeps (id) VALUES (9) RETURNING id) SELECT * FROM n",
     "INSERT inside WITH"),
    ("WITH m AS (WITH x AS (SELECT 1) DELETE FROM runs RETURNING 1) SELECT 1", "DELETE inside WITH"),
    ("WITH x AS (SELECT 1) /* (SELECT */ DELETE FROM runs", "DELETE"),
    ("WITH x AS (SELECT 1) INSERT INTO sweeps (id) VALUES (9)", "INSERT"),
]


@pytest.mark.parametrize("query,refused", WITH_REFUSALS)
def test_a_modifying_statement_inside_with_is_named_on_sqlite(db, capsys, query, refused):
    err = assert_usage_error(capsys, "sql", query, "--db", db)
    assert err == f"pogo: error: refused: {refused}{READ_ONLY}"


@pytest.mark.parametrize("query,refused", WITH_REFUSALS + [
    ("WITH m AS (MERGE INTO runs r USING runs s ON r.id = s.id WHEN MATCHED THEN DELETE) SELECT 1",
     "MERGE inside WITH"),
])
def test_a_modifying_statement_inside_with_is_named_on_postgresql(pg_url, capsys, query, refused):
    _build_empty(pg_url)
    err = assert_usage_error(capsys, "sql", query, "--db", pg_url)
    assert err == f"pogo: error: refused: {refused}{READ_ONLY}"


def _build_empty(url):
    from pogo_cli.store import Store

    Store.open(url).close()


def test_the_words_in_strings_comments_and_names_are_not_statements(db, pg_url, capsys):
    both = ["WITH x AS (SELECT replace('(delete', 'd', 'D') AS r) SELECT r FROM x -- (DELETE",
            'WITH "delete" AS (SELECT 1 AS "update") SELECT "update" FROM "delete" /* (INSERT */']
    for query in both:
        assert _sql(capsys, db, query).splitlines()[1].strip() in ("(Delete", "1")
        assert _sql(capsys, pg_url, query).splitlines()[1].strip() in ("(Delete", "1")
    pg_only = ["WITH x AS (SELECT $q$(DELETE$q$ AS s) SELECT s FROM x",
               "WITH x AS (SELECT E'\\'(DELETE' AS s) SELECT s FROM x",
               "WITH x AS (SELECT 1 AS s /* /* nested */ (DELETE */) SELECT s FROM x"]
    assert [_sql(capsys, pg_url, q) for q in pg_only] == ["s\n(DELETE\n", "s\n'(DELETE\n", "s\n1\n"]


# -- PostgreSQL functions that act outside the query ---------------------------

@pytest.mark.parametrize("query,name", [
    ("SELECT pg_logical_emit_message(true, 'pogo', 'x')", "pg_logical_emit_message"),
    ("SELECT pg_create_restore_point('pogo')", "pg_create_restore_point"),
    ("SELECT pg_switch_wal()", "pg_switch_wal"),
    ("SELECT txid_current()", "txid_current"),
    ("SELECT pg_current_xact_id()", "pg_current_xact_id"),
    ("SELECT pg_stat_reset()", "pg_stat_reset"),
    ("SELECT pg_advisory_xact_lock(1)", "pg_advisory_xact_lock"),
    ("SELECT pg_try_advisory_lock(1)", "pg_try_advisory_lock"),
    ("SELECT pg_notify('a', 'b')", "pg_notify"),
    ("SELECT pg_backup_start('pogo')", "pg_backup_start"),
    ("SELECT * FROM pg_create_physical_replication_slot('pogo')", "pg_create_physical_replication_slot"),
    ("SELECT pg_replication_origin_create('pogo')", "pg_replication_origin_create"),
    ("SELECT pg_read_binary_file('/etc/hostname')", "pg_read_binary_file"),
    ("SELECT * FROM pg_ls_waldir()", "pg_ls_waldir"),
    ("SELECT pg_reload_conf()", "pg_reload_conf"),
    ("SELECT set_config('work_mem', '1GB', false)", "set_config"),
    ("SELECT pg_cancel_backend /* /* nested */ */ (1)", "pg_cancel_backend"),
    ("SELECT pg_terminate_backend/* ( */(1)", "pg_terminate_backend"),
    ('SELECT pg_catalog."pg_logical_emit_message"(true, \'pogo\', \'x\')', "pg_logical_emit_message"),
    ('SELECT U&"pg_switch\\005fwal"()', "pg_switch_wal"),
])
def test_functions_acting_outside_the_query_are_refused(pg_url, capsys, query, name):
    _build_empty(pg_url)
    err = assert_usage_error(capsys, "sql", query, "--db", pg_url)
    assert err == f"pogo: error: refused: {name}(){READ_ONLY}"
    assert _sql(capsys, pg_url, "SELECT count(*) AS n FROM pg_replication_slots") == "n\n0\n"


def test_sequences_and_reading_forms_on_postgresql(pg_url, capsys):
    _build_empty(pg_url)
    for function in ("nextval", "setval"):
        args = "pg_get_serial_sequence('runs', 'id')" + (", 5" if function == "setval" else "")
        err = assert_usage_error(capsys, "sql", f"SELECT {function}({args})", "--db", pg_url)
        assert err == (f"pogo: error: refused: cannot execute {function}() in a read-only transaction "
                       "(pogo sql is read-only)\n")
    # The _if_assigned forms and the snapshot only read.
    assert _sql(capsys, pg_url, "SELECT pg_current_xact_id_if_assigned() IS NULL AS a, "
                                "txid_current_snapshot() IS NOT NULL AS b, 1 AS pg_notify") == (
        "a     b     pg_notify\nTrue  True          1\n")


# -- JSON columns -----------------------------------------------------------------

def test_json_columns_print_as_json_on_sqlite(db, capsys):
    import sqlite3

    raw = sqlite3.connect(db).execute("SELECT config FROM experiments WHERE id = 1").fetchone()[0]
    stored = json.loads(raw)
    out = _sql(capsys, db, "SELECT config FROM experiments WHERE id = 1")
    assert out == "config\n" + json.dumps(stored, separators=(",", ":"), sort_keys=True) + "\n"
    assert out.startswith('config\n{"agent":{"action_noise":null,"backend":"fused","batch_size":100,')
    rows = json.loads(_sql(capsys, db, "SELECT id, config FROM experiments WHERE id = 1", "--format", "json"))
    assert rows == [{"id": 1, "config": stored}]
    assert _sql(capsys, db, "SELECT design FROM optima", "--format", "csv") == (
        'design\n"{""spring_k"":3605.0,""zeta"":0.0}"\n')
    # An expression's JSON text is a plain string: only JSON columns are parsed.
    assert json.loads(_sql(capsys, db, "SELECT json_object('b', 1, 'a', 2) AS j", "--format", "json")) == [
        {"j": '{"b":1,"a":2}'}]


def test_json_columns_print_the_same_on_sqlite_and_postgresql(db, pg_db, capsys):
    queries = ["SELECT id, config FROM experiments ORDER BY id",
               "SELECT design, config FROM optima",
               "SELECT name, config FROM (SELECT id, config->>'name' AS name, config FROM experiments) e "
               "ORDER BY id"]
    for query in queries:
        for fmt in ("text", "csv", "json"):
            on_sqlite = _sql(capsys, db, query, "--format", fmt)
            assert _sql(capsys, pg_db, query, "--format", fmt) == on_sqlite, (query, fmt)
    text = _sql(capsys, pg_db, "SELECT design FROM optima")
    assert text == 'design\n{"spring_k":3605.0,"zeta":0.0}\n'  # JSONB stores zeta first; keys print sorted
    assert json.loads(_sql(capsys, pg_db, "SELECT design FROM optima", "--format", "json")) == [
        {"design": {"spring_k": 3605.0, "zeta": 0.0}}]
