"""FROZEN: the experiment and sweep identities that revisions 0003 and 0004 store. Never edit.

Revisions ``0003_identity`` and ``0004_design_variables`` recompute every
stored experiment's and sweep's ``config_hash``. They used to call the
application (pogo_cli.spec.stored_identity_hash, pogo_cli.sweep.stored_sweep_hash,
pogo_cli.store.rehash), so any later change to pogo's config schema would have
silently changed what an old migration computes. This module is that code as
it stood in pogo 0.4.1 (schema revision 0006), copied with no import of pogo:
the stored-config upgrade to the 0.3.0 format, pogo's config schema (pydantic
2, strict) written out as plain checks, the normalised dump, the identity and
the hashes. Both revisions use it because both called the same functions: a
0.1.0 config is upgraded to the 0.3.0 format before it is hashed, so 0003 and
0004 compute the same hash.

What must stay exactly as it was:

- a config that pogo 0.4.1 refused (a missing or unknown key, a value of the
  wrong type or out of its range, ...) gets ``None`` from the hash functions
  (the row keeps its old hash);
- an accepted one is dumped as pydantic dumped it (integral floats of integer
  keys as ints, numbers of float keys as floats, -0.0 as 0.0, lists), and
  hashed as pogo hashed it (sha256 of sorted-key JSON; experiments with compact
  separators, sweeps with json's default ones).

One case differs on purpose: pogo 0.4.1 failed with an OverflowError while
wording its refusal of an integer too large for a float (over 1.8e308, which no
pogo ever stored); here such a config is refused like any other (None).

If pogo's identity changes again, a new revision gets a new frozen module;
this one stays as it is. tests/test_migrations_frozen.py checks that upgraded
databases get the hashes the application gives their stored configs.
"""

from __future__ import annotations

import hashlib
import importlib.util
import ipaddress
import json
import math
import re
import unicodedata
from typing import Any, Callable

import sqlalchemy as sa


# -- rehashing rows (was pogo_cli.store.rehash) ----------------------------------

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


# -- stored configs in the 0.3.0 format (was pogo_cli.spec.upgrade_stored_config) --

#: Units of the two variables of releases before 0.3.0, whose spaces held only bounds.
_LEGACY_VARIABLES = {"spring_k": ("model.spring_k", "N/m"), "zeta": ("model.zeta", "-")}
#: The nominal design the presets give since 0.3.0 (the model's spring_k and zeta).
_LEGACY_NOMINAL = {"spring_k": 5760.0, "zeta": 0.01}


def upgrade_stored_config(stored: dict[str, Any]) -> dict[str, Any]:
    """A stored config in the 0.3.0 format (a copy; older formats are converted).

    0.1.0 and 0.2.0 spaces were ``{name, spring_k: {low, high}, zeta: {low, high}}``
    and the model had no nominal design; both variables were always designed,
    so the nominal values never entered a result.
    """
    config = json.loads(json.dumps(stored))
    space = config.get("space")
    if isinstance(space, dict):
        for name, (target, unit) in _LEGACY_VARIABLES.items():
            variable = space.get(name)
            if isinstance(variable, dict) and "target" not in variable:
                space[name] = {"target": target, "low": variable.get("low"),
                               "high": variable.get("high"), "unit": unit}
    model = config.get("model")
    if isinstance(model, dict):
        for key, value in _LEGACY_NOMINAL.items():
            model.setdefault(key, value)
    return config


# -- hashes (were pogo_cli.spec.stored_identity_hash and pogo_cli.sweep.stored_sweep_hash) --

#: Keys that did not change what a seed computes, dropped from an experiment's identity.
_NON_IDENTITY_KEYS = (("n_jobs",), ("seeds", "count"), ("launcher",))


def stored_identity_hash(stored: dict[str, Any]) -> str | None:
    """The identity hash of a stored experiment config, or None if it does not validate.

    Stored configs are identities (no n_jobs, no seeds.count); those keys are
    filled with placeholders, which the identity drops again.
    """
    config = upgrade_stored_config(stored)
    name = config.get("name")
    config.setdefault("n_jobs", 1)
    config.setdefault("launcher", {"name": "local"})
    if isinstance(config.get("seeds"), dict):
        config["seeds"].setdefault("count", 1)
    try:
        normalised = _experiment(config)
    except _Invalid:
        return None
    normalised["name"] = normalised["name"] or (f"{normalised['space']['name']}-"
                                                f"{normalised['reward']['name']}-{normalised['agent']['name']}")
    if normalised["name"] != name:
        return None
    identity = json.loads(json.dumps(normalised, sort_keys=True))
    for path in _NON_IDENTITY_KEYS:
        node = identity
        for key in path[:-1]:
            node = node.get(key, {})
        node.pop(path[-1], None)
    text = json.dumps(identity, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def stored_sweep_hash(stored: dict) -> str | None:
    """The identity hash of a stored sweep config, or None if it does not validate."""
    stored = upgrade_stored_config(stored)
    try:
        dump = {"space": _space(stored["space"]), "model": _model(stored["model"]),
                "command": _command(stored["command"])}
    except (_Invalid, KeyError, TypeError):
        return None
    resolution = stored.get("resolution")
    if isinstance(resolution, bool) or not isinstance(resolution, int):
        return None
    identity = {"space": dump["space"], "model": dump["model"], "command": dump["command"],
                "resolution": resolution}
    return hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()


# -- the config schema of pogo 0.4.1, as plain checks ------------------------------
# Every section is a mapping with exactly its keys (none missing, none unknown).
# Types are strict: a bool is no number, a string no number, a number no string.

class _Invalid(Exception):
    """The config would not have validated."""


def _integer(value, ge: int, le: int) -> int:
    """An integer key: an int (not a bool), or an integral finite float (3.0 -> 3)."""
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int) or not ge <= value <= le:
        raise _Invalid
    return value


def _real(value, *, ge: float | None = None, gt: float | None = None, le: float | None = None) -> float:
    """A float key: a finite float or an int (not a bool), as a float; -0.0 becomes 0.0."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _Invalid
    try:
        number = float(value)
    except OverflowError:
        raise _Invalid from None
    if not math.isfinite(number):
        raise _Invalid
    if (ge is not None and not number >= ge) or (gt is not None and not number > gt) \
            or (le is not None and not number <= le):
        raise _Invalid
    return number + 0.0


def _string(value, *, min_length: int = 0, max_length: int | None = None) -> str:
    """A str (valid Unicode: no lone surrogate), its length in characters."""
    if not isinstance(value, str):
        raise _Invalid
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        raise _Invalid from None
    if len(value) < min_length or (max_length is not None and len(value) > max_length):
        raise _Invalid
    return value


def _boolean(value) -> bool:
    if not isinstance(value, bool):
        raise _Invalid
    return value


def _choice(value, *choices: str) -> str:
    if not isinstance(value, str) or value not in choices:
        raise _Invalid
    return value


def _optional(check: Callable, value, **bounds):
    return None if value is None else check(value, **bounds)


def _items(value) -> tuple:
    """A list (or tuple) key's items."""
    if isinstance(value, list):
        value = tuple(value)
    if not isinstance(value, tuple):
        raise _Invalid
    return value


def _section(value, fields: dict[str, Callable[[Any], Any]]) -> dict[str, Any]:
    """A mapping with exactly these keys, each checked (and dumped) by its function, in order."""
    if not isinstance(value, dict) or set(value) != set(fields):
        raise _Invalid
    return {key: check(value[key]) for key, check in fields.items()}


def _tagged(value, options: dict[str, Callable[[Any], dict]]) -> dict[str, Any]:
    """A section told apart by its ``name`` (a reward, an agent, a launcher)."""
    if not isinstance(value, dict):
        raise _Invalid
    tag = value.get("name")
    if not isinstance(tag, str) or tag not in options:
        raise _Invalid
    return options[tag](value)


SPRING_K_MAX = 1.0e6  # N/m
ZETA_MAX = 10.0

#: model's keys and their ranges, in the schema's order.
_MODEL_RANGES = {
    "spring_k": {"ge": 0.0, "le": SPRING_K_MAX},
    "zeta": {"ge": 0.0, "le": ZETA_MAX},
    "rod_mass": {"ge": 0.001, "le": 1000.0},
    "actuator_mass": {"ge": 0.001, "le": 1000.0},
    "gravity": {"gt": 0.0, "le": 100.0},
    "spring_cubic": {"ge": 0.0, "le": 1.0e10},
    "compression_limit": {"ge": 1.0e-4, "le": 0.1},
    "actuator_max_accel": {"ge": 0.001, "le": 1.0e4},
    "actuator_max_velocity": {"ge": 0.001, "le": 100.0},
    "duration": {"ge": 0.001, "le": 10.0},
    "sample_interval": {"ge": 1.0e-5, "le": 0.1},
}
#: command's keys and their ranges.
_COMMAND_RANGES = {
    "stroke_down": {"ge": 0.0, "le": 1.0},
    "stroke_up": {"ge": 0.0, "le": 1.0},
    "pause": {"ge": 0.0, "le": 10.0},
}
_RANGES = {"model": _MODEL_RANGES, "command": _COMMAND_RANGES}
#: Keys of model that set the simulation grid, not the design.
_NOT_DESIGNABLE = ("model.duration", "model.sample_interval")


def _model(value) -> dict[str, float]:
    model = _section(value, {key: (lambda v, r=r: _real(v, **r)) for key, r in _MODEL_RANGES.items()})
    steps = model["duration"] / model["sample_interval"]
    if abs(steps - round(steps)) > 1e-9 * steps or round(steps) < 1:  # whole samples
        raise _Invalid
    return model


def _command(value) -> dict[str, float]:
    return _section(value, {key: (lambda v, r=r: _real(v, **r)) for key, r in _COMMAND_RANGES.items()})


def _target(value) -> str:
    target = _string(value)
    if re.fullmatch(r"(model|command)\.[a-z_]+", target) is None:
        raise _Invalid
    return target


def _variable(value) -> dict[str, Any]:
    variable = _section(value, {"target": _target, "low": _real, "high": _real,
                                "unit": lambda v: _string(v, max_length=20)})
    target = variable["target"]
    if target in _NOT_DESIGNABLE:
        raise _Invalid
    section, _, key = target.partition(".")
    if key not in _RANGES[section]:
        raise _Invalid
    if variable["low"] >= variable["high"]:  # an inverted or empty range
        raise _Invalid
    for end in ("low", "high"):  # inside the target's own range
        _real(variable[end], **_RANGES[section][key])
    return variable


def _space(value) -> dict[str, Any]:
    """A space: ``name`` and design variables keyed by their names (in their order)."""
    if not isinstance(value, dict) or "name" not in value:
        raise _Invalid
    space = {"name": _string(value["name"], min_length=1, max_length=100)}
    seen: set[str] = set()
    for name, variable in value.items():
        if name == "name":
            continue
        _string(name)
        space[name] = _variable(variable)
    for name, variable in space.items():
        if name == "name":
            continue
        if not name.isidentifier() or variable["target"] in seen:
            raise _Invalid
        seen.add(variable["target"])
    if len(space) == 1:  # no design variable
        raise _Invalid
    return space


def _reward(value) -> dict[str, Any]:
    return _tagged(value, {
        "height": lambda v: _section(v, {"name": _string}),
        "target": lambda v: _section(v, {"name": _string,
                                         "target_height": lambda x: _real(x, gt=0.0, le=100.0)}),
    })


def _pair(value) -> list:
    """td3's train_freq: [count, "episode" or "step"]."""
    items = _items(value)
    if len(items) != 2:
        raise _Invalid
    return [_integer(items[0], ge=1, le=1_000_000), _choice(items[1], "episode", "step")]


def _layers(value) -> list[int]:
    """td3's net_arch: 1 to 8 layer widths."""
    items = _items(value)
    if not 1 <= len(items) <= 8:
        raise _Invalid
    return [_integer(item, ge=1, le=4096) for item in items]


def _td3(value) -> dict[str, Any]:
    agent = _section(value, {
        "name": _string,
        "learning_rate": lambda v: _real(v, gt=0.0, le=1.0),
        "learning_starts": lambda v: _integer(v, ge=0, le=10_000_000),
        "batch_size": lambda v: _integer(v, ge=1, le=65_536),
        "tau": lambda v: _real(v, gt=0.0, le=1.0),
        "gamma": lambda v: _real(v, ge=0.0, le=1.0),
        "train_freq": _pair,
        "gradient_steps": lambda v: _integer(v, ge=-1, le=1000),
        "action_noise": lambda v: _optional(_real, v, gt=0.0, le=10.0),
        "policy_delay": lambda v: _integer(v, ge=1, le=1000),
        "target_policy_noise": lambda v: _real(v, ge=0.0, le=10.0),
        "target_noise_clip": lambda v: _real(v, ge=0.0, le=10.0),
        "buffer_size": lambda v: _optional(_integer, v, ge=1, le=10_000_000),
        "net_arch": _layers,
        "init_obs_dim": lambda v: _optional(_integer, v, ge=1, le=1_000_000),
    })
    if agent["gradient_steps"] == 0:
        raise _Invalid
    return agent


def _scramble(value) -> bool:
    """sobol's scramble: only true (pydantic's Literal[True] took 1 and 1.0 for it too)."""
    if isinstance(value, (bool, int, float)) and value == 1:
        return True
    raise _Invalid


def _cmaes(value) -> dict[str, Any]:
    agent = _section(value, {
        "name": _string,
        "n_startup_trials": lambda v: _integer(v, ge=0, le=1_000_000),
        "popsize": lambda v: _optional(_integer, v, ge=2, le=100_000),
        "use_separable_cma": _boolean,
        "with_margin": _boolean,
        "lr_adapt": _boolean,
        "restart_strategy": lambda v: _choice(v, "none", "ipop"),
        "inc_popsize": lambda v: _integer(v, ge=1, le=100),
    })
    for key, other in (("lr_adapt", "use_separable_cma"), ("lr_adapt", "with_margin"),
                       ("with_margin", "use_separable_cma")):
        if agent[key] and agent[other]:
            raise _Invalid
    return agent


def _tpe(value) -> dict[str, Any]:
    agent = _section(value, {
        "name": _string,
        "n_startup_trials": lambda v: _integer(v, ge=0, le=1_000_000),
        "n_ei_candidates": lambda v: _integer(v, ge=1, le=100_000),
        "multivariate": _boolean,
        "group": _boolean,
        "constant_liar": _boolean,
    })
    if agent["group"] and not agent["multivariate"]:
        raise _Invalid
    return agent


def _agent(value) -> dict[str, Any]:
    return _tagged(value, {
        "td3": _td3,
        "random": lambda v: _section(v, {"name": _string}),
        "sobol": lambda v: _section(v, {"name": _string, "qmc_type": lambda x: _choice(x, "sobol"),
                                        "scramble": _scramble}),
        "grid": lambda v: _section(v, {"name": _string}),
        "cmaes": _cmaes,
        "tpe": _tpe,
        "gp": lambda v: _section(v, {
            "name": _string,
            "n_startup_trials": lambda x: _integer(x, ge=0, le=1_000_000),
            "deterministic_objective": _boolean,
            "max_evaluations": lambda x: _optional(_integer, x, ge=1, le=100_000),
        }),
    })


_DASK_ADDRESS = r"^(?P<scheme>[A-Za-z][A-Za-z0-9+.-]*)://(?P<rest>\S+)$"
_HOSTNAME = r"(?=.{1,253}$)[A-Za-z0-9_](?:[A-Za-z0-9_-]{0,61}[A-Za-z0-9_])?(?:\.[A-Za-z0-9_](?:[A-Za-z0-9_-]{0,61}[A-Za-z0-9_])?)*\.?"


def _dask_address_works(address: str) -> bool:
    """Whether pogo 0.4.1 accepted this Dask scheduler address."""
    match = re.fullmatch(_DASK_ADDRESS, address)
    if match is None:
        return False
    scheme, rest = match.group("scheme").lower(), match.group("rest")
    if scheme in ("tls", "inproc"):
        return False
    if scheme == "ucx" and importlib.util.find_spec("distributed_ucxx") is None:
        return False
    if scheme not in ("tcp", "ucx"):
        return False
    if rest.startswith("["):
        host, _, port_part = rest[1:].partition("]")
        try:
            ipaddress.IPv6Address(host)
        except ValueError:
            return False
        if port_part and not port_part.startswith(":"):
            return False
        has_port, port = bool(port_part), port_part[1:]
    else:
        if rest.count(":") > 1:
            return False
        host, colon, port = rest.partition(":")
        has_port = bool(colon)
        if re.fullmatch(r"[0-9.]+", host):
            try:
                ipaddress.IPv4Address(host)
            except ValueError:
                return False
        elif not re.fullmatch(_HOSTNAME, host):
            return False
    if not has_port:
        return False
    return bool(re.fullmatch(r"[0-9]{1,5}", port)) and 1 <= int(port) <= 65535


def _dask(value) -> dict[str, Any]:
    launcher = _section(value, {
        "name": _string,
        "address": lambda v: _optional(_string, v, max_length=500),
        "connect_timeout_s": lambda v: _real(v, gt=0.0, le=3600.0),
    })
    if launcher["address"] is None or not _dask_address_works(launcher["address"]):
        raise _Invalid
    return launcher


def _launcher(value) -> dict[str, Any]:
    return _tagged(value, {"local": lambda v: _section(v, {"name": _string}), "dask": _dask})


# The simulator's step budget (was pogo_cli.physics.stepping): a space whose
# stiffest, most damped design needed more RK4 steps was refused.
_DEFAULT_SUBSTEPS = 10
_STEP_RATE = 0.02
_MAX_CONTACT_STEPS = 10_000_000


def _contact_steps(alpha: float, zeta: float, total_mass: float, beta: float, limit: float,
                   duration: float, sample_interval: float) -> int:
    c = 2.0 * zeta * math.sqrt(alpha * total_mass)
    samples = int(round(duration / sample_interval))
    stiffness = alpha + 3.0 * beta * limit * limit
    rate = math.sqrt(stiffness / total_mass) + c / total_mass
    needed = int(math.ceil(sample_interval * rate / _STEP_RATE))
    return samples * max(_DEFAULT_SUBSTEPS, needed)


def _check_space_cost(model: dict[str, float], space: dict[str, Any]) -> None:
    worst = {"spring_k": model["spring_k"], "zeta": model["zeta"]}
    values = dict(model)
    for name, variable in space.items():
        if name == "name":
            continue
        section, _, key = variable["target"].partition(".")
        if section == "model":
            values[key] = variable["high"] if key != "rod_mass" and key != "actuator_mass" else variable["low"]
            if key in worst:
                worst[key] = variable["high"]
    steps = _contact_steps(worst["spring_k"], worst["zeta"], values["rod_mass"] + values["actuator_mass"],
                           values["spring_cubic"], values["compression_limit"], values["duration"],
                           values["sample_interval"])
    if steps > _MAX_CONTACT_STEPS:
        raise _Invalid


def _unsafe_file_name(name: str) -> bool:
    return any(c in "/\\" or unicodedata.category(c) in ("Cc", "Cf", "Cs") for c in name)


#: Replay memory one seed might use (bytes).
_MAX_REPLAY_BYTES = 4 * 2**30


def _experiment(value) -> dict[str, Any]:
    """A whole experiment config, normalised as pydantic dumped it."""
    config = _section(value, {
        "name": lambda v: _optional(_string, v, min_length=1, max_length=200),
        "seeds": lambda v: _section(v, {"count": lambda x: _integer(x, ge=1, le=10_000),
                                        "base": lambda x: _integer(x, ge=0, le=2**63 - 1)}),
        "episodes": lambda v: _integer(v, ge=1, le=1_000_000),
        "n_jobs": lambda v: _integer(v, ge=1, le=1024),
        "env": lambda v: _section(v, {"observation": lambda x: _choice(x, "sums", "series")}),
        "model": _model,
        "command": _command,
        "space": _space,
        "reward": _reward,
        "agent": _agent,
        "launcher": _launcher,
    })
    _check_space_cost(config["model"], config["space"])
    name = config["name"]
    if name is not None and (not name.strip() or _unsafe_file_name(name)):
        raise _Invalid
    agent = config["agent"]
    if agent["name"] == "td3":
        episodes = config["episodes"]
        if agent["buffer_size"] is not None and agent["buffer_size"] < episodes:
            raise _Invalid
        model = config["model"]
        samples = int(round(model["duration"] / model["sample_interval"])) + 1
        obs = 4 if config["env"]["observation"] == "sums" else 4 * samples
        if (agent["buffer_size"] or episodes) * (2 * obs + 2 + 2) * 4 > _MAX_REPLAY_BYTES:
            raise _Invalid
    return config
