"""Co-design reports and ground truth: the joint optimum, the codesign table against hand
computations, the three figures, and `pogo optimum task=control codesign=...`."""

import json

import numpy as np
import pytest
from test_codesign import method_overrides

from pogo_cli.config.loader import load
from pogo_cli.core.truth import stored_or_found
from pogo_cli.store import Store
from pogo_cli.tasks.codesign.problem import CodesignProblem
from pogo_cli.tasks.codesign.truth import find_joint_optimum, joint
from pogo_cli.tasks.design.problem import DesignProblem
from pogo_cli.tasks.design.truth import optimum as design_optimum

from clihelp import run_cli

SMALL = dict(outer_popsize=2, outer_generations=2, inner_evaluations=1000, polish_evaluations=4, finalists=2,
             outer_restarts=2, restarts=2, max_restarts=2, cma_evaluations=0, de_evaluations=400,
             switch_evaluations=50, period_evaluations=400, screen_evaluations=300, screened=2)


def _stored_joint(store, problem):
    return store.find_truth("joint", problem.config_hash, names=problem.names, steps=problem.episode_steps)


def test_the_joint_optimum_beats_every_design_it_tried_and_says_when_it_is_bounded():
    cfg = load(["task=control", "codesign=nested", "space=spring"])
    problem = CodesignProblem.from_config(cfg)
    found = find_joint_optimum(problem, **SMALL)
    task = problem.task(found.vector)
    replay = task.rollout(found.commands)
    assert replay.episode_return == found.value and replay.outcomes["max_height"] == found.height
    assert 0.0 <= found.vector[0] <= 11520.0
    assert found.bounded_by(problem) == problem.bounds_hit(found.vector)
    # On (within 0.1 % of the range of) the high bound, the optimum says it is bounded; the low bound
    # 0 N/m is the physical one and never reported.
    assert problem.bounds_hit([11520.0]) == problem.bounds_hit([11509.0]) == ["spring_k high (11520 N/m)"]
    assert problem.bounds_hit([11500.0]) == [] and problem.bounds_hit([0.0]) == []
    narrow = CodesignProblem.from_config(load(["task=control", "codesign=nested"]))
    assert narrow.bounds_hit([11520.0, 0.02]) == ["spring_k high (11520 N/m)", "zeta high (0.02)"]
    # Better than the stutter on its own best design, and than the nominal design's optimum.
    from pogo_cli.tasks.control.truth import find_trajectory_optimum

    nominal = find_trajectory_optimum(problem.task([5760.0]), restarts=1, max_restarts=1, de_evaluations=1000,
                                      switch_evaluations=0, period_evaluations=0)
    assert found.value >= nominal.value


def test_the_joint_optimum_is_stored_reused_and_beaten_by_a_stored_result(tmp_path):
    cfg = load(["task=control", "codesign=nested", "space=spring"])
    problem = CodesignProblem.from_config(cfg)
    store = Store.open(str(tmp_path / "t.db"))
    try:
        first, status = stored_or_found(problem, store, **SMALL)
        assert status == "stored"
        again, status = stored_or_found(problem, store, **SMALL)
        assert status == "reused" and again.value == first.value
        np.testing.assert_array_equal(again.commands, first.commands)
        np.testing.assert_array_equal(again.vector, first.vector)
        # Another method's problem (same space, model and control) shares it.
        other = CodesignProblem.from_config(load(["task=control", "codesign=as-action", "space=spring"]))
        assert other.config_hash == problem.config_hash
        assert CodesignProblem.from_config(load(["task=control", "codesign=nested"])).config_hash != problem.config_hash
    finally:
        store.close()


@pytest.fixture(scope="module")
def codesign_db(tmp_path_factory):
    """Two seeds of every method, tiny budgets, and a synthetic joint optimum just above them."""
    from pogo_cli.cli.main import main

    path = str(tmp_path_factory.mktemp("codesign") / "c.db")
    for method in ("alternating", "distribution", "nested", "as-action"):
        with pytest.raises(SystemExit) as info:
            main(["run", *method_overrides(method), "seeds.count=2", "n_jobs=1", "--quiet", "--db", path])
        assert info.value.code in (0, None)
    cfg = load(["task=control", "codesign=nested"])
    problem = CodesignProblem.from_config(cfg)
    store = Store.open(path)
    try:
        heights = store.finished_runs().recommended_height
        long = store.episode_values(kinds=["outcome"], names=["max_height"])
        top = float(long.value.max())
        # The optimum: the nominal design's stutter-free search is not needed here; 0.5 % above the
        # best episode makes "within 1 %" reachable and "within 0.1 %" not.
        design = np.array([5760.0, 0.01])
        commands = np.zeros(100)
        optimum = joint(problem, design, commands, top * 1.005, top * 1.005,
                        "de design x de bang-bang + polish, restarts (test)", 1, 0.0,
                        (top * 1.005, top * 1.004), (top * 1.005, top * 1.003))
        assert store.write_truth(optimum)
        narrow = DesignProblem.from_config(cfg)
        from pogo_cli.tasks.design.truth import current_value

        # The search's method and its design's own height: `pogo optimum` reuses it as it is.
        store.write_truth(current_value(narrow, design_optimum(narrow, {"spring_k": 3605.29, "zeta": 0.0}, 0.0, 0.0,
                                                              "differential_evolution+nelder-mead x4", 1, 0.0)))
        assert heights.max() <= top * 1.005
    finally:
        store.close()
    return path, problem


def test_codesign_table_against_hand_computations(codesign_db, capsys):
    path, problem = codesign_db
    code, out, err = run_cli(capsys, "report", "--table", "codesign", "--format", "json", "--db", path)
    assert code == 0, err
    rows = json.loads(out)
    methods = [r["method"] for r in rows]
    assert methods == ["alternating (cmaes designer)", "distribution", "nested", "as-action",
                       "stutter command, optimum of space=narrow"]
    store = Store.open(path)
    try:
        optimum = _stored_joint(store, problem)
        runs = store.finished_runs()
        recs = store.recommendation_frame(runs.experiment_id.unique())
        long = store.episode_values(kinds=["outcome", "episode"], names=["max_height", "budget_spent"])
    finally:
        store.close()
    for row, (eid, mine) in zip(rows, runs.groupby("experiment_id")):
        assert row["experiment_id"] == eid and row["budget_steps"] == 1200 and row["seeds"] == 2
        regret = optimum.value - mine.recommended_reward.to_numpy()
        assert row["regret_mean"] == pytest.approx(regret.mean(), rel=1e-12)
        assert row["regret_std"] == pytest.approx(regret.std(), rel=1e-12, abs=1e-15)
        ks = recs[(recs.experiment_id == eid) & (recs.name == "spring_k")].value.to_numpy()
        assert row["spring_k_mean"] == pytest.approx(ks.mean(), rel=1e-12)
        assert row["final_height_mean"] == pytest.approx(mine.recommended_height.mean(), rel=1e-12)
        # Steps to 1 %: each seed's first episode at >= 99 % of the optimum's height, by hand.
        reached = []
        for run_id in mine.run_id:
            wide = long[long.run_id == run_id].pivot(index="episode", columns="name", values="value")
            hit = wide[wide.max_height >= 0.99 * optimum.height]
            if len(hit):
                reached.append(hit.budget_spent.iloc[0])
        assert row["seeds_within_1pct"] == len(reached)
        if reached:
            assert row["steps_to_1pct"] == np.median(reached)
        assert row["seeds_within_0.1pct"] == 0 and row["steps_to_0.1pct"] is None
        # Above the stutter at its optimum (the reference row's height), by hand too.
        stutter = rows[-1]["final_height_mean"]
        above = []
        for run_id in mine.run_id:
            wide = long[long.run_id == run_id].pivot(index="episode", columns="name", values="value")
            hit = wide[wide.max_height > stutter]
            if len(hit):
                above.append(hit.budget_spent.iloc[0])
        assert row["steps_to_stutter"] == (np.median(above) if above else None)
        assert row["seeds_above_stutter"] == int((mine.recommended_height > stutter).sum())
    assert sum(r["seeds_within_1pct"] for r in rows[:4]) >= 1  # the best episode is within 0.5 %
    reference = rows[-1]
    # The stutter at 3605.29 N/m, zeta 0 as an episode of control=pogo: the design simulator's height.
    jump = DesignProblem.from_config(load([])).simulate([3605.29, 0.0])
    assert reference["final_height_mean"] == jump.outcomes["max_height"]
    assert reference["regret_mean"] == pytest.approx(optimum.value - jump.outcomes["max_height"], rel=1e-12)


def test_codesign_table_prints_integers_as_integers(codesign_db, capsys):
    # The reference row lacks an id and a budget: those stay blank/null, the others integers.
    import csv
    import io

    path, _ = codesign_db
    code, out, err = run_cli(capsys, "report", "--table", "codesign", "--format", "csv", "--db", path)
    assert code == 0, err
    header, *rows = list(csv.reader(io.StringIO(out)))
    counts = ["experiment_id", "budget_steps", "seeds", "seeds_within_1pct", "seeds_within_0.1pct",
              "seeds_above_stutter"]
    at = [header.index(c) for c in counts]
    for eid, row in enumerate(rows[:4], start=1):
        assert [row[i] for i in at[:3]] == [str(eid), "1200", "2"]
        assert all(row[i].isdigit() for i in at[3:]), row
    reference = rows[4]
    assert [reference[i] for i in at] == ["", "", "0", "0", "0", "0"]
    assert out.splitlines()[5].startswith(',"stutter command, optimum of space=narrow",-,,0,3605.29,,0.0,,')
    code, out, err = run_cli(capsys, "report", "--table", "codesign", "--format", "json", "--db", path)
    assert code == 0, err
    assert out.count('"budget_steps": 1200,\n') == 4 and '"budget_steps": null,\n' in out
    assert [f'"experiment_id": {i},\n' in out for i in (1, 2, 3, 4)] == [True] * 4
    assert '"experiment_id": null,\n' in out and "1200.0" not in out and '"seeds": 2.0' not in out
    for row in json.loads(out):
        assert all(row[c] is None or type(row[c]) is int for c in counts), row


def test_report_all_on_codesign_runs_only_says_what_the_database_holds(codesign_db, capsys, tmp_path):
    path, _ = codesign_db
    code, out, err = run_cli(capsys, "report", "--all", "--out", str(tmp_path), "--db", path)
    assert code == 0, err
    why = ("no finished design-task runs in the database, only 4 co-design experiments (--table codesign); "
           "run `pogo run -m space=narrow,broad reward=height,target`")
    lines = err.splitlines()
    for skipped in ("table learned-params", "table learners", "figure variables-vs-episode",
                    "figure learner-regret"):
        assert f"skipped {skipped}: {why}" in lines
    assert "no finished runs in the database" not in err


def test_codesign_figures_draw_from_the_database(codesign_db, capsys, tmp_path):
    path, problem = codesign_db
    figures = ("codesign-designs", "codesign-heights", "codesign-trajectory")
    for figure in figures:
        code, out, err = run_cli(capsys, "report", "--figure", figure, "--out", str(tmp_path), "--db", path)
        assert code == 0, err
    written = sorted(p.name for p in tmp_path.iterdir())
    assert written == sorted(f"{f}-narrow-pogo-{problem.config_hash[:8]}.{ext}" for f in figures
                             for ext in ("pdf", "png"))


def test_the_controllers_reports_leave_codesign_runs_out(codesign_db, capsys):
    path, _ = codesign_db
    code, out, err = run_cli(capsys, "report", "--table", "controllers", "--db", path)
    assert code == 1 and "no finished controller runs" in err


def test_a_final_rollout_above_the_joint_optimum_fails_loudly(codesign_db, capsys, tmp_path):
    import shutil

    path, problem = codesign_db
    copy = str(tmp_path / "copy.db")
    shutil.copy(path, copy)
    store = Store.open(copy)
    try:
        stored = _stored_joint(store, problem)
        low = joint(problem, stored.vector, stored.commands, 1e-6, 1e-6, stored.method, 1, 0.0)
        store.write_truth(low, replace=True)
    finally:
        store.close()
    code, out, err = run_cli(capsys, "report", "--table", "codesign", "--db", copy)
    assert code == 1 and "beats the stored joint optimum" in err and err.count("\n") == 1


def test_optimum_codesign_text_is_exact_for_a_stored_optimum(codesign_db, capsys):
    path, problem = codesign_db
    code, out, err = run_cli(capsys, "optimum", "task=control", "codesign=nested", "--db", path)
    assert code == 0, err
    store = Store.open(path)
    try:
        stored = _stored_joint(store, problem)
    finally:
        store.close()
    jump = DesignProblem.from_config(load([])).simulate([3605.29, 0.0]).outcomes["max_height"]
    end = problem.task(stored.vector).rollout(stored.commands)
    assert not end.rising_at_end and stored.uncertainty == pytest.approx(stored.value * 0.001 / 1.005, rel=1e-9)
    assert out.splitlines() == [
        "joint optimum of space narrow x open-loop trajectory on control pogo, reward max_height: de design x "
        "de bang-bang + polish, restarts (test), 1 rollouts, 0.0 s (reused stored optimum)",
        "spring_k           5760 N/m",
        "zeta               0.01",
        f"max_height         {stored.height:.9g} m",
        f"reward             {stored.value:.9g}",
        f"stutter max_height {jump:.9g} m (the fixed command at its optimum of the space: spring_k 3605.29 N/m, "
        "zeta 0)",
        f"gain               {stored.height / jump - 1:+.1%} in max height over the stutter",
        f"uncertainty        {stored.uncertainty:.3g} in the reward, {stored.height_uncertainty:.3g} m in max "
        "height (the spread of its 2 outer restarts: a regret below it is at the optimum)",
        f"end                not rising when the horizon ends ({end.end_velocity:.3g} m/s)",
        "commands           100 periods of 0.01 s (optimum_points, kind command)"]


@pytest.mark.parametrize("lowered", [False, True])
def test_seed_agreement_against_hand_computations(codesign_db, capsys, tmp_path, lowered):
    """Each variable's range over seeds, the seeds at the optimum's design (every variable within 2 %
    of its range, normalised over the space's bounds), and whether the seeds that jump within 5 % of
    the optimum's height agree (their designs' widest normalised range within 2 %). ``lowered``: the
    joint optimum's height set to the lowest final height (its value kept), so that every seed
    jumps high and each method's agreement is decided."""
    import shutil
    import sqlite3

    path, problem = codesign_db
    if lowered:
        shutil.copy(path, tmp_path / "c.db")
        path = str(tmp_path / "c.db")
        with sqlite3.connect(path) as conn:
            (low,), = conn.execute("SELECT min(value) FROM recommendation_values WHERE kind = 'outcome' AND "
                                   "name = 'max_height'").fetchall()
            conn.execute("UPDATE optima SET height = ? WHERE config LIKE '{\"task\": \"codesign\"%'", (low,))
    code, out, err = run_cli(capsys, "report", "--table", "codesign", "--format", "json", "--db", path)
    assert code == 0, err
    rows = json.loads(out)
    store = Store.open(path)
    try:
        optimum = _stored_joint(store, problem)
        runs = store.finished_runs()
        recs = store.recommendation_frame(runs.experiment_id.unique())
    finally:
        store.close()
    bounds = {v.name: (v.low, v.high) for v in problem.space.variables}
    names = list(problem.names)
    for row, (eid, mine) in zip(rows, runs.groupby("experiment_id")):
        mine = mine.sort_values("seed")
        designs = np.array([[recs[(recs.experiment_id == eid) & (recs.seed == s) & (recs.name == n)].value.iloc[0]
                             for n in names] for s in mine.seed])
        unit = np.array([[(d[j] - bounds[n][0]) / (bounds[n][1] - bounds[n][0]) for j, n in enumerate(names)]
                         for d in designs])
        best = np.array([(optimum.vector[j] - bounds[n][0]) / (bounds[n][1] - bounds[n][0])
                         for j, n in enumerate(names)])
        for j, n in enumerate(names):
            assert row[f"{n}_range"] == pytest.approx(designs[:, j].max() - designs[:, j].min(), rel=1e-12, abs=1e-12)
        at = [bool(np.all(np.abs(u - best) <= 0.02 + 1e-9)) for u in unit]
        assert row["seeds_at_optimum_design"] == sum(at)
        assert row["fraction_at_optimum_design"] == pytest.approx(sum(at) / len(at), rel=1e-12)
        high = mine.recommended_height.to_numpy() >= 0.95 * optimum.height
        assert row["high_seeds"] == int(high.sum())
        if high.sum() >= 2:
            spread = max(unit[high, j].max() - unit[high, j].min() for j in range(len(names)))
            assert row["high_seeds_spread"] == pytest.approx(spread, rel=1e-9, abs=1e-12)
            assert row["high_seeds_agree"] == (spread <= 0.02)
        else:
            assert row["high_seeds_spread"] is None and row["high_seeds_agree"] is None
    assert rows[-1]["high_seeds"] == 0 and rows[-1]["high_seeds_agree"] is None
    if lowered:
        assert [r["high_seeds"] for r in rows[:4]] == [2] * 4
        assert all(isinstance(r["high_seeds_agree"], bool) for r in rows[:4])


def test_the_codesign_table_says_where_the_designers_rollouts_went(codesign_db, capsys):
    path, _ = codesign_db
    code, out, err = run_cli(capsys, "report", "--table", "codesign", "--format", "json", "--db", path)
    assert code == 0, err
    rows = json.loads(out)
    # alternating: 3 updates of 3 rollouts of 100 steps, from the budget; the others: nested's
    # candidates' judging rollouts (evaluations too), none for distribution and as-action.
    assert [r["designer_budget"] for r in rows] == ["shared", "-", "-", "-", "-"]
    store = Store.open(path)
    try:
        long = store.episode_values(kinds=["episode"], names=["steps", "phase"])
    finally:
        store.close()
    wide = long.pivot_table(index=["experiment_id", "run_id", "episode"], columns="name", values="value").reset_index()
    for row in rows[:4]:
        mine = wide[wide.experiment_id == row["experiment_id"]]
        per_run = mine[mine.phase == 1.0].groupby("run_id").steps.sum().reindex(mine.run_id.unique(), fill_value=0)
        assert row["evaluation_steps_per_seed"] == pytest.approx(per_run.mean(), rel=1e-12)
    assert rows[0]["evaluation_steps_per_seed"] == 300.0


def test_the_budget_table_counts_the_designers_rollouts_apart(codesign_db, capsys, tmp_path):
    """Co-design rows of `--table budget`: the budget is codesign.steps, and the simulated steps add
    the design rollouts that codesign.designer_budget=apart keeps beside it."""
    import csv
    import io
    import shutil

    from pogo_cli.cli.main import main

    path, _ = codesign_db
    db = str(tmp_path / "apart.db")
    shutil.copy(path, db)
    with pytest.raises(SystemExit) as info:
        main(["run", *method_overrides("alternating", "codesign.designer_budget=apart"), "seeds.count=2",
              "n_jobs=1", "--quiet", "--db", db])
    assert info.value.code in (0, None)
    code, out, err = run_cli(capsys, "report", "--table", "budget", "--format", "csv", "--db", db)
    assert code == 0, err
    rows = list(csv.DictReader(io.StringIO(out)))
    assert [r["kind"] for r in rows] == ["codesign"] * 5
    by_series = {r["series"]: r for r in rows}
    shared = by_series["alternating (cmaes designer), td3"]
    assert shared["budget_steps"] == "1200" and float(shared["simulated_steps_per_seed"]) == 1200.0
    apart = next(r for name, r in by_series.items() if "designer_budget" in name)
    assert apart["series"] == 'alternating (cmaes designer), td3, codesign.designer_budget="apart"'
    # 1200 controller steps; an update after each 300 but the last: 3 of 3 rollouts of 100 steps.
    assert apart["budget_steps"] == "1200" and float(apart["steps_per_seed"]) == 1200.0
    assert float(apart["simulated_steps_per_seed"]) == 2100.0
