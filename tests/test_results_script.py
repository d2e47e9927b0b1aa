"""scripts/results-budget (`make results-budget`): the commands of docs/results/budget.md.

The script trains for hours, so here it runs with a pogo that only records its arguments, and
every command it would run is then checked before any work: a run's overrides build its
experiment (``build_run_spec``: the config validated, the task and learner made, the budget's
rules checked), a tuning's and a ground truth's compose and validate (`pogo config show`), and
each preset it names is in conf/.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

from pogo_cli.experiments.spec import build_run_spec

from clihelp import run_cli

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "results-budget"
FLAGS_WITH_VALUE = {"--db", "--trials", "--seeds", "--preset", "--table"}


def _recorded(tmp_path) -> list[list[str]]:
    log = tmp_path / "calls"
    stub = tmp_path / "pogo"
    stub.write_text(f'#!/bin/sh\nprintf "%s\\037" "$@" >> "{log}"\nprintf "\\n" >> "{log}"\n')
    stub.chmod(0o755)
    env = {**os.environ, "POGO": str(stub), "DB": str(tmp_path / "budget.db"), "TUNE_DB": str(tmp_path / "tune.db")}
    # From another directory: the script finds the repository itself.
    done = subprocess.run(["sh", str(SCRIPT)], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr
    return [line.rstrip("\x1f").split("\x1f") for line in log.read_text().splitlines()]


def _overrides(args: list[str]) -> list[str]:
    out, skip = [], False
    for arg in args:
        if skip:
            skip = False
        elif arg in FLAGS_WITH_VALUE:
            skip = True
        elif not arg.startswith("--"):
            out.append(arg)
    return out


def test_every_command_of_the_results_script_validates(tmp_path, capsys):
    calls = _recorded(tmp_path)
    commands = [c[0] for c in calls]
    # The ground truths first, the tuning before the runs that name its preset, the reports last.
    assert commands[:3] == ["optimum", "optimum", "tune"] and commands[-2:] == ["report", "report"]
    assert commands.count("run") == 4 + 20 + 2 + 12 + 3 + 2 and commands.count("tune") == 2
    for call in calls:
        assert "--db" in call and call[call.index("--db") + 1].startswith(str(tmp_path)), call
        if call[0] == "run":
            build_run_spec(_overrides(call[1:]))
        elif call[0] in ("tune", "optimum"):
            code, out, err = run_cli(capsys, "config", "show", *_overrides(call[1:]))
            assert code == 0 and err == "", (call, err)
    presets = {arg.split("=", 1)[1] for call in calls for arg in call if arg.startswith("agent_task=")}
    assert presets == {"ppo-as-action-tuned", "ppo-control-tuned"}
    for name in presets:
        assert (ROOT / "conf" / "agent_task" / f"{name}.yaml").is_file(), name


def test_a_failed_command_is_named_and_the_script_goes_on_and_fails(tmp_path):
    stub = tmp_path / "pogo"
    stub.write_text('#!/bin/sh\n[ "$1" = optimum ] && exit 1\nexit 0\n')
    stub.chmod(0o755)
    env = {**os.environ, "POGO": str(stub), "DB": str(tmp_path / "b.db"), "TUNE_DB": str(tmp_path / "t.db")}
    done = subprocess.run(["sh", str(SCRIPT)], cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 1
    assert done.stdout.count("!! failed (exit 1): pogo optimum") == 11, done.stdout
    assert done.stdout.count("== run ") == 43, done.stdout
