"""From command-line overrides (Hydra's grammar) to a config: the only module that imports Hydra.

Which to call when, each with one job:

- :func:`load` (overrides -> ``PogoConfig``): what an entry point calls, once: composed,
  validated, and the overrides' own rules applied (none may be shadowed by a design variable,
  unused by the task, unread by the designer or overridden by the control preset). Its result is
  the one object passed down.
- :func:`resolved` (a ``PogoConfig`` or overrides -> ``PogoConfig``): for a library function that
  takes either: a config as is, overrides through :func:`load`.
- :func:`load_problem` (a ``PogoConfig`` or overrides -> ``DesignProblem``): the design task built
  from :func:`resolved`'s config.
- :func:`compose` (overrides -> a plain mapping): Hydra's composition only, read from pogo's cache
  when it can be; nothing validated (shell completion; a mapping a caller edits before validating).
- :func:`validate` (a composed mapping -> ``PogoConfig``): the schema's validation
  (pogo_cli.config.schema.validate, imported only here: pydantic costs 0.3 s), without the
  overrides' rules: for a mapping that no user typed as overrides.
- :func:`physics_from_config` (a composed mapping -> model and command parameters, the whole
  mapping validated) and :func:`physics_preset` (the same from overrides): the simulator's inputs
  alone, for code that simulates without a task (tests, benchmarks).
- :func:`show` (overrides -> YAML text): what ``pogo config show`` prints.
- :func:`check_learner` (``PogoConfig``): the checks only a run or a shown config needs: the
  learner constructed once, able to learn the reward's objectives.

Also the multirun helpers (:func:`expand_multirun`, :func:`validate_combinations`) and shell
completion (:func:`completions`). Every failure is a :class:`~pogo_cli.errors.UsageError` with one
line naming the key (for a group, the valid options).
"""

from __future__ import annotations

import hashlib
import importlib.util
import itertools
import json
import os
import re
import shlex
import tempfile
from typing import Any, Sequence

from pogo_cli import __version__
from pogo_cli.core.identity import identity_hash
from pogo_cli.errors import UsageError
from pogo_cli.learners import check_learner as check_agent
from pogo_cli.learners import unread_by_designer
from pogo_cli.physics.command import CommandParams
from pogo_cli.physics.params import ModelParams
from pogo_cli.resources import cache_dir, config_dir
from pogo_cli.tasks import task_kind

#: Config groups and the directory they live in under conf/.
#: Config groups (conf/<group>/<option>.yaml). agent_task is an optional default of config.yaml (a
#: learner's settings for a task, where some exist), so Hydra would skip an option it does not find:
#: named on the command line, it is checked as every group is.
GROUPS = ("model", "command", "space", "reward", "agent", "launcher", "control", "task", "codesign", "agent_task")


def group_options(group: str) -> list[str]:
    """The preset names available for a config group."""
    return sorted(p.stem for p in (config_dir() / group).glob("*.yaml"))


def compose(overrides: Sequence[str] = ()) -> dict[str, Any]:
    """Compose conf/config.yaml with Hydra overrides; returns a plain resolved dict.

    A composition that succeeded is kept in pogo's cache (:func:`_cache_key`) and
    read back next time without importing Hydra (a third of a second). Errors
    are never cached: a bad override always reaches Hydra, and its message.
    """
    overrides = list(overrides)
    _check_groups(overrides)
    key = _cache_key(overrides)
    if key is not None:
        cached = _cache_read(key)
        if cached is not None:
            return cached
    cfg = _hydra_compose(overrides)
    if key is not None:
        _cache_write(key, cfg)
    return cfg


def _hydra_compose(overrides: list[str]) -> dict[str, Any]:
    # Hydra and OmegaConf (a third of a second) only on a cache miss: a cached config is read without them.
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.errors import HydraException, MissingConfigException, OverrideParseException
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    try:
        with initialize_config_dir(config_dir=str(config_dir()), version_base=None):
            cfg = hydra_compose(config_name="config", overrides=overrides)
        return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]
    except OverrideParseException as exc:
        raise UsageError(f"cannot parse override: {_parse_message(exc)}") from None
    except MissingConfigException as exc:
        raise UsageError(_one_line(str(exc))) from None
    except (HydraException, OmegaConfBaseException) as exc:
        raise UsageError(_hydra_message(exc, overrides)) from None
    except OSError as exc:  # Hydra looks overrides up as files
        raise UsageError(f"cannot compose the config from these overrides ({exc.strerror})") from None
    except (ValueError, TypeError) as exc:  # Hydra's own checks of override values
        raise UsageError(f"cannot compose the config from these overrides: {_one_line(str(exc))}") from None


# -- the composed-config cache ----------------------------------------------------
# What Hydra composes is a function of conf/'s files, the overrides and Hydra
# itself, so that is the key. Resolvers (${oc.env:...}, ${now:...}) read the
# environment or the clock: a config or an override with one is never cached,
# nor is an override of Hydra's own config (hydra.searchpath reads other files)
# or of a group by its path (a/b=c).
# The cache is an optimisation only: any failure to read or write it means Hydra.

#: Bumped when what a cache entry holds, or how compose() builds a config, changes.
CACHE_FORMAT = 1
#: Entries kept; past this the oldest half goes (an entry is a few kB).
CACHE_ENTRIES = 512
_RESOLVER = re.compile(r"\$\{[^}]*:")


def _cache_key(overrides: list[str]) -> str | None:
    """sha256 of everything the composition depends on; None: not cacheable (or no cache)."""
    try:
        if cache_dir() is None:
            return None
        if any(_uncacheable(item) for item in overrides):
            return None
        root = config_dir()
        files = []
        for path in sorted(root.rglob("*")):
            if path.is_file():
                data = path.read_bytes()
                if _RESOLVER.search(data.decode("utf-8", "replace")):
                    return None
                files.append([path.relative_to(root).as_posix(), hashlib.sha256(data).hexdigest()])
        identity = {"format": CACHE_FORMAT, "pogo": __version__, "conf": str(root), "files": files,
                    "hydra": _hydra_fingerprint(), "overrides": overrides}
        return identity_hash(identity)
    except Exception:  # the cache must never be why a command fails
        return None


def _uncacheable(item: str) -> bool:
    """An override whose composition may read more than conf/ and the overrides: a resolver, Hydra's
    own config, or a config group path (``a/b=c`` could point Hydra outside conf/)."""
    key = item.partition("=")[0].lstrip("+~")
    return bool(_RESOLVER.search(item)) or key.startswith("hydra") or "/" in key or "\\" in key


def _hydra_fingerprint() -> list:
    """Hydra's and OmegaConf's version files and the Hydra plugins installed, found without importing them."""
    found = []
    for name, version_file in (("hydra", "__init__.py"), ("omegaconf", "version.py")):
        spec = importlib.util.find_spec(name)
        if spec is None or not spec.submodule_search_locations:
            raise ImportError(name)
        location = list(spec.submodule_search_locations)[0]
        with open(os.path.join(location, version_file), "rb") as handle:
            found.append([location, handle.read().decode("utf-8", "replace")])
    plugins = importlib.util.find_spec("hydra_plugins")  # a namespace package: searchpath plugins
    if plugins is not None:
        for location in sorted(plugins.submodule_search_locations or ()):
            found.append([location, sorted(os.listdir(location))])
    return found


def _cache_path(key: str):
    return cache_dir() / "config" / f"{key}.json"


def _cache_read(key: str) -> dict[str, Any] | None:
    try:
        with open(_cache_path(key), encoding="utf-8") as handle:
            entry = json.load(handle)
        if entry.get("format") == CACHE_FORMAT and entry.get("key") == key and isinstance(entry.get("config"), dict):
            return entry["config"]
    except Exception:  # missing, unreadable, corrupt: compose with Hydra
        pass
    return None


def _same(a: Any, b: Any) -> bool:
    """Equal and of the same types all the way down (1 and 1.0 differ; NaN equals nothing)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, dict):
        return list(a) == list(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b


def _cache_write(key: str, cfg: dict[str, Any]) -> None:
    """Store a composed config, atomically, if JSON gives it back exactly; errors are ignored."""
    temp = None
    try:
        text = json.dumps({"format": CACHE_FORMAT, "key": key, "config": cfg}, allow_nan=False)
        if not _same(json.loads(text)["config"], cfg):
            return  # e.g. a non-string key: JSON would not give this config back
        path = _cache_path(key)
        path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
        _cache_prune(path.parent)
        fd, temp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".json")
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
        os.replace(temp, path)  # readers see the old entry or the whole new one
        temp = None
    except Exception:
        pass
    finally:
        if temp is not None:
            try:
                os.unlink(temp)
            except OSError:
                pass


def _cache_prune(folder) -> None:
    entries = [e for e in os.scandir(folder) if e.name.endswith(".json")]
    if len(entries) < CACHE_ENTRIES:
        return
    entries.sort(key=lambda e: e.stat().st_mtime_ns)
    for entry in entries[: len(entries) // 2]:
        try:
            os.unlink(entry.path)
        except OSError:
            pass


#: Longest override key pogo looks up: Hydra turns keys into file names, and
#: an over-long one would reach the file system as ENAMETOOLONG.
MAX_KEY_LENGTH = 200


def _printable(text: str) -> str:
    """``text`` with control characters escaped (\\n, \\x07): an error stays one line on the terminal."""
    return "".join(c if c.isprintable() else ascii(c)[1:-1] for c in text)


def _short(text: str, limit: int = 60) -> str:
    text = _printable(text)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def _check_groups(overrides: list[str]) -> None:
    # Hydra's own message for an unknown group option spans several lines; give ours first.
    for item in overrides:
        key = item.split("=", 1)[0].lstrip("+~")
        if len(key) > MAX_KEY_LENGTH or any(len(part) > 100 for part in re.split(r"[./@]", key)):
            raise UsageError(f"{_short(key)}: unknown config key (too long to be one)")
        match = re.fullmatch(r"([a-z_]+)=(glob|range|interval|choice)\(.*\)", item)
        if match:
            raise UsageError(f"{item}: a sweep; use -m/--multirun")
        group_key, _, option = item.lstrip("+~").partition("=")
        if group_key in GROUPS and "=" in item and not re.fullmatch(r"[A-Za-z0-9_.-]+(,[A-Za-z0-9_.-]+)*",
                                                                     option):
            raise UsageError(f"{_short(item)}: {group_key} takes an option name "
                             f"(valid: {', '.join(group_options(group_key))})")
        match = re.fullmatch(r"([a-z_]+)=([^,]*)", item)
        if match and match.group(1) in GROUPS:
            group, option = match.groups()
            options = group_options(group)
            if option not in options:
                raise UsageError(
                    f"{group}={_short(option)}: unknown {group} (valid: {', '.join(options)})"
                )


def _parse_message(exc: Exception) -> str:
    # Hydra echoes the override: a control character in it is shown escaped, never sent to the terminal.
    return _printable(_one_line(str(exc)).split(" See https://")[0])


def _one_line(text: str) -> str:
    return " ".join(text.split())


def default_choice(group: str) -> str | None:
    """The option conf/config.yaml's defaults list picks for a config group (None if none)."""
    # yaml (20 ms) only to read conf/config.yaml or print a config: a cached compose needs none.
    import yaml

    defaults = yaml.safe_load((config_dir() / "config.yaml").read_text()).get("defaults", [])
    for entry in defaults:
        if isinstance(entry, dict) and group in entry:
            return entry[group]
    return None


def chosen_option(group: str, overrides: Sequence[str]) -> str | None:
    """The option of ``group`` that these overrides compose: the last ``group=option``, else the default."""
    choice = default_choice(group)
    for item in overrides:
        key, sep, option = item.partition("=")
        if sep and key == group:
            choice = option
    return choice


def _hydra_message(exc: Exception, overrides: Sequence[str] = ()) -> str:
    text = _one_line(str(exc))
    match = re.search(r"Could not delete from config\. '([^']+)' does not exist", text)
    if match:
        key = match.group(1)
        group = key.split(".", 1)[0]
        where = f" with {group}={chosen_option(group, overrides)}" if group in GROUPS and "." in key else ""
        return f"{key}: not in the config{where}, nothing to delete"
    match = re.search(r"Could not delete from config\. The value of '([^']+)' is (.*) and not (.*)\.$", text)
    if match:
        key, value, given = match.groups()
        return (f"~{key}={_short(given)}: {key} is {_short(value)}, not {_short(given)}; "
                f"~{key} deletes it whatever its value")
    match = re.search(r"Could not delete '([^']+)'\. No match in the defaults list", text)
    if match:
        what = match.group(1)
        group = what.split("=", 1)[0]
        chosen = chosen_option(group, overrides) if group in GROUPS else None
        now = f" ({group} is {chosen})" if chosen else ""
        return f"~{what}: not in the defaults list{now}, nothing to delete"
    match = re.search(r"Could not override '([^']+)'", text)
    if match:
        key = match.group(1)
        name = key[len("control.model."):] if key.startswith("control.model.") else ""
        if name in ModelParams.__dataclass_fields__:
            # A model key the chosen control preset does not set: it can still be added.
            return (f"{key}: control={chosen_option('control', overrides)} does not set it; "
                    f"add it with +{key}=...")
        return f"{key}: unknown config key"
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
    """A composed mapping validated by the one schema (``schema.PogoConfig``), without the
    overrides' rules (:func:`load` applies them)."""
    # pydantic (0.3 s) only to validate: shell completion composes a config and never validates it.
    from pogo_cli.config import schema

    return schema.validate(cfg)


def physics_from_config(cfg: dict[str, Any]) -> tuple[ModelParams, CommandParams]:
    """The model parameters and jump command of a composed mapping, after validating all of it."""
    valid = validate(cfg)
    return ModelParams(**valid.model.model_dump()), CommandParams(**valid.command.model_dump())


def physics_preset(overrides: Sequence[str] = ()) -> tuple[ModelParams, CommandParams]:
    """The model and command that ``overrides`` select (the YAML presets are the only defaults):
    :func:`physics_from_config` of their composition."""
    return physics_from_config(compose(overrides))


def show(overrides: Sequence[str] = ()) -> str:
    """The resolved, validated config as YAML (every float exact, so it reads back as the same config)."""
    # yaml (20 ms) only to read conf/config.yaml or print a config: a cached compose needs none.
    import yaml

    class Dumper(yaml.SafeDumper):
        pass

    def exact_float(dumper, value: float):
        # PyYAML rounds to 15 digits, and YAML 1.1 reads 1e-05 (no dot) as a string.
        text = repr(value)
        if "e" in text and "." not in text:
            mantissa, exponent = text.split("e")
            text = f"{mantissa}.0e{exponent}"
        return dumper.represent_scalar("tag:yaml.org,2002:float", text)

    Dumper.add_representer(float, exact_float)
    valid = load(overrides)
    check_learner(valid)  # what `pogo run` refuses, show refuses too
    dumped = valid.model_dump(mode="json")
    dumped["name"] = valid.experiment_name
    # No identity holds control.model (its keys are in model with task=control); shown so that
    # the printed config reads back as this one, and says which keys the preset sets.
    dumped["control"]["model"] = dict(valid.control.model)
    # Show only what the task reads, as `pogo run` refuses an override of the rest
    # (refuse_unused): so the printed config reads back as this one.
    for section in task_kind(valid).unused:
        dumped.pop(section, None)
    return yaml.dump(dumped, Dumper=Dumper, sort_keys=False)


def completions(incomplete: str, args: Sequence[str] = ()) -> list[str]:
    """Shell completions for an override being typed: ``space=`` -> space=broad, space=narrow.

    Config keys are those of the config that the group choices among ``args``
    (the words already on the command line) compose: after ``agent=cmaes``,
    ``agent.po`` completes to CMA-ES's keys, not TD3's. Only whole
    ``group=option`` words naming an existing option count; anything else in
    ``args`` is ignored.
    """
    if "=" in incomplete:
        key, value = incomplete.split("=", 1)
        if key in GROUPS:
            return [f"{key}={o}" for o in group_options(key) if o.startswith(value)]
        return []
    keys = [f"{g}=" for g in GROUPS] + [f"{k}=" for k in _leaf_keys(compose(chosen_groups(args)))]
    return sorted(k for k in set(keys) if k.startswith(incomplete))


def chosen_groups(args: Sequence[str]) -> list[str]:
    """The ``group=option`` words of ``args`` that name an existing option, the last per group."""
    chosen: dict[str, str] = {}
    for word in args:
        group, sep, option = str(word).partition("=")
        if sep and group in GROUPS and option in group_options(group):
            chosen.pop(group, None)
            chosen[group] = option
    return [f"{group}={option}" for group, option in chosen.items()]


def _leaf_keys(node: Any, prefix: str = "") -> list[str]:
    if isinstance(node, dict):
        keys = []
        for key, value in node.items():
            keys += _leaf_keys(value, f"{prefix}{key}.")
        return keys
    return [prefix.rstrip(".")]


def load(overrides: Sequence[str] = (), *, replay: bool = False):
    """The validated config of these overrides (``schema.PogoConfig``), with the checks every
    command makes: the one object an entry point composes and passes down.

    ``replay`` (``pogo simulate --actions``): the model's own design is what a replayed trajectory
    simulates, so a design variable does not shadow the model's spring constant or damping ratio
    (physics.params.ROD_TARGETS) there.
    """
    composed = compose(overrides)
    cfg = validate(composed)
    if not replay:
        refuse_shadowed(overrides, cfg)
    refuse_unused(overrides, cfg)
    refuse_unread_by_designer(overrides, cfg)
    refuse_shadowed_by_control(overrides, cfg, composed, replay)
    return cfg


def refuse_unread_by_designer(overrides: Sequence[str], valid) -> None:
    """Refuse an override of a designer key that codesign=alternating's designer does not read: it
    would change the experiment's identity and nothing else (the preset's value is kept, so
    stored experiments keep their hashes)."""
    if getattr(valid.codesign, "designer", None) is None:  # the method has no designer
        return
    name = valid.codesign.designer.name
    unread = unread_by_designer(name)
    for item in overrides:
        key = item.partition("=")[0].lstrip("+~")
        parts = key.split(".")
        if "=" in item and len(parts) == 3 and parts[:2] == ["codesign", "designer"] and parts[2] in unread:
            raise UsageError(f"{key}: not read by codesign=alternating's designer ({name}: "
                             f"{unread[parts[2]]}); drop it")


def refuse_shadowed_by_control(overrides: Sequence[str], valid, composed: dict[str, Any],
                               replay: bool = False) -> None:
    """Refuse ``model.<key>=...`` where the control preset's ``control.model`` sets that key and the
    control task reads it (task=control, or a replay: ``pogo simulate --actions``).

    control.model wins over model there (docs/results/control.md, "Presets"), so the override would never
    be used; the message names the key to set instead. The preset's own value (``composed``, the
    config before control.model is merged, holds the override's) changes nothing, and is allowed.
    """
    if not task_kind(valid).controls and not replay:
        return
    preset = valid.control.model
    model = composed.get("model") if isinstance(composed.get("model"), dict) else {}
    for item in overrides:
        key, sep, _ = item.partition("=")
        key = key.lstrip("+")
        section, _, name = key.partition(".")
        given = model.get(name)
        same = isinstance(given, (int, float)) and not isinstance(given, bool) and given == preset.get(name)
        if sep and section == "model" and name in preset and not same:
            raise UsageError(f"{_short(key)}: control={valid.control.name} sets the control task's "
                             f"{name} (control.model.{name} = {preset[name]!r}), which wins over model.{name}; "
                             f"set control.model.{name}=... instead")


def refuse_unused(overrides: Sequence[str], valid) -> None:
    """Refuse an override of a config section the task never reads (its TaskKind's ``unused``):
    it would change the experiment's identity and nothing else."""
    unused = task_kind(valid).unused
    for item in overrides:
        key = item.partition("=")[0].lstrip("+~")
        section = key.partition(".")[0]
        if "=" in item and section in unused:
            raise UsageError(f"{_short(key)}: {unused[section]}; drop it")


def resolved(config_or_overrides):
    """A validated config as is; override strings loaded (:func:`load`). Library functions take
    either, so the CLI composes once at its entry and passes the config down."""
    # pydantic (0.3 s) only to validate: shell completion composes a config and never validates it.
    from pogo_cli.config.schema import PogoConfig

    if isinstance(config_or_overrides, PogoConfig):
        return config_or_overrides
    return load(config_or_overrides or [])


def load_problem(overrides: Sequence[str] = ()):
    """The design problem (``problem.DesignProblem``) of these overrides, or of a validated config
    (:func:`resolved`)."""
    # The design task (and its simulator) only when a problem is built: `pogo config show` and
    # completion import no task (pogo_cli.tasks names them rather than imports them for this).
    from pogo_cli.tasks.design.problem import DesignProblem

    return DesignProblem.from_config(resolved(overrides))


def refuse_shadowed(overrides: Sequence[str], valid) -> None:
    """Refuse an override of a model or command key that a design variable sets.

    Every design sets that key, so the value would never be used, yet it
    would be part of the config and so of the experiment's identity: the
    same experiment under another name (issue 14).
    """
    if not task_kind(valid).searches_space:  # one design: no space searched
        return
    targets = {variable.target: name for name, variable in valid.space.variables.items()}
    shadowed = [(item, item.partition("=")[0].lstrip("+")) for item in overrides
                if "=" in item and item.partition("=")[0].lstrip("+") in targets]
    if not shadowed:
        return
    # The same value as without the override (as `pogo config show` prints it
    # back) changes nothing, and is allowed.
    try:
        baseline = validate(compose([o for o in overrides if o not in {i for i, _ in shadowed}]))
    except UsageError:
        baseline = None
    for _, key in shadowed:
        section, _, field = key.partition(".")
        value = getattr(getattr(valid, section), field)
        if baseline is None or getattr(getattr(baseline, section), field) != value:
            name = targets[key]
            raise UsageError(f"{key}: set by the design variable space.{name} in every design, so this "
                             f"value would never be used; drop it, or drop the variable (~space.{name})")


def check_learner(cfg) -> None:
    """The validated config's learner constructed once (pogo_cli.learners.check_learner), and
    able to learn its reward's objectives."""
    cfg.check_learner_objectives()
    check_agent(cfg.agent)


def expand_multirun(overrides: Sequence[str], what: str = "experiments") -> list[list[str]]:
    """Hydra sweep overrides (``space=narrow,broad``) as their Cartesian product of plain overrides.

    ``what`` names one combination in the too-many message (``pogo optimum``'s are problems).
    """
    # Hydra's override parser (a third of a second) only for -m: a plain command line never needs it.
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    try:
        parsed = OverridesParser.create().parse_overrides(list(overrides))
    except HydraException as exc:
        raise UsageError(f"cannot parse override: {_parse_message(exc)}") from None
    from hydra.core.override_parser.types import Glob  # Hydra only for -m, as above

    choices = []
    for override, text in zip(parsed, overrides):
        if not override.is_sweep_override():
            choices.append([text])
            continue
        key = override.get_key_element()
        if isinstance(override.value(), Glob):
            # Hydra resolves glob() through its config loader; pogo's groups are
            # plain directories, so filter their option names the same way.
            group = override.key_or_group
            if group not in GROUPS or override.package:
                raise UsageError(f"{text}: glob() chooses options of a config group "
                                 f"({', '.join(GROUPS)}), and {key} is not one")
            values = override.value().filter(group_options(group))
            if not values:
                raise UsageError(f"{text}: matches no {group} (valid: {', '.join(group_options(group))})")
            choices.append([f"{key}={value}" for value in values])
        elif override.is_discrete_sweep():
            values = list(override.sweep_string_iterator())
            if not values:
                raise UsageError(f"{text}: the sweep is empty")
            choices.append([f"{key}={value}" for value in values])
        else:
            raise UsageError(f"{text}: only comma lists, range() and glob() can be swept "
                             "(e.g. space=narrow,broad)")
    combos = [list(combo) for combo in itertools.product(*choices)]
    if len(combos) > MAX_MULTIRUN:
        raise UsageError(f"-m: {len(combos)} {what}, at most {MAX_MULTIRUN} in one command")
    return combos


#: Most experiments one `pogo run -m` may expand to.
MAX_MULTIRUN = 1000


def validate_combinations(command: str, overrides: Sequence[str], override_sets: Sequence[Sequence[str]],
                          build):
    """``build(combination)`` for each combination of ``pogo COMMAND -m OVERRIDES``, in order.

    A multirun gives every key to every combination, so a key that only some options of a
    swept group have (``-m codesign=nested,as-action codesign.inner_steps=500``: as-action has
    no inner_steps) cannot be given there. Its error says so and names the commands that do it:
    one per option, each with only its own keys.
    """
    built = []
    for combination in override_sets:
        try:
            built.append(build(list(combination)))
        except UsageError as exc:
            hint = _per_option_commands(command, overrides, override_sets, combination, str(exc))
            if hint is None:
                raise
            raise UsageError(hint) from None
    return built


def _per_option_commands(command, overrides, override_sets, combination, message: str) -> str | None:
    found = re.match(r"([A-Za-z_][\w.]*): unknown config key$", message)
    group = found.group(1).split(".")[0] if found else None
    if group not in GROUPS:
        return None
    options = list(dict.fromkeys(item.split("=", 1)[1] for combo in override_sets for item in combo
                                 if item.startswith(f"{group}=")))
    chosen = next((item.split("=", 1)[1] for item in combination if item.startswith(f"{group}=")), None)
    if len(options) < 2 or chosen is None:
        return None  # the group is not swept: the key is simply unknown

    def of_group(item: str) -> bool:
        name = item.lstrip("+~").split("=", 1)[0]
        return name == group or name.startswith(f"{group}.")

    keyed = [item for item in overrides if not item.startswith(("+", "~")) and item.split("=", 1)[0]
             .startswith(f"{group}.")]
    others = [item for item in overrides if not of_group(item)]
    base = [item for item in combination if not of_group(item)]
    multi = len(override_sets) > len(options)  # other groups are swept too: keep -m for them
    commands, owners = [], 0
    for option in options:
        section = compose([*base, f"{group}={option}"]).get(group)
        own = [item for item in keyed if _has_key(section, item.split("=", 1)[0].split(".")[1:])]
        owners += any(item.split("=", 1)[0] == found.group(1) for item in own)
        commands.append(shlex.join(["pogo", command, *(["-m"] if multi else []), *others,
                                    f"{group}={option}", *own]))
    if not owners:
        return None  # no option has the key: it is simply unknown
    return (f"{found.group(1)}: not a key of {group}={chosen}, and a multirun gives every key to every "
            f"combination; run one command per {group}, each with its own keys: " + "; ".join(commands))


def _has_key(section, path: Sequence[str]) -> bool:
    for part in path:
        if not isinstance(section, dict) or part not in section:
            return False
        section = section[part]
    return True
