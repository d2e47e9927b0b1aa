"""The building blocks of every config model (pydantic v2), for each component's own models.

Each component's config model lives beside the component (``physics.config``,
``core.space_config``, ``core.reward_config``, ``tasks.control.config``, ``learners.config``,
``codesign.config``, ``config.launchers``) and is composed into the one ``PogoConfig`` by
``pogo_cli.config.schema``. They share what is here:

- :class:`Section`: strict (a string is not a number, a bool is not an integer), frozen,
  NaN and infinity refused, unknown keys refused. Defaults live in ``conf/`` YAML only: every
  field of a section is required, so a key missing from a preset is reported, never filled in.
- :data:`Int` (a strict integer that takes integral floats: Hydra reads ``1e3`` as a float) and
  :data:`Real` (a finite float; ``-0.0`` becomes ``0.0``, so both dump and hash alike).
- :func:`keyed` and :func:`message`: a validator's own error, at a key of its section or at
  the section itself; :func:`describe`: one pydantic error in pogo's words;
  :func:`field_adapter`: one field's type and range, to check a value against it alone.

Every number of a section has a range: the range in which the simulator is accurate to 1e-8 m at
a bounded cost, or in which the learner is meaningful; docs/configuration.md's table is checked
against them by a test.
"""

from __future__ import annotations

import math
from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, TypeAdapter
from pydantic_core import PydanticCustomError


def _integral(value: Any) -> Any:
    # Hydra reads `episodes=1e3` or `3.0` as a float; an integral float means
    # that integer. Anything else is left for the strict int check to refuse.
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        return int(value)
    return value


#: A strict integer that also accepts integral floats (3.0 -> 3).
Int = Annotated[int, BeforeValidator(_integral)]


def _positive_zero(value: float) -> float:
    # -0.0 == 0.0, but it dumps as "-0.0" and would hash as another experiment.
    return value + 0.0


#: A strict, finite float (ints are accepted and become floats; -0.0 becomes 0.0).
Real = Annotated[float, AfterValidator(_positive_zero)]


# The base of every config section: strict, frozen, no unknown keys, no NaN or infinity. (No
# docstring: a section without its own would inherit it as its JSON schema's description.)
class Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


def as_tuple(value: Any) -> Any:
    """A list as a tuple: YAML and Hydra give lists; a frozen config holds tuples."""
    if isinstance(value, list):
        return tuple(value)
    return value


def keyed(key: str, text: str) -> PydanticCustomError:
    """A cross-field error reported at ``<section>.<key>``."""
    return PydanticCustomError("pogo_keyed", "{message}", {"key": key, "message": text})


def message(text: str) -> PydanticCustomError:
    """A validator's error reported at its section itself, in these words."""
    return PydanticCustomError("pogo_message", "{message}", {"message": text})


def field_adapter(model: type[BaseModel], key: str) -> TypeAdapter:
    """A validator for one field of a section, with its type and range."""
    field = model.model_fields[key]
    return TypeAdapter(Annotated[field.annotation, field],
                       config=ConfigDict(strict=True, allow_inf_nan=False))


#: pydantic error types -> pogo's wording; ``{got}`` is the offending value's repr.
MESSAGES = {
    "extra_forbidden": "unknown config key",
    "missing": "missing (the presets in conf/ set every key)",
    "int_type": "expected an integer, got {got}",
    "int_from_float": "expected an integer, got {got}",
    "int_parsing": "expected an integer, got {got}",
    "float_type": "expected a number, got {got}",
    "float_parsing": "expected a number, got {got}",
    "finite_number": "must be finite, got {got}",
    "string_type": "expected a string, got {got}",
    "list_type": "expected a list, got {got}",
    "tuple_type": "expected a list, got {got}",
    "model_type": "expected a mapping of keys, got {got}",
    "model_attributes_type": "expected a mapping of keys, got {got}",
    "dict_type": "expected a mapping of keys, got {got}",
    "greater_than_equal": "must be >= {ge}, got {got}",
    "greater_than": "must be > {gt}, got {got}",
    "less_than_equal": "must be <= {le}, got {got}",
    "less_than": "must be < {lt}, got {got}",
    "too_short": "must have at least {min_length} item(s), got {got}",
    "too_long": "must have at most {max_length} item(s), got {got}",
    "string_too_short": "expected a non-empty string, got {got}",
    "string_too_long": "at most {max_length} characters, got {length}",
    "string_pattern_mismatch": "must match {pattern}, got {got}",
    "bool_type": "expected true or false, got {got}",
    "bool_parsing": "expected true or false, got {got}",
    "literal_error": "must be one of {expected}, got {got}",
    "union_tag_invalid": "unknown option {tag!r} (valid: {expected_tags})",
    "union_tag_not_found": "missing (the group's option name; see conf/)",
}


def describe(error: dict) -> str:
    """What is wrong, in pogo's words, of one pydantic error (an item of ``exc.errors()``);
    pogo_cli.config.errors adds the dotted key it is at."""
    got = error.get("input")
    if isinstance(got, int) and not isinstance(got, bool) and abs(got) >= 10**15:
        got = float(got)  # 1e30, not thirty digits
    template = MESSAGES.get(error["type"])
    if template is None:
        return str(error.get("msg", error["type"]))
    length = len(got) if isinstance(got, str) else None
    return template.format(got=repr(got), length=length, **(error.get("ctx") or {}))
