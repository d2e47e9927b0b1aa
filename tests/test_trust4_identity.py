"""Issue 25, section 7: identity and silent surprises.

Variable order is part of an experiment's identity; a designer key codesign does not read, a
budget that leaves a controller without an update and a hypervolume reference no design can
beat are refused; a rerun that misses a stored experiment only by a changed default says so.
"""

import json
import shutil
import sqlite3
from pathlib import Path

import pytest

from pogo_cli.experiments.spec import build_run_spec, stored_identity_hash

from clihelp import assert_usage_error, run_cli

ASSETS = Path(__file__).parent / "assets"
#: narrow with its variables in the other order (zeta first): the same box, another action.
REVERSED = ["~space.spring_k", "+space.spring_k={target:model.spring_k,low:0,high:11520,unit:N/m}"]
#: The hash of the default experiment (narrow, height, TD3 fused) before the order entered the
#: identity: spaces in the canonical order keep it.
DEFAULT_HASH = "737d11b71eee6f856f3f709687fc4ea0f21ec303af191a0ccd81fc84528d735c"


def _rows(db, query):
    with sqlite3.connect(db) as conn:
        return conn.execute(query).fetchall()


# -- variable order --------------------------------------------------------------------

def test_two_variable_orders_are_two_experiments_and_the_canonical_one_keeps_its_hash():
    default, reversed_ = build_run_spec([]), build_run_spec(REVERSED)
    assert default.space.names == ("spring_k", "zeta") and reversed_.space.names == ("zeta", "spring_k")
    assert default.config_hash == DEFAULT_HASH and "space_order" not in default.identity
    assert reversed_.identity["space_order"] == ["zeta", "spring_k"]
    assert reversed_.config_hash != default.config_hash
    # A stored identity hashes back to its own hash, in either order (what migrations and
    # reports recompute); the codesign space's canonical order has no order key either.
    assert stored_identity_hash(reversed_.identity) == reversed_.config_hash
    assert stored_identity_hash(default.identity) == default.config_hash
    codesign = build_run_spec(["space=codesign"])
    assert "space_order" not in codesign.identity
    assert stored_identity_hash(codesign.identity) == codesign.config_hash


@pytest.mark.parametrize("asset", ["pogo-0.5.0.db", "pogo-0.6.0.db", "pogo-0.7.0.db"])
def test_release_experiments_keep_their_stored_hashes(asset):
    rows = _rows(ASSETS / asset, "SELECT config, config_hash FROM experiments ORDER BY id")
    assert rows and [stored_identity_hash(json.loads(c)) for c, _ in rows] == [h for _, h in rows]


def test_a_run_in_another_variable_order_starts_its_own_experiment(tmp_path, capsys):
    db = tmp_path / "order.db"
    shutil.copy(ASSETS / "pogo-0.7.0.db", db)
    assert run_cli(capsys, "db", "upgrade", "--db", str(db))[0] == 0
    quick = ("agent=random", "episodes=3", "seeds.count=1", "n_jobs=1", "--quiet", "--db", str(db))
    before = _rows(db, "SELECT count(*) FROM experiments")[0][0]
    for _ in range(2):  # the second run resumes each: nothing new
        for extra in ([], REVERSED):
            code, _, err = run_cli(capsys, "run", *extra, *quick)
            assert code == 0, err
    rows = _rows(db, "SELECT e.config_hash, group_concat(v.name, ',') FROM experiments e JOIN "
                     "(SELECT * FROM experiment_variables ORDER BY position) v ON v.experiment_id = e.id "
                     f"WHERE e.id > {before} GROUP BY e.id ORDER BY e.id")
    assert [order for _, order in rows] == ["spring_k,zeta", "zeta,spring_k"]
    assert rows[0][0] == build_run_spec(["agent=random", "episodes=3"]).config_hash
    assert rows[1][0] == build_run_spec(["agent=random", "episodes=3", *REVERSED]).config_hash
    assert _rows(db, f"SELECT count(*) FROM runs WHERE experiment_id > {before}") == [(2,)]


# -- a designer key codesign does not read ---------------------------------------------

@pytest.mark.parametrize("designer, key, why", [
    ("gp", "max_evaluations=1", "gp: each design update spends codesign.designer_evaluations rollouts"),
    ("cmaes", "restart_strategy=none", "cmaes: each design update is one CMA-ES run of "
                                       "codesign.designer_evaluations rollouts, never restarted"),
    ("td3", "buffer_size=5", "td3: its replay holds the codesign.designer_evaluations designs of one update"),
])
def test_a_designer_key_the_designer_does_not_read_is_refused(capsys, tmp_path, designer, key, why):
    # The paper's one-step TD3 designer (docs/results/codesign.md): one random design, then TD3.
    one_step = ["codesign.designer.learning_starts=1"] if designer == "td3" else []
    err = assert_usage_error(capsys, "run", "task=control", "codesign=alternating",
                             f"agent@codesign.designer={designer}", *one_step, f"codesign.designer.{key}",
                             "--db", str(tmp_path / "unused.db"))
    name = key.partition("=")[0]
    assert err == (f"pogo: error: codesign.designer.{name}: not read by codesign=alternating's designer "
                   f"({why}); drop it\n")
    assert not (tmp_path / "unused.db").exists()
    # The keys it reads are taken, and the preset's own value of an unread one stays.
    spec = build_run_spec(["task=control", "codesign=alternating", "agent@codesign.designer=gp",
                           "codesign.designer.n_startup_trials=2"])
    assert spec.task.settings.designer.max_evaluations == 100


# -- a budget that leaves a controller without an update -------------------------------

@pytest.mark.parametrize("overrides, message", [
    (["agent=ppo", "episodes=2"],
     "agent.n_steps: a rollout of 1000 steps does not fit in the budget of 200 env steps (episodes=2 x 100 "
     "steps), so ppo never updates; set it to at most 200 or raise episodes"),
    (["agent=sac", "episodes=5"],
     "agent.learning_starts: 500 random steps fill the budget of 500 env steps (episodes=5 x 100 steps), "
     "so sac never updates; set it below 500 or raise episodes"),
    (["agent=td3", "episodes=3"],
     "agent.learning_starts: 500 random steps fill the budget of 300 env steps (episodes=3 x 100 steps), "
     "so td3 never updates; set it below 300 or raise episodes"),
    (["codesign=nested", "agent=ppo", "codesign.inner_steps=1000"],
     "agent.n_steps: a rollout of 1000 steps does not fit in each candidate's codesign.inner_steps=1000 "
     "training steps, so ppo never updates; set it to at most 999 or raise codesign.inner_steps"),
    (["codesign=as-action", "agent=ppo", "codesign.steps=1000"],
     "agent.n_steps: a rollout of 1000 steps does not fit in the budget of codesign.steps=1000 env steps, "
     "so ppo never updates; set it to at most 999 or raise codesign.steps"),
    # 1200 steps: 300 of training, 300 of design rollouts, then 600 of training (no update fits).
    (["codesign=alternating", "codesign.steps=1200", "codesign.design_every=300",
      "codesign.designer_evaluations=3", "agent.learning_starts=900"],
     "agent.learning_starts: 900 random steps fill the controller's 900 training steps of "
     "codesign.steps=1200 (in chunks of at most 300: codesign.design_every), so td3 never updates; "
     "set it below 900 or raise codesign.steps or codesign.design_every"),
])
def test_a_budget_without_a_single_controller_update_is_refused(capsys, tmp_path, overrides, message):
    db = tmp_path / "unused.db"
    err = assert_usage_error(capsys, "run", "task=control", *overrides, "--db", str(db))
    assert err == f"pogo: error: {message}\n"
    assert not db.exists()


def test_the_smallest_budgets_with_an_update_are_taken():
    assert build_run_spec(["task=control", "agent=ppo", "episodes=10"]).episodes == 10  # n_steps 1000
    assert build_run_spec(["task=control", "agent=sac", "episodes=6"]).episodes == 6  # 600 > 500 steps
    build_run_spec(["task=control", "codesign=nested", "agent=ppo", "codesign.inner_steps=1001"])
    build_run_spec(["task=control", "codesign=alternating", "codesign.steps=1200", "codesign.design_every=300",
                    "codesign.designer_evaluations=3", "agent.learning_starts=899"])


def test_the_alternating_chunks_are_what_its_loop_spends():
    from pogo_cli.config.schema import alternating_training_chunks

    assert alternating_training_chunks(1200, 300, 300) == [300, 300, 300]
    assert alternating_training_chunks(1300, 300, 300) == [300, 300, 100]
    assert alternating_training_chunks(3000, 1000, 300) == [1000, 1000, 400]
    assert alternating_training_chunks(30000, 3000, 1000) == [3000] * 7 + [2000]
    assert alternating_training_chunks(500, 1000, 300) == [500]


# -- a hypervolume reference no design can beat -----------------------------------------

@pytest.mark.parametrize("reference", ["-1", "0"])
def test_a_hypervolume_reference_below_a_nonnegative_outcome_is_refused(capsys, tmp_path, reference):
    err = assert_usage_error(capsys, "run", "reward=height-energy", "agent=nsga2",
                             f"reward.objectives.1.reference={reference}", "--db", str(tmp_path / "u.db"))
    assert err == (f"pogo: error: reward.objectives.1.reference: {float(reference)!r} J: energy is never "
                   "below 0 J, so no design is better than this reference and every hypervolume would be 0; "
                   "give the worst energy worth counting (above 0 J)\n")
    # A maximised objective's reference below 0 is beaten by every design, and taken.
    build_run_spec(["reward=height-energy", "agent=nsga2", "reward.objectives.0.reference=-1"])


# -- a rerun that misses a stored experiment by a changed default ------------------------

def test_an_old_command_rerun_names_the_stored_experiment_and_the_override(tmp_path, capsys):
    db = tmp_path / "old.db"
    shutil.copy(ASSETS / "pogo-0.5.0.db", db)
    assert run_cli(capsys, "db", "upgrade", "--db", str(db))[0] == 0
    args = ("run", "seeds.count=1", "episodes=4", "n_jobs=1", "--quiet", "--db", str(db))
    code, _, err = run_cli(capsys, *args)  # 0.5.0 ran this command with SB3's TD3
    assert code == 0
    assert err == ("pogo: note: starting a new experiment narrow-height-td3; the stored experiment 1 "
                   "(narrow-height-td3, 2 finished seeds) is the same but for agent.backend, sb3 by default "
                   "before 0.6: add agent.backend=sb3 to resume it\n")
    # Said once, when the new experiment is made; the override resumes the stored one.
    assert run_cli(capsys, *args)[2] == ""
    code, _, err = run_cli(capsys, *args, "agent.backend=sb3")
    assert (code, err) == (0, "")
    assert _rows(db, "SELECT experiment_id, count(*) FROM runs WHERE experiment_id IN (1, 6) "
                     "GROUP BY experiment_id") == [(1, 2), (6, 1)]
