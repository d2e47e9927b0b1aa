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


def validate(cfg: dict[str, Any]):
    """The composed config validated by the one schema (``schema.PogoConfig``)."""
    from pogo_cli import schema

    return schema.validate(cfg)


def physics_from_config(cfg: dict[str, Any]) -> tuple[ModelParams, CommandParams]:
    """The model parameters and jump command of a composed config, after validating all of it."""
    valid = validate(cfg)
    return ModelParams(**valid.model.model_dump()), CommandParams(**valid.command.model_dump())


def physics_preset(overrides: Sequence[str] = ()) -> tuple[ModelParams, CommandParams]:
    """The model and command that ``overrides`` select (the YAML presets are the only defaults)."""
    return physics_from_config(compose(overrides))


def spec_from_config(cfg: dict[str, Any]) -> "RunSpec":
    """Validate a composed config into a frozen RunSpec; a UsageError names the bad key."""
    from pogo_cli.spec import RunSpec

    return RunSpec.from_config(validate(cfg))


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
