"""pydantic's errors in pogo's words: one line, ``<dotted key>: <what is wrong>``.

:func:`format_error` words the first error of a ``ValidationError`` (what is wrong:
:func:`pogo_cli.settings.describe`) at the dotted key a user types, without pydantic's
union tags; the validators of one piece of input outside a whole config use it: a stored
section (:func:`validate_section`, :func:`validate_reward`) and a design typed on the command
line or read from a CSV file (:func:`validate_design`). A whole config is
:func:`pogo_cli.config.schema.validate`'s.
"""

from __future__ import annotations

from typing import Any, Mapping

from pydantic import BaseModel, TypeAdapter, ValidationError

from pogo_cli.core.reward_config import RewardConfig, reward_kind
from pogo_cli.errors import UsageError
from pogo_cli.physics.config import DesignInput, ModelConfig, check_cost
from pogo_cli.physics.params import ROD_DESIGN
from pogo_cli.settings import describe

_TAGGED = {"reward", "agent", "launcher", "codesign"}  # discriminated unions: pydantic puts the tag in the path


def _dotted(loc: tuple, config: Mapping[str, Any] | None) -> str:
    """The key a user types for a pydantic error's location: no union tags, no validator names."""
    parts = [str(p) for p in loc]
    if len(parts) > 1 and parts[0] in _TAGGED and isinstance(config, Mapping):
        section = config.get(parts[0])
        tag = reward_kind(section) if parts[0] == "reward" else (
            section.get("name") if isinstance(section, Mapping) else None)
        if isinstance(section, Mapping) and parts[1] == str(tag):
            del parts[1]
        # A union inside a section (codesign.designer): its tag too.
        if parts[0] == "codesign" and len(parts) > 2 and parts[1] == "designer" and isinstance(section, Mapping):
            designer = section.get("designer")
            if isinstance(designer, Mapping) and parts[2] == str(designer.get("name")):
                del parts[2]
    if parts and parts[-1] in ("function-after", "function-before"):
        parts.pop()
    parts = [p for p in parts if not p.startswith("function-")]
    return ".".join(parts)


def _key_named_first(key: str, message: str, config: Mapping[str, Any] | None) -> tuple[str, str]:
    """A section's message that starts with one of the section's keys ("actuator_start -0.01 m is
    outside ...") is that key's: (``section.key``, the rest). Other messages are left as they are."""
    section: Any = config
    for part in key.split(".") if key else []:
        section = section.get(part) if isinstance(section, Mapping) else None
    first, _, rest = message.partition(" ")
    if isinstance(section, Mapping) and first in section and rest:
        return (f"{key}.{first}" if key else first), rest
    return key, message


def format_error(exc: ValidationError, config: Mapping[str, Any] | None = None,
                 prefix: str = "") -> str:
    """One line for the first error: ``<dotted key>: <what is wrong>``."""
    error = exc.errors(include_url=False)[0]
    loc = tuple(error["loc"])
    if error["type"] == "pogo_keyed":
        loc = loc + (error["ctx"]["key"],)
        message = error["ctx"]["message"]
    elif error["type"] == "pogo_message":
        message = error["ctx"]["message"]
    elif error["type"] in ("value_error", "assertion_error"):
        # A validator's own ValueError or assert: its words, without pydantic's
        # "Value error, " / "Assertion failed, " (a library's text, not pogo's).
        message = str((error.get("ctx") or {}).get("error") or error.get("msg", error["type"]))
        # An assert's message goes on with pytest-style lines ("assert 0.5 <= 0"): its first line only.
        message = message.removeprefix("Value error, ").removeprefix("Assertion failed, ").split("\n")[0]
    else:
        message = describe(error)
    key = _dotted(loc, config)
    if error["type"] in ("value_error", "assertion_error"):
        key, message = _key_named_first(key, message, config)
    if error["type"] in ("union_tag_invalid", "union_tag_not_found"):
        key = f"{key}.name" if key else "name"
    key = f"{prefix}{key}" if key else prefix.rstrip(".")
    return f"{key}: {message}" if key else message


def validate_reward(values: Any):
    """Validate a (stored) ``reward`` section; errors name ``reward.key``."""
    try:
        return TypeAdapter(RewardConfig).validate_python(values, strict=True)
    except ValidationError as exc:
        raise UsageError(format_error(exc, {"reward": values}, prefix="reward.")) from None


def validate_section(model: type[BaseModel], values: Any, prefix: str):
    """Validate one section (e.g. a stored ``model`` mapping); errors name ``prefix.key``."""
    try:
        return model.model_validate(values)
    except ValidationError as exc:
        raise UsageError(format_error(exc, None, prefix=f"{prefix}.")) from None


def validate_design(stiffness: Any, damping: Any, model: ModelConfig, where: str = "",
                    names: tuple[str, str] = ROD_DESIGN) -> DesignInput:
    """A design, the spring constant (N/m) and the damping ratio, inside the simulator's range
    and step budget.

    ``where`` prefixes the message (e.g. a file and line); ``names`` are what the user calls
    the two values (CSV columns, or the CLI's options), in :data:`ROD_DESIGN`'s order.
    """
    try:
        design = DesignInput.model_validate(dict(zip(ROD_DESIGN, (stiffness, damping))))
    except ValidationError as exc:
        message = format_error(exc)
        for field, name in zip(ROD_DESIGN, names):
            if message.startswith(f"{field}:"):
                message = name + message[len(field):]
        raise UsageError(f"{where}{message}") from None
    try:
        check_cost(model, *(getattr(design, key) for key in ROD_DESIGN), keys=names)
    except UsageError as exc:
        raise UsageError(f"{where}{exc}") from None
    return design
