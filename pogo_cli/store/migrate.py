"""Alembic, configured in code from the package's own migrations/ directory.

Before anything writes to a database, :func:`inspect_schema` reads its schema
revision without changing a byte: SQLite files are opened read-only with the
standard library, so a file that is not SQLite, not pogo's, or from a newer
pogo is refused untouched.
"""

from __future__ import annotations

import os
import sqlite3
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Iterator

from alembic import command
from alembic.config import Config
from alembic.script import ScriptDirectory
from sqlalchemy import Engine, inspect, text

from pogo_cli.errors import RuntimeFault, UsageError
from pogo_cli.resources import migrations_dir
from pogo_cli.store.db import (
    display_url,
    is_locked,
    is_sqlite_memory,
    locked_fault,
    make_engine,
    readonly_connect,
    release_sqlite,
    require_writable,
    resolve_url,
    sqlite_path,
)

VERSION_TABLE = "pogo_schema_version"


def alembic_config() -> Config:
    config = Config()
    config.set_main_option("script_location", str(migrations_dir()))
    return config


def script_directory() -> ScriptDirectory:
    return ScriptDirectory.from_config(alembic_config())


def head_revision() -> str:
    return script_directory().get_current_head()


def known_revisions() -> list[str]:
    """Revision ids from the first to head."""
    return [rev.revision for rev in reversed(list(script_directory().walk_revisions()))]


@dataclass(frozen=True)
class SchemaState:
    """``status``: new (no pogo tables yet), current, old (needs upgrade), newer (from a newer pogo)."""

    status: str
    revision: str | None


def _classify(revision: str | None, has_tables: bool, where: str) -> SchemaState:
    if revision is None:
        if has_tables:
            raise UsageError(f"{where}: not a pogo database (it has tables but no {VERSION_TABLE})")
        return SchemaState("new", None)
    if revision == head_revision():
        return SchemaState("current", revision)
    if revision in known_revisions():
        return SchemaState("old", revision)
    return SchemaState("newer", revision)


def inspect_schema(url: str, engine: Engine | None = None) -> SchemaState:
    """The database's schema state; reads only."""
    path = sqlite_path(url)
    if path is not None:
        if not path.exists() or path.stat().st_size == 0:
            return SchemaState("new", None)
        try:
            conn = readonly_connect(path)
            try:
                tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
                revision = None
                if VERSION_TABLE in tables:
                    row = conn.execute(f"SELECT version_num FROM {VERSION_TABLE}").fetchone()
                    revision = row[0] if row else None
            finally:
                conn.close()
        except sqlite3.DatabaseError as exc:
            if is_locked(exc):  # another connection's EXCLUSIVE lock outlasted the busy timeout
                raise locked_fault(path) from None
            raise UsageError(f"{path}: not a readable SQLite database ({exc})") from None
        return _classify(revision, bool(tables - {VERSION_TABLE}), str(path))
    assert engine is not None
    with engine.connect() as conn:
        tables = set(inspect(conn).get_table_names())
        revision = None
        if VERSION_TABLE in tables:
            revision = conn.execute(text(f"SELECT version_num FROM {VERSION_TABLE}")).scalar()
    return _classify(revision, bool(tables - {VERSION_TABLE}), display_url(url))


#: Key of the PostgreSQL advisory lock that serialises schema creation and upgrades.
ADVISORY_LOCK_KEY = 0x706F676F  # "pogo"


@contextmanager
def schema_lock(url: str, engine: Engine | None = None) -> Iterator[None]:
    """Hold the database's schema lock: one pogo at a time creates or upgrades a schema.

    Whoever gets it second re-inspects and finds the work done. SQLite: an
    exclusive flock on the database's folder (no file is created; readers
    never take it). PostgreSQL: a session advisory lock on its own connection.
    """
    path = sqlite_path(url)
    if path is not None:
        # fcntl is POSIX-only: imported for a SQLite file's lock alone, so a PostgreSQL store needs none.
        import fcntl

        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(path.parent, os.O_RDONLY)
        except OSError:  # no folder to lock: opening the database reports why, in one line
            yield
            return
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            yield
        finally:
            os.close(fd)  # releases the lock
        return
    if engine is not None and engine.dialect.name == "postgresql":
        with engine.connect() as conn:
            conn.execute(text("SELECT pg_advisory_lock(:k)"), {"k": ADVISORY_LOCK_KEY})
            conn.commit()
            try:
                yield
            finally:
                conn.execute(text("SELECT pg_advisory_unlock(:k)"), {"k": ADVISORY_LOCK_KEY})
                conn.commit()
        return
    yield


def upgrade(engine: Engine, revision: str = "head") -> None:
    """Run migrations up to ``revision`` in one transaction."""
    config = alembic_config()
    try:
        with engine.begin() as conn:
            config.attributes["connection"] = conn
            command.upgrade(config, revision)
    except (RuntimeFault, UsageError):
        raise
    except Exception as exc:  # a database whose rows a migration cannot read (edited by hand)
        if is_locked(exc):
            raise locked_fault(sqlite_path(str(engine.url)) or display_url(str(engine.url))) from None
        require_writable(str(engine.url))  # a read-only file or folder: say so, not "the upgrade failed"
        detail = " ".join(str(exc).split())[:200]
        raise RuntimeFault(f"{display_url(str(engine.url))}: the upgrade failed ({type(exc).__name__}: "
                           f"{detail}); the database was left as it was") from None


def require_current(url: str, engine: Engine | None = None, *, create: bool) -> SchemaState:
    """Refuse old, newer or foreign databases before anything is written.

    ``create``: a new (absent or empty) database may be created at head.
    """
    state = inspect_schema(url, engine)
    where = sqlite_path(url) or display_url(url)  # never print a password
    if state.status == "old":
        raise RuntimeFault(
            f"{where}: database schema is at revision {state.revision}, this pogo needs "
            f"{head_revision()}; run `pogo db upgrade` first")
    if state.status == "newer":
        raise RuntimeFault(
            f"{where}: database schema revision {state.revision} is from a newer pogo; "
            "upgrade pogo to use it (the file was left unchanged)")
    if state.status == "new" and not create:
        raise UsageError(f"{where}: no pogo database here yet (run `pogo run` or `pogo db upgrade`)")
    return state


def upgrade_database(db=None) -> tuple[str | None, str]:
    """``pogo db upgrade``: create the database or upgrade it to head, under the schema lock.

    Returns (the revision it was at, None for a new database; the head). A
    database from a newer pogo, or a foreign one, is refused untouched. Two
    upgrades at once are safe: the second waits, then finds it at head.
    """
    url = resolve_url(db)
    if is_sqlite_memory(url):
        raise UsageError(f"--db {url}: an in-memory database vanishes when pogo exits; give a file path")
    engine = None if sqlite_path(url) is not None else make_engine(url)
    head = head_revision()
    with schema_lock(url, engine):
        state = inspect_schema(url, engine)
        if state.status == "newer":
            require_current(url, engine, create=True)  # raises with the message
        if state.status == "current":
            if engine is not None:
                engine.dispose()
            return head, head
        require_writable(url)
        engine = engine or make_engine(url)
        upgrade(engine)
        engine.dispose()
        release_sqlite(sqlite_path(url))
    return state.revision, head
