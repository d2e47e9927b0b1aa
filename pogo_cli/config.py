"""Configuration: the only module that imports Hydra.

``compose(overrides)`` turns command-line overrides (Hydra's grammar) into a
plain, resolved mapping; the ``*_from_config`` functions validate it into
frozen dataclasses. Every failure is a :class:`~pogo_cli.errors.UsageError`
with one line naming the key (for a group, the valid options).
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING, Any, Sequence

from pogo_cli.errors import UsageError
from pogo_cli.physics.command import CommandParams
from pogo_cli.physics.params import ModelParams
from pogo_cli.resources import config_dir

if TYPE_CHECKING:
    from pogo_cli.spec import RunSpec

#: Config groups and the directory they live in under conf/.
GROUPS = ("model", "command", "space", "reward", "agent")


def group_options(group: str) -> list[str]:
    """The preset names available for a config group."""
    return sorted(p.stem for p in (config_dir() / group).glob("*.yaml"))


def compose(overrides: Sequence[str] = ()) -> dict[str, Any]:
    """Compose conf/config.yaml with Hydra overrides; returns a plain resolved dict."""
    from hydra import compose as hydra_compose, initialize_config_dir
    from hydra.errors import HydraException, MissingConfigException, OverrideParseException
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    overrides = list(overrides)
    _check_groups(overrides)
    try:
        with initialize_config_dir(config_dir=str(config_dir()), version_base=None):
            cfg = hydra_compose(config_name="config", overrides=overrides)
        return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]
    except OverrideParseException as exc:
        raise UsageError(f"cannot parse override: {_parse_message(exc)}") from None
    except MissingConfigException as exc:
        raise UsageError(_one_line(str(exc))) from None
    except (HydraException, OmegaConfBaseException) as exc:
        raise UsageError(_hydra_message(exc)) from None


def _check_groups(overrides: list[str]) -> None:
    # Hydra's own message for an unknown group option spans several lines; give ours first.
    for item in overrides:
        match = re.fullmatch(r"([a-z_]+)=([^,]*)", item)
        if match and match.group(1) in GROUPS:
            group, option = match.groups()
            options = group_options(group)
            if option not in options:
                raise UsageError(
                    f"{group}={option}: unknown {group} (valid: {', '.join(options)})"
                )


def _parse_message(exc: Exception) -> str:
    return _one_line(str(exc)).split(" See https://")[0]


def _one_line(text: str) -> str:
    return " ".join(text.split())


def _hydra_message(exc: Exception) -> str:
    text = _one_line(str(exc))
    match = re.search(r"Could not override '([^']+)'", text)
    if match:
        return f"{match.group(1)}: unknown config key"
    match = re.search(r"Key '([^']+)' is not in struct", text)
    if match:
        return f"{match.group(1)}: unknown config key"
    match = re.search(r"Ambiguous value for argument '([^']+)'", text)
    if match:
        return f"{match.group(1)}: a comma list is a sweep; use -m/--multirun (or key=[a,b] for a list)"
    match = re.search(r"Sweep parameters '([^']+)' are not allowed", text)
    if match:
        return f"{match.group(1)}: a comma list is a sweep; use -m/--multirun"
    return text


def physics_from_config(cfg: dict[str, Any]) -> tuple[ModelParams, CommandParams]:
    """The validated model parameters and jump command of a composed config."""
    return ModelParams.from_mapping(cfg["model"]), CommandParams.from_mapping(cfg["command"])


_TOP_LEVEL_KEYS = ("name", "seeds", "episodes", "n_jobs", "env") + GROUPS


def _integer(key: str, value: Any, minimum: int) -> int:
    import math

    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int):
        raise UsageError(f"{key}: expected an integer, got {value!r}")
    if value < minimum:
        raise UsageError(f"{key}: must be >= {minimum}, got {value!r}")
    return value


def spec_from_config(cfg: dict[str, Any]) -> "RunSpec":
    """Validate a composed config into a frozen RunSpec; a UsageError names the bad key."""
    import json

    from pogo_cli.agents import agent_settings
    from pogo_cli.design import DesignSpace
    from pogo_cli.rewards import Reward
    from pogo_cli.spec import OBSERVATIONS, RunSpec

    for key in cfg:
        if key not in _TOP_LEVEL_KEYS:
            raise UsageError(f"{key}: unknown config key")
    seeds = cfg.get("seeds")
    if not isinstance(seeds, dict):
        raise UsageError(f"seeds: expected seeds.count and seeds.base, got {seeds!r}")
    for key in seeds:
        if key not in ("count", "base"):
            raise UsageError(f"seeds.{key}: unknown config key (valid: base, count)")
    seed_count = _integer("seeds.count", seeds.get("count"), 1)
    if seed_count > 10000:
        raise UsageError(f"seeds.count: at most 10000 distinct seeds, got {seed_count}")
    seed_base = _integer("seeds.base", seeds.get("base"), 0)
    episodes = _integer("episodes", cfg.get("episodes"), 1)
    n_jobs = _integer("n_jobs", cfg.get("n_jobs"), 1)
    env = cfg.get("env")
    if not isinstance(env, dict) or set(env) - {"observation"}:
        extra = sorted(set(env) - {"observation"}) if isinstance(env, dict) else []
        raise UsageError(f"env.{extra[0]}: unknown config key" if extra else f"env: expected a mapping, got {env!r}")
    observation = env.get("observation")
    if observation not in OBSERVATIONS:
        raise UsageError(f"env.observation: must be one of {', '.join(OBSERVATIONS)}, got {observation!r}")
    for group in GROUPS:
        if not isinstance(cfg.get(group), dict):
            raise UsageError(f"{group}: expected a config group (valid: {', '.join(group_options(group))})")
    model, command = physics_from_config(cfg)
    space = DesignSpace.from_mapping(cfg["space"])
    reward = Reward.from_mapping(cfg["reward"])
    agent_name, agent = agent_settings(cfg["agent"], episodes=episodes)
    name = cfg.get("name")
    if name is None:
        name = f"{space.name}-{reward.name}-{agent_name}"
    if not isinstance(name, str) or not name.strip():
        raise UsageError(f"name: expected a non-empty string, got {name!r}")
    canonical = dict(cfg, name=name)
    return RunSpec(
        name=name, space=space, reward=reward, agent_name=agent_name, agent=agent,
        model=model, command=command, observation=observation, episodes=episodes,
        seed_base=seed_base, seed_count=seed_count, n_jobs=n_jobs,
        config_json=json.dumps(canonical, sort_keys=True),
    )


def build_run_spec(overrides: Sequence[str] = ()) -> "RunSpec":
    """compose + validate: the one call `pogo run` makes before any work starts."""
    return spec_from_config(compose(overrides))


def expand_multirun(overrides: Sequence[str]) -> list[list[str]]:
    """Hydra sweep overrides (``space=narrow,broad``) as their Cartesian product of plain overrides."""
    import itertools

    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    try:
        parsed = OverridesParser.create().parse_overrides(list(overrides))
    except HydraException as exc:
        raise UsageError(f"cannot parse override: {_parse_message(exc)}") from None
    choices = []
    for override, text in zip(parsed, overrides):
        if override.is_sweep_override():
            if override.is_discrete_sweep():
                key = override.get_key_element()
                choices.append([f"{key}={value}" for value in override.sweep_string_iterator()])
            else:
                raise UsageError(f"{text}: only comma lists can be swept (e.g. space=narrow,broad)")
        else:
            choices.append([text])
    return [list(combo) for combo in itertools.product(*choices)]
