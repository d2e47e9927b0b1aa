"""`pogo tune` (issue 28): Optuna TPE over a learner's settings, every trial an experiment on the tuning
seeds, a median pruner on the seeds' final rewards, a resumable study, the best settings as a preset."""

import sqlite3

import numpy as np
import optuna
import pytest

from pogo_cli.config.loader import load
from pogo_cli.experiments import orchestrate, tune
from pogo_cli.resources import config_dir

from clihelp import assert_usage_error, run_cli

SPACE = ["--param", "agent.learning_rate=tag(log,interval(1e-5,1e-2))", "--param", "agent.n_steps=choice(200,400)",
         "--param", "agent.batch_size=choice(50,100)"]
CONTROL = ["task=control", "agent=ppo", "episodes=4", "n_jobs=1"]


@pytest.fixture
def preset():
    """A preset name of this test's own, removed afterwards (presets are written into conf/)."""
    name = "pytest-tuned"
    path = config_dir() / "agent_task" / f"{name}.yaml"
    yield name
    path.unlink(missing_ok=True)


def _study(db, name):
    return optuna.load_study(study_name=name, storage=f"sqlite:///{str(db).removesuffix('.db')}.optuna.db")


def _stored(db):
    """Per experiment name: {seed: final reward} of its finished runs."""
    with sqlite3.connect(db) as conn:
        rows = conn.execute("SELECT e.name, r.seed, c.reward FROM runs r JOIN experiments e ON e.id = r.experiment_id "
                            "JOIN recommendations c ON c.run_id = r.id WHERE r.status = 'finished'").fetchall()
    out = {}
    for name, seed, reward in rows:
        out.setdefault(name, {})[seed] = reward
    return out


def test_tuning_ppo_on_the_control_task_stores_every_trial_and_writes_the_best_as_a_preset(capsys, tmp_path,
                                                                                           preset):
    db = tmp_path / "tune.db"
    code, out, err = run_cli(capsys, "tune", *CONTROL, "--trials", "3", "--seeds", "2", *SPACE, "--preset", preset,
                             "--db", str(db))
    assert code == 0, err
    study_name = "control-pogo-max_height-ppo-tune"
    seeds = tune.tuning_seeds(tune.TUNING_SEED_BASE, 2, 70504)
    stored = _stored(db)
    assert sorted(stored) == [f"{study_name}-t00{i}" for i in range(3)]
    study = _study(db, study_name)
    assert [t.state.name for t in study.trials] == ["COMPLETE"] * 3
    for t in study.trials:
        rewards = stored[t.user_attrs["experiment"]]
        assert sorted(rewards) == sorted(seeds)  # the tuning seeds, none of the results'
        assert t.value == pytest.approx(np.mean([rewards[s] for s in seeds]), rel=1e-12)
        assert t.intermediate_values[1] == pytest.approx(rewards[seeds[0]], rel=1e-12)
        assert set(t.params) == {"agent.learning_rate", "agent.n_steps", "agent.batch_size"}
    best = max(study.trials, key=lambda t: (t.value, -t.number))
    # The preset holds the best trial's agent config; `pogo run ... agent_task=NAME` composes it.
    agent = load([*CONTROL, f"agent_task={preset}"]).agent.model_dump(mode="json")
    assert {key: agent[key.removeprefix("agent.")] for key in best.params} == best.params
    assert agent == load([*CONTROL, *(f"{k}={v}" for k, v in best.params.items())]).agent.model_dump(mode="json")
    text = (config_dir() / "agent_task" / f"{preset}.yaml").read_text()
    assert text.startswith("# @package agent\n# Tuned by `pogo tune` on ")
    assert f"# Name it as: pogo run {' '.join(CONTROL)} agent_task={preset}\n" in text
    lines = out.splitlines()
    assert lines[0].split() == ["trial", "state", "seeds", "mean_reward", "agent.batch_size", "agent.learning_rate",
                                "agent.n_steps"]
    assert [line.split()[:3] for line in lines[1:4]] == [[str(i), "complete", "2"] for i in range(3)]
    assert lines[4] == f"study      {study_name} (sqlite:///{tmp_path}/tune.optuna.db): 3 trials, 3 run now"
    assert lines[5].startswith(f"best       trial {best.number}: mean final reward {best.value:.6g} over 2 seeds (")
    assert lines[6] == f"preset     {config_dir() / 'agent_task' / f'{preset}.yaml'} (pogo run ... agent_task={preset})"
    assert lines[7].startswith(f"seeds      tuning {seeds}; results' first 100 [1042, 7671, 163, ")
    assert err.splitlines()[0].startswith("trial 0 complete (2 seeds, ") and err.count("\n") == 3
    # Rerun with more trials: the study resumes (trials 0-2 are not trained again).
    code, out, err = run_cli(capsys, "tune", *CONTROL, "--trials", "4", "--seeds", "2", *SPACE, "--preset", preset,
                             "--db", str(db))
    assert code == 0, err
    assert err.count("\n") == 1 and err.startswith("trial 3 ")
    assert len(_stored(db)) == 4 and _stored(db)[f"{study_name}-t000"] == stored[f"{study_name}-t000"]


def test_tuning_td3_on_the_design_task_starts_from_its_own_settings(capsys, tmp_path, preset):
    db = tmp_path / "design.db"
    args = ["agent=td3", "episodes=12", "agent.learning_starts=4", "n_jobs=1"]
    code, out, err = run_cli(capsys, "tune", *args, "--trials", "2", "--seeds", "1", "--param",
                             "agent.learning_rate=tag(log,interval(1e-5,1e-2))", "--param",
                             "agent.tau=choice(0.005,0.02)",
                             "--preset", preset, "--db", str(db))
    assert code == 0, err
    study = _study(db, "narrow-height-td3-tune")
    first = study.trials[0]
    assert first.params == {"agent.learning_rate": 0.001, "agent.tau": 0.005}  # TD3's own settings
    assert first.user_attrs["pogo_note"] == "the learner's own settings"
    stored = _stored(db)
    for t in study.trials:
        assert t.state.name == "COMPLETE"
        assert t.value == pytest.approx(list(stored[t.user_attrs["experiment"]].values())[0], rel=1e-12)


def test_a_pruned_trial_keeps_its_seeds_and_a_cut_trial_resumes(capsys, tmp_path, preset, monkeypatch):
    db = tmp_path / "prune.db"
    # A pruner that stops every trial after its first seed: the pruned path, whatever the rewards.
    monkeypatch.setattr(tune, "make_pruner", lambda startup, kind: optuna.pruners.ThresholdPruner(lower=1e9))
    command = ["tune", *CONTROL, "--trials", "2", "--seeds", "2", *SPACE, "--preset", preset, "--db", str(db)]
    code, out, err = run_cli(capsys, *command)
    assert code == 0, err
    study_name = "control-pogo-max_height-ppo-tune"
    study = _study(db, study_name)
    assert [t.state.name for t in study.trials] == ["PRUNED", "PRUNED"]
    assert all(len(seeds) == 1 for seeds in _stored(db).values())  # each kept the seed it trained
    assert "best       none: no trial completed" in out.splitlines()
    assert not (config_dir() / "agent_task" / f"{preset}.yaml").exists()
    # Now a trial cut by a Ctrl-C after its first seed, with the median pruner back.
    monkeypatch.undo()
    real = orchestrate.run_experiment
    calls = []

    def cut_second(spec, store, **kwargs):
        calls.append(spec.seed_count)
        if len(calls) == 2:
            raise orchestrate.Interrupted(1, 2, "SIGINT")
        return real(spec, store, **kwargs)

    monkeypatch.setattr(orchestrate, "run_experiment", cut_second)
    code, out, err = run_cli(capsys, *command[:6], "3", *command[7:])
    assert code == 130 and out == "", err
    assert err.splitlines()[-1] == ("pogo: interrupted (SIGINT): the study keeps its finished trials and the cut "
                                    "trial's stored seeds; rerun the same command to resume")
    cut = _study(db, study_name).trials[2]
    assert cut.state.name == "RUNNING"
    first_seed = _stored(db)[cut.user_attrs["experiment"]]
    monkeypatch.undo()
    code, out, err = run_cli(capsys, *command[:6], "3", *command[7:])
    assert code == 0, err
    trials = _study(db, study_name).trials
    assert trials[2].state.name == "FAIL" and trials[3].params == cut.params
    assert trials[3].user_attrs["pogo_note"] == "resumes trial 2"
    assert trials[3].user_attrs["experiment"] == cut.user_attrs["experiment"] and trials[3].state.name != "FAIL"
    # Its first seed was not trained again: the same run, and now the second seed beside it.
    with sqlite3.connect(db) as conn:
        runs = conn.execute("SELECT r.seed, r.started_at FROM runs r JOIN experiments e ON e.id = r.experiment_id "
                            "WHERE e.name = ? ORDER BY r.id", (cut.user_attrs["experiment"],)).fetchall()
    assert len(runs) == 2 and runs[0][0] == next(iter(first_seed))
    assert _stored(db)[cut.user_attrs["experiment"]].items() >= first_seed.items()
    assert "trial 2 resumed" in out


def test_the_median_pruner_stops_a_trial_below_the_median_at_its_step():
    study = optuna.create_study(direction="maximize", pruner=tune.make_pruner(1, "median"))
    first = study.ask()
    first.report(1.0, 1)
    study.tell(first, 1.0)
    low, high = study.ask(), study.ask()
    low.report(0.5, 1)
    high.report(2.0, 1)
    assert low.should_prune() and not high.should_prune()
    assert isinstance(tune.make_pruner(1, "none"), optuna.pruners.NopPruner)


@pytest.mark.parametrize("text, param", [
    ("agent.learning_rate=tag(log, interval(1e-5, 1e-2))",
     tune.Param("agent.learning_rate", "float", 1e-5, 1e-2, True)),
    ("agent.n_epochs=range(3, 21)", tune.Param("agent.n_epochs", "int", 3, 20)),
    ("agent.gamma=choice(0.99, 0.999)", tune.Param("agent.gamma", "choice", choices=(0.99, 0.999))),
    ("agent.backend=choice(sb3,jax)", tune.Param("agent.backend", "choice", choices=("sb3", "jax"))),
    ("agent.tau=interval(0.001,0.1)", tune.Param("agent.tau", "float", 0.001, 0.1)),
])
def test_param_reads_hydras_optuna_sweeper_grammar(text, param):
    assert tune.parse_param(text) == param


@pytest.mark.parametrize("args, message", [
    (["--param", "learning_rate=choice(1,2)"], "--param learning_rate=choice(1,2): expected KEY=SPEC with a dotted "
                                               "config key, e.g. agent.learning_rate='tag(log, interval(1e-5, 1e-3))'"),
    (["--param", "agent.tau=uniform(0,1)"], "--param agent.tau=uniform(0,1): the distribution must be choice(...), "
                                            "interval(lo, hi), tag(log, interval(lo, hi)) or range(lo, hi)"),
    (["--param", "agent.tau=tag(log,interval(0,1))"], "--param agent.tau=tag(log,interval(0,1)): a log scale needs a "
                                                      "positive lower bound"),
    (["--param", "agent.tau=interval(1,x)"], "--param agent.tau=interval(1,x): 'x' is not a number"),
    (["--param", "agent.tau=interval(2,1)"], "--param agent.tau=interval(2,1): the lower bound must be below the "
                                             "upper"),
    (["--param", "agent.tau=choice(1,1)"], "--param agent.tau=choice(1,1): a choice needs one value or more, each "
                                           "once"),
    (["--param", "agent.tau=choice(1)", "--param", "agent.tau=choice(2)"], "--param agent.tau: given twice"),
    (["seeds.base=3"], "pogo tune: seeds.base=3: the tuning seeds and the trials' names are pogo tune's (--seeds, "
                       "--seed-base, --study)"),
    (["agent.learning_rate=0.1"], "pogo tune: agent.learning_rate=0.1 is a searched setting; leave it out or drop it "
                                  "from the space"),
    (["--trials", "0"], "pogo tune: --trials and --seeds must be at least 1 (got 0 and 3)"),
    (["--pruner", "hyperband"], "--pruner hyperband: expected median or none"),
    (["--study", "a b"], "--study a b: letters, digits, - and _ only (80 at most)"),
    (["--preset", "td3-control"], "--preset td3-control: {conf}/agent_task/td3-control.yaml exists and was not "
                                  "written by pogo tune; choose another --preset"),
])
def test_bad_input_is_one_line_and_exit_2(capsys, tmp_path, args, message):
    db = tmp_path / "bad.db"
    err = assert_usage_error(capsys, "tune", "task=control", "agent=ppo", *args, "--db", str(db))
    assert err == f"pogo: error: {message.format(conf=config_dir())}\n"
    assert not (tmp_path / "bad.optuna.db").exists()


def test_a_learner_without_a_space_and_overlapping_seeds_are_refused(capsys, tmp_path):
    err = assert_usage_error(capsys, "tune", "agent=random", "--db", str(tmp_path / "x.db"))
    assert err == ("pogo: error: pogo tune: agent=random has no search space of its own (tunable: ppo, sac, td3); "
                   "give one with --param KEY=SPEC\n")
    results = set(np.random.default_rng(70504).integers(0, 10000, size=100).tolist())
    base = next(b for b in range(10_000) if set(np.random.default_rng(b).integers(0, 10000, size=3).tolist()) & results)
    err = assert_usage_error(capsys, "tune", "task=control", "agent=ppo", "--seed-base", str(base),
                             "--db", str(tmp_path / "x.db"))
    shared = sorted(set(np.random.default_rng(base).integers(0, 10000, size=3).tolist()) & results)[0]
    assert err == (f"pogo: error: --seed-base {base}: tuning seed {shared} is also one of the results' seeds "
                   "(seeds.base=70504); choose another --seed-base\n")


def test_a_server_database_needs_a_storage():
    with pytest.raises(Exception, match="give the study's storage with --storage URL"):
        tune.study_storage_url("postgresql://u@h/db", None)
    assert tune.study_storage_url("sqlite:///r/pogo.db", None) == "sqlite:///r/pogo.optuna.db"
    assert tune.study_storage_url("postgresql://u@h/db", "s.db") == "sqlite:///s.db"
