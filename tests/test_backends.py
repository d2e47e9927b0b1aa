"""The store on both databases: an SQLite file and a real PostgreSQL server (tests/pgserver.py).

Creation at head, idempotent seed inserts, refusals that store nothing,
resume, optima and recommendations, concurrent writers and upgrades, and
`pogo db copy` between the two with every row preserved.
"""

import subprocess
import sys
from datetime import datetime, timezone

import numpy as np
import pytest
from sqlalchemy import inspect, select, text

from pogo_cli.core.results import SeedResult
from pogo_cli.errors import RuntimeFault
from pogo_cli.experiments.launchers import train_seed
from pogo_cli.experiments.spec import build_run_spec
from pogo_cli.physics.outcomes import NAMES as OUTCOME_NAMES
from pogo_cli.store import Store, migrate
from pogo_cli.store.copy import TABLES, table_counts

from clihelp import run_cli

HEAD = migrate.head_revision()
POGO = [sys.executable, "-m", "pogo_cli.cli.main"]


def _spec(*extra):
    return build_run_spec(["agent=random", "seeds.count=3", "episodes=10", *extra])


def test_a_new_database_is_created_at_head(db_url, capsys):
    assert run_cli(capsys, "db", "current", "--db", db_url)[1].startswith("none (no pogo schema")
    Store.open(db_url).close()
    assert run_cli(capsys, "db", "current", "--db", db_url)[1] == f"{HEAD} (head)\n"
    store = Store.open(db_url)
    try:
        names = set(inspect(store.engine).get_table_names()) | set(inspect(store.engine).get_view_names())
        assert {"experiments", "runs", "episodes", "recommendations", "v_episodes", "v_learned_designs",
                "v_recommendations", "v_design_values", "pogo_schema_version"} <= names
        if store.engine.dialect.name == "postgresql":
            with store.engine.connect() as conn:
                assert conn.get_isolation_level() == "READ COMMITTED"
                assert conn.execute(text("SHOW timezone")).scalar_one() == "UTC"
            with store.engine.connect() as conn:
                types = dict(conn.execute(text(
                    "SELECT table_name || '.' || column_name, data_type FROM information_schema.columns "
                    "WHERE data_type IN ('json', 'jsonb')")).all())
            assert types == {"experiments.config": "jsonb", "experiments.versions": "jsonb",
                             "sweeps.config": "jsonb", "optima.config": "jsonb", "optima.design": "jsonb"}
    finally:
        store.close()


def test_seed_inserts_are_idempotent_and_a_bad_seed_stores_nothing(db_url):
    spec = _spec()
    results = [train_seed(spec, s) for s in spec.seeds]
    store = Store.open(db_url)
    try:
        record = store.open_experiment(spec)
        assert store.write_seed(record.id, results[0]) is True
        assert store.write_seed(record.id, results[0]) is False  # the same seed again: stored once
        outcomes = results[1].outcomes.copy()
        outcomes[4, OUTCOME_NAMES.index("energy")] = np.nan
        broken = SeedResult(**{**results[1].__dict__, "outcomes": outcomes})
        with pytest.raises(RuntimeFault, match="episode 4 has a non-finite energy; nothing of this seed"):
            store.write_seed(record.id, broken)
        assert store.seed_counts(spec) == (1, 3)
        assert store.write_seed(record.id, results[1]) is True
        # Reopening finds the experiment by its hash and the stored seeds.
        again = store.open_experiment(spec)
        assert (again.id, again.finished_seeds, again.created) == (record.id, frozenset(spec.seeds[:2]), False)
        with store.engine.connect() as conn:
            episodes = conn.execute(text("SELECT count(*) FROM episodes")).scalar_one()
            rec = conn.execute(text("SELECT seed, height, reward FROM v_recommendations ORDER BY seed")).all()
        assert episodes == 20
        assert sorted(rec) == sorted((r.seed, r.recommendation.height, r.recommendation.reward)
                                     for r in results[:2])
    finally:
        store.close()


def test_run_resume_report_and_sql_work_on_both(db_url, capsys):
    args = ("run", "agent=cmaes", "seeds.count=2", "episodes=12", "n_jobs=1", "--quiet", "--db", db_url)
    assert run_cli(capsys, *args)[0] == 0
    code, out, _ = run_cli(capsys, "sql", "SELECT count(*) AS n FROM episodes", "--db", db_url)
    assert (code, out) == (0, "n\n24\n") or (code, out) == (0, " n\n24\n")
    assert run_cli(capsys, "run", "agent=cmaes", "seeds.count=3", "episodes=12", "n_jobs=1", "--quiet",
                   "--db", db_url)[0] == 0
    code, out, _ = run_cli(capsys, "sql", "SELECT count(*) AS n FROM runs", "--db", db_url, "--format", "csv")
    assert out == "n\n3\n"
    assert run_cli(capsys, "optimum", "--db", db_url)[0] == 0
    code, out, _ = run_cli(capsys, "sweep", "--resolution", "5", "--db", db_url)
    assert code == 0 and out.startswith("sweep narrow: 5 x 5 = 25 designs")
    assert "reused stored sweep 1" in run_cli(capsys, "sweep", "--resolution", "5", "--db", db_url)[1]
    code, out, err = run_cli(capsys, "report", "--table", "learners", "--format", "csv", "--db", db_url)
    assert code == 0, err
    assert out.splitlines()[1].startswith("narrow-height-cmaes,cmaes,narrow,height,3,12,0.1168288395")
    code, _, err = run_cli(capsys, "sql", "DELETE FROM runs", "--db", db_url)
    assert (code, err) == (2, "pogo: error: refused: DELETE is not allowed (pogo sql is read-only)\n")


@pytest.mark.parametrize("query, message", [
    ("UPDATE runs SET seed = 1", "refused: UPDATE is not allowed"),
    ("DROP TABLE runs", "refused: DROP TABLE is not allowed"),
    ("SELECT 1; SELECT 2", "refused: multiple statements"),
    ("WITH gone AS (DELETE FROM runs RETURNING 1) SELECT * FROM gone", "refused: DELETE inside WITH is not allowed"),
    ("SELECT pg_terminate_backend(1)", "refused: pg_terminate_backend() is not allowed"),
    ("COPY runs TO STDOUT", "refused: COPY is not allowed"),
    ("SET statement_timeout = 0", "refused: SET is not allowed"),
])
def test_pogo_sql_on_postgresql_refuses_what_writes(pg_url, capsys, query, message):
    Store.open(pg_url).close()
    code, out, err = run_cli(capsys, "sql", query, "--db", pg_url)
    assert (code, out) == (2, "") and message in err and err.count("\n") == 1


def test_pogo_sql_on_postgresql_stops_at_its_timeout(pg_url, capsys):
    Store.open(pg_url).close()
    code, _, err = run_cli(capsys, "sql", "SELECT pg_sleep(30)", "--timeout", "0.5", "--db", pg_url)
    assert (code, err) == (1, "pogo: error: query stopped after the 0.5 s time limit (--timeout)\n")
    code, out, _ = run_cli(capsys, "sql", "SELECT 7 % 3 AS r", "--db", pg_url, "--format", "csv")
    assert (code, out) == (0, "r\n1\n")


def _processes(commands):
    procs = [subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for c in commands]
    return [(p.wait(timeout=600), *p.communicate()) for p in procs]


def test_three_pogo_runs_on_one_new_experiment_lose_nothing_and_duplicate_nothing(db_url):
    # Started together on a database that does not exist yet: they also race to create it.
    command = [*POGO, "run", "agent=random", "seeds.count=8", "episodes=15", "n_jobs=1", "--quiet",
               "--db", db_url]
    outcomes = _processes([command] * 3)
    assert [code for code, _, _ in outcomes] == [0, 0, 0], outcomes
    store = Store.open(db_url)
    try:
        spec = build_run_spec(["agent=random", "seeds.count=8", "episodes=15"])
        with store.engine.connect() as conn:
            seeds = conn.execute(text("SELECT seed FROM runs ORDER BY seed")).scalars().all()
            episodes = conn.execute(text("SELECT count(*) FROM episodes")).scalar_one()
            experiments = conn.execute(text("SELECT count(*) FROM experiments")).scalar_one()
        assert seeds == sorted(spec.seeds) and episodes == 8 * 15 and experiments == 1
    finally:
        store.close()


def test_two_concurrent_upgrades_are_safe(db_url):
    outcomes = _processes([[*POGO, "db", "upgrade", "--db", db_url]] * 2)
    assert sorted(code for code, _, _ in outcomes) == [0, 0], outcomes
    assert sorted(out for _, out, _ in outcomes) == [
        f"already at {HEAD} (head)\n", f"upgraded empty database -> {HEAD} (head)\n"]


def _all_rows(url):
    store = Store.open_existing(url)
    try:
        rows = {}
        with store.engine.connect() as conn:
            for model in TABLES:
                table = model.__table__
                result = conn.execute(select(table).order_by(*table.primary_key.columns))
                rows[table.name] = [_normal(dict(r._mapping)) for r in result]
        return rows
    finally:
        store.close()


def _view_rows(url, view, key):
    store = Store.open_existing(url)
    try:
        with store.engine.connect() as conn:
            return [tuple(r) for r in conn.execute(text(f"SELECT * FROM {view} ORDER BY {key}"))]
    finally:
        store.close()


def _normal(row):
    # SQLite hands back naive UTC datetimes, PostgreSQL aware ones: compare as UTC.
    for key, value in row.items():
        if isinstance(value, datetime) and value.tzinfo is None:
            row[key] = value.replace(tzinfo=timezone.utc)
    return row


def test_db_copy_sqlite_to_postgresql_and_back_keeps_every_row(tmp_path, pg_url, capsys):
    source = str(tmp_path / "local.db")
    for args in (["agent=td3", "agent.learning_starts=5"], ["agent=random"], ["space=codesign", "agent=cmaes"],
                 ["task=control", "agent=ppo", "agent.n_steps=200", "agent.batch_size=50", "agent.n_epochs=2"]):
        assert run_cli(capsys, "run", *args, "seeds.count=2", "episodes=8", "n_jobs=1", "--quiet",
                       "--db", source)[0] == 0
    assert run_cli(capsys, "sweep", "--resolution", "5", "--db", source)[0] == 0
    assert run_cli(capsys, "optimum", "--db", source)[0] == 0
    code, out, err = run_cli(capsys, "db", "copy", source, pg_url)
    assert code == 0, err
    # 8 runs x (variables + every outcome + reward (+ a controller's episode steps)), each run's 8
    # episodes one chunk: 4 narrow runs (2 variables), 2 codesign (5), 2 controllers (2, + steps); a
    # recommendation the same without the steps. A controller's rollout: 5 series of 1001 samples (16
    # chunks) and 2 of 100 periods (2).
    n = len(OUTCOME_NAMES)
    chunks = 4 * (2 + n + 1) + 2 * (5 + n + 1) + 2 * (2 + n + 1 + 1)
    recommended = 4 * (2 + n + 1) + 2 * (5 + n + 1) + 2 * (2 + n + 1)
    assert out == (f"copied 4 experiments, 11 experiment_variables, 8 runs, {chunks} episode_values, "
                   f"{recommended} recommendation_values, 168 rollout_values, 1 sweeps, 25 sweep_points, 1 optima, "
                   "0 optimum_points\n")
    back = str(tmp_path / "back.db")
    assert run_cli(capsys, "db", "copy", pg_url, back)[0] == 0
    original = _all_rows(source)
    assert _all_rows(pg_url) == original
    assert _all_rows(back) == original
    # Every view decodes the stored bytes alike on both servers, bit for bit.
    for view, key in (("v_episodes", "run_id, episode"), ("v_episode_values", "run_id, episode, kind, name"),
                      ("v_design_values", "run_id, episode, position"),
                      ("episode_designs", "run_id, episode, variable"),
                      ("v_learned_designs", "run_id"), ("v_recommendations", "run_id"),
                      ("recommendation_designs", "run_id, variable"), ("v_rollout_values", "run_id, kind, name, idx")):
        assert _view_rows(pg_url, view, key) == _view_rows(source, view, key), view
    # 4 narrow runs x 8 episodes x (2 variables + every outcome + reward), 2 codesign runs x 8 x (5 + n + 1),
    # 2 controller runs x 8 x (2 + n + 1 + steps): one chunk each.
    assert len(_view_rows(source, "v_episode_values", "run_id")) == 8 * chunks
    assert len(_view_rows(source, "v_rollout_values", "run_id")) == 2 * (5 * 1001 + 2 * 100)
    # New rows on the server get new ids after the copied ones.
    assert run_cli(capsys, "run", "agent=random", "seeds.count=3", "episodes=8", "n_jobs=1", "--quiet",
                   "--db", pg_url)[0] == 0
    assert table_counts(Store.open(pg_url).engine)["runs"] == 9


def test_db_copy_refuses_a_destination_with_data_and_changes_nothing(tmp_path, capsys):
    source, target = str(tmp_path / "a.db"), str(tmp_path / "b.db")
    for db in (source, target):
        assert run_cli(capsys, "run", "agent=random", "seeds.count=1", "episodes=5", "n_jobs=1", "--quiet",
                       "--db", db)[0] == 0
    before = (tmp_path / "b.db").read_bytes()
    code, out, err = run_cli(capsys, "db", "copy", source, target)
    assert (code, out) == (2, "")
    assert err == (f"pogo: error: sqlite:///{target}: the destination already holds pogo data; "
                   "db copy writes only into an empty database\n")
    assert (tmp_path / "b.db").read_bytes() == before
    assert run_cli(capsys, "db", "copy", source, source)[2] == ("pogo: error: db copy: "
                                                                "SRC and DST are the same database\n")
    assert run_cli(capsys, "db", "copy", str(tmp_path / "none.db"), target)[2].endswith(
        "none.db: no pogo database there to copy\n")
