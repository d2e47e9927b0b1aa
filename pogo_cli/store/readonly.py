"""Read-only SQL over a pogo database (``pogo sql``).

A read-only open alone still lets ATTACH and VACUUM INTO write other files,
so a statement that writes is refused by its leading keywords (named as the
user wrote it: DROP TABLE, VACUUM INTO, ...), and every statement also passes
an SQLite authorizer that allows reading and nothing else: SELECT (with
WITH/recursion), reads of tables and views, plain functions, table-valued
pragma functions, and a few introspection PRAGMAs. A progress handler stops a
runaway query at the time limit. The file is opened so that nothing is
created beside it (no -wal, no -shm). On PostgreSQL the same keyword
refusals come first, then one prepared statement runs in a READ ONLY
transaction with a statement timeout, and is rolled back.
"""

from __future__ import annotations

import sqlite3
import time
from pathlib import Path

from pogo_cli.errors import RuntimeFault, UsageError
from pogo_cli.store.db import readonly_connect, resolve_url, sqlite_path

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
    if not path.exists():
        raise UsageError(f"{path}: no such database file")
    return readonly_connect(path)


_READING = {"SELECT", "WITH", "VALUES", "PRAGMA", "EXPLAIN"}
_OBJECTS = {"TABLE", "VIEW", "INDEX", "TRIGGER"}
_QUALIFIERS = {"TEMP", "TEMPORARY", "UNIQUE", "VIRTUAL"}


def _leading_words(sql: str, count: int = 5) -> list[str]:
    """The statement's first words, upper-cased, past comments and whitespace."""
    words: list[str] = []
    i, n = 0, len(sql)
    while i < n and len(words) < count:
        if sql.startswith("--", i):
            i = sql.find("\n", i)
            i = n if i < 0 else i + 1
        elif sql.startswith("/*", i):
            i = sql.find("*/", i + 2)
            i = n if i < 0 else i + 2
        elif sql[i].isalpha():
            j = i
            while j < n and (sql[j].isalnum() or sql[j] == "_"):
                j += 1
            words.append(sql[i:j].upper())
            i = j
        elif sql[i].isspace():
            i += 1
        else:
            break
    return words


def statement_kind(sql: str) -> str | None:
    """The kind of a statement that writes or changes state (``DROP TABLE``, ``VACUUM INTO``, ...).

    None for the reading forms (SELECT, WITH, VALUES, EXPLAIN, PRAGMA), which
    the authorizer then checks clause by clause.
    """
    words = _leading_words(sql)
    if not words or words[0] in _READING:
        return None
    first = words[0]
    if first in ("CREATE", "DROP"):
        rest = [w for w in words[1:] if w in _QUALIFIERS or w in _OBJECTS]
        kind = [first]
        for word in rest:
            kind.append(word)
            if word in _OBJECTS:
                break
        return " ".join(kind)
    if first == "ALTER":
        return "ALTER TABLE"
    if first == "VACUUM":
        return "VACUUM INTO" if "INTO" in words[1:3] else "VACUUM"
    if first in ("INSERT", "REPLACE", "UPDATE", "DELETE", "ATTACH", "DETACH", "REINDEX", "ANALYZE",
                 "BEGIN", "COMMIT", "END", "ROLLBACK", "SAVEPOINT", "RELEASE"):
        return first
    return None  # not a statement SQLite knows either: its own syntax error says so


#: PostgreSQL functions that act outside the query even in a read-only transaction
#: (signal other sessions, read or write server files, change settings, take locks).
_PG_DENIED_FUNCTIONS = ("pg_terminate_backend", "pg_cancel_backend", "pg_reload_conf", "pg_rotate_logfile",
                        "lo_import", "lo_export", "pg_read_file", "pg_read_binary_file", "pg_ls_dir",
                        "pg_stat_file", "set_config", "pg_advisory", "pg_try_advisory", "dblink",
                        "pg_notify", "pg_switch_wal", "pg_promote", "pg_log_backend_memory_contexts")
_PG_READING = {"SELECT", "WITH", "VALUES", "TABLE", "EXPLAIN"}


def run_query(sql: str, db=None, timeout_s: float = 10.0) -> tuple[list[str], list[tuple]]:
    """(column names, rows) of one read-only query; refused forms raise UsageError."""
    url = resolve_url(db)
    if not sql.strip():
        raise UsageError("empty query")
    kind = statement_kind(sql)
    if kind is not None:
        raise UsageError(f"refused: {kind} is not allowed (pogo sql is read-only)")
    path = sqlite_path(url)
    if path is None:
        from sqlalchemy.engine import make_url

        if make_url(url).get_backend_name() != "postgresql":
            raise UsageError(f"pogo sql reads SQLite and PostgreSQL databases, got {url}")
        return _run_postgresql(sql, url, timeout_s)
    conn = _connect(path)
    refused: list[str] = []

    def authorizer(action, arg1, arg2, _db, _trigger):
        if action in _ALLOWED:
            return sqlite3.SQLITE_OK
        if action == sqlite3.SQLITE_UPDATE and arg1 == "sqlite_master":
            # Table-valued pragma functions (pragma_table_info('episodes')) ask
            # this while they read the schema; SQLite offers them only for
            # pragmas without side effects, and the connection is read-only.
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


def _run_postgresql(sql: str, url: str, timeout_s: float) -> tuple[list[str], list[tuple]]:
    """One query in a READ ONLY transaction with a statement timeout, rolled back after.

    The same leading-keyword refusals as on SQLite come first; PostgreSQL
    then refuses any write itself, and a prepared statement refuses a second
    statement. Functions that act outside the query are refused by name;
    for a hard guarantee, give pogo sql a role with SELECT rights only.
    """
    import re

    import psycopg
    from sqlalchemy import create_engine
    from sqlalchemy.exc import OperationalError
    from sqlalchemy.pool import NullPool

    words = _leading_words(sql, 1)
    if words and words[0] not in _PG_READING:
        raise UsageError(f"refused: {words[0]} is not allowed (pogo sql is read-only)")
    lowered = sql.lower()
    for name in _PG_DENIED_FUNCTIONS:
        if re.search(rf"\b{name}\w*\s*\(", lowered) or f'"{name}' in lowered:
            raise UsageError(f"refused: {name}() is not allowed (pogo sql is read-only)")
    engine = create_engine(url, poolclass=NullPool)
    try:
        try:
            raw = engine.raw_connection()
        except OperationalError as exc:
            raise RuntimeFault(f"{url}: cannot connect ({' '.join(str(exc.orig).split())[:200]})") from None
        try:
            cursor = raw.cursor()
            cursor.execute("SET TRANSACTION READ ONLY")
            cursor.execute(f"SET LOCAL statement_timeout = {max(1, int(timeout_s * 1000))}")
            # Parameters force the extended protocol (one statement); % is then literal as %%.
            cursor.execute(sql.replace("%", "%%"), (), prepare=True)
            columns = [d[0] for d in cursor.description or []]
            rows = [tuple(r) for r in cursor.fetchall()] if cursor.description else []
            return columns, rows
        except psycopg.errors.QueryCanceled:
            raise RuntimeFault(f"query stopped after the {timeout_s:g} s time limit (--timeout)") from None
        except psycopg.errors.ReadOnlySqlTransaction as exc:
            raise UsageError(f"refused: {exc.diag.message_primary} (pogo sql is read-only)") from None
        except psycopg.Error as exc:
            message = exc.diag.message_primary or str(exc)
            if "multiple commands" in message:
                raise UsageError("refused: multiple statements (pogo sql runs one query)") from None
            raise UsageError(f"SQL error: {' '.join(message.split())}") from None
        finally:
            raw.rollback()
            raw.close()
    finally:
        engine.dispose()
