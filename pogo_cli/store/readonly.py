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

On both, a data-modifying statement inside WITH is refused by name
(``DELETE inside WITH``), and the result is bounded: rows are fetched in
chunks and counted, and the query stops past :data:`MAX_RESULT_BYTES`
(SQLite also caps each value there with SQLITE_LIMIT_LENGTH, so that
``zeroblob(10**9)`` fails before it is made). Values of JSON columns come
back as :class:`~pogo_cli.output.JsonValue` on both.
"""

from __future__ import annotations

import json
import re
import sqlite3
import time
from pathlib import Path

from sqlalchemy.engine import make_url
from sqlalchemy.pool import NullPool

from pogo_cli.errors import RuntimeFault, UsageError
from pogo_cli.output import JsonValue
from pogo_cli.store.db import is_locked, locked_fault, readonly_connect, resolve_url, server_engine, sqlite_path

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


def _json_from_sqlite(data: bytes):
    """A JSON column's value (SQLite hands back its text); text that is not JSON stays as it is."""
    try:
        return JsonValue(json.loads(data), len(data))
    except ValueError:  # SQLite does not check what a JSON column holds
        try:
            return data.decode()
        except UnicodeDecodeError:
            return data


# Columns declared JSON (pogo's config, versions, design) are parsed by declared type.
sqlite3.register_converter("JSON", _json_from_sqlite)


def _connect(path: Path) -> sqlite3.Connection:
    if not path.exists():
        raise UsageError(f"{path}: no such database file")
    return readonly_connect(path, detect_types=sqlite3.PARSE_DECLTYPES)


#: The most a result may hold: the sum of its values' sizes (text in characters,
#: BLOBs and JSON in bytes, each number or NULL 8). SQLite also caps each value here.
MAX_RESULT_BYTES = 64 * 2**20
_FETCH_ROWS = 1000


def _size_text(count: int) -> str:
    for unit, size in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if count >= size and count % size == 0:
            return f"{count // size} {unit}"
    return f"{count} bytes"


def _too_large() -> RuntimeFault:
    return RuntimeFault(f"result is larger than {_size_text(MAX_RESULT_BYTES)}; "
                        "add a LIMIT or select fewer columns")


def _value_too_large() -> RuntimeFault:
    return RuntimeFault(f"a value is larger than {_size_text(MAX_RESULT_BYTES)}, the most a result may hold; "
                        "select a part of it, e.g. with substr()")


def _row_size(row) -> int:
    size = 0
    for value in row:
        if isinstance(value, (str, bytes)):
            size += len(value)
        elif isinstance(value, JsonValue):
            size += value.size
        else:
            size += 8
    return size


def _bounded_rows(chunks):
    """The rows of ``chunks`` (lists of rows), stopping with a RuntimeFault past MAX_RESULT_BYTES."""
    rows: list[tuple] = []
    total = 0
    for chunk in chunks:
        for row in chunk:
            total += _row_size(row)
            if total > MAX_RESULT_BYTES:
                raise _too_large()
            rows.append(tuple(row))
    return rows


def _tokens(sql: str, postgresql: bool) -> list[tuple[str, str]]:
    """The statement's tokens, comments left out, as (kind, text) pairs.

    Kinds: "word" (upper-cased keyword or name), "name" (a quoted identifier's
    text, lower-cased), "string" (a literal; text empty), "punct" (one
    character). PostgreSQL's lexing when ``postgresql`` (nested comments,
    E'...' escapes, dollar quotes, U&"..." names); SQLite's otherwise
    (`name` and [name] identifiers).
    """
    tokens: list[tuple[str, str]] = []
    i, n = 0, len(sql)

    def quoted(start: int, quote: str, backslashes: bool = False) -> tuple[str, int]:
        j, parts = start + 1, []
        while j < n:
            ch = sql[j]
            if backslashes and ch == "\\":
                parts.append(sql[j:j + 2])
                j += 2
            elif ch == quote:
                if sql.startswith(quote * 2, j):
                    parts.append(quote)
                    j += 2
                else:
                    return "".join(parts), j + 1
            else:
                parts.append(ch)
                j += 1
        return "".join(parts), n

    while i < n:
        ch = sql[i]
        if ch.isspace():
            i += 1
        elif sql.startswith("--", i):
            j = sql.find("\n", i)
            i = n if j < 0 else j + 1
        elif sql.startswith("/*", i):
            if postgresql:  # PostgreSQL's block comments nest
                depth, i = 1, i + 2
                while i < n and depth:
                    if sql.startswith("/*", i):
                        depth, i = depth + 1, i + 2
                    elif sql.startswith("*/", i):
                        depth, i = depth - 1, i + 2
                    else:
                        i += 1
            else:
                j = sql.find("*/", i + 2)
                i = n if j < 0 else j + 2
        elif ch.isalnum() or ch == "_":
            j = i + 1
            while j < n and (sql[j].isalnum() or sql[j] == "_" or (postgresql and sql[j] == "$")):
                j += 1
            word = sql[i:j].upper()
            if postgresql and word == "E" and sql.startswith("'", j):
                i = quoted(j, "'", backslashes=True)[1]
                tokens.append(("string", ""))
            elif postgresql and word == "U" and sql.startswith("&'", j):
                i = quoted(j + 1, "'")[1]
                tokens.append(("string", ""))
            elif postgresql and word == "U" and sql.startswith('&"', j):
                text, i = quoted(j + 1, '"')
                text = re.sub(r"\\(\\|\+[0-9A-Fa-f]{6}|[0-9A-Fa-f]{4})",
                              lambda m: "\\" if m.group(1) == "\\" else chr(int(m.group(1).lstrip("+"), 16)),
                              text)
                tokens.append(("name", text.lower()))
            else:
                tokens.append(("word", word))
                i = j
        elif ch == "'":
            i = quoted(i, "'")[1]
            tokens.append(("string", ""))
        elif ch == '"' or (not postgresql and ch == "`"):
            text, i = quoted(i, ch)
            tokens.append(("name", text.lower()))
        elif not postgresql and ch == "[":
            j = sql.find("]", i + 1)
            j = n if j < 0 else j
            tokens.append(("name", sql[i + 1:j].lower()))
            i = j + 1
        elif postgresql and ch == "$" and (match := re.match(r"\$(?:[^\W\d]\w*)?\$", sql[i:])):
            tag = match.group(0)
            j = sql.find(tag, i + len(tag))
            i = n if j < 0 else j + len(tag)
            tokens.append(("string", ""))
        else:
            tokens.append(("punct", ch))
            i += 1
    return tokens


_MODIFYING = {"INSERT", "UPDATE", "DELETE", "MERGE", "REPLACE"}


def modifying_in_with(tokens: list[tuple[str, str]]) -> str | None:
    """The data-modifying statement of a WITH query, named (``DELETE inside WITH``, or
    ``DELETE`` as the main statement after the WITH list); None if there is none.

    A modifying statement's verb follows "(" (a CTE body) or ")" (the main
    statement after the last CTE), and is not itself followed by "(" (a
    function such as replace()).
    """
    if ("word", "WITH") not in tokens:
        return None
    depth = 0
    for k, (kind, text) in enumerate(tokens):
        if kind == "punct":
            depth += (text == "(") - (text == ")")
        elif (kind == "word" and text in _MODIFYING and k and tokens[k - 1] in (("punct", "("), ("punct", ")"))
              and tokens[k + 1:k + 2] != [("punct", "(")]):
            return text if depth <= 0 else f"{text} inside WITH"
    return None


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


#: PostgreSQL functions that act outside the query even in a READ ONLY transaction
#: (what a rollback does not undo), refused by name: every function whose name
#: starts with one of these prefixes...
_PG_DENIED_PREFIXES = (
    # signal the server or other sessions
    "pg_terminate_backend", "pg_cancel_backend", "pg_reload_conf", "pg_rotate_logfile", "pg_promote",
    "pg_log_", "pg_wal_replay_", "pg_notify",
    # read or write the server's files
    "lo_import", "lo_export", "pg_read_", "pg_ls_", "pg_stat_file", "pg_file_",
    # settings, locks, other connections
    "set_config", "pg_advisory", "pg_try_advisory", "dblink",
    # WAL, backups, restore points, replication slots and origins, statistics
    "pg_switch_wal", "pg_switch_xlog", "pg_logical_", "pg_create_", "pg_drop_replication_slot",
    "pg_copy_", "pg_replication_", "pg_sync_replication_slots", "pg_backup_", "pg_start_backup",
    "pg_stop_backup", "pg_stat_reset",
)
#: ... and these exactly (they assign a transaction id; their _if_assigned forms only read).
_PG_DENIED_NAMES = ("txid_current", "pg_current_xact_id")
_PG_DENIED = re.compile(r"\b((?:%s)\w*|(?:%s))\s*\(" % ("|".join(_PG_DENIED_PREFIXES), "|".join(_PG_DENIED_NAMES)))
_PG_READING = {"SELECT", "WITH", "VALUES", "TABLE", "EXPLAIN"}


def _pg_refused_function(sql: str, tokens: list[tuple[str, str]]) -> str | None:
    """The refused function that ``sql`` calls, if any.

    Searched in the tokens (comments out, quoted names unquoted, strings
    blanked) and, to be safe, in the text as written.
    """
    code = " ".join("''" if kind == "string" else text.lower() for kind, text in tokens)
    lowered = sql.lower()
    for source in (code, lowered):
        match = _PG_DENIED.search(source)
        if match:
            return match.group(1)
    for name in _PG_DENIED_PREFIXES + _PG_DENIED_NAMES:
        if f'"{name}' in lowered:
            return name
    return None


def run_query(sql: str, db=None, timeout_s: float = 10.0) -> tuple[list[str], list[tuple]]:
    """(column names, rows) of one read-only query; refused forms raise UsageError."""
    url = resolve_url(db)
    # Only spaces, comments and semicolons: no statement at all (SQLite would run nothing, silently).
    if not sql.strip() or all(token == ("punct", ";") for token in _tokens(sql, postgresql=False)):
        raise UsageError("empty query")
    kind = statement_kind(sql)
    if kind is not None:
        raise UsageError(f"refused: {kind} is not allowed (pogo sql is read-only)")
    path = sqlite_path(url)
    if path is None:
        if make_url(url).get_backend_name() != "postgresql":
            raise UsageError(f"pogo sql reads SQLite and PostgreSQL databases, got {url}")
    tokens = _tokens(sql, postgresql=path is None)
    kind = modifying_in_with(tokens)
    if kind is not None:
        raise UsageError(f"refused: {kind} is not allowed (pogo sql is read-only)")
    if path is None:
        return _run_postgresql(sql, url, timeout_s, tokens)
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
    conn.setlimit(sqlite3.SQLITE_LIMIT_LENGTH, MAX_RESULT_BYTES)  # no value (zeroblob) past the bound
    try:
        cursor = conn.execute(sql)
        columns = [d[0] for d in cursor.description or []]
        rows = _bounded_rows(iter(lambda: cursor.fetchmany(_FETCH_ROWS), []))
        return columns, rows
    except sqlite3.Error as exc:
        if refused:
            raise UsageError(f"refused: {refused[0]} (pogo sql is read-only)") from None
        if getattr(exc, "sqlite_errorcode", None) == sqlite3.SQLITE_TOOBIG:
            raise _value_too_large() from None
        message = str(exc)
        if "one statement" in message:
            raise UsageError("refused: multiple statements (pogo sql runs one query)") from None
        if message == "interrupted":
            raise RuntimeFault(f"query stopped after the {timeout_s:g} s time limit (--timeout)") from None
        if "readonly" in message or "read-only" in message:
            raise UsageError(f"refused: {message} (pogo sql is read-only)") from None
        if is_locked(exc):  # a runtime condition, not a fault of the query
            raise locked_fault(path) from None
        raise UsageError(f"SQL error: {message}") from None
    except ValueError as exc:  # sqlite3's own DATE/TIMESTAMP converters (declared types, as JSON's)
        raise RuntimeFault(f"cannot read a DATE or TIMESTAMP column's value as a date ({exc}); "
                           "select it as text: CAST(column AS TEXT)") from None
    finally:
        conn.close()


def _run_postgresql(sql: str, url: str, timeout_s: float,
                    tokens: list[tuple[str, str]]) -> tuple[list[str], list[tuple]]:
    """One query in a READ ONLY transaction with a statement timeout, rolled back after.

    The same leading-keyword refusals as on SQLite come first; PostgreSQL
    then refuses any write itself, and a prepared statement refuses a second
    statement. Functions that act outside the query are refused by name;
    for a hard guarantee, give pogo sql a role with SELECT rights only.
    Rows are streamed (single-row mode) and counted; past MAX_RESULT_BYTES
    the query is cancelled. json and jsonb values become JsonValue.
    """
    # psycopg (and libpq, 50 ms) only for a PostgreSQL URL: pogo sql on SQLite never loads it.
    import psycopg
    from psycopg.adapt import Loader

    words = _leading_words(sql, 1)
    if words and words[0] not in _PG_READING:
        raise UsageError(f"refused: {words[0]} is not allowed (pogo sql is read-only)")
    name = _pg_refused_function(sql, tokens)
    if name is not None:
        raise UsageError(f"refused: {name}() is not allowed (pogo sql is read-only)")

    class JsonLoader(Loader):
        def load(self, data):
            text = bytes(data)
            return JsonValue(json.loads(text), len(text))

    engine = server_engine(url, poolclass=NullPool)
    try:
        raw = engine.raw_connection()  # a server that cannot be reached: one RuntimeFault line
        try:
            cursor = raw.cursor()
            cursor.execute("SET TRANSACTION READ ONLY")
            cursor.execute(f"SET LOCAL statement_timeout = {max(1, int(timeout_s * 1000))}")
            for type_name in ("json", "jsonb"):
                cursor.adapters.register_loader(type_name, JsonLoader)
            # stream() uses the extended protocol (one statement) and single-row
            # mode, so rows arrive as they are counted; % is literal as %%.
            stream = cursor.stream(sql.replace("%", "%%"), ())
            try:
                rows = _bounded_rows([row] for row in stream)
            finally:
                stream.close()  # past the bound: cancels the query
            if cursor.description is not None:
                columns = [d.name for d in cursor.description]
            else:  # no row came: the statement (still prepared, unnamed) tells its columns
                described = raw.driver_connection.pgconn.describe_prepared(b"")
                encoding = raw.driver_connection.info.encoding
                columns = [described.fname(i).decode(encoding) for i in range(described.nfields)]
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
