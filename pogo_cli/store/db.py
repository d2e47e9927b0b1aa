"""Engines and sessions.

Writers get WAL, a busy timeout, foreign keys and synchronous=FULL on every
SQLite connection, and hand the file back in rollback-journal mode when they
close, so that a finished database can be read from a read-only folder.
Readers open SQLite files read-only through :func:`readonly_connect` and
create nothing beside the database (no -wal, no -shm).
"""

from __future__ import annotations

import errno
import os
import re
import sqlite3
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from sqlalchemy import Connection, Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.exc import NoSuchModuleError, SQLAlchemyError
from sqlalchemy.orm import Session, sessionmaker
from sqlalchemy.pool import NullPool

from pogo_cli.errors import RuntimeFault, UsageError

DEFAULT_DB = Path("results") / "pogo.db"
#: How long an SQLite connection waits for another writer's lock before giving up, in s
#: (the environment variable POGO_BUSY_TIMEOUT overrides it).
BUSY_TIMEOUT_S = 30.0
SQLITE_HEADER = b"SQLite format 3\x00"


def busy_timeout_s() -> float:
    """Seconds an SQLite connection waits for a lock: ``POGO_BUSY_TIMEOUT``, else 30 s.

    A long wait lets many writers share one file; a short one suits scripts
    (and the tests) that would rather hear at once that the file is locked.
    """
    value = os.environ.get("POGO_BUSY_TIMEOUT")
    if value is None or not value.strip():
        return BUSY_TIMEOUT_S
    try:
        seconds = float(value)
    except ValueError:
        seconds = float("nan")
    if not 0.0 <= seconds <= 86_400.0:  # NaN fails both
        raise UsageError(f"POGO_BUSY_TIMEOUT: expected seconds in [0, 86400], got {value!r}")
    return seconds


def is_locked(exc: BaseException) -> bool:
    """Whether a database error is SQLite's busy timeout running out (another connection holds the lock)."""
    message = str(getattr(exc, "orig", None) or exc).lower()
    return "database is locked" in message or "database table is locked" in message


def locked_fault(where=None) -> RuntimeFault:
    """The one line a database locked by another connection becomes (exit 1); ``where`` names it."""
    return RuntimeFault(f"{f'{where}: ' if where else ''}the database is locked by another writer "
                        f"(waited {busy_timeout_s():g} s; run again when it has finished, "
                        "or raise POGO_BUSY_TIMEOUT)")


def sqlite_unwritable(path: Path) -> str | None:
    """Why a writer cannot write the SQLite file at ``path`` (None if it can).

    Asked of the file system itself, since root ignores file modes but not an
    immutable file (chattr +i) or a read-only mount; SQLite also needs the
    folder writable for its journal. Creates nothing that stays.
    """
    if path.exists():
        try:
            os.close(os.open(path, os.O_RDWR))
        except OSError as exc:
            return f"the file is read-only ({exc.strerror})"
    folder = _existing_parent(path)
    try:
        tempfile.TemporaryFile(dir=folder).close()
    except OSError as exc:
        return f"its folder {folder} is read-only ({exc.strerror})"
    return None


def require_writable(url: str) -> None:
    """A RuntimeFault naming why an SQLite database cannot be written (nothing for servers)."""
    path = sqlite_path(url)
    reason = None if path is None else sqlite_unwritable(path)
    if reason is not None:
        doing = "write the database" if path.exists() else "create the database"
        raise RuntimeFault(f"{path}: cannot {doing}: {reason}")


def resolve_url(db: str | os.PathLike | None = None) -> str:
    """``--db`` beats ``POGO_DB`` beats ``results/pogo.db``; a path or an SQLAlchemy URL."""
    value = str(db) if db is not None else os.environ.get("POGO_DB") or str(DEFAULT_DB)
    if not value.strip():
        raise UsageError("--db: empty database path")
    if "\x00" in value:
        raise UsageError("--db: the path contains a NUL byte")
    if "://" in value:
        try:
            url = make_url(value)
        except Exception:
            raise UsageError(f"--db: not a database path or URL: {value!r}") from None
        _check_driver(url)
        return value
    path = Path(value).expanduser().absolute()
    _check_path_length(path)
    return f"sqlite:///{path}"


def _check_path_length(path: Path) -> None:
    try:
        name_max = os.pathconf(_existing_parent(path), "PC_NAME_MAX")
        path_max = os.pathconf(_existing_parent(path), "PC_PATH_MAX")
    except OSError:
        name_max, path_max = 255, 4096
    for part in path.parts:
        if len(os.fsencode(part)) > name_max:
            raise UsageError(f"--db: a path component is {len(os.fsencode(part))} bytes, "
                             f"longer than the file system allows ({name_max})")
    # -wal and -shm sit beside the file, so leave room for their suffix.
    if len(os.fsencode(str(path))) + 4 >= path_max:
        raise UsageError(f"--db: the path is longer than the file system allows ({path_max} bytes)")


def _existing_parent(path: Path) -> Path:
    for parent in [path, *path.parents]:
        if parent.exists():
            return parent if parent.is_dir() else parent.parent
    return Path("/")


def _check_driver(url) -> None:
    """An unknown URL scheme or a driver that is not installed is a usage error."""
    try:
        dialect = url.get_dialect()
    except NoSuchModuleError:
        raise UsageError(f"--db: unknown database URL scheme {url.drivername!r} "
                         "(use a file path, sqlite:///PATH or an SQLAlchemy URL)") from None
    try:
        dialect.import_dbapi()
    except ImportError as exc:
        raise UsageError(f"--db: the database driver for {url.drivername!r} is not installed "
                         f"({exc.name or exc})") from None


def sqlite_path(url: str) -> Path | None:
    """The database file of an SQLite URL (None for other backends or in-memory)."""
    parsed = make_url(url)
    if parsed.get_backend_name() != "sqlite" or not parsed.database or parsed.database == ":memory:":
        return None
    return Path(parsed.database)


def is_sqlite_memory(url: str) -> bool:
    parsed = make_url(url)
    return parsed.get_backend_name() == "sqlite" and parsed.database in (None, "", ":memory:")


def _sqlite_pragmas(dbapi_connection, _record) -> None:
    # The driver's own transaction handling commits before every CREATE, DROP or
    # ALTER, so a schema change could not be rolled back (an interrupted `pogo db
    # upgrade` left half a migration). pysqlite opens no transactions here, and
    # _sqlite_begin opens each one explicitly (SQLAlchemy's pysqlite recipe).
    dbapi_connection.isolation_level = None
    cursor = dbapi_connection.cursor()
    cursor.execute(f"PRAGMA busy_timeout={round(busy_timeout_s() * 1000)}")
    cursor.execute("PRAGMA foreign_keys=ON")
    # FULL: a committed seed survives even a power cut, not only a killed process.
    cursor.execute("PRAGMA synchronous=FULL")
    try:
        cursor.execute("PRAGMA journal_mode=WAL")
    except sqlite3.OperationalError as exc:
        # A read-only file (immutable, a read-only mount) stays in rollback-journal
        # mode, in which it can still be read: a stored result is reused, and a
        # write fails as one line (writing()).
        if "readonly" not in str(exc):
            raise
    cursor.close()


def _sqlite_begin(conn) -> None:
    """Every SQLAlchemy transaction is one SQLite transaction, DDL included.

    IMMEDIATE: it takes the write lock at once (waiting up to the busy timeout for
    another writer), so a transaction that reads and then writes never finds its
    snapshot outdated by another pogo's commit, which SQLite reports at once as
    busy, without waiting. Only writers use this engine; readers open the file
    read-only (make_readonly_engine).
    """
    conn.exec_driver_sql("BEGIN IMMEDIATE")


def make_engine(url: str) -> Engine:
    """A read-write engine; creates the SQLite file's directory if needed."""
    path = sqlite_path(url)
    if path is not None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            if exc.errno == errno.ENAMETOOLONG:
                raise UsageError(f"--db: {path.parent}: name too long for the file system") from None
            raise RuntimeFault(f"{path.parent}: cannot create the database directory ({exc.strerror})") from None
        engine = create_engine(url, connect_args={"timeout": busy_timeout_s()})
        event.listen(engine, "connect", _sqlite_pragmas)
        event.listen(engine, "begin", _sqlite_begin)
        return engine
    # A server: READ COMMITTED (each seed is one short transaction, and a
    # seed another pogo stored meanwhile is seen at once), and a connection
    # checked before use, since a server may drop idle ones.
    # Times are stored and read in UTC whatever the server's zone.
    args = {"options": "-c timezone=UTC"} if make_url(url).get_backend_name() == "postgresql" else {}
    return server_engine(url, isolation_level="READ COMMITTED", pool_pre_ping=True, connect_args=args)


def server_engine(url: str, **options) -> Engine:
    """An engine of a database server whose every connection attempt that fails is one line.

    Every engine pogo makes for a server comes from here, so the first
    connection of any command (run, sql, report, db ...) fails the same way: a
    RuntimeFault naming the URL, its password hidden, and the server's problem.
    """
    engine = create_engine(url, **options)

    def connect(dialect, _record, cargs, cparams):
        try:
            return dialect.connect(*cargs, **cparams)
        except dialect.loaded_dbapi.Error as exc:
            raise RuntimeFault(f"{display_url(url)}: cannot connect: {connect_failure(url, exc)}") from None

    event.listen(engine, "do_connect", connect)
    return engine


def display_url(url: str) -> str:
    """The URL as pogo prints it: the password, if any, as ***."""
    return make_url(url).render_as_string(hide_password=True)


def connect_failure(url: str, exc: Exception) -> str:
    """What a failed connection to the server at ``url`` says, in a few words (from the driver's message)."""
    parsed = make_url(url)
    host = parsed.host or "localhost"
    where = f"{host}:{parsed.port or 5432}" if parsed.host else "this machine's socket"
    text = " ".join(str(exc).split())
    # libpq: 'connection to server at "H", port P failed: FATAL:  <reason>' (one per address tried).
    reason = re.split(r"failed: (?:FATAL: )?", text)[-1].strip()
    lowered = text.lower()
    if "connection refused" in lowered:
        return f"connection refused (is the server running on {where}?)"
    if ("failed to resolve host" in lowered or "could not translate host name" in lowered
            or "name or service not known" in lowered or "nodename nor servname" in lowered):
        return f'could not translate host name "{host}" to an address (is the host name right?)'
    match = re.search(r'password authentication failed for user "[^"]*"', text)
    if match:
        return f"{match.group(0)} (check the user and password in the URL)"
    if "no password supplied" in lowered:
        return "the server asks for a password and the URL gives none (USER:PASSWORD@HOST)"
    match = re.search(r'database "([^"]+)" does not exist', text)
    if match:
        return f'{match.group(0)} on {where} (create it first, e.g. createdb {match.group(1)})'
    match = re.search(r'role "([^"]+)" does not exist', text)
    if match:
        return f"{match.group(0)} on {where}"
    if "timeout expired" in lowered or "timed out" in lowered:
        return f"no answer from {where} (timeout expired)"
    return reason[:300] or type(exc).__name__


def release_sqlite(path: Path | None) -> None:
    """Leave WAL mode if no other connection uses the file (best effort).

    A WAL database needs its -shm file to be read, which a read-only folder
    cannot hold; in rollback-journal mode it can be read anywhere. When
    another pogo still has the file open, the switch fails at once and that
    writer does it when it closes.
    """
    if path is None or not path.exists():
        return
    try:
        conn = sqlite3.connect(path, timeout=0)
        try:
            conn.execute("PRAGMA journal_mode=DELETE")
        finally:
            conn.close()
    except sqlite3.Error:
        pass


def sqlite_header(path: Path) -> bytes:
    """The first 100 bytes of a database file (UsageError if it is not an SQLite file)."""
    if path.is_dir():
        raise UsageError(f"{path}: is a directory, not a database file")
    try:
        with open(path, "rb") as handle:
            header = handle.read(100)
    except OSError as exc:
        raise RuntimeFault(f"{path}: cannot read the database ({exc.strerror})") from None
    if header[:16] != SQLITE_HEADER:
        raise UsageError(f"{path}: not an SQLite database")
    return header


def readonly_connect(path: Path, detect_types: int = 0) -> sqlite3.Connection:
    """A read-only sqlite3 connection that creates no file beside the database.

    Rollback-journal files are read in place. A WAL file whose -wal exists has
    a writer (or committed data a crashed writer left): it is read through
    that WAL. A WAL file without -wal holds everything in the main file; it is
    opened immutable, since a read-only open would create -wal and -shm.
    """
    header = sqlite_header(path)
    uri = f"{path.as_uri()}?mode=ro"
    wal_mode = header[18:20] == b"\x02\x02"
    if wal_mode and not Path(f"{path}-wal").exists():
        uri += "&immutable=1"
    try:
        return sqlite3.connect(uri, uri=True, timeout=busy_timeout_s(), detect_types=detect_types)
    except sqlite3.Error as exc:
        raise RuntimeFault(f"{path}: cannot open the database read-only ({exc})") from None


def make_readonly_engine(path: Path) -> Engine:
    """A SQLAlchemy engine over :func:`readonly_connect` (SQLite files only)."""
    return create_engine("sqlite://", creator=lambda: readonly_connect(path), poolclass=NullPool)


@contextmanager
def session_scope(engine: Engine) -> Iterator[Session]:
    """One transaction: commit on success, roll back on any error, always close."""
    session = sessionmaker(engine, expire_on_commit=False)()
    try:
        yield session
        session.commit()
    except BaseException:
        session.rollback()
        raise
    finally:
        session.close()


#: What a failed write says happened to the data it was writing.
NOTHING_STORED = "nothing of it was stored"


def write_failure(what: str, exc: BaseException, stored: str = NOTHING_STORED) -> RuntimeFault:
    """The one line a database error on a write becomes: what, the driver's words, what was kept.

    ``<what>: could not be stored (<error type>: <the first line of the driver's message,
    at most 200 characters>); <stored>``. PostgreSQL's further lines (DETAIL, HINT,
    CONTEXT) are left out; SQLite's messages are one line.
    """
    message = str(getattr(exc, "orig", None) or exc)
    lines = [" ".join(line.split()) for line in message.splitlines()]
    detail = next((line for line in lines if line), type(exc).__name__)[:200]
    return RuntimeFault(f"{what}: could not be stored ({type(exc).__name__}: {detail}); {stored}")


@contextmanager
def writing(engine: Engine, what: str, stored: str = NOTHING_STORED) -> Iterator[Connection]:
    """One write transaction on ``engine``: every write of pogo goes through here.

    Commits when the block ends, rolls back on any error (so nothing of the
    write is stored and nothing stored before changes), and turns a database
    error (SQLAlchemy's, or the driver's own: sqlite3, psycopg) into
    :func:`write_failure`'s RuntimeFault. Other errors pass through unchanged.
    """
    try:
        with engine.begin() as conn:
            yield conn
    except (SQLAlchemyError, engine.dialect.loaded_dbapi.Error) as exc:
        raise write_failure(what, exc, stored) from None
