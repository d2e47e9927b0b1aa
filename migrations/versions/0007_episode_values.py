"""Every variable, outcome and objective of an episode stored alike: compact arrays per run.

Release 0.4 stored the paper's two variables and four sums as columns of
``episodes``, every other variable as a row of ``episode_designs``, and only
the height of each outcome. From here on an episode's values are
``episode_values`` rows, one per (run, kind, name, chunk of episodes):

- ``kind``: ``variable`` (a design variable, by its name in
  ``experiment_variables``), ``outcome`` (a simulation outcome: max_height,
  energy, ..., the four sums) or ``objective`` (the experiment's reward
  ``reward``, or each objective of a multi-objective reward);
- ``first_episode``: the 0-based episode of the chunk's first value;
- ``data``: the values of up to 64 consecutive episodes as big-endian IEEE
  754 float64 (8 bytes each).

Why arrays rather than one row per value (Optuna's long form): a 100-seed
experiment has 100,000 episodes, and measured on 400,000 episodes with 13
quantities each, one row per value made the file 3.0x release 0.4's, arrays
1.16x; a chunk of 64 stays inside one SQLite page (512 bytes), so a view
reads a few hundred bytes per value, never a whole run's array.

The long form is a view, ``v_episode_values`` (experiment_id, run_id, seed,
episode, kind, name, value), and every table and view of 0.4 stays readable
under its name with its columns: ``episodes`` (plus every outcome of 0.5),
``episode_designs``, ``recommendations``, ``recommendation_designs``,
``v_episodes``, ``v_learned_designs``, ``v_design_values``,
``v_recommendations``. The views decode the bytes in plain SQL, exactly
(bit for bit, tested), so they work in any SQLite client (3.35 or later, for
its math functions) and, through the SQL function ``pogo_f64``, in any
PostgreSQL one. A non-finite value (pogo never stores one) reads as NULL.

Recommendations move to ``recommendation_values`` (run_id, kind, name,
value): one row per variable, outcome and objective of the recommended design.

A multi-objective problem's ground truth is a front, not one design: its
``optima`` row (design ``{}``; ``height``: the first objective's best value on
the front; ``value``: the front's hypervolume) owns ``optimum_points``
(optimum_id, point, kind, name, value), one row per variable (``kind``
``variable``) and objective (``objective``) of each point of the front.

The upgrade keeps every row: 0.4's heights become the outcome ``max_height``,
its sums the outcomes ``sum_*``, its rewards the objective ``reward``; the
outcomes 0.4 did not record (energy, ...) are absent for those episodes
(NULL in the views). Everything it needs is in this file; it imports no
pogo code.

Revision ID: 0007_episode_values
Revises: 0006_postgresql
Create Date: 2026-12-16
"""
import math
import struct

import sqlalchemy as sa
from alembic import op

revision = "0007_episode_values"
down_revision = "0006_postgresql"
branch_labels = None
depends_on = None

#: Episodes per ``episode_values`` row: 512 bytes of data, inside one SQLite page.
CHUNK = 64
#: The outcomes of release 0.5, shown as columns of the ``episodes`` view, in this order.
OUTCOME_COLUMNS = ("sum_x", "sum_xdot", "sum_xa", "sum_xadot", "apex_time", "energy", "peak_power",
                   "max_compression", "command_energy")
#: Every byte value once, in order: a byte's value is its position in this blob, less one.
OCTETS = "X'" + "".join(f"{i:02X}" for i in range(256)) + "'"

PG_F64 = """
CREATE FUNCTION pogo_f64(data bytea, i integer) RETURNS double precision
LANGUAGE sql IMMUTABLE STRICT PARALLEL SAFE AS $$
  SELECT CASE WHEN e = 2047 THEN NULL
              ELSE (CASE WHEN bits < 0 THEN -1.0 ELSE 1.0 END)::float8
                   * ((CASE WHEN e > 0 THEN 4503599627370496 ELSE 0 END) + (bits & 4503599627370495))::float8
                   * power(2.0::float8, (GREATEST(e, 1) - 1075)::float8) END
  FROM (SELECT bits, ((bits >> 52) & 2047)::integer AS e
        FROM (SELECT ('x' || encode(substring(data FROM 8 * i + 1 FOR 8), 'hex'))::bit(64)::bigint AS bits) AS b) AS c
$$
"""


def _decode(dialect: str, data: str, index: str) -> str:
    """SQL for the float64 at ``index`` (0-based) of the big-endian blob ``data``.

    SQLite has no function from bytes to a number, so each byte's value is
    found in OCTETS (joined as ``octets.b``) and the IEEE 754 fields are put
    together in integer arithmetic: (2^52 + mantissa) * 2^(exponent - 1075),
    exact because both factors are exact doubles.
    """
    if dialect == "postgresql":
        return f"pogo_f64({data}, {index})"

    def byte(j: int) -> str:
        return f"(instr(octets.b, substr({data}, 8 * ({index}) + {j + 1}, 1)) - 1)"

    b0, b1 = byte(0), byte(1)
    exponent = f"((({b0} & 127) << 4) | ({b1} >> 4))"
    mantissa = "((" + f"({b1} & 15) << 48)" + "".join(f" | ({byte(j)} << {8 * (7 - j)})" for j in range(2, 8)) + ")"
    return (f"(CASE WHEN {exponent} = 2047 THEN NULL ELSE "
            f"(CASE WHEN {b0} >= 128 THEN -1.0 ELSE 1.0 END) * "
            f"((CASE WHEN {exponent} > 0 THEN 4503599627370496 ELSE 0 END) + {mantissa}) * "
            f"pow(2.0, max({exponent}, 1) - 1075) END)")


def _nominal(dialect: str, key: str) -> str:
    """The experiment's model value of ``key`` (from its stored config)."""
    if dialect == "postgresql":
        return f"(x.config -> 'model' ->> '{key}')::double precision"
    return f"CAST(json_extract(x.config, '$.model.{key}') AS REAL)"


def _octets(dialect: str) -> str:
    return "" if dialect == "postgresql" else f"CROSS JOIN (SELECT {OCTETS} AS b) AS octets"


def _views(dialect: str) -> list[str]:
    d = lambda table: _decode(dialect, f"{table}.data", "p.position")  # noqa: E731
    same_chunk = "{t}.run_id = h.run_id AND {t}.first_episode = h.first_episode"
    outcome_joins = "\n".join(
        f"LEFT JOIN episode_values o{j} ON {same_chunk.format(t=f'o{j}')} AND o{j}.kind = 'outcome' "
        f"AND o{j}.name = '{name}'" for j, name in enumerate(OUTCOME_COLUMNS))
    outcome_columns = "".join(f",\n       {d(f'o{j}')} AS {name}" for j, name in enumerate(OUTCOME_COLUMNS))
    outcome_names = "".join(f", e.{name}" for name in OUTCOME_COLUMNS)
    def paper_name(name: str) -> str:
        # Experiments stored without variable rows (by hand) had the paper's two variables.
        return (f"CASE WHEN EXISTS (SELECT 1 FROM experiment_variables ev WHERE ev.experiment_id = "
                f"r.experiment_id) THEN NULL ELSE '{name}' END")

    def episode_rows(last_only: bool) -> str:
        # Every episode; or (last_only) each run's last, read from its last chunk alone.
        position = "p.position = length(h.data) / 8 - 1" if last_only else "8 * p.position < length(h.data)"
        last_chunk = ("\n  AND h.first_episode = (SELECT MAX(l.first_episode) FROM episode_values l WHERE "
                      "l.run_id = h.run_id AND l.kind = 'outcome' AND l.name = 'max_height')") if last_only else ""
        return f"""
SELECT h.run_id AS run_id, h.first_episode + p.position AS episode,
       COALESCE({d('k')}, {_nominal(dialect, 'spring_k')}) AS spring_k,
       COALESCE({d('z')}, {_nominal(dialect, 'zeta')}) AS zeta,
       {d('h')} AS height, {d('w')} AS reward{outcome_columns}
FROM episode_values h
JOIN chunk_positions p ON {position}
JOIN runs r ON r.id = h.run_id
JOIN experiments x ON x.id = r.experiment_id
{_octets(dialect)}
LEFT JOIN experiment_variables kv ON kv.experiment_id = r.experiment_id AND kv.target = 'model.spring_k'
LEFT JOIN episode_values k ON {same_chunk.format(t='k')} AND k.kind = 'variable' AND k.name = COALESCE(kv.name, {paper_name('spring_k')})
LEFT JOIN experiment_variables zv ON zv.experiment_id = r.experiment_id AND zv.target = 'model.zeta'
LEFT JOIN episode_values z ON {same_chunk.format(t='z')} AND z.kind = 'variable' AND z.name = COALESCE(zv.name, {paper_name('zeta')})
LEFT JOIN episode_values w ON {same_chunk.format(t='w')} AND w.kind = 'objective' AND w.name = 'reward'
{outcome_joins}
WHERE h.kind = 'outcome' AND h.name = 'max_height'{last_chunk}"""

    episodes = "CREATE VIEW episodes AS" + episode_rows(False)
    columns = ("x.id AS experiment_id, x.name AS experiment, x.space AS space, x.reward AS reward_name, "
               "x.agent AS agent, r.id AS run_id, r.seed AS seed, e.episode AS episode, e.spring_k AS spring_k, "
               f"e.zeta AS zeta, e.height AS height, e.reward AS reward{outcome_names}")
    v_episodes = f"""
CREATE VIEW v_episodes AS
SELECT {columns}
FROM episodes e
JOIN runs r ON r.id = e.run_id
JOIN experiments x ON x.id = r.experiment_id
"""
    v_learned_designs = f"""
CREATE VIEW v_learned_designs AS
SELECT {columns}
FROM ({episode_rows(True)}) e
JOIN runs r ON r.id = e.run_id
JOIN experiments x ON x.id = r.experiment_id
WHERE r.status = 'finished'
"""
    long_form = f"""
SELECT r.experiment_id AS experiment_id, h.run_id AS run_id, r.seed AS seed,
       h.first_episode + p.position AS episode, {{columns}}
FROM episode_values h
JOIN chunk_positions p ON 8 * p.position < length(h.data)
JOIN runs r ON r.id = h.run_id
{_octets(dialect)}
{{joins}}"""
    v_design_values = "CREATE VIEW v_design_values AS" + long_form.format(
        columns=f"v.name AS variable, v.target AS target, v.position AS position, {d('h')} AS value",
        joins="JOIN experiment_variables v ON v.experiment_id = r.experiment_id AND v.name = h.name\n"
              "WHERE h.kind = 'variable'")
    v_episode_values = "CREATE VIEW v_episode_values AS" + long_form.format(
        columns=f"h.kind AS kind, h.name AS name, {d('h')} AS value", joins="")
    episode_designs = f"""
CREATE VIEW episode_designs AS
SELECT run_id, episode, variable, value FROM v_design_values
WHERE target NOT IN ('model.spring_k', 'model.zeta')
"""
    recommendations = """
CREATE VIEW recommendations AS
SELECT h.run_id AS run_id, h.value AS height, w.value AS reward
FROM recommendation_values h
LEFT JOIN recommendation_values w ON w.run_id = h.run_id AND w.kind = 'objective' AND w.name = 'reward'
WHERE h.kind = 'outcome' AND h.name = 'max_height'
"""
    recommendation_designs = """
CREATE VIEW recommendation_designs AS
SELECT run_id, name AS variable, value FROM recommendation_values WHERE kind = 'variable'
"""
    v_recommendations = """
CREATE VIEW v_recommendations AS
SELECT x.id AS experiment_id, x.name AS experiment, x.space AS space, x.reward AS reward_name,
       x.agent AS agent, r.id AS run_id, r.seed AS seed, c.height AS height, c.reward AS reward
FROM recommendations c
JOIN runs r ON r.id = c.run_id
JOIN experiments x ON x.id = r.experiment_id
"""
    return [episodes, v_episodes, v_learned_designs, v_design_values, v_episode_values, episode_designs,
            recommendations, recommendation_designs, v_recommendations]


#: Views of release 0.4, dropped before their tables become views themselves (dependants first).
OLD_VIEWS = ("v_recommendations", "v_learned_designs", "v_episodes", "v_design_values")
NEW_VIEWS = ("v_recommendations", "recommendation_designs", "recommendations", "episode_designs",
             "v_episode_values", "v_design_values", "v_learned_designs", "v_episodes", "episodes")


def _chunks(episodes: list[int]):
    """(first episode, index slice) of each run of consecutive episodes, at most CHUNK long."""
    start = 0
    for i in range(1, len(episodes) + 1):
        if i == len(episodes) or episodes[i] != episodes[i - 1] + 1 or i - start == CHUNK:
            yield int(episodes[start]), slice(start, i)
            start = i


def _pack(values) -> bytes:
    return struct.pack(f">{len(values)}d", *values)


def _move_data(conn) -> None:
    variables: dict[int, list[tuple[str, str]]] = {}
    for exp_id, name, target in conn.execute(sa.text(
            "SELECT experiment_id, name, target FROM experiment_variables ORDER BY experiment_id, position")):
        variables.setdefault(exp_id, []).append((name, target))
    insert_values = sa.text("INSERT INTO episode_values (run_id, kind, name, first_episode, data) "
                            "VALUES (:run_id, :kind, :name, :first, :data)")
    columns = {"spring_k": 1, "zeta": 2, "max_height": 3, "reward": 4, "sum_x": 5, "sum_xdot": 6,
               "sum_xa": 7, "sum_xadot": 8}
    for run_id, exp_id in conn.execute(sa.text("SELECT id, experiment_id FROM runs ORDER BY id")).all():
        rows = conn.execute(sa.text(
            "SELECT episode, spring_k, zeta, height, reward, sum_x, sum_xdot, sum_xa, sum_xadot "
            "FROM episodes WHERE run_id = :r ORDER BY episode"), {"r": run_id}).all()
        if rows:
            episodes = [int(row[0]) for row in rows]
            column = lambda name: [float(row[columns[name]]) for row in rows]  # noqa: E731
            series = [("outcome", name, column(name))
                      for name in ("max_height", "sum_x", "sum_xdot", "sum_xa", "sum_xadot")]
            series.append(("objective", "reward", column("reward")))
            designs: dict[str, dict[int, float]] = {}
            for episode, variable, value in conn.execute(sa.text(
                    "SELECT episode, variable, value FROM episode_designs WHERE run_id = :r"), {"r": run_id}):
                designs.setdefault(variable, {})[int(episode)] = float(value)
            # Experiments stored without variable rows (by hand) had the paper's two.
            for name, target in variables.get(exp_id) or [("spring_k", "model.spring_k"), ("zeta", "model.zeta")]:
                if target in ("model.spring_k", "model.zeta"):
                    values = column(target.removeprefix("model."))
                else:
                    stored = designs.get(name, {})
                    values = [stored.get(e, math.nan) for e in episodes]
                series.append(("variable", name, values))
            conn.execute(insert_values, [
                {"run_id": run_id, "kind": kind, "name": name, "first": first, "data": _pack(values[part])}
                # In key order, so that SQLite fills its pages.
                for kind, name, values in sorted(series, key=lambda q: q[:2]) for first, part in _chunks(episodes)])
        recommendation = conn.execute(sa.text("SELECT height, reward FROM recommendations WHERE run_id = :r"),
                                      {"r": run_id}).first()
        if recommendation is not None:
            values = [("outcome", "max_height", recommendation[0]), ("objective", "reward", recommendation[1])]
            values += [("variable", name, value) for name, value in conn.execute(sa.text(
                "SELECT variable, value FROM recommendation_designs WHERE run_id = :r ORDER BY variable"),
                {"r": run_id})]
            conn.execute(sa.text("INSERT INTO recommendation_values (run_id, kind, name, value) "
                                 "VALUES (:run_id, :kind, :name, :value)"),
                         [{"run_id": run_id, "kind": k, "name": n, "value": float(v)} for k, n, v in values])


def upgrade() -> None:
    conn = op.get_bind()
    dialect = conn.dialect.name
    for view in OLD_VIEWS:
        op.execute(f"DROP VIEW {view}")
    op.create_table(
        "episode_values",
        sa.Column("run_id", sa.Integer, sa.ForeignKey("runs.id", ondelete="CASCADE"), primary_key=True),
        sa.Column("kind", sa.String(20), primary_key=True),
        sa.Column("name", sa.String(100), primary_key=True),
        sa.Column("first_episode", sa.Integer, primary_key=True),
        sa.Column("data", sa.LargeBinary, nullable=False),
        sqlite_with_rowid=False,
    )
    op.create_table(
        "recommendation_values",
        sa.Column("run_id", sa.Integer, sa.ForeignKey("runs.id", ondelete="CASCADE"), primary_key=True),
        sa.Column("kind", sa.String(20), primary_key=True),
        sa.Column("name", sa.String(100), primary_key=True),
        sa.Column("value", sa.Float, nullable=False),
    )
    op.create_table(
        "optimum_points",
        sa.Column("optimum_id", sa.Integer, sa.ForeignKey("optima.id", ondelete="CASCADE"), primary_key=True),
        sa.Column("point", sa.Integer, primary_key=True),
        sa.Column("kind", sa.String(20), primary_key=True),
        sa.Column("name", sa.String(100), primary_key=True),
        sa.Column("value", sa.Float, nullable=False),
    )
    op.create_table("chunk_positions", sa.Column("position", sa.Integer, primary_key=True))
    conn.execute(sa.text("INSERT INTO chunk_positions (position) VALUES (:p)"), [{"p": p} for p in range(CHUNK)])
    _move_data(conn)
    op.drop_table("episode_designs")
    op.drop_table("recommendation_designs")
    op.drop_table("recommendations")
    op.drop_table("episodes")
    if dialect == "postgresql":
        op.execute(PG_F64)
    for view in _views(dialect):
        op.execute(view)


def downgrade() -> None:
    raise RuntimeError("0007_episode_values has no downgrade: restore the copy of the database "
                       "made before upgrading")
