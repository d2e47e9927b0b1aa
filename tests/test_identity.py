"""Experiment identity is the normalised config; databases of release 0.1.0 keep resuming."""

import shutil
import sqlite3
from pathlib import Path

import pytest

from pogo_cli import __version__
from pogo_cli.experiments.spec import build_run_spec, stored_identity_hash

from clihelp import run_cli
from presets import STORED_TD3

ASSET = Path(__file__).parent / "assets" / "pogo-0.1.0.db"
QUICK = ("n_jobs=1", "--quiet")


@pytest.mark.parametrize("a,b", [
    (["episodes=3"], ["episodes=3.0"]),
    (["episodes=1000"], ["episodes=1e3"]),
    (["space.spring_k.high=11520"], ["space.spring_k.high=11520.0"]),
    (["space.spring_k.high=11520"], []),
    (["agent.net_arch=[400.0,300]"], []),
    (["reward=target", "reward.target_height=0.1"], ["reward=target", "reward.target_height=1e-1"]),
    (["seeds.count=5", "n_jobs=1"], ["seeds.count=7"]),
])
def test_equal_configs_hash_equally(a, b):
    assert build_run_spec(a).config_hash == build_run_spec(b).config_hash


def _rows(db, query):
    conn = sqlite3.connect(db)
    try:
        return conn.execute(query).fetchall()
    finally:
        conn.close()


def _table_counts(db):
    return {t: _rows(db, f"SELECT count(*) FROM {t}")[0][0]
            for t in ("experiments", "runs", "episodes", "sweeps", "sweep_points")}


@pytest.fixture
def upgraded(tmp_path, capsys):
    db = tmp_path / "old.db"
    shutil.copy(ASSET, db)
    before = _table_counts(db)
    episodes = _rows(db, "SELECT * FROM episodes ORDER BY run_id, episode")
    code, out, err = run_cli(capsys, "db", "upgrade", "--db", str(db))
    assert (code, out, err) == (0, "upgraded 0002_sweeps -> 0010_view_decoding (head)\n", "")
    assert _table_counts(db) == before  # every row kept
    # 0.1.0's columns, bit for bit (the view adds the outcomes 0.1.0 did not record, NULL).
    columns = "run_id, episode, spring_k, zeta, height, reward, sum_x, sum_xdot, sum_xa, sum_xadot"
    assert _rows(db, f"SELECT {columns} FROM episodes ORDER BY run_id, episode") == episodes
    assert _rows(db, "SELECT DISTINCT energy, apex_time FROM episodes") == [(None, None)]
    return db


def test_upgrade_records_each_runs_pogo_version(upgraded):
    assert _rows(upgraded, "SELECT DISTINCT pogo_version FROM runs") == [("0.1.0",)]


def test_after_the_upgrade_the_same_commands_train_nothing(upgraded, capsys):
    # The three commands that made the 0.1.0 database (see tests/assets/README.md).
    for args in (["seeds.count=2", "episodes=4"], ["seeds.count=1", "episodes=4.0"],
                 ["space=broad", "reward=target", "seeds.count=1", "episodes=4",
                  "space.spring_k.high=10944"]):
        code, out, err = run_cli(capsys, "run", *args, STORED_TD3, *QUICK, "--db", str(upgraded))
        assert code == 0, err
    assert _rows(upgraded, "SELECT count(*) FROM runs") == [(4,)]


def test_after_the_upgrade_a_larger_run_trains_only_the_missing_seeds(upgraded, capsys):
    code, out, err = run_cli(capsys, "run", "seeds.count=3", "episodes=4", STORED_TD3, *QUICK, "--db", str(upgraded))
    assert code == 0, err
    assert out.splitlines()[1].split()[:2] == ["narrow-height-td3", "3"]
    assert _rows(upgraded, "SELECT r.seed, r.pogo_version FROM runs r WHERE r.experiment_id = 1 "
                           "ORDER BY r.id") == [(1042, "0.1.0"), (7671, "0.1.0"), (163, __version__)]


def test_upgrade_rehashes_each_experiment_to_its_normalised_identity(upgraded):
    rows = _rows(upgraded, "SELECT id, config, config_hash FROM experiments ORDER BY id")
    import json

    hashes = {row_id: h for row_id, _, h in rows}
    configs = {row_id: json.loads(c) for row_id, c, _ in rows}
    assert hashes[1] == stored_identity_hash(configs[1]) == build_run_spec(["episodes=4", STORED_TD3]).config_hash
    assert hashes[3] == build_run_spec(["space=broad", "reward=target", "episodes=4",
                                                STORED_TD3]).config_hash
    # 0.1.0 stored `episodes=4.0` as an experiment of its own; it is the same identity as 1,
    # so it keeps its rows under a hash of its own and later runs resume experiment 1.
    assert stored_identity_hash(configs[2]) == hashes[1] and hashes[2] != hashes[1]
    assert len(set(hashes.values())) == 3


def test_upgrade_rehashes_sweeps_so_an_identical_sweep_is_reused(upgraded, capsys):
    code, out, err = run_cli(capsys, "sweep", "space=narrow", "--resolution", "5", "--db", str(upgraded))
    assert code == 0, err
    assert "reused stored sweep 1" in out


def test_negative_zero_is_the_same_experiment_as_zero():
    from pogo_cli.experiments.spec import build_run_spec

    assert (build_run_spec(["space.spring_k.low=-0.0"]).config_hash
            == build_run_spec(["space.spring_k.low=0.0"]).config_hash == build_run_spec([]).config_hash)
    assert build_run_spec(["model.gravity=9.81", "space.zeta.low=-0.0"]).identity["space"]["zeta"]["low"] == 0.0


@pytest.mark.parametrize("command,override,variable", [
    ("run", "model.spring_k=1000", "spring_k"),
    ("config show", "model.zeta=0.5", "zeta"),
    ("optimum", "command.pause=0.1 space=codesign", "pause"),
    ("sweep", "++model.spring_k=1000", "spring_k"),
])
def test_a_model_key_that_a_design_variable_sets_is_refused(capsys, tmp_path, command, override, variable):
    from clihelp import assert_usage_error

    db = tmp_path / "shadow.db"
    extra = [] if command == "config show" else ["--db", str(db)]
    err = assert_usage_error(capsys, *command.split(), *override.split(), *extra)
    key = override.split()[0].lstrip("+").split("=")[0]
    assert err == (f"pogo: error: {key}: set by the design variable space.{variable} in every design, so "
                   f"this value would never be used; drop it, or drop the variable (~space.{variable})\n")
    assert not db.exists()
    # A key no variable sets is still a plain override.
    assert build_run_spec(["model.spring_k=1000", "space=codesign", "~space.spring_k"]).model.spring_k == 1000.0


def test_a_shadowed_key_at_its_own_value_changes_nothing_and_is_allowed():
    assert build_run_spec(["model.spring_k=5760.0"]).config_hash == build_run_spec([]).config_hash
