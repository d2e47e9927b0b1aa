"""Recomputing stored identities inside a migration (shared by every revision that changes them).

A migration that changes how pogo identifies experiments or sweeps calls
:func:`rehash` with this release's hash function, so that rerunning the
command that made an experiment still finds it.
"""

from __future__ import annotations

import hashlib
import json
from typing import Callable

import sqlalchemy as sa


def load_json(value):
    """A JSON column's value as Python (SQLite hands back text)."""
    return json.loads(value) if isinstance(value, str) else value


def rehash(conn, table: str, new_hash: Callable[[dict], str | None]) -> None:
    """Give every row of ``table`` the hash ``new_hash(config)`` (its old one where that is None).

    Where two rows turn out to be one identity, the oldest takes the hash and
    the others keep all their rows under a hash of their own.
    """
    rows = conn.execute(sa.text(f"SELECT id, config, config_hash FROM {table} ORDER BY id")).all()
    wanted: dict[int, str] = {}
    owners: dict[str, int] = {}
    for row_id, config, old in rows:
        fresh = new_hash(load_json(config)) or old
        if fresh in owners:
            fresh = hashlib.sha256(f"{fresh}:duplicate:{row_id}".encode()).hexdigest()
        owners[fresh] = row_id
        wanted[row_id] = fresh
    # Two passes, so that no intermediate state collides on the unique hash.
    for row_id in wanted:
        conn.execute(sa.text(f"UPDATE {table} SET config_hash = :h WHERE id = :i"),
                     {"h": f"migrating-{row_id}", "i": row_id})
    for row_id, fresh in wanted.items():
        conn.execute(sa.text(f"UPDATE {table} SET config_hash = :h WHERE id = :i"),
                     {"h": fresh, "i": row_id})
