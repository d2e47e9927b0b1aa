import csv
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
#: Test data kept in the repository (tests/data/README.md).
DATA = REPO / "tests" / "data"


@pytest.fixture(scope="session")
def reference_rows():
    """Rows of tests/data/reference_heights.csv as floats (docs/study.md, "Reference heights")."""
    path = DATA / "reference_heights.csv"
    with open(path, newline="") as handle:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(handle)]


@pytest.fixture(autouse=True)
def _isolated_db(tmp_path, monkeypatch):
    # No test may touch results/pogo.db: POGO_DB points into the test's tmp dir.
    monkeypatch.setenv("POGO_DB", str(tmp_path / "pogo.db"))


@pytest.fixture(scope="session")
def pg_server():
    """One real PostgreSQL server for the whole session (tests/pgserver.py)."""
    from pgserver import PostgresServer

    server = PostgresServer().start()
    try:
        yield server
    finally:
        server.stop()


@pytest.fixture
def pg_url(pg_server):
    """A fresh, empty PostgreSQL database of that server, as an SQLAlchemy URL."""
    return pg_server.create_database()


@pytest.fixture(params=["sqlite", "postgresql"])
def db_url(request, tmp_path):
    """The store tests' database: an SQLite file, then a PostgreSQL database."""
    if request.param == "sqlite":
        return str(tmp_path / "store.db")
    return request.getfixturevalue("pg_url")
