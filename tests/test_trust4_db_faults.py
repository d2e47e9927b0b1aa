"""Database faults named as what they are (issue 25, item 6): a database locked by another writer
is a runtime error (exit 1) saying so, and a database that cannot be written still serves what
only reads it, while a write is refused in one line naming why.

The lock is held by a second process (``BEGIN EXCLUSIVE`` on its own connection), with pogo's
busy timeout lowered through POGO_BUSY_TIMEOUT so that each refusal takes a fraction of a
second. Tests run as root, which ignores file modes: a file or folder that cannot be written
is made immutable (``chattr +i``), or, for another user, read-only by its mode.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np
import pytest

from pogo_cli.config.loader import load_problem as load_problem
from pogo_cli.store import Store
from pogo_cli.tasks.design.truth import METHOD, optimum

from clihelp import run_cli

HOLD = """
import sqlite3, sys
conn = sqlite3.connect(sys.argv[1], isolation_level=None)
conn.execute("BEGIN EXCLUSIVE")
print("held", flush=True)
sys.stdin.read()  # until the test closes the pipe
"""


def _locked_line(path, seconds: str = "0.2") -> str:
    return (f"pogo: error: {path}: the database is locked by another writer (waited {seconds} s; "
            "run again when it has finished, or raise POGO_BUSY_TIMEOUT)\n")


@pytest.fixture
def locked(tmp_path, monkeypatch):
    """A current pogo database whose EXCLUSIVE lock another process holds; its path."""
    path = tmp_path / "locked.db"
    Store.open(str(path)).close()
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(path)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline() == "held\n"
        monkeypatch.setenv("POGO_BUSY_TIMEOUT", "0.2")
        yield path
    finally:
        holder.stdin.close()
        holder.wait(timeout=30)


@pytest.mark.parametrize("args", [
    ("optimum", "space=narrow", "--refresh"),
    ("optimum", "task=control", "--refresh"),
    ("run", "task=control", "seeds.count=1", "episodes=10", "agent.learning_starts=100", "n_jobs=1"),
    ("run", "agent=random", "seeds.count=1", "episodes=2", "n_jobs=1"),
    ("db", "upgrade"),
    ("sql", "SELECT count(*) FROM experiments"),
])
def test_a_database_locked_by_another_writer_is_a_runtime_error_saying_so(capsys, locked, args):
    start = time.monotonic()
    code, out, err = run_cli(capsys, *args, "--db", str(locked))
    assert (code, out, err) == (1, "", _locked_line(locked))
    assert time.monotonic() - start < 20  # the busy timeout, not 30 s per connection


def test_the_lock_released_the_same_command_works(capsys, tmp_path, monkeypatch):
    path = tmp_path / "free.db"
    Store.open(str(path)).close()
    monkeypatch.setenv("POGO_BUSY_TIMEOUT", "0.2")
    code, out, err = run_cli(capsys, "sql", "SELECT count(*) AS n FROM experiments", "--db", str(path))
    assert (code, out, err) == (0, "n\n0\n", "")


@pytest.mark.parametrize("value", ["soon", "-1", "nan", "1e9"])
def test_a_busy_timeout_that_is_not_seconds_is_a_usage_error(capsys, tmp_path, monkeypatch, value):
    monkeypatch.setenv("POGO_BUSY_TIMEOUT", value)
    code, out, err = run_cli(capsys, "run", "agent=random", "seeds.count=1", "episodes=2",
                             "--db", str(tmp_path / "t.db"))
    assert (code, out, err) == (2, "", f"pogo: error: POGO_BUSY_TIMEOUT: expected seconds in [0, 86400], "
                                       f"got {value!r}\n")


# -- a database that cannot be written ---------------------------------------------------------

def _make_unwritable(path) -> str:
    """Make ``path`` (a file or folder) unwritable even for root; the strerror writes then get."""
    if subprocess.run(["chattr", "+i", str(path)], capture_output=True).returncode == 0:
        return "Operation not permitted"
    if os.geteuid() != 0:
        path.chmod(0o555 if path.is_dir() else 0o444)
        return "Permission denied"
    pytest.skip("no chattr +i here, and root ignores file modes")


def _make_writable(path) -> None:
    subprocess.run(["chattr", "-i", str(path)], capture_output=True)
    path.chmod(0o755 if path.is_dir() else 0o644)


@pytest.fixture
def unwritable(tmp_path):
    """A pogo database holding the optimum of space=narrow that cannot be written: (path, strerror)."""
    path = tmp_path / "frozen.db"
    spec = load_problem(["space=narrow"])
    # Stored with its design's height as simulated today, so that it is reused as it is.
    found = spec.evaluate(np.array([[3605.3, 0.0]]))
    height, value = float(found.heights[0]), float(spec.rewards(found)[0])
    store = Store.open(str(path))
    store.write_truth(optimum(spec, {"spring_k": 3605.3, "zeta": 0.0}, height, value, METHOD, 22154, 30.7))
    store.close()
    reason = _make_unwritable(path)
    try:
        yield path, reason
    finally:
        _make_writable(path)


def test_a_stored_optimum_is_reused_from_a_database_that_cannot_be_written(capsys, unwritable):
    path, _ = unwritable
    before = path.read_bytes()
    code, out, err = run_cli(capsys, "optimum", "space=narrow", "--db", str(path))
    assert (code, err) == (0, "")
    height = float(out.splitlines()[3].split()[1])
    assert 0.11 < height < 0.12  # the narrow space's optimum height, about 0.1168 m
    assert out == (f"optimum of narrow, reward height: {METHOD}, 22154 evaluations, 30.7 s (reused stored optimum)\n"
                   "spring_k    3605.3 N/m\n"
                   "zeta        0\n"
                   f"max_height  {height:.9g} m\n"
                   f"reward      {height:.9g}\n")
    assert path.read_bytes() == before and sorted(p.name for p in path.parent.iterdir()) == ["frozen.db"]


@pytest.mark.parametrize("args, doing", [
    (("optimum", "space=narrow", "--refresh"), "--refresh searches again and stores what it finds"),
    (("optimum", "space=broad"), "this optimum is not stored in it, and `pogo optimum` stores what it finds"),
    (("optimum", "task=control"), "this optimum is not stored in it, and `pogo optimum` stores what it finds"),
    (("optimum", "task=control", "codesign=nested"),
     "this optimum is not stored in it, and `pogo optimum` stores what it finds"),
])
def test_an_optimum_that_would_be_written_is_refused_before_its_search(capsys, unwritable, args, doing):
    path, reason = unwritable
    before = path.read_bytes()
    start = time.monotonic()
    code, out, err = run_cli(capsys, *args, "--db", str(path))
    assert (code, out, err) == (1, "", f"pogo: error: {path}: cannot write the database: the file is read-only "
                                       f"({reason}); {doing}\n")
    assert time.monotonic() - start < 30  # no search ran (the shortest takes longer here)
    assert path.read_bytes() == before


@pytest.mark.parametrize("args", [
    ("db", "copy", "SRC", "DST"),
    ("db", "upgrade", "--db", "DST"),
    ("run", "agent=random", "seeds.count=1", "episodes=2", "n_jobs=1", "--db", "DST"),
])
def test_a_database_in_a_folder_that_cannot_be_written_names_the_folder(capsys, tmp_path, args):
    source = tmp_path / "source.db"
    Store.open(str(source)).close()
    folder = tmp_path / "frozen"
    folder.mkdir()
    target = folder / "dst.db"
    reason = _make_unwritable(folder)
    try:
        argv = [str(source) if a == "SRC" else str(target) if a == "DST" else a for a in args]
        code, out, err = run_cli(capsys, *argv)
        assert (code, out, err) == (1, "", f"pogo: error: {target}: cannot create the database: its folder "
                                           f"{folder} is read-only ({reason})\n")
        assert list(folder.iterdir()) == []
    finally:
        _make_writable(folder)
