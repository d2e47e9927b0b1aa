"""A database made by 0.8.0 (tests/assets/pogo-0.8.0.db) under 0.9: upgrade, resume, ground truth."""

import json
import shutil
import sqlite3
from pathlib import Path

from pogo_cli.experiments.spec import stored_identity_hash
from pogo_cli.tasks.control import truth

import truth_budgets
from clihelp import run_cli

ASSET = Path(__file__).parent / "assets" / "pogo-0.8.0.db"


def test_a_0_8_database_upgrades_resumes_and_its_control_optimum_is_judged_again(tmp_path, capsys,
                                                                                  monkeypatch):
    db = tmp_path / "old.db"
    shutil.copy(ASSET, db)
    with sqlite3.connect(db) as conn:
        experiments = conn.execute("SELECT config, config_hash FROM experiments ORDER BY id").fetchall()
        counts = conn.execute("SELECT count(*) FROM runs").fetchone(), conn.execute(
            "SELECT count(*) FROM episode_values").fetchone()
        (old_method, old_height), = conn.execute("SELECT method, height FROM optima").fetchall()
    assert len(experiments) == 2 and old_method.startswith("cma-es ipop + de bang-bang")
    assert [stored_identity_hash(json.loads(c)) for c, _ in experiments] == [h for _, h in experiments]
    code, _, err = run_cli(capsys, "db", "upgrade", "--db", str(db))
    assert code == 0, err
    # Both experiments resume: nothing is trained again.
    for args in (["seeds.count=2", "episodes=4"],
                 ["task=control", "agent=ppo", "agent.n_steps=200", "agent.batch_size=50", "agent.n_epochs=2",
                  "episodes=4", "seeds.count=2"]):
        code, _, err = run_cli(capsys, "run", *args, "n_jobs=1", "--quiet", "--db", str(db))
        assert code == 0, err
    with sqlite3.connect(db) as conn:
        assert (conn.execute("SELECT count(*) FROM runs").fetchone(),
                conn.execute("SELECT count(*) FROM episode_values").fetchone()) == counts
        assert [h for (h,) in conn.execute("SELECT config_hash FROM experiments ORDER BY id")] == \
            [h for _, h in experiments]
    # 0.8's trajectory optimum (a weak, small-budget one) is searched past once, and stored under
    # 0.9's search, with its restarts; the next call reuses it.
    truth_budgets.small(monkeypatch)
    code, out, err = run_cli(capsys, "optimum", "task=control", "--format", "json", "--db", str(db))
    assert code == 0, err
    first = json.loads(out)
    assert first["status"] in ("replaced", "kept") and first["method"].startswith(truth.METHOD)
    assert first["max_height"] >= old_height - 1e-5 and len(first["restart_values"]) == 2
    code, out, err = run_cli(capsys, "optimum", "task=control", "--format", "json", "--db", str(db))
    assert code == 0, err
    again = json.loads(out)
    assert (again["status"], again["max_height"]) == ("reused", first["max_height"])
