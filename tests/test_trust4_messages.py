"""Messages (issue 25, item 10): each says what is wrong in pogo's words and names the key, row
or argument; a Ctrl-C as a command finishes is one line; a multirun names the commands that
give each option its own keys."""

from __future__ import annotations

import json
import os
import shlex
import signal
import subprocess
import sys
import time

import pytest
import yaml
from pydantic import BaseModel, ValidationError, model_validator

from pogo_cli.config import loader as config
from pogo_cli.config.schema import format_error
from pogo_cli.experiments.spec import build_run_spec
from pogo_cli.tasks.control.task import ControlTask

from clihelp import assert_usage_error, run_cli

# -- validators' errors: dotted, without pydantic's words --------------------------------------

@pytest.mark.parametrize("overrides, line", [
    (("task=control", "control.actuator_start=-0.01"),
     "control.actuator_start: -0.01 m is outside the travel [-0.008, 0] m (control.travel)"),
    (("task=control", "control.travel=0.004", "control.actuator_start=-0.005"),
     "control.actuator_start: -0.005 m is outside the travel [-0.004, 0] m (control.travel)"),
    (("model.sample_interval=0.0007",),
     "model.sample_interval: must divide model.duration into whole samples, got 1.0 / 0.0007"),
    (("space.spring_k.low=20000",), "space.spring_k: low (20000.0) is greater than high (11520.0)"),
    (("task=control", "codesign=distribution", "codesign.min_std=9"),
     "codesign.min_std: must be <= init_std (0.5), got 9.0"),
    (("launcher=dask",), "launcher.address: required with launcher=dask, e.g. launcher.address=tcp://HOST:8786"),
])
def test_a_cross_field_rule_names_its_dotted_key_in_pogos_words(capsys, overrides, line):
    err = assert_usage_error(capsys, "config", "show", *overrides)
    assert err == f"pogo: error: {line}\n"
    assert "Value error" not in err and "Assertion failed" not in err


class _Inner(BaseModel):
    start: float
    travel: float

    @model_validator(mode="after")
    def _rule(self):
        if self.start < -self.travel:
            raise ValueError(f"start {self.start!r} m is below the travel")
        if self.travel > 1:
            raise ValueError("the travel is longer than the rod")
        assert self.start <= 0, "start must be at or below the top"
        return self


class _Outer(BaseModel):
    control: _Inner


@pytest.mark.parametrize("section, line", [
    ({"start": -2.0, "travel": 1.0}, "control.start: -2.0 m is below the travel"),
    ({"start": 0.0, "travel": 3.0}, "control: the travel is longer than the rod"),
    ({"start": 0.5, "travel": 1.0}, "control.start: must be at or below the top"),
])
def test_a_plain_value_error_or_assert_in_a_validator_is_reworded_too(section, line):
    """Any validator's ValueError or assert (not only pogo's own error types) loses pydantic's
    prefix, and names the key its message starts with."""
    config_ = {"control": section}
    with pytest.raises(ValidationError) as info:
        _Outer.model_validate(config_)
    assert format_error(info.value, config_) == line


# -- the actions CSV ---------------------------------------------------------------------------

def _crawlab_commands(n: int) -> list[float]:
    return [10.0 if (k // 20) % 2 else -10.0 for k in range(n)]


def test_fewer_commands_are_whole_only_when_the_landings_end_the_episode(capsys, tmp_path):
    task = ControlTask.from_config(config.load(["task=control", "control=crawlab"]))
    ended = len(task.rollout(_crawlab_commands(task.steps)).commands)  # the landings end it here
    assert 1 < ended < task.steps
    path = tmp_path / "short.csv"
    path.write_text("accel\n" + "".join(f"{u!r}\n" for u in _crawlab_commands(ended)))
    code, out, err = run_cli(capsys, "simulate", "--actions", str(path), "control=crawlab", "--format", "json")
    assert (code, err) == (0, "")
    assert json.loads(out)["max_height"] == task.rollout(_crawlab_commands(ended)).outcomes["max_height"]
    path.write_text("accel\n" + "".join(f"{u!r}\n" for u in _crawlab_commands(ended - 1)))
    err = assert_usage_error(capsys, "simulate", "--actions", str(path), "control=crawlab")
    assert err == (f"pogo: error: {path}: {ended - 1} commands, but control.horizon 4.0 s / control.dt 0.01 s is "
                   "400 periods: the horizon needs 400 commands, one per period (fewer only if "
                   "control.landings 2 ends the episode before they run out)\n")


# -- pogo sql, pogo db copy --------------------------------------------------------------------

@pytest.mark.parametrize("query", ["", "   ", "   ;  ", ";", ";;\n;", " -- nothing\n;", "/* x */ ;"])
def test_a_query_with_no_statement_is_an_empty_query(capsys, tmp_path, query):
    err = assert_usage_error(capsys, "sql", query, "--db", str(tmp_path / "none.db"))
    assert err == "pogo: error: empty query\n"


@pytest.mark.parametrize("args, line", [
    (("SRC", "sqlite://"), "DST sqlite://: an in-memory database would lose every result when pogo exits; "
                          "give a file path"),
    (("SRC", ""), "DST: empty database path"),
    (("foo://x", "SRC"), "SRC: unknown database URL scheme 'foo' (use a file path, sqlite:///PATH or an "
                         "SQLAlchemy URL)"),
    (("MISSING", "DST"), "SRC MISSING: no pogo database there to copy"),
])
def test_db_copy_names_its_arguments_not_db(capsys, tmp_path, args, line):
    from pogo_cli.store import Store

    source = tmp_path / "src.db"
    Store.open(str(source)).close()
    names = {"SRC": str(source), "DST": str(tmp_path / "dst.db"), "MISSING": str(tmp_path / "missing.db")}
    argv = [names.get(a, a) for a in args]
    err = assert_usage_error(capsys, "db", "copy", *argv)
    assert err == f"pogo: error: {line.replace('MISSING', names['MISSING'])}\n"
    assert not (tmp_path / "dst.db").exists()


# -- pogo config show --------------------------------------------------------------------------

def _overrides(node, prefix=""):
    for key, value in node.items():
        if isinstance(value, dict):
            yield from _overrides(value, f"{prefix}{key}.")
        elif isinstance(value, list):
            yield f"{prefix}{key}=[{','.join(str(v) for v in value)}]"
        else:
            yield f"{prefix}{key}={'null' if value is None else value}"


@pytest.mark.parametrize("args, absent", [
    (["task=control", "codesign=nested"], {"episodes", "reward", "env"}),
    (["task=control", "codesign=as-action"], {"episodes", "reward", "env"}),
    (["task=control"], {"space", "reward", "env"}),
])
def test_config_show_of_the_control_task_shows_what_it_reads_and_reads_back(capsys, args, absent):
    code, out, err = run_cli(capsys, "config", "show", *args)
    assert (code, err) == (0, "")
    shown = yaml.safe_load(out)
    assert not absent & set(shown)
    assert ("space" in shown) == ("codesign=nested" in args or "codesign=as-action" in args)
    # Read back after the group choices (codesign.name alone does not choose the group).
    assert build_run_spec([*args, *_overrides(shown)]).config_hash == build_run_spec(args).config_hash


# -- a multirun across a group's options -------------------------------------------------------

def test_a_key_only_some_swept_options_have_names_one_command_per_option(capsys, tmp_path):
    db = tmp_path / "never.db"
    err = assert_usage_error(capsys, "run", "-m", "task=control", "codesign=nested,as-action",
                             "codesign.inner_steps=2000", "seeds.count=1", "--db", str(db))
    commands = ["pogo run task=control seeds.count=1 codesign=nested codesign.inner_steps=2000",
                "pogo run task=control seeds.count=1 codesign=as-action"]
    assert err == ("pogo: error: codesign.inner_steps: not a key of codesign=as-action, and a multirun gives "
                   "every key to every combination; run one command per codesign, each with its own keys: "
                   + "; ".join(commands) + "\n")
    assert not db.exists()
    # Each command it names is valid, and they are the experiments the multirun meant.
    specs = [build_run_spec(shlex.split(c)[2:]) for c in commands]
    assert [s.config["codesign"]["name"] for s in specs] == ["nested", "as-action"]
    assert specs[0].config["codesign"]["inner_steps"] == 2000


def test_other_swept_groups_and_shared_keys_stay_in_each_command(capsys):
    err = assert_usage_error(capsys, "optimum", "-m", "agent=td3,random", "space=narrow,broad", "agent.tau=0.01",
                             "episodes=5")
    commands = ["pogo optimum -m space=narrow,broad episodes=5 agent=td3 agent.tau=0.01",
                "pogo optimum -m space=narrow,broad episodes=5 agent=random"]
    assert err.endswith("run one command per agent, each with its own keys: " + "; ".join(commands) + "\n")
    for command in commands:
        for combination in config.expand_multirun(shlex.split(command)[3:]):
            config.load(combination)  # valid


def test_a_key_no_option_has_is_still_simply_unknown(capsys):
    err = assert_usage_error(capsys, "run", "-m", "task=control", "codesign=nested,as-action", "codesign.nope=1")
    assert err == "pogo: error: codesign.nope: unknown config key\n"


# -- Ctrl-C as a command finishes ----------------------------------------------------------------

ENTRY = [sys.executable, "-m", "pogo_cli.entry"]
SIGTERM_BIT = 1 << (signal.SIGTERM - 1)


def _handler_in_place(pid: int) -> bool:
    with open(f"/proc/{pid}/status") as handle:
        caught = next((int(line.split()[1], 16) for line in handle if line.startswith("SigCgt:")), 0)
    return bool(caught & SIGTERM_BIT)


def _upgrade(db):
    proc = subprocess.Popen([*ENTRY, "db", "upgrade", "--db", str(db)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    started = time.monotonic()
    while not _handler_in_place(proc.pid):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - started < 60
        time.sleep(0.001)
    return proc


def test_ctrl_c_at_any_moment_of_a_first_db_upgrade_is_one_line(tmp_path):
    # Timed against this machine: a first upgrade from its handler's installation to its exit.
    first = _upgrade(tmp_path / "timing.db")
    start = time.monotonic()
    first.communicate(timeout=120)
    total = time.monotonic() - start
    outcomes = []
    for i, fraction in enumerate((0.2, 0.5, 0.8, 0.9, 0.95, 1.0, 1.05)):
        proc = _upgrade(tmp_path / f"u{i}.db")
        time.sleep(total * fraction)
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=60)
        outcomes.append(proc.returncode)
        assert "Traceback" not in err and "Exception" not in err, err
        if proc.returncode == 0:  # done before the signal came
            assert (out, err) == (f"upgraded empty database -> {config_head()} (head)\n", ""), (fraction, out, err)
        else:
            # Never killed without a word (-2, what a shell shows as 130).
            assert proc.returncode == 130, (fraction, proc.returncode, out, err)
            assert err.startswith("pogo: interrupted (SIGINT)") and err.count("\n") == 1, (fraction, err)
    assert 130 in outcomes


def config_head() -> str:
    from pogo_cli.store.migrate import head_revision

    return head_revision()
