"""The one config schema: YAML-only defaults, strict types; `pogo config show`; shell completion."""

import os
import subprocess
import sys

import pytest
import yaml

from pogo_cli.config import schema
from pogo_cli.config.loader import GROUPS, compose, group_options, validate
from pogo_cli.experiments.spec import build_run_spec
from pogo_cli.resources import config_dir

from clihelp import assert_usage_error, run_cli


def _sections(model):
    yield model
    for field in model.model_fields.values():
        for candidate in getattr(field.annotation, "__args__", ()) + (field.annotation,):
            if isinstance(candidate, type) and issubclass(candidate, schema._Section):
                yield from _sections(candidate)


def test_python_holds_no_defaults_the_yaml_is_the_only_source():
    seen = set()
    for section in [schema.PogoConfig, schema.HeightReward, schema.TargetReward]:
        for model in _sections(section):
            if model in seen:
                continue
            seen.add(model)
            for name, field in model.model_fields.items():
                assert field.is_required(), f"{model.__name__}.{name} has a default in Python"
    assert len(seen) >= 9


@pytest.mark.parametrize("group", GROUPS)
def test_every_preset_validates(group):
    # launcher=dask needs the user's scheduler address; every other preset is complete.
    needs = {("launcher", "dask"): ["launcher.address=tcp://127.0.0.1:8786"],
             # Controllers only learn the control task.
             ("agent", "sac"): ["task=control"], ("agent", "ppo"): ["task=control"],
             # Concurrent design learns a controller too.
             **{("codesign", m): ["task=control"] for m in ("alternating", "distribution", "nested", "as-action")}}
    for option in group_options(group):
        validate(compose([f"{group}={option}", *needs.get((group, option), _agent_task_needs(group, option))]))


def _agent_task_needs(group: str, option: str) -> list[str]:
    """What a conf/agent_task preset is for: the command its header names (one `pogo tune`
    wrote), else its <agent>-<task> name's learner and task."""
    if group != "agent_task":
        return []
    text = (config_dir() / "agent_task" / f"{option}.yaml").read_text()
    for line in text.splitlines():
        if line.startswith("# Name it as: pogo run "):
            return [item for item in line.removeprefix("# Name it as: pogo run ").split()
                    if not item.startswith("agent_task=")]
    agent, _, task = option.partition("-")
    return [f"agent={agent}", f"task={task}"]


def test_a_learner_of_the_other_task_is_refused_in_one_line():
    with pytest.raises(Exception, match="^agent: sac trains a controller \\(task=control\\); task=design takes "
                                        "agent=td3, random"):
        validate(compose(["agent=sac"]))
    with pytest.raises(Exception, match="^agent: cmaes searches designs \\(task=design\\); task=control takes "
                                        "agent=td3, sac, ppo$"):
        validate(compose(["task=control", "agent=cmaes"]))


def test_the_dask_preset_asks_for_its_address():
    with pytest.raises(Exception, match="^launcher.address: required with launcher=dask"):
        validate(compose(["launcher=dask"]))


def test_a_key_missing_from_the_yaml_is_named():
    with pytest.raises(Exception, match="^agent.tau: missing"):
        validate(compose(["~agent.tau"]))


def test_strings_are_not_numbers_anywhere(capsys, tmp_path):
    for override in ("model.rod_mass='0.175'", "command.pause='0.1'", "space.zeta.high='0.02'",
                     "agent.learning_rate='1e-3'", "episodes='5'"):
        key = override.split("=")[0]
        assert_usage_error(capsys, "run", override, "--db", str(tmp_path / "x.db"),
                           contains=f"{key}: expected a")


def test_config_show_prints_the_resolved_validated_config(capsys):
    code, out, err = run_cli(capsys, "config", "show", "space=broad", "reward=target", "episodes=3.0")
    assert (code, err) == (0, "")
    shown = yaml.safe_load(out)
    assert out.startswith("name: broad-target-td3\nseeds:\n  count: 100\n  base: 70504\nepisodes: 3\n")
    assert shown["space"] == {
        "name": "broad",
        "spring_k": {"target": "model.spring_k", "low": 576.0, "high": 10944.0, "unit": "N/m"},
        "zeta": {"target": "model.zeta", "low": 0.0075, "high": 0.1425, "unit": "-"}}
    assert shown["reward"] == {"name": "target", "target_height": 0.1}
    assert shown["agent"]["net_arch"] == [400, 300] and shown["agent"]["train_freq"] == [1, "episode"]


def _overrides(node, prefix=""):
    for key, value in node.items():
        if isinstance(value, dict):
            yield from _overrides(value, f"{prefix}{key}.")
        elif isinstance(value, list):
            yield f"{prefix}{key}=[{','.join(str(v) for v in value)}]"
        else:
            yield f"{prefix}{key}={'null' if value is None else value}"


def test_config_show_reads_back_as_the_same_experiment(capsys):
    args = ["space=broad", "model=paper_table", "model.sample_interval=1e-5", "command.pause=0.1"]
    _, out, _ = run_cli(capsys, "config", "show", *args)
    shown = yaml.safe_load(out)
    assert build_run_spec(list(_overrides(shown))).config_hash == build_run_spec(args).config_hash


def test_config_show_refuses_bad_overrides(capsys):
    assert_usage_error(capsys, "config", "show", "agent.tau=2", contains="agent.tau: must be <= 1.0, got 2")


def _complete(words: str, cword: int) -> list[str]:
    env = dict(os.environ, _POGO_COMPLETE="complete_bash", COMP_WORDS=words, COMP_CWORD=str(cword))
    done = subprocess.run([sys.executable, "-m", "pogo_cli.cli.main"], env=env, capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0 and done.stderr == "", done.stderr
    return done.stdout.split()


def test_shell_completion_of_commands_options_and_config_groups():
    assert _complete("pogo r", 1) == ["run", "report"]
    assert _complete("pogo run --m", 2) == ["--multirun"]
    assert _complete("pogo run space=", 2) == ["space=broad", "space=codesign", "space=crawlab", "space=narrow",
                                               "space=spring"]
    assert _complete("pogo run agent_task=", 2) == [f"agent_task={name}" for name in group_options("agent_task")]
    assert _complete("pogo simulate model=p", 2) == ["model=paper_table"]
    assert _complete("pogo run agent.learning_", 2) == ["agent.learning_rate=", "agent.learning_starts="]
    assert _complete("pogo run seeds.", 2) == ["seeds.base=", "seeds.count="]
    assert _complete("pogo db ", 2) == ["upgrade", "copy", "current"]


def test_completion_can_be_installed(capsys):
    code, out, _ = run_cli(capsys, "--help")
    assert code == 0 and "--install-completion" in out and "--show-completion" in out


CONFIGURATION = __import__("pathlib").Path(__file__).resolve().parent.parent / "docs" / "configuration.md"


def _field(dotted):
    import annotated_types as at

    models = {"model": schema.ModelConfig, "command": schema.CommandConfig, "reward": schema.TargetReward,
              "agent": schema.TD3Config, "seeds": schema.SeedsConfig,
              }
    prefix, _, name = dotted.rpartition(".")
    field = (models[prefix] if prefix else schema.PogoConfig).model_fields[name]
    low = high = None
    for item in field.metadata:
        if isinstance(item, at.Ge):
            low = ("[", item.ge)
        if isinstance(item, at.Gt):
            low = ("(", item.gt)
        if isinstance(item, at.Le):
            high = item.le
    return low, high


def test_the_docs_range_table_is_the_schema():
    import re

    section = CONFIGURATION.read_text().split("## Accepted ranges")[1].split("**At the edges.**")[0]
    checked = 0
    for line in section.splitlines():
        match = re.match(r"^\| (.+?) \| ([\[(])([^,]+), ([^\]]+)\]", line)
        if not match:
            continue
        keys = re.findall(r"`([^`]+)`", match.group(1))
        first = keys[0]
        for key in keys:
            if key.startswith("--") or " " in key or "/" in key:
                continue
            if "." not in key and key not in schema.PogoConfig.model_fields:
                continue  # a CSV column: the same range as the key before it
            dotted = first.rpartition(".")[0] + key if key.startswith(".") else key
            low, high = _field(dotted)
            assert high == float(match.group(4)), dotted
            if match.group(3) != "episodes":
                assert low == (match.group(2), float(match.group(3))), dotted
            checked += 1
    assert checked >= 24
