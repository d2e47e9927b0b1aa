"""Read-only SQL over a pogo database (``pogo sql``).

A read-only open alone still lets ATTACH and VACUUM INTO write other files,
so every statement also passes an SQLite authorizer that allows reading and
nothing else: SELECT (with WITH/recursion), reads of tables and views, plain
functions, and a few introspection PRAGMAs. A progress handler stops a
runaway query at the time limit.
"""

from __future__ import annotations

import sqlite3
import time
from pathlib import Path

from pogo_cli.errors import RuntimeFault, UsageError
from pogo_cli.store.db import resolve_url, sqlite_path
from pogo_cli.store.migrate import SQLITE_HEADER

_ALLOWED = {sqlite3.SQLITE_SELECT, sqlite3.SQLITE_READ, sqlite3.SQLITE_RECURSIVE}
_READ_PRAGMAS = {"table_info", "table_xinfo", "table_list", "index_list", "index_info",
                 "index_xinfo", "foreign_key_list"}
_DENIED_FUNCTIONS = {"load_extension", "readfile", "writefile", "edit", "fts3_tokenizer"}

# Action codes by value (several sqlite3 constants share 24, so name them here).
_ACTION_NAMES = {
    sqlite3.SQLITE_INSERT: "INSERT", sqlite3.SQLITE_UPDATE: "UPDATE", sqlite3.SQLITE_DELETE: "DELETE",
    sqlite3.SQLITE_ATTACH: "ATTACH (or VACUUM INTO)", sqlite3.SQLITE_DETACH: "DETACH",
    sqlite3.SQLITE_TRANSACTION: "a transaction statement", sqlite3.SQLITE_SAVEPOINT: "SAVEPOINT",
    sqlite3.SQLITE_ALTER_TABLE: "ALTER TABLE", sqlite3.SQLITE_REINDEX: "REINDEX",
    sqlite3.SQLITE_ANALYZE: "ANALYZE", sqlite3.SQLITE_CREATE_VTABLE: "CREATE VIRTUAL TABLE",
    sqlite3.SQLITE_DROP_VTABLE: "DROP VIRTUAL TABLE",
}


def _action_name(action: int) -> str:
    if action in _ACTION_NAMES:
        return _ACTION_NAMES[action]
    for name in dir(sqlite3):
        if (name.startswith(("SQLITE_CREATE_", "SQLITE_DROP_")) and getattr(sqlite3, name) == action):
            return name.removeprefix("SQLITE_").replace("_", " ")
    return f"action {action}"


def _connect(path: Path) -> sqlite3.Connection:
    if not path.is_file():
        raise UsageError(f"{path}: no such database file")
    with open(path, "rb") as handle:
        if handle.read(16) != SQLITE_HEADER:
            raise UsageError(f"{path}: not an SQLite database")
    return sqlite3.connect(f"{path.as_uri()}?mode=ro", uri=True)


def run_query(sql: str, db=None, timeout_s: float = 10.0) -> tuple[list[str], list[tuple]]:
    """(column names, rows) of one read-only query; refused forms raise UsageError."""
    url = resolve_url(db)
    path = sqlite_path(url)
    if path is None:
        raise UsageError(f"pogo sql reads SQLite databases only, got {url}")
    if not sql.strip():
        raise UsageError("empty query")
    conn = _connect(path)
    refused: list[str] = []

    def authorizer(action, arg1, arg2, _db, _trigger):
        if action in _ALLOWED:
            return sqlite3.SQLITE_OK
        if action == sqlite3.SQLITE_FUNCTION:
            if (arg2 or "").lower() in _DENIED_FUNCTIONS:
                refused.append(f"{arg2}() is not allowed")
                return sqlite3.SQLITE_DENY
            return sqlite3.SQLITE_OK
        if action == sqlite3.SQLITE_PRAGMA:
            if (arg1 or "").lower() in _READ_PRAGMAS:
                return sqlite3.SQLITE_OK
            refused.append(f"PRAGMA {arg1} is not allowed")
            return sqlite3.SQLITE_DENY
        refused.append(f"{_action_name(action)} is not allowed")
        return sqlite3.SQLITE_DENY

    deadline = time.monotonic() + timeout_s
    conn.set_authorizer(authorizer)
    conn.set_progress_handler(lambda: 1 if time.monotonic() > deadline else 0, 10_000)
    try:
        cursor = conn.execute(sql)
        rows = cursor.fetchall()
        columns = [d[0] for d in cursor.description or []]
        return columns, rows
    except sqlite3.Error as exc:
        if refused:
            raise UsageError(f"refused: {refused[0]} (pogo sql is read-only)") from None
        message = str(exc)
        if "one statement" in message:
            raise UsageError("refused: multiple statements (pogo sql runs one query)") from None
        if message == "interrupted":
            raise RuntimeFault(f"query stopped after the {timeout_s:g} s time limit (--timeout)") from None
        if "readonly" in message or "read-only" in message:
            raise UsageError(f"refused: {message} (pogo sql is read-only)") from None
        raise UsageError(f"SQL error: {message}") from None
    finally:
        conn.close()
