"""The task key (0.7): design experiments stored before it upgrade, keep their hashes and resume.

``tests/assets/pogo-0.6.0.db`` was made by pogo 0.6.0 (tests/assets/README.md).
Migration 0009_control_task writes ``task: design`` and 0.7's control section
into every stored experiment; a design experiment's identity leaves both out.
"""

import json
import shutil
import sqlite3
from pathlib import Path

from pogo_cli.config.stored_configs import CONTROL_BEFORE_0_7
from pogo_cli.experiments.spec import build_run_spec

from clihelp import run_cli

ASSET = Path(__file__).parent / "assets" / "pogo-0.6.0.db"


def test_the_shipped_control_preset_is_what_the_migration_writes():
    # conf/control/pogo.yaml may change later; the frozen copy is what 0.7 shipped. n_envs came in
    # 0.10, and a stored section without it reads as one env, the preset's value.
    shipped = dict(build_run_spec([]).config["control"])
    assert shipped.pop("n_envs") == 1
    assert shipped == CONTROL_BEFORE_0_7


def test_a_design_experiments_hash_leaves_the_task_and_control_out():
    base = build_run_spec(["seeds.count=2", "episodes=4"])
    other_control = build_run_spec(["seeds.count=2", "episodes=4", "control=crawlab",
                                    "model.spring_cubic=1e8", "model.gravity=2.70756",
                                    "model.actuator_max_accel=63.2", "model.actuator_max_velocity=2.0"])
    assert "task" not in base.identity and "control" not in base.identity
    assert base.config_hash == other_control.config_hash
    with sqlite3.connect(ASSET) as conn:  # pogo 0.6.0 stored the same experiment under this hash
        (stored,) = conn.execute("SELECT config_hash FROM experiments WHERE id = 1").fetchone()
    assert base.config_hash == stored


def test_0_6_databases_upgrade_with_the_design_task_and_resume(tmp_path, capsys):
    db = tmp_path / "old.db"
    shutil.copy(ASSET, db)
    with sqlite3.connect(db) as conn:
        before = conn.execute("SELECT id, config, config_hash FROM experiments ORDER BY id").fetchall()
        old_values = conn.execute("SELECT * FROM episode_values").fetchall()
    code, out, err = run_cli(capsys, "db", "upgrade", "--db", str(db))
    assert (code, out, err) == (0, "upgraded 0008_td3_backend -> 0010_view_decoding (head)\n", "")
    with sqlite3.connect(db) as conn:
        after = conn.execute("SELECT id, config, config_hash FROM experiments ORDER BY id").fetchall()
    assert len(after) == len(before) == 4
    for (i, old, old_hash), (j, new, new_hash) in zip(before, after):
        assert (i, old_hash) == (j, new_hash)
        assert json.loads(new) == {**json.loads(old), "task": "design", "control": CONTROL_BEFORE_0_7}
    code, out, err = run_cli(capsys, "run", "seeds.count=3", "episodes=4", "n_jobs=1", "--quiet", "--db", str(db))
    assert code == 0, err
    with sqlite3.connect(db) as conn:
        assert conn.execute("SELECT COUNT(*) FROM experiments").fetchone() == (4,)
        assert conn.execute("SELECT COUNT(*) FROM runs WHERE experiment_id = 1").fetchone() == (3,)
        values = conn.execute("SELECT * FROM episode_values").fetchall()
    assert set(old_values) <= set(values)  # every stored chunk kept, byte for byte
