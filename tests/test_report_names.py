"""Issue 14: one file per experiment however names collide, and reports that say what they did.

Figure stems are unique per experiment (``-e<id>`` where slugged names
collide), stderr maps each per-experiment file to its experiment, unsafe new
names are refused, `pogo optimum -m` exists, and the messages of missing data
name the right table or figure and a command that works.
"""

from __future__ import annotations

import json
import shlex
import sqlite3
from contextlib import closing
from pathlib import Path

import pytest

from pogo_cli.config.loader import load
from pogo_cli.config.loader import load_problem as load_problem
from pogo_cli.reports import build
from pogo_cli.tasks.design.truth import optimum

from clihelp import assert_usage_error, run_cli

RUN_ALL = "pogo run -m space=narrow,broad reward=height,target"
#: The max-height optimum of the narrow space (docs/usage/optimum.md), above every reward a sampler can find.
NARROW_BEST = optimum(load_problem(["space=narrow"]), {"spring_k": 3605.291416357425, "zeta": 0.0},
                      0.11682895036833298, 0.11682895036833298, "hand", 10, 0.5)


def _train(db: Path, *runs: list[str]) -> None:
    """Tiny random-search experiments, stored in ``db`` (ids 1, 2, ... in order)."""
    from pogo_cli.experiments import orchestrate
    from pogo_cli.experiments.spec import build_run_spec
    from pogo_cli.store import Store

    store = Store.open(str(db))
    try:
        for overrides in runs:
            spec = build_run_spec(["agent=random", "seeds.count=2", "n_jobs=1", *overrides])
            orchestrate.run_experiment(spec, store, progress=False)
    finally:
        orchestrate.shutdown_workers()
        store.close()


@pytest.fixture(scope="module")
def samplers_db(tmp_path_factory) -> Path:
    """Only random search: 1 and 2 share the name narrow-height-random; 3 is narrow-target-random;
    4 is named sub_evil, and 5 (renamed below, as 0.4.x stored it) sub/evil; 6 uses model=paper_table."""
    db = tmp_path_factory.mktemp("names") / "samplers.db"
    _train(db, ["episodes=5"], ["episodes=6"], ["episodes=5", "reward=target"],
           ["episodes=5", "name=sub_evil"], ["episodes=4", "name=sub_evil_old"],
           ["episodes=5", "model=paper_table"])
    with closing(sqlite3.connect(db)) as conn, conn:  # an older pogo stored any name
        conn.execute("UPDATE experiments SET name = 'sub/evil' WHERE id = 5")
    return db


def _stems(out: str) -> list[str]:
    return [Path(line).name for line in out.splitlines()]


# -- 1. one file per experiment -----------------------------------------------------------------

def test_experiments_sharing_a_name_get_one_file_each_and_stderr_says_which(samplers_db, capsys, tmp_path):
    code, out, err = run_cli(capsys, "report", "--figure", "variables-vs-episode", "--out", str(tmp_path),
                             "--db", str(samplers_db))
    assert code == 0, err
    stems = ["narrow-height-random-e1", "narrow-height-random-e2", "narrow-target-random",
             "sub_evil-e4", "sub_evil-e5", "narrow-height-random-e6"]
    assert out.splitlines() == [str(tmp_path / f"variables-vs-episode-{s}.{ext}")
                                for s in stems for ext in ("png", "pdf")]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(_stems(out))  # nothing overwritten
    assert err == (
        "figure variables-vs-episode-narrow-height-random-e1: experiment 1 narrow-height-random "
        "(agent random, 2 seeds x 5 episodes)\n"
        "figure variables-vs-episode-narrow-height-random-e2: experiment 2 narrow-height-random "
        "(agent random, 2 seeds x 6 episodes)\n"
        "figure variables-vs-episode-narrow-target-random: experiment 3 narrow-target-random "
        "(agent random, 2 seeds x 5 episodes)\n"
        "figure variables-vs-episode-sub_evil-e4: experiment 4 sub_evil (agent random, 2 seeds x 5 episodes)\n"
        "figure variables-vs-episode-sub_evil-e5: experiment 5 sub/evil (agent random, 2 seeds x 4 episodes)\n"
        "figure variables-vs-episode-narrow-height-random-e6: experiment 6 narrow-height-random "
        "(agent random, 2 seeds x 5 episodes)\n")


def test_all_writes_every_experiments_file_too(samplers_db, capsys, tmp_path):
    code, out, err = run_cli(capsys, "report", "--all", "--out", str(tmp_path), "--db", str(samplers_db))
    assert code == 0, err
    variables = [s for s in _stems(out) if s.startswith("variables-vs-episode-")]
    assert len(variables) == len(set(variables)) == 12
    assert "variables-vs-episode-sub_evil-e5.pdf" in variables
    mapped = [line for line in err.splitlines() if line.startswith("figure variables-vs-episode-")]
    assert len(mapped) == 6 and mapped[4].startswith("figure variables-vs-episode-sub_evil-e5: experiment 5 ")


def test_stems_are_unique_ignoring_case_and_after_slugging():
    named = [(1, "a"), (2, "a"), (3, "a-e1"), (4, "x/y"), (5, "x_y"), (6, "Z"), (7, "z"), (8, "solo"),
             (9, "we ird")]
    assert build._unique_stems(named) == {1: "a-e1", 2: "a-e2", 3: "a-e1-e3", 4: "x_y-e4", 5: "x_y-e5",
                                          6: "Z-e6", 7: "z-e7", 8: "solo", 9: "we_ird"}


@pytest.mark.parametrize("name,shown", [("sub/evil", "'sub/evil'"), ("a\\b", "'a\\\\b'"),
                                         ("tab\there", "'tab\\there'"), ("'nul\x00'", "'nul\\x00'"),
                                         ("'rtl\u202eabc'", "'rtl\\u202eabc'"),
                                         ("'two\nlines'", "'two\\nlines'")])
def test_new_names_must_be_usable_in_file_names(capsys, name, shown):
    for command in (["config", "show"], ["run", "agent=random", "episodes=5"]):
        err = assert_usage_error(capsys, *command, f"name={name}")
        assert err == ("pogo: error: name: must be usable in a file name (no /, \\ or control "
                       f"characters), got {shown}\n")


def test_an_unquoted_control_character_is_a_parse_error_shown_escaped(capsys):
    err = assert_usage_error(capsys, "config", "show", "name=bell\x07")
    assert err == "pogo: error: cannot parse override: LexerNoViableAltException: name=bell\\x07 ^\n"


def test_names_with_spaces_and_dots_are_still_fine(capsys):
    code, out, _ = run_cli(capsys, "config", "show", "name=my run v1.2")
    assert code == 0 and "name: my run v1.2\n" in out


# -- 2. pogo optimum -m -------------------------------------------------------------------------

def _fake_find_optimum(spec, **_):
    design = {name: float(i + 1) for i, name in enumerate(spec.space.names)}
    return optimum(spec, design, 0.125, float(spec.reward(0.125)), "fake", 42, 1.25)


def test_optimum_multirun_one_block_per_problem(capsys, tmp_path, monkeypatch):
    from pogo_cli.tasks.design import truth

    monkeypatch.setattr(truth, "find_optimum", _fake_find_optimum)
    monkeypatch.setattr(truth, "METHOD", "fake")  # the fake is the search whose results are reused
    # The fake optimum's design does not simulate to its value; here it stands for one that does.
    monkeypatch.setattr(truth, "current_value", lambda spec, optimum: optimum.ordered(spec.space.names))
    db = str(tmp_path / "o.db")
    code, out, err = run_cli(capsys, "optimum", "-m", "space=narrow,spring", "reward=height,target", "--db", db)
    assert (code, err) == (0, "")
    block = ("pogo optimum space={space} reward={reward}\n"
             "optimum of {space}, reward {reward}: fake, 42 evaluations, 1.2 s (stored)\n"
             "{design}"
             "max_height  0.125 m\n"
             "reward      {value}\n")
    narrow = "spring_k    1 N/m\nzeta        2\n"
    spring = "spring_k    1 N/m\n"
    target = "0.8"  # 1 / (1 + |0.125 - 0.1| / 0.1)
    assert out == "\n".join([
        block.format(space="narrow", reward="height", design=narrow, value="0.125"),
        block.format(space="narrow", reward="target", design=narrow, value=target),
        block.format(space="spring", reward="height", design=spring, value="0.125"),
        block.format(space="spring", reward="target", design=spring, value=target)])
    # Run again: all four reused; JSON is a list, each object naming its overrides.
    code, out, _ = run_cli(capsys, "optimum", "-m", "space=narrow,spring", "reward=height,target",
                           "--db", db, "--format", "json")
    rows = json.loads(out)
    assert [(r["overrides"], r["space"], r["reward"], r["reused"]) for r in rows] == [
        (["space=narrow", "reward=height"], "narrow", "height", True),
        (["space=narrow", "reward=target"], "narrow", "target", True),
        (["space=spring", "reward=height"], "spring", "height", True),
        (["space=spring", "reward=target"], "spring", "target", True)]
    assert rows[3]["design"] == {"spring_k": 1.0} and rows[3]["reward_value"] == pytest.approx(0.8)
    # Without -m the output is one object and one block, as before.
    code, out, _ = run_cli(capsys, "optimum", "space=spring", "--db", db, "--format", "json")
    assert json.loads(out) == {k: v for k, v in rows[2].items() if k != "overrides"}
    code, out, _ = run_cli(capsys, "optimum", "space=spring", "--db", db)
    assert out == ("optimum of spring, reward height: fake, 42 evaluations, 1.2 s (reused stored optimum)\n"
                   "spring_k    1 N/m\nmax_height  0.125 m\nreward      0.125\n")


def test_optimum_multirun_validates_every_problem_before_any_work(capsys, tmp_path, monkeypatch):
    from pogo_cli.tasks.design import truth

    def fail(*_args, **_kwargs):
        raise AssertionError("no problem may be solved")

    monkeypatch.setattr(truth, "find_optimum", fail)
    db = tmp_path / "o.db"
    assert_usage_error(capsys, "optimum", "-m", "space=narrow,nope", "--db", str(db),
                       contains="space=nope: unknown space (valid: broad, codesign, crawlab, narrow, spring)")
    assert_usage_error(capsys, "optimum", "-m", "space=narrow,broad", "model.gravity=0", "--db", str(db),
                       contains="model.gravity: must be > 0.0, got 0")
    assert_usage_error(capsys, "optimum", "-m", "space=narrow", "episodes=range(1,1002)", "--db", str(db),
                       contains="-m: 1001 problems, at most 1000 in one command")
    assert_usage_error(capsys, "optimum", "space=narrow,broad", contains="use -m/--multirun")
    assert not db.exists()


def test_optimum_multirun_end_to_end(capsys, tmp_path):
    db = str(tmp_path / "o.db")
    code, out, err = run_cli(capsys, "optimum", "-m", "space=spring", "reward=height,target", "--db", db,
                             "--format", "json")
    assert (code, err) == (0, ""), err
    rows = json.loads(out)
    assert [(r["space"], r["reward"], r["reused"]) for r in rows] == [("spring", "height", False),
                                                                       ("spring", "target", False)]
    # 0.8: 0.112862256 m; the spring optimum's rod grazes the stop, which 0.9 meets.
    assert rows[0]["max_height"] == pytest.approx(0.11286132, abs=1e-8)
    assert rows[1]["reward_value"] == pytest.approx(1.0)
    with closing(sqlite3.connect(db)) as conn:
        assert conn.execute("SELECT count(*) FROM optima").fetchone() == (2,)


# -- 3. deleting keys, and the optimum hints of codesign-jump ------------------------------------

@pytest.mark.parametrize("overrides,message", [
    (["~space.stroke_up"], "space.stroke_up: not in the config with space=narrow, nothing to delete"),
    (["space=broad", "~space.pause"], "space.pause: not in the config with space=broad, nothing to delete"),
    (["~nope"], "nope: not in the config, nothing to delete"),
    (["~space.spring_k.low=3"], "~space.spring_k.low=3: space.spring_k.low is 0.0, not 3; "
                                "~space.spring_k.low deletes it whatever its value"),
    (["~model=paper_table"], "~model=paper_table: not in the defaults list (model is reference), "
                             "nothing to delete"),
])
def test_a_deletion_of_what_is_not_there_is_one_line(capsys, overrides, message):
    err = assert_usage_error(capsys, "config", "show", *overrides)
    assert err == f"pogo: error: {message}\n"


def test_codesign_jump_with_a_deleted_variable_names_the_key(capsys, tmp_path):
    err = assert_usage_error(capsys, "report", "--figure", "codesign-jump", "--out", str(tmp_path),
                             "~space.stroke_up")
    assert err == "pogo: error: space.stroke_up: not in the config with space=narrow, nothing to delete\n"


@pytest.fixture
def codesign_only_db(tmp_path):
    """The co-design optimum alone, by hand; no narrow one."""
    from pogo_cli.store import Store

    db = tmp_path / "c.db"
    store = Store.open(str(db))
    store.write_truth(optimum(load_problem(["space=codesign"]),
                              {"spring_k": 11520.0, "zeta": 0.0, "pause": 0.229, "stroke_down": 0.008,
                               "stroke_up": 0.008}, 0.1396, 0.1396, "hand", 10, 0.5))
    store.close()
    return db


@pytest.mark.parametrize("overrides,hint", [
    ([], "pogo optimum space=narrow"),
    (["space=narrow"], "pogo optimum space=narrow"),  # was `pogo optimum space=narrow space=narrow`
    (["space=codesign"], "pogo optimum space=narrow"),
])
def test_codesign_jump_hint_is_a_command_that_works(capsys, tmp_path, codesign_only_db, overrides, hint):
    code, out, err = run_cli(capsys, "report", "--figure", "codesign-jump", "--out", str(tmp_path / "f"),
                             "--db", str(codesign_only_db), *overrides)
    assert (code, out) == (1, "")
    assert err == f"pogo: error: codesign-jump: no stored optimum of space=narrow; run `{hint}`\n"


def test_codesign_jump_hint_keeps_the_reports_other_overrides(capsys, tmp_path):
    code, _, err = run_cli(capsys, "report", "--figure", "codesign-jump", "--out", str(tmp_path / "f"),
                           "--db", str(tmp_path / "none.db"), "space=narrow", "model=paper_table")
    assert code == 1
    assert err == ("pogo: error: codesign-jump: no pogo database yet; run "
                   f"`{RUN_ALL}` first\n")
    from pogo_cli.store import Store

    store = Store.open(str(tmp_path / "empty.db"))
    store.close()
    code, _, err = run_cli(capsys, "report", "--figure", "codesign-jump", "--out", str(tmp_path / "f"),
                           "--db", str(tmp_path / "empty.db"), "space=narrow", "model=paper_table")
    assert err == ("pogo: error: codesign-jump: no stored optimum of space=codesign; run "
                   "`pogo optimum space=codesign model=paper_table`\n")


# -- 4. messages that named the wrong thing ------------------------------------------------------

NO_PAPER_CASES = ("no finished TD3 runs of the paper's cases (narrow or broad space, height or target "
                  f"reward, preset model, command and TD3 settings); run `{RUN_ALL}`")


@pytest.mark.parametrize("figure", list(build.CURVE_FIGURES))
def test_samplers_only_database_says_there_are_no_td3_runs_of_the_papers_cases(samplers_db, capsys,
                                                                                tmp_path, figure):
    code, out, err = run_cli(capsys, "report", "--figure", figure, "--out", str(tmp_path),
                             "--db", str(samplers_db))
    assert (code, out) == (1, "")
    assert err == f"pogo: error: {figure}: {NO_PAPER_CASES}\n"


def test_td3_runs_that_are_no_paper_case_draw_no_empty_height_vs_time(capsys, tmp_path):
    from pogo_cli.store import Store

    import fixture_db

    store = fixture_db.build(tmp_path / "f.db")
    store.close()
    with closing(sqlite3.connect(tmp_path / "f.db")) as conn, conn:  # every experiment another model's
        for (exp_id, config) in conn.execute("SELECT id, config FROM experiments").fetchall():
            config = json.loads(config)
            config["model"]["gravity"] = 9.81
            conn.execute("UPDATE experiments SET config = ? WHERE id = ?", (json.dumps(config), exp_id))
    data = build.ReportData(load([]), Store.open_existing(str(tmp_path / "f.db")))
    with pytest.raises(build.MissingData) as info:
        build.draw("height-vs-time", data)
    assert str(info.value) == f"height-vs-time: {NO_PAPER_CASES}"


def test_all_on_a_missing_database_names_each_skipped_table_and_figure(capsys, tmp_path):
    code, out, err = run_cli(capsys, "report", "--all", "--out", str(tmp_path / "f"),
                             "--db", str(tmp_path / "missing.db"))
    assert code == 0
    assert _stems(out) == ["model-params.csv", "model-params.md", "model-params.tex"] + [
        f"{name}.{ext}" for name in ("jump-command", "actuator-motion", "impulse-decomposition",
                                     "stutter-jump") for ext in ("png", "pdf")]
    why = f"no pogo database yet; run `{RUN_ALL}` first"
    assert err == "".join(
        [f"skipped table {t}: {why}\n" for t in ("learned-params", "hyperparameters", "learned-designs",
                                                 "learners", "pareto", "backends", "controllers", "codesign",
                                                 "budget")]
        + [f"skipped figure {f}: {why}\n" for f in ("design-space-narrow", "design-space-broad",
                                                    *build.CURVE_FIGURES, "height-vs-time",
                                                    "variables-vs-episode", "codesign-jump",
                                                    "learner-regret", "learner-ecdf", "pareto",
                                                    "pareto-regret", "control-learning-curves",
                                                    "control-trajectories", "codesign-designs", "codesign-heights",
                                                    "codesign-trajectory", "regret-vs-budget")])


@pytest.mark.parametrize("table", ["learned-params", "hyperparameters", "learned-designs", "learners", "pareto",
                                   "backends", "controllers", "codesign", "budget"])
def test_each_table_on_a_missing_database_names_itself(capsys, tmp_path, table):
    code, out, err = run_cli(capsys, "report", "--table", table, "--db", str(tmp_path / "missing.db"))
    assert (code, out) == (1, "")
    assert err == f"pogo: error: {table}: no pogo database yet; run `{RUN_ALL}` first\n"


@pytest.fixture
def judged_db(samplers_db, tmp_path):
    """samplers_db with the narrow max-height optimum (the reference model's) stored by hand."""
    import shutil

    from pogo_cli.store import Store

    db = tmp_path / "judged.db"
    shutil.copy(samplers_db, db)
    store = Store.open(str(db))
    store.write_truth(NARROW_BEST)
    store.close()
    return db


LEFT_OUT = [
    "learners: left out experiment 3 narrow-target-random, which has no stored optimum; run "
    "`pogo optimum space=narrow reward=target` to include it",
    "learners: left out experiment 6 narrow-height-random, which has no stored optimum; run "
    "`pogo optimum space=narrow reward=height model=paper_table` to include it",
]


def test_learners_table_names_what_it_leaves_out_and_the_command(judged_db, capsys):
    code, out, err = run_cli(capsys, "report", "--table", "learners", "--format", "json", "--db", str(judged_db))
    assert code == 0
    assert [(r["experiment"], r["budget"]) for r in json.loads(out)] == [
        ("narrow-height-random", 5), ("narrow-height-random", 6), ("sub_evil", 5), ("sub/evil", 4)]
    assert err.splitlines() == LEFT_OUT


def test_learner_figures_name_what_they_leave_out_and_what_each_file_draws(judged_db, capsys, tmp_path):
    code, out, err = run_cli(capsys, "report", "--figure", "learner-ecdf", "--out", str(tmp_path),
                             "--db", str(judged_db))
    assert code == 0
    assert _stems(out) == ["learner-ecdf-narrow-height.png", "learner-ecdf-narrow-height.pdf"]
    assert err.splitlines() == [line.replace("learners:", "learner-ecdf:") for line in LEFT_OUT] + [
        "figure learner-ecdf-narrow-height: narrow space, reward height (optimum 0.11682895): experiments "
        "1 narrow-height-random, 2 narrow-height-random, 4 sub_evil, 5 sub/evil"]


def test_all_names_what_the_learners_leave_out_once(judged_db, capsys, tmp_path):
    code, _, err = run_cli(capsys, "report", "--all", "--out", str(tmp_path), "--db", str(judged_db))
    assert code == 0
    lines = err.splitlines()
    assert [line for line in lines if "left out" in line] == LEFT_OUT
    assert [line for line in lines if line.startswith("figure learner-")] == [
        f"figure learner-{kind}-narrow-height: narrow space, reward height (optimum 0.11682895): "
        "experiments 1 narrow-height-random, 2 narrow-height-random, 4 sub_evil, 5 sub/evil"
        for kind in ("regret", "ecdf")]


@pytest.mark.parametrize("overrides", [
    ["agent=random"],
    ["space=codesign", "~space.stroke_up", "reward=target", "reward.target_height=0.09"],
    ["space=broad", "model=paper_table", "command.pause=0.05"],
    ["space.zeta.high=0.03", "model.gravity=9.81", "space.zeta.unit=no unit"],
    ["+space.mass.target=model.rod_mass", "+space.mass.low=0.1", "+space.mass.high=0.3",
     "+space.mass.unit=kg"],
])
def test_the_optimum_command_of_a_stored_config_composes_its_problem(overrides):
    from pogo_cli.config.loader import compose, validate

    config = validate(compose(overrides)).model_dump(mode="json")
    command = build.ReportData(load([]), None).optimum_command(config)
    words = shlex.split(command)
    assert words[:2] == ["pogo", "optimum"]
    assert load_problem(words[2:]).config_hash == load_problem(overrides).config_hash
