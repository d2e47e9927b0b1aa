import csv
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SHARED = REPO.parent / "shared"


@pytest.fixture(scope="session")
def reference_rows():
    """Rows of ../shared/reference/heights.csv as floats."""
    path = SHARED / "reference" / "heights.csv"
    with open(path, newline="") as handle:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(handle)]


@pytest.fixture(autouse=True)
def _isolated_db(tmp_path, monkeypatch):
    # No test may touch results/pogo.db: POGO_DB points into the test's tmp dir.
    monkeypatch.setenv("POGO_DB", str(tmp_path / "pogo.db"))
