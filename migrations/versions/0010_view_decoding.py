"""The views decode every double, read a damaged chunk as NULL, and learned designs are designs.

0007's views (and 0009's ``v_rollout_values``) read an exponent of 2047 as
NULL, so a stored ``inf`` or ``-inf`` came back as NULL; and they decoded a
chunk whose length is not a whole number of float64 values (a truncated
13-byte chunk: two values, the second from 5 bytes) as if it were whole.
From here on, in plain SQL on SQLite and through ``pogo_f64`` on PostgreSQL:

- every finite double decodes exactly (as before), ``inf`` and ``-inf`` decode
  as themselves, and NaN reads as NULL (a NaN stands for a value that was not
  recorded, as 0007's upgrade wrote for a variable an old episode lacked;
  SQLite has no NaN to give back, so both databases read it alike);
- a damaged chunk, one whose ``data`` is not a multiple of 8 bytes or holds
  more than 64 values, keeps its rows (one per started 8 bytes, at most 64)
  and reads as NULL in every one of them: the view cannot tell which of its
  bytes are right. pogo's own readers refuse such a chunk with one line naming
  its run.

``v_learned_designs`` was every finished run's last episode, controllers'
included; it is now the design task's (an experiment whose config has no
``task`` is a design one, as every experiment before 0.7 was).

No stored row changes. On PostgreSQL ``pogo_f64`` is replaced (same name and
signature) and the views are made again; on SQLite the views are made again.
Frozen: stdlib only, no pogo imports; the view text below is 0007's and
0009's with the new decoding.

Revision ID: 0010_view_decoding
Revises: 0009_control_task
Create Date: 2026-12-17
"""
from alembic import op

revision = "0010_view_decoding"
down_revision = "0009_control_task"
branch_labels = None
depends_on = None

#: Values per chunk (episode_values, rollout_values; chunk_positions holds 0..63).
CHUNK = 64
#: The outcomes of release 0.5, shown as columns of the ``episodes`` view, in this order.
OUTCOME_COLUMNS = ("sum_x", "sum_xdot", "sum_xa", "sum_xadot", "apex_time", "energy", "peak_power",
                   "max_compression", "command_energy")
#: Every byte value once, in order: a byte's value is its position in this blob, less one.
OCTETS = "X'" + "".join(f"{i:02X}" for i in range(256)) + "'"

PG_F64 = f"""
CREATE OR REPLACE FUNCTION pogo_f64(data bytea, i integer) RETURNS double precision
LANGUAGE sql IMMUTABLE STRICT PARALLEL SAFE AS $$
  SELECT CASE WHEN octet_length(data) % 8 <> 0 OR octet_length(data) > {8 * CHUNK} THEN NULL
              WHEN e = 2047 THEN (CASE WHEN (bits & 4503599627370495) <> 0 THEN NULL
                                       WHEN bits < 0 THEN '-Infinity'::float8 ELSE 'Infinity'::float8 END)
              ELSE (CASE WHEN bits < 0 THEN -1.0 ELSE 1.0 END)::float8
                   * ((CASE WHEN e > 0 THEN 4503599627370496 ELSE 0 END) + (bits & 4503599627370495))::float8
                   * power(2.0::float8, (GREATEST(e, 1) - 1075)::float8) END
  FROM (SELECT bits, ((bits >> 52) & 2047)::integer AS e
        FROM (SELECT ('x' || rpad(encode(substring(data FROM 8 * i + 1 FOR 8), 'hex'), 16, '0'))::bit(64)::bigint
                     AS bits) AS b) AS c
$$
"""
def _decode(dialect: str, data: str, index: str) -> str:
    """SQL for the float64 at ``index`` (0-based) of the big-endian blob ``data``: exact for every
    finite double, +-inf as themselves, NULL for NaN and for every value of a damaged blob.

    SQLite has no function from bytes to a number, so each byte's value is found in OCTETS (joined
    as ``octets.b``) and the IEEE 754 fields are put together in integer arithmetic, as in 0007.
    SQLite reads the literal 9e999 as +inf.
    """
    if dialect == "postgresql":
        return f"pogo_f64({data}, {index})"

    def byte(j: int) -> str:
        return f"(instr(octets.b, substr({data}, 8 * ({index}) + {j + 1}, 1)) - 1)"

    b0, b1 = byte(0), byte(1)
    exponent = f"((({b0} & 127) << 4) | ({b1} >> 4))"
    mantissa = "((" + f"({b1} & 15) << 48)" + "".join(f" | ({byte(j)} << {8 * (7 - j)})" for j in range(2, 8)) + ")"
    return (f"(CASE WHEN length({data}) % 8 <> 0 OR length({data}) > {8 * CHUNK} THEN NULL "
            f"WHEN {exponent} = 2047 THEN (CASE WHEN {mantissa} <> 0 THEN NULL "
            f"WHEN {b0} >= 128 THEN -9e999 ELSE 9e999 END) ELSE "
            f"(CASE WHEN {b0} >= 128 THEN -1.0 ELSE 1.0 END) * "
            f"((CASE WHEN {exponent} > 0 THEN 4503599627370496 ELSE 0 END) + {mantissa}) * "
            f"pow(2.0, max({exponent}, 1) - 1075) END)")


def _nominal(dialect: str, key: str) -> str:
    """The experiment's model value of ``key`` (from its stored config)."""
    if dialect == "postgresql":
        return f"(x.config -> 'model' ->> '{key}')::double precision"
    return f"CAST(json_extract(x.config, '$.model.{key}') AS REAL)"


def _design_task(dialect: str) -> str:
    """SQL true for an experiment (``x``) of the design task."""
    if dialect == "postgresql":
        return "COALESCE(x.config ->> 'task', 'design') = 'design'"
    return "COALESCE(json_extract(x.config, '$.task'), 'design') = 'design'"


def _octets(dialect: str) -> str:
    return "" if dialect == "postgresql" else f"CROSS JOIN (SELECT {OCTETS} AS b) AS octets"


def _views(dialect: str) -> list[str]:
    """The views of 0007 that decode (dependencies first) and 0009's v_rollout_values."""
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
WHERE r.status = 'finished' AND {_design_task(dialect)}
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
    episode_designs = """
CREATE VIEW episode_designs AS
SELECT run_id, episode, variable, value FROM v_design_values
WHERE target NOT IN ('model.spring_k', 'model.zeta')
"""
    v_rollout_values = f"""
CREATE VIEW v_rollout_values AS
SELECT r.experiment_id AS experiment_id, v.run_id AS run_id, r.seed AS seed, v.kind AS kind,
       v.name AS name, v.first_index + p.position AS idx, {_decode(dialect, "v.data", "p.position")} AS value
FROM rollout_values v
JOIN chunk_positions p ON 8 * p.position < length(v.data)
JOIN runs r ON r.id = v.run_id
{_octets(dialect)}
WHERE r.status = 'finished'
"""
    return [episodes, v_episodes, v_learned_designs, v_design_values, v_episode_values, episode_designs,
            v_rollout_values]


#: The views made again, dependants first (the order they are dropped in).
VIEWS = ("v_rollout_values", "episode_designs", "v_episode_values", "v_design_values", "v_learned_designs",
         "v_episodes", "episodes")


def upgrade() -> None:
    dialect = op.get_bind().dialect.name
    for view in VIEWS:
        op.execute(f"DROP VIEW {view}")
    if dialect == "postgresql":
        op.execute(PG_F64)
    for view in _views(dialect):
        op.execute(view)


def downgrade() -> None:
    raise NotImplementedError("0010_view_decoding has no downgrade: restore a copy of the database "
                              "made before the upgrade")
