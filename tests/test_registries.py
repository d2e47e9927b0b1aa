"""Tasks and co-design methods are registered once: outside their registries no module compares a
task's or a method's name with a string (issue 26). Everything else asks the registry entry."""

from __future__ import annotations

import re
from pathlib import Path

from pogo_cli.codesign import METHOD_NAMES
from pogo_cli.tasks import TASKS, task_kind

PACKAGE = Path(__file__).resolve().parent.parent / "pogo_cli"
#: The registries themselves, where the names are defined.
REGISTRIES = {"tasks/__init__.py", "codesign/__init__.py"}
NAMES = sorted({*TASKS, "none", *METHOD_NAMES})
_QUOTED = "|".join(re.escape(name) for name in NAMES)
#: `x == "control"`, `"none" != x`, `x in ("design", ...)`, `"design" in x`, `.get("task") == ...`
COMPARISON = re.compile(rf"""(==|!=)\s*["']({_QUOTED})["']|["']({_QUOTED})["']\s*(==|!=|in\b|not\s+in\b)"""
                        rf"""|\bin\s*[(\[{{]\s*["']({_QUOTED})["']""")


#: The same words meaning something else, and why.
OTHER_MEANING = (
    'settings.restart_strategy == "none"',  # CMA-ES's restart strategy, not a co-design method
    'parts[0] == "codesign"',  # the codesign config section of an override's key
    'pruner == "none"',  # `pogo tune --pruner none`: Optuna's pruner choice, not a co-design method
)


def _offenders() -> list[str]:
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        relative = path.relative_to(PACKAGE).as_posix()
        if relative in REGISTRIES:
            continue
        for number, line in enumerate(path.read_text().splitlines(), 1):
            code = line.split("#", 1)[0]
            if COMPARISON.search(code) and not any(other in code for other in OTHER_MEANING):
                found.append(f"{relative}:{number}: {line.strip()}")
    return found


def test_no_task_or_method_name_is_compared_outside_the_registries():
    assert _offenders() == []


def test_the_check_finds_a_comparison(tmp_path):
    # The pattern itself: each form a comparison can take is caught; a name in a message is not.
    for caught in ('if cfg.task == "control":', 'if "none" != name:', 'x in ("design", "control")',
                   'if "codesign" in kinds:', 'config.get("codesign", {}).get("name", "none") != "none"'):
        assert COMPARISON.search(caught), caught
    for allowed in ('raise UsageError("add task=control")', 'TASKS["control"]', 'f"codesign={method}"'):
        assert not COMPARISON.search(allowed), allowed


def test_every_config_names_one_registered_task():
    assert task_kind({}).name == "design"  # a stored config of a release before 0.7
    assert task_kind({"task": "control", "codesign": {"name": "none"}}).name == "control"
    assert task_kind({"task": "control", "codesign": {"name": "nested"}}).name == "codesign"
    assert [kind.name for kind in TASKS.values()] == list(TASKS)


def test_one_reward_vocabulary_names_each_reward_once():
    from pogo_cli.core.rewards import CONTROL_ALIASES, CONTROL_REWARDS, PER_STEP, VOCABULARY
    from pogo_cli.physics import rollout

    # The kernel's codes are the vocabulary's control rewards, in order.
    assert rollout.REWARDS == CONTROL_REWARDS
    assert all("control.reward" in VOCABULARY[name].keys for name in CONTROL_REWARDS)
    # `height` means the max height; the control task's per-period height has its own name.
    assert VOCABULARY["height"].keys == ("reward",) and VOCABULARY["step_height"].timing == PER_STEP
    assert CONTROL_ALIASES == {"height": "step_height"}


def test_the_old_per_step_name_is_an_alias_with_the_same_identity():
    from pogo_cli.experiments.spec import build_run_spec

    old = build_run_spec(["task=control", "control.reward=height"])
    new = build_run_spec(["task=control", "control.reward=step_height"])
    assert old.config == new.config and old.config["control"]["reward"] == "step_height"
    assert old.config_hash == new.config_hash and old.name == new.name == "control-pogo-height-td3"
    assert old.task.config_hash == new.task.config_hash
    # The identity keeps the spelling every stored experiment was hashed with.
    assert new.identity["control"]["reward"] == "height"


def test_one_identity_hash():
    """Experiments, ground truths and sweeps are hashed by core.identity alone (the config cache's
    file digests are contents, not identities)."""
    users = sorted(path.relative_to(PACKAGE).as_posix() for path in PACKAGE.rglob("*.py")
                   if "hashlib" in path.read_text())
    assert users == ["config/loader.py", "core/identity.py"]
    loader = (PACKAGE / "config" / "loader.py").read_text()
    assert loader.count("hashlib.sha256(") == 1 and "hashlib.sha256(data)" in loader
