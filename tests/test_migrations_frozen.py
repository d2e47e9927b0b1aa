"""Migrations run frozen code: no revision imports pogo, and old databases get today's hashes.

An old migration must compute tomorrow exactly what it computes today, so
revisions import only alembic, sqlalchemy, the standard library and modules
of migrations/frozen/ (which are never edited). What they compute must be
what the application expects: after an upgrade, every stored experiment,
sweep and optimum carries the hash that today's pogo gives its stored config,
so the commands that made them resume them.
"""

from __future__ import annotations

import ast
import copy
import hashlib
import json
import math
import random
import re
import shutil
import sqlite3
import sys
from pathlib import Path

import pytest

from pogo_cli.config.stored_configs import upgrade_stored_config
from pogo_cli.experiments.spec import stored_identity_hash
from pogo_cli.experiments.sweep import stored_sweep_hash
from pogo_cli.store import migrate
from pogo_cli.store.db import make_engine, resolve_url

HEAD = migrate.head_revision()
MIGRATIONS = Path(__file__).resolve().parent.parent / "migrations"
ASSETS = Path(__file__).parent / "assets"
#: Release databases older than head.
RELEASES = ("pogo-0.1.0.db", "pogo-0.2.0.db", "pogo-0.2.0-four.db", "pogo-0.3.0.db", "pogo-0.4.0.db",
            "pogo-0.5.0.db", "pogo-0.6.0.db")
#: Columns the migrations rewrite (checked on their own); every other stored value stays.
REWRITTEN = {"experiments": {"config", "config_hash"}, "sweeps": {"config", "config_hash"}}

#: sha256 of each frozen module as it was frozen. A frozen module is never edited:
#: a revision that needs other code gets a new module of its own.
FROZEN = {"identity_0004.py": "bf681f6786312512e3fba082cff31636f432ea55545145ebbd58718aa80442d4"}


def _migration_files() -> list[Path]:
    files = [p for p in sorted(MIGRATIONS.rglob("*.py")) if p != MIGRATIONS / "env.py"]
    assert any(p.parent.name == "versions" for p in files) and any(p.parent.name == "frozen" for p in files)
    return files


def _imported_modules(tree: ast.AST) -> list[str]:
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            found.append("." * node.level + (node.module or ""))
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", None)) in (
                "import_module", "__import__") and node.args and isinstance(node.args[0], ast.Constant):
            found.append(str(node.args[0].value))
    return found


@pytest.mark.parametrize("path", _migration_files(), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_no_migration_imports_pogo(path):
    text = path.read_text(encoding="utf-8")
    assert not re.search(r"^\s*(from|import)\s+pogo_cli\b|import_module\(\s*['\"]pogo_cli", text, re.M), (
        f"{path.name} imports pogo_cli: a migration must not run today's application code")
    allowed = {"alembic", "sqlalchemy", *sys.stdlib_module_names}
    for module in _imported_modules(ast.parse(text)):
        assert module.split(".")[0] in allowed, f"{path.name} imports {module!r}"


@pytest.mark.parametrize("name", sorted(FROZEN))
def test_frozen_modules_are_never_edited(name):
    text = (MIGRATIONS / "frozen" / name).read_text(encoding="utf-8").replace("\r\n", "\n")
    assert hashlib.sha256(text.encode()).hexdigest() == FROZEN[name], (
        f"migrations/frozen/{name} changed: frozen modules are never edited (old databases would "
        "migrate differently); give a new revision a new frozen module instead")


# -- upgrading copies of old databases ----------------------------------------------------

def _columns(conn, table: str) -> list[str]:
    return [row[1] for row in conn.execute(f"PRAGMA table_info({table})")]


def _rows(conn, table: str, columns: list[str]) -> list[tuple]:
    """The rows of a table, or of the view that keeps its name and columns since 0.5 (episodes,
    recommendations, ...), in one order for both: a view has no rowid."""
    return sorted(conn.execute(f"SELECT {', '.join(columns)} FROM {table}").fetchall(), key=repr)


def _snapshot(db: Path) -> dict:
    """Every table's rows (columns as of now), and each experiment's / sweep's config and hash."""
    with sqlite3.connect(db) as conn:
        tables = [r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table' "
                                             "AND name != 'pogo_schema_version' ORDER BY name")]
        snap = {"columns": {t: _columns(conn, t) for t in tables}, "rows": {}, "stored": {}}
        for table in tables:
            keep = [c for c in snap["columns"][table] if c not in REWRITTEN.get(table, ())]
            snap["rows"][table] = _rows(conn, table, keep)
        for table in ("experiments", "sweeps", "optima"):
            if table in tables:
                snap["stored"][table] = {row_id: (json.loads(config), config_hash) for row_id, config, config_hash
                                         in conn.execute(f"SELECT id, config, config_hash FROM {table}")}
    return snap


def _upgrade(db: Path) -> None:
    engine = make_engine(resolve_url(str(db)))
    try:
        migrate.upgrade(engine)
    finally:
        engine.dispose()


def _rows_as_before(db: Path, before: dict) -> dict:
    """The rows of the tables that existed before, in the columns they had then."""
    with sqlite3.connect(db) as conn:
        return {t: _rows(conn, t, [c for c in cols if c not in REWRITTEN.get(t, ())])
                for t, cols in before["columns"].items()}


def _expected_hashes(before: dict[int, tuple], today: dict[int, str | None]) -> dict[int, str]:
    """Today's hash of each stored config (its old one where today's pogo refuses it); where two
    rows are one identity, the oldest takes the hash and the others one of their own."""
    owners: set[str] = set()
    expected = {}
    for row_id in sorted(before):
        fresh = today[row_id] or before[row_id][1]
        if fresh in owners:
            fresh = hashlib.sha256(f"{fresh}:duplicate:{row_id}".encode()).hexdigest()
        owners.add(fresh)
        expected[row_id] = fresh
    return expected


def _check_upgrade(db: Path, before: dict) -> tuple[dict, dict]:
    """(a) every row kept, configs in today's format; (b) today's hashes.

    Returns the new snapshot, and the hash today's pogo gives each stored experiment's and
    sweep's config (None: it refuses it).
    """
    after = _snapshot(db)
    assert _rows_as_before(db, before) == before["rows"]  # every row and value kept
    assert HEAD == migrate.inspect_schema(resolve_url(str(db))).revision
    today = {}
    for table, app_hash in (("experiments", stored_identity_hash), ("sweeps", stored_sweep_hash)):
        old, new = before["stored"][table], after["stored"][table]
        assert set(new) == set(old)
        for row_id, (config, _) in old.items():
            assert new[row_id][0] == upgrade_stored_config(config)  # the 0.3.0 format, nothing else changed
        today[table] = {row_id: app_hash(config) for row_id, (config, _) in new.items()}
        expected = _expected_hashes(old, today[table])
        assert {row_id: h for row_id, (_, h) in new.items()} == expected, table
    return after, today


def _optimum_hash(config: dict) -> str:
    """The hash today's pogo stores an optimum of this stored config under."""
    from pydantic import TypeAdapter

    from pogo_cli.config import schema
    from pogo_cli.tasks.design import truth

    sections = {key: schema.validate_section(model, config[key], key).model_dump(mode="json")
                for key, model in (("space", schema.SpaceConfig), ("model", schema.ModelConfig),
                                   ("command", schema.CommandConfig))}
    reward = TypeAdapter(schema.RewardConfig).validate_python(config["reward"], strict=True)
    return truth.truth_hash(truth.truth_identity(**sections, reward=reward.model_dump(mode="json")))


@pytest.mark.parametrize("asset", RELEASES)
def test_release_database_upgrades_with_every_row_and_todays_hashes(tmp_path, asset):
    db = tmp_path / asset
    shutil.copy(ASSETS / asset, db)
    before = _snapshot(db)
    _upgrade(db)
    after, today = _check_upgrade(db, before)
    # Every stored config of a release is valid today: each hash above is today's, none the old one.
    assert all(all(hashes.values()) for hashes in today.values())
    if asset == "pogo-0.1.0.db":  # 0.1.0's `episodes=4.0` experiment is experiment 1's identity
        hashes = {row_id: h for row_id, (_, h) in after["stored"]["experiments"].items()}
        assert hashes[2] == hashlib.sha256(f"{hashes[1]}:duplicate:2".encode()).hexdigest()
    # Optima (0.3.0 made two) are found under the hash today's pogo looks them up by.
    from pogo_cli.config import loader

    optima = after["stored"]["optima"]
    assert len(optima) == {"pogo-0.3.0.db": 2, "pogo-0.4.0.db": 1, "pogo-0.5.0.db": 1,
                            "pogo-0.6.0.db": 1}.get(asset, 0)
    for config, config_hash in optima.values():
        assert config_hash == _optimum_hash(config)
        assert config_hash == loader.load_problem([f"space={config['space']['name']}"]).config_hash


# -- many stored configs, valid today or not ---------------------------------------------

_AGENTS = [
    {"name": "random"}, {"name": "grid"}, {"name": "sobol", "qmc_type": "sobol", "scramble": True},
    {"name": "cmaes", "n_startup_trials": 1, "popsize": None, "use_separable_cma": False, "with_margin": False,
     "lr_adapt": False, "restart_strategy": "ipop", "inc_popsize": 2},
    {"name": "tpe", "n_startup_trials": 10, "n_ei_candidates": 24, "multivariate": True, "group": False,
     "constant_liar": False},
    {"name": "gp", "n_startup_trials": 10, "deterministic_objective": True, "max_evaluations": None},
]
_VARIABLES = {
    "pause": {"target": "command.pause", "low": 0.0, "high": 0.5, "unit": "s"},
    "gravity": {"target": "model.gravity", "low": 1, "high": 20, "unit": "m/s^2"},
    "spring_cubic": {"target": "model.spring_cubic", "low": 0, "high": 1e10, "unit": "N/m^3"},
    "rod_mass": {"target": "model.rod_mass", "low": 0.001, "high": 1, "unit": "kg"},
    "bad name": {"target": "command.stroke_up", "low": 0.0, "high": 0.008, "unit": "m"},
}
_LAUNCHERS = [{"name": "local"}, {"name": "dask", "address": "tcp://h:8786", "connect_timeout_s": 30},
              {"name": "dask", "address": "tls://h:1", "connect_timeout_s": 30},
              {"name": "dask", "address": "tcp://[::1]:99999", "connect_timeout_s": 30}]
#: Changes of several keys at once, by dotted path (None: drop the key).
_COMBINATIONS = [
    {"model.duration": 10.0, "model.sample_interval": 1e-5},  # over the simulator's step budget
    {"model.duration": 1.0, "model.sample_interval": 1e-5},
    {"model.duration": 10, "model.sample_interval": 0.001, "space.spring_k.high": 1e6, "space.zeta.high": 10},
    {"model.spring_cubic": 1e10, "model.compression_limit": 0.1, "space.zeta.high": 10.0,
     "space.spring_k.high": 1e6, "model.duration": 10.0},
    {"env.observation": "series", "episodes": 1_000_000},  # a replay buffer over 4 GiB
    {"env.observation": "series", "episodes": 100_000},
    {"agent.buffer_size": 3, "episodes": 4}, {"agent.buffer_size": 4, "episodes": 4.0},
    {"name": None}, {"name": "narrow-height-td3"}, {"name": "other"},
    {"space.zeta.target": "model.spring_k"}, {"space.zeta.low": 0.02},
    {"model.sample_interval": 0.003}, {"model.duration": 1.0005},  # not whole samples
    {"model.duration": 0.001, "model.sample_interval": 0.002},
]
_OTHER = ["", "u" * 20, "u" * 21, "x" * 201, "a/b", " ", "s\u00e9", "\ud800", "3", None, [], {}, True,
          "model.spring_k", "command.pause", "model.duration", "model.nope", "series", "step", "local"]


def _substitutes(value) -> list:
    """Values to try in place of ``value``: near ones, of other types, out of range."""
    if isinstance(value, bool):
        return [not value, 1, 1.0, 0, None, "true"]
    if isinstance(value, int):
        return [value * 2, -value, value + 1, float(value), value + 0.5, 0, 1, 2, 2**63, True, None, "3"]
    if isinstance(value, float):
        near = [-value, value * 1e6, value / 1e6, value * 2, 1e300, float("inf"), float("nan"), -0.0, 0, True,
                None]
        return near + ([int(value)] if value.is_integer() else [])
    if isinstance(value, list):
        return [[], [1], [1, "episode"], [1.0, "step"], [1, "episode", 2], [400.0, 300], [True], [0], "ab",
                list(range(1, 10)), tuple(value), None]
    if isinstance(value, dict):
        return [None, [], {}, {**value, "extra": 1}]
    return _OTHER


_DROP = object()  # a key to drop


def _field(config: dict, path: tuple):
    """Today's schema field (pydantic FieldInfo) of the key at ``path``, if there is one."""
    import typing

    from pogo_cli.config import schema

    def options(union):  # Annotated[Union[...], discriminator]; a member may be Annotated[model, Tag]
        members = [typing.get_args(m)[0] if typing.get_origin(m) is typing.Annotated else m
                   for m in typing.get_args(typing.get_args(union)[0])]
        # Rewards told by their keys (one outcome, several objectives) have free names: not here.
        return {typing.get_args(m.model_fields["name"].annotation)[0]: m for m in members
                if typing.get_args(m.model_fields["name"].annotation)}

    sections = {"model": schema.ModelConfig, "command": schema.CommandConfig, "seeds": schema.SeedsConfig}
    tagged = {"agent": schema.AgentConfig, "reward": schema.RewardConfig, "launcher": schema.LauncherConfig}
    if len(path) == 1:
        return schema.PogoConfig.model_fields.get(path[0])
    section, key = path[0], path[-1]
    if len(path) == 2 and section in sections:
        return sections[section].model_fields.get(key)
    if len(path) == 2 and section in tagged and isinstance(config.get(section), dict):
        model = options(tagged[section]).get(config[section].get("name"))
        return model.model_fields.get(key) if model else None
    if len(path) == 3 and section == "space" and key in ("low", "high"):
        target = str(config["space"][path[1]].get("target", ""))
        model = {"model": schema.ModelConfig, "command": schema.CommandConfig}.get(target.partition(".")[0])
        return model.model_fields.get(target.partition(".")[2]) if model else None
    return None


def _boundaries(config: dict, path: tuple) -> list:
    """Each bound of the key's range in today's schema, and the numbers just inside and outside it."""
    field = _field(config, path)
    values = []
    for constraint in getattr(field, "metadata", ()):
        for name in ("ge", "gt", "le", "lt"):
            bound = getattr(constraint, name, None)
            if isinstance(bound, bool) or not isinstance(bound, (int, float)):
                continue
            if isinstance(bound, int):
                values += [bound - 1, bound, bound + 1, float(bound)]
            else:
                values += [math.nextafter(bound, -math.inf), bound, math.nextafter(bound, math.inf)]
    return values


def _set(config: dict, path: tuple, value) -> None:
    """Set (a copy of) ``value``, or drop the key, at ``path``."""
    node = config
    for key in path[:-1]:
        node = node.setdefault(key, {}) if isinstance(node, dict) else node[key]
    if value is _DROP:
        del node[path[-1]]
    else:
        node[path[-1]] = copy.deepcopy(value)


def _paths(node, prefix=()):
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, value in items:
        yield prefix + (key,), value
        yield from _paths(value, prefix + (key,))


def _bases(config: dict) -> list[tuple[dict, tuple]]:
    """A stored experiment config, and the same with each other learner, variable and launcher,
    each with the part to vary (``()``: every key)."""
    bases = [(config, ())]
    for agent in _AGENTS:
        bases.append(({**copy.deepcopy(config), "agent": copy.deepcopy(agent),
                       "name": f"{config['space']['name']}-{config['reward']['name']}-{agent['name']}"}, ("agent",)))
    for name, variable in _VARIABLES.items():
        other = copy.deepcopy(config)
        other["space"][name] = copy.deepcopy(variable)
        bases.append((other, ("space", name)))
    bases += [({**copy.deepcopy(config), "launcher": copy.deepcopy(launcher)}, ("launcher",))
              for launcher in _LAUNCHERS]
    return bases


def _systematic(config: dict, part: tuple = ()):
    """``config`` with one key of ``part`` changed (each key, each substitute), dropped or added."""
    for path, value in list(_paths(config)):
        if path[:len(part)] != part:
            continue
        for substitute in [_DROP, *_substitutes(value), *_boundaries(config, path)]:
            changed = copy.deepcopy(config)
            _set(changed, path, substitute)
            yield changed
        if isinstance(value, dict):
            changed = copy.deepcopy(config)
            _set(changed, (*path, "extra"), 1)
            yield changed


def _combined(config: dict):
    """``config`` with each of the combinations of changes."""
    for combination in _COMBINATIONS:
        changed = copy.deepcopy(config)
        for dotted, value in combination.items():
            _set(changed, tuple(dotted.split(".")), _DROP if value is None and dotted != "name" else value)
        yield changed


def _mutate(config: dict, rng: random.Random) -> dict:
    """``config`` with two to four random keys changed, dropped or added."""
    config = copy.deepcopy(config)
    for _ in range(rng.choice([2, 2, 3, 4])):
        paths = list(_paths(config))
        if not paths:
            break
        path, value = rng.choice(paths)
        choices = [_DROP, *_substitutes(value)] if len(path) > 1 or rng.random() < 0.5 else _substitutes(value)
        _set(config, path, rng.choice(choices))
    return config


def _migratable(config: dict) -> bool:
    """Whether 0004 can store this experiment's variables (each one's four keys, plain values).

    0004 fails on any other, as it always has: its transaction is rolled back, the database
    kept as it was.
    """
    try:
        space = upgrade_stored_config(config).get("space") or {}
    except AttributeError:
        return False
    if not isinstance(space, dict):
        return False
    variables = [(k, v) for k, v in space.items() if k != "name" and isinstance(v, dict)]
    try:
        json.dumps(variables, ensure_ascii=False).encode()
    except UnicodeEncodeError:
        return False
    return all(_bindable(v.get(key)) for _, v in variables for key in ("target", "low", "high", "unit"))


def _bindable(value) -> bool:
    """A value SQLite stores in a NOT NULL column: text, a number (not NaN), an int of 64 bits."""
    if isinstance(value, int):
        return -2**63 <= value < 2**63
    return isinstance(value, str) or (isinstance(value, float) and value == value)


@pytest.mark.parametrize("asset", ["pogo-0.1.0.db", "pogo-0.2.0.db"])
def test_configs_valid_or_not_upgrade_to_todays_hashes(tmp_path, asset):
    """Thousands of stored configs near the releases' own (valid today or refused, duplicates
    among them) get exactly the hash today's pogo gives them, or keep theirs."""
    db = tmp_path / asset
    shutil.copy(ASSETS / asset, db)
    rng = random.Random(20261213)
    with sqlite3.connect(db) as conn:
        experiments = [json.loads(c) for (c,) in conn.execute("SELECT config FROM experiments ORDER BY id")]
        sweeps = [json.loads(c) for (c,) in conn.execute("SELECT config FROM sweeps ORDER BY id")]
        variants = [v for base, part in _bases(experiments[0]) for v in _systematic(base, part)]
        variants += [v for base in experiments for v in _combined(base)]
        variants += [_mutate(rng.choice(_bases(rng.choice(experiments)))[0], rng) for _ in range(500)]
        rows = [(f"variant-{i}", hashlib.sha256(f"e{i}".encode()).hexdigest(), json.dumps(config))
                for i, config in enumerate(v for v in variants if _migratable(v))]
        conn.executemany("INSERT INTO experiments (name, space, reward, agent, config_hash, config, created_at, "
                         "pogo_version, versions) VALUES (?, 'narrow', 'height', 'td3', ?, ?, "
                         "'2026-12-13 00:00:00', '0.1.0', '{}')", rows)
        sweep_variants = [*_systematic(sweeps[0]), *(_mutate(sweeps[0], rng) for _ in range(200))]
        conn.executemany("INSERT INTO sweeps (space, resolution, config_hash, config, created_at, pogo_version, "
                         "wall_s) VALUES ('narrow', 5, ?, ?, '2026-12-13 00:00:00', '0.1.0', 0.1)",
                         [(hashlib.sha256(f"s{i}".encode()).hexdigest(), json.dumps(config))
                          for i, config in enumerate(sweep_variants)])
    before = _snapshot(db)
    _upgrade(db)
    _, today = _check_upgrade(db, before)
    # The sample is worth something: many configs valid today, many refused, some duplicates.
    for table, hashes in today.items():
        valid = [h for h in hashes.values() if h is not None]
        print(table, len(hashes), "configs,", len(valid), "valid today,", len(set(valid)), "identities")
        assert len(hashes) > (1500 if table == "experiments" else 300), table
        assert 0.15 * len(hashes) <= len(valid) <= 0.7 * len(hashes), table
        assert len(set(valid)) < len(valid), table
