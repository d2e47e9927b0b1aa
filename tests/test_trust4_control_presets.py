"""Issue 25, section 3: a control preset's physics is the control task's only.

``control.model`` (conf/control/*.yaml) holds the model keys a preset sets; only the control task
(and co-design) applies them over ``model``. Every design command gives the same result and the
same identity whatever ``control=`` says, and the control experiments 0.8.0 made with
``control=crawlab`` keep their hashes.
"""

import sqlite3

import pytest

from pogo_cli.cli.simulate import evaluate_actions
from pogo_cli.config import stored_configs
from pogo_cli.config.loader import group_options, load, show
from pogo_cli.experiments.spec import build_run_spec
from pogo_cli.experiments.sweep import sweep_spec
from pogo_cli.tasks.control.task import ControlTask

from clihelp import assert_usage_error, run_cli

PRESETS = group_options("control")


def test_every_preset_is_tested_and_crawlab_sets_physics():
    assert PRESETS == ["crawlab", "pogo"]
    assert load(["control=crawlab"]).control.model == {"spring_cubic": 0.0, "gravity": 9.81,
                                                       "actuator_max_accel": 10.0, "actuator_max_velocity": 1.0}
    assert load(["control=pogo"]).control.model == {}


@pytest.mark.parametrize("preset", PRESETS)
def test_simulate_is_the_same_under_every_control_preset(capsys, preset):
    base = run_cli(capsys, "simulate", "--spring-k", "5760", "--zeta", "0.01")
    other = run_cli(capsys, "simulate", "--spring-k", "5760", "--zeta", "0.01", f"control={preset}")
    assert base == other
    assert base[0] == 0 and "max_height       0.10321464 m\n" in base[1]


def _rows(db, sql):
    with sqlite3.connect(db) as conn:
        return conn.execute(sql).fetchall()


@pytest.mark.parametrize("preset", PRESETS)
def test_run_is_the_same_experiment_under_every_control_preset(capsys, tmp_path, preset):
    args = ("run", "agent=random", "episodes=3", "seeds.count=1", "n_jobs=1", "--quiet")
    base_db, other_db = tmp_path / "base.db", tmp_path / "other.db"
    assert run_cli(capsys, *args, "--db", str(base_db))[0] == 0
    assert run_cli(capsys, *args, f"control={preset}", "--db", str(other_db))[0] == 0
    sql = "SELECT name, config_hash, config FROM experiments"
    assert _rows(base_db, sql) == _rows(other_db, sql)
    values = "SELECT * FROM episode_values"
    assert _rows(base_db, values) == _rows(other_db, values) != []
    # Run again beside the first: it resumes that experiment, it does not make a second one.
    assert run_cli(capsys, *args, f"control={preset}", "--db", str(base_db))[0] == 0
    assert _rows(base_db, "SELECT COUNT(*) FROM experiments") == [(1,)]


@pytest.mark.parametrize("preset", PRESETS)
def test_sweep_is_the_same_under_every_control_preset(capsys, tmp_path, preset):
    base, other = tmp_path / "base.db", tmp_path / "other.db"
    assert run_cli(capsys, "sweep", "space=narrow", "--resolution", "2", "--db", str(base))[0] == 0
    assert run_cli(capsys, "sweep", "space=narrow", "--resolution", "2", f"control={preset}",
                   "--db", str(other))[0] == 0
    for sql in ("SELECT config_hash, config FROM sweeps", "SELECT * FROM sweep_points"):
        assert _rows(base, sql) == _rows(other, sql) != []
    assert sweep_spec(load([f"control={preset}"]), 2).config_hash == sweep_spec(load([]), 2).config_hash


@pytest.mark.parametrize("preset", PRESETS)
def test_optimum_is_the_same_problem_under_every_control_preset(capsys, tmp_path, preset):
    db = str(tmp_path / "truth.db")
    code, first, _ = run_cli(capsys, "optimum", "space=spring", "--db", db)
    assert code == 0 and "(stored)" in first.splitlines()[0]
    code, second, _ = run_cli(capsys, "optimum", "space=spring", f"control={preset}", "--db", db)
    assert code == 0
    # The same stored optimum is reused: one row, the same design and height.
    assert second.splitlines()[1:] == first.splitlines()[1:]
    assert _rows(db, "SELECT COUNT(*) FROM optima") == [(1,)]


# What pogo 0.8.0 computed for control=crawlab (before control.model existed), recorded with it.
CRAWLAB_0_8_0 = {
    ("task=control", "control=crawlab", "agent=ppo", "seeds.count=1", "episodes=4", "n_jobs=1"):
        "7182e80ac8ca2a68331cbb546238f6ca297e08b2c660e693e8b50e818051d2dc",
    ("task=control", "control=crawlab", "seeds.count=1", "episodes=4", "n_jobs=1"):
        "a63e1439a806f5eaa9efe4f415b6e521efcfe3ac1757154c845869314db4156f",
    ("task=control", "control=crawlab", "codesign=as-action", "seeds.count=1", "n_jobs=1"):
        "c71ece3bef607ec4a081ee7990853c64ebbbd320e75f7e19b261f18d66aa39e7",
}


@pytest.mark.parametrize("overrides", list(CRAWLAB_0_8_0))
def test_crawlab_control_experiments_keep_their_0_8_0_hashes(overrides):
    spec = build_run_spec(list(overrides))
    assert spec.config_hash == CRAWLAB_0_8_0[overrides]
    assert "model" not in spec.identity["control"]
    assert spec.config["model"]["gravity"] == 9.81 and spec.config["model"]["spring_cubic"] == 0.0
    # The trajectory optimum is stored under 0.8.0's hash too.
    control = getattr(spec.task, "base", spec.task)  # co-design's control task on the nominal design
    assert control.config_hash == "517172326e28b8b23dff4dcfc7a04efa2ca3f1dae017a431e2489e10a393909b"
    if spec.task is not control:
        assert spec.task.config_hash == "eb7279d81f8036b263314bc3b9c1a635cbcce54518a57f5c8dc68ab913caaa7a"
    # A stored config (no control.model: its model is the effective one) reads back as the same.
    from pogo_cli.experiments.spec import stored_identity_hash

    assert stored_identity_hash(spec.identity) == spec.config_hash
    assert stored_configs.control_task(spec.identity).model == control.model


def test_control_model_wins_and_a_shadowed_model_override_is_refused(capsys):
    task = ControlTask.from_config(load(["task=control", "control=crawlab", "control.model.gravity=5"]))
    assert (task.model.gravity, task.model.actuator_max_accel) == (5.0, 10.0)
    assert_usage_error(capsys, "run", "task=control", "control=crawlab", "model.gravity=5",
                       contains="model.gravity: control=crawlab sets the control task's gravity "
                                "(control.model.gravity = 9.81), which wins over model.gravity; "
                                "set control.model.gravity=... instead")
    # A key the preset does not set is the model's, as ever.
    assert ControlTask.from_config(load(["task=control", "control=crawlab", "model.rod_mass=0.2"])
                                   ).model.rod_mass == 0.2
    # The design task never reads control.model: its model.gravity stays the user's.
    assert load(["control=crawlab", "model.gravity=5"]).model.gravity == 5.0


def test_control_model_keys_are_checked_in_one_line(capsys):
    assert_usage_error(capsys, "config", "show", "task=control", "control=crawlab", "+control.model.foo=1",
                       contains="control.model.foo: not a model key (valid: spring_k, zeta, ")
    assert_usage_error(capsys, "config", "show", "task=control", "control=crawlab", "control.model.gravity=500",
                       contains="control.model.gravity: must be <= 100.0, got 500")
    assert_usage_error(capsys, "config", "show", "task=control", "control.model.gravity=5",
                       contains="control.model.gravity: control=pogo does not set it; "
                                "add it with +control.model.gravity=...")


def test_config_show_prints_the_control_tasks_effective_model():
    import yaml

    shown = yaml.safe_load(show(["task=control", "control=crawlab"]))
    assert shown["model"] == {"spring_k": 5760.0, "zeta": 0.01, "rod_mass": 0.175, "actuator_mass": 1.003,
                              "gravity": 9.81, "spring_cubic": 0.0, "compression_limit": 0.008,
                              "actuator_max_accel": 10.0, "actuator_max_velocity": 1.0, "duration": 1.0,
                              "sample_interval": 0.001}
    assert shown["control"]["model"] == {"spring_cubic": 0.0, "gravity": 9.81, "actuator_max_accel": 10.0,
                                         "actuator_max_velocity": 1.0}
    # The design task's model is the reference one, whatever the control group says.
    assert yaml.safe_load(show(["control=crawlab"]))["model"]["gravity"] == 2.70756


def test_a_replay_simulates_the_control_presets_physics(tmp_path):
    # `pogo simulate --actions` composes the design task's config; its replay is the control task's.
    commands = [10.0, -10.0, 10.0, -10.0] * 100
    path = tmp_path / "a.csv"
    path.write_text("accel\n" + "\n".join(str(c) for c in commands) + "\n")
    cfg = load(["control=crawlab"], replay=True)
    assert cfg.model.gravity == 2.70756 and ControlTask.from_config(cfg).model.gravity == 9.81
    task = ControlTask.from_config(load(["task=control", "control=crawlab"]))
    assert task.model == ControlTask.from_config(cfg).model
    replay = evaluate_actions(path, overrides=cfg)
    assert replay["max_height"] == task.rollout(commands).outcomes["max_height"]
