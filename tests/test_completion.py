"""Shell completion of overrides composes the config of the group choices already typed (issue 14)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from pogo_cli.config.loader import chosen_groups, completions

CODESIGN_ST = ["space.stroke_down.high=", "space.stroke_down.low=", "space.stroke_down.target=",
               "space.stroke_down.unit=", "space.stroke_up.high=", "space.stroke_up.low=",
               "space.stroke_up.target=", "space.stroke_up.unit="]


def test_keys_follow_the_chosen_groups():
    assert completions("agent.po") == ["agent.policy_delay="]  # TD3, the default
    assert completions("agent.po", ["agent=cmaes"]) == ["agent.popsize="]
    assert completions("space.st") == []  # narrow has no strokes
    assert completions("space.st", ["space=codesign"]) == CODESIGN_ST
    assert completions("reward.t", ["reward=target"]) == ["reward.target_height="]
    assert completions("reward.t", ["reward=height"]) == []


def test_only_whole_choices_of_existing_options_count():
    ignored = ["agent=nope", "agent=cmaes,tpe", "agent=", "~agent=cmaes", "+agent=cmaes", "agent",
               "agent.popsize=3", "space=glob(*)", "--db", "x.db", "model.gravity=oops"]
    assert chosen_groups(ignored) == []
    assert completions("agent.po", ignored) == ["agent.policy_delay="]
    # The last choice of a group wins, as in Hydra.
    assert chosen_groups(["agent=cmaes", "space=codesign", "agent=td3"]) == ["space=codesign", "agent=td3"]
    assert completions("agent.po", ["agent=cmaes", "agent=td3"]) == ["agent.policy_delay="]


def test_completion_callback_never_raises(monkeypatch):
    from pogo_cli.cli import main as cli
    from pogo_cli.config import loader as config

    class Ctx:
        params = {"overrides": ["agent=cmaes"]}

    assert cli._complete_overrides(Ctx(), "agent.po") == ["agent.popsize="]
    assert cli._complete_overrides(None, "agent.po") == ["agent.policy_delay="]

    def broken(*_args):
        raise RuntimeError("conf/ is unreadable")

    monkeypatch.setattr(config, "compose", broken)
    assert cli._complete_overrides(Ctx(), "agent.po") == []


def _complete(words: str, cword: int) -> list[str]:
    env = dict(os.environ, _POGO_COMPLETE="complete_bash", COMP_WORDS=words, COMP_CWORD=str(cword))
    done = subprocess.run([sys.executable, "-m", "pogo_cli.cli.main"], env=env, capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0 and done.stderr == "", done.stderr
    return done.stdout.split()


@pytest.mark.parametrize("words,cword,expected", [
    ("pogo run agent=cmaes agent.po", 3, ["agent.popsize="]),
    ("pogo run --db x.db -q agent=cmaes agent.po", 6, ["agent.popsize="]),
    ("pogo optimum -m space=codesign space.st", 4, CODESIGN_ST),
    ("pogo report --table learners space=codesign space.pa", 5,
     ["space.pause.high=", "space.pause.low=", "space.pause.target=", "space.pause.unit="]),
    ("pogo run agent=nope agent.po", 3, ["agent.policy_delay="]),
])
def test_shell_completion_uses_the_groups_on_the_command_line(words, cword, expected):
    assert _complete(words, cword) == expected
