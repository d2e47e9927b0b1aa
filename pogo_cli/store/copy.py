"""`pogo db copy SRC DST`: every row of a pogo database into an empty one (SQLite <-> PostgreSQL).

Both sides must be at this pogo's schema revision (DST is created if new).
Rows keep their ids, so every reference stays valid; on PostgreSQL the id
sequences are moved past the copied ids. The whole copy is one transaction
on DST: it lands completely or not at all, and SRC is only read.
"""

from __future__ import annotations

from sqlalchemy import func, insert, select, text

from pogo_cli.errors import UsageError
from pogo_cli.store.db import display_url, writing
from pogo_cli.store.models import (
    EpisodeValues,
    Experiment,
    ExperimentVariable,
    OptimumPoint,
    OptimumRow,
    RecommendationValue,
    RolloutValues,
    Run,
    Sweep,
    SweepPoint,
)

#: Tables in an order in which every row's references exist before it (chunk_positions is
#: the schema's own, filled by its migration on both sides).
TABLES = (Experiment, ExperimentVariable, Run, EpisodeValues, RecommendationValue, RolloutValues, Sweep,
          SweepPoint, OptimumRow, OptimumPoint)
CHUNK_ROWS = 2_000


def table_counts(engine) -> dict[str, int]:
    with engine.connect() as conn:
        return {m.__tablename__: conn.execute(select(func.count()).select_from(m)).scalar_one()
                for m in TABLES}


def require_empty(store) -> None:
    """UsageError if ``store`` holds any pogo row (checked before anything writes to it)."""
    if any(table_counts(store.engine).values()):
        raise UsageError(f"{display_url(store.url)}: the destination already holds pogo data; "
                         "db copy writes only into an empty database")


def copy_database(source, target) -> dict[str, int]:
    """Copy every row of ``source`` (a Store) into ``target`` (an empty Store); returns rows per table."""
    require_empty(target)
    copied = {}
    with source.engine.connect() as src, writing(target.engine, f"db copy into {display_url(target.url)}") as dst:
        for model in TABLES:
            table = model.__table__
            ordered = select(table).order_by(*table.primary_key.columns)
            result = src.execution_options(stream_results=True).execute(ordered)
            count = 0
            while rows := result.fetchmany(CHUNK_ROWS):
                dst.execute(insert(table), [dict(row._mapping) for row in rows])
                count += len(rows)
            copied[table.name] = count
        if dst.dialect.name == "postgresql":
            for model in (Experiment, Run, Sweep, OptimumRow):
                name = model.__tablename__
                dst.execute(text(f"SELECT setval(pg_get_serial_sequence('{name}', 'id'), "
                                 f"COALESCE((SELECT max(id) FROM {name}), 0) + 1, false)"))
    return copied
