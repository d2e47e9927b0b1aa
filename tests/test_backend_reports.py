"""Every table and figure is the same on SQLite and PostgreSQL.

PostgreSQL's JSONB keeps a mapping's keys in its own order (shortest first),
not in the order they were written, so a stored design or config read by
position draws the wrong design there (issue 14: the co-design figure said
"k 0 N/m, pause 11520000 ms"). One database is built on SQLite, copied to a
real PostgreSQL server with `pogo db copy`, and every table (every format)
and every figure (its texts and drawn data) is compared between the two.
"""

import json

import numpy as np
import pytest

from pogo_cli.config.loader import load
from pogo_cli.config.loader import load_problem as load_problem
from pogo_cli.reports import build
from pogo_cli.store import Store
from pogo_cli.tasks.design.truth import METHOD, optimum

import fixture_db
from clihelp import run_cli

CODESIGN = {"spring_k": 11520.0, "zeta": 0.0, "pause": 0.229, "stroke_down": 0.008, "stroke_up": 0.008}


@pytest.fixture(scope="module")
def databases(tmp_path_factory, pg_server):
    """(SQLite path, PostgreSQL URL) holding the same rows."""

    from pogo_cli.store.copy import copy_database

    path = tmp_path_factory.mktemp("backends") / "reports.db"
    store = fixture_db.build(path)
    store.write_truth(optimum(load_problem(["space=narrow"]), {"spring_k": 3605.0, "zeta": 0.0}, 0.1172, 0.1172,
                              "hand", 10, 0.5))
    # Under the search's own method name and with its design's own height, so that `pogo optimum`
    # reuses it (no 30 s search; one whose design does not give its value is searched again).
    from pogo_cli.tasks.design.truth import current_value

    codesign = load_problem(["space=codesign"])
    store.write_truth(current_value(codesign, optimum(codesign, dict(CODESIGN), 0.0, 0.0, METHOD, 10, 0.5)))
    store.close()
    from pogo_cli.experiments import orchestrate
    from pogo_cli.experiments import sweep as sweeps
    from pogo_cli.experiments.spec import build_run_spec
    from pogo_cli.tasks.design import front

    store = Store.open(str(path))
    for space in ("narrow", "broad"):
        sweeps.run_sweep(sweeps.sweep_spec([f"space={space}"], 5), store)
    try:  # a multi-objective experiment and a coarse reference front: the pareto table and figures
        mo = ["space=narrow", "reward=height-energy"]
        orchestrate.run_experiment(build_run_spec([*mo, "agent=random", "seeds.count=2", "episodes=10",
                                                   "n_jobs=1"]), store, progress=False)
        problem = load_problem(mo)
        store.write_truth(front.find_reference_front(problem, points=2, grid=21, popsize=5, maxiter=5))
        # narrow-height-td3's twin on the other TD3 backend: the backends table.
        other = "sb3" if load([]).agent.backend == "fused" else "fused"
        orchestrate.run_experiment(build_run_spec([f"agent.backend={other}", "seeds.count=2",
                                                   f"episodes={fixture_db.EPISODES}", "n_jobs=1",
                                                   f"name=narrow-height-td3-{other}"]), store, progress=False)
        # A controller and its trajectory optimum: the controllers table and the control figures.
        from pogo_cli.tasks.control.truth import find_trajectory_optimum

        control = build_run_spec(["task=control", "agent=ppo", "agent.n_steps=200", "agent.batch_size=50",
                                  "agent.n_epochs=2", "episodes=3", "seeds.count=2", "n_jobs=1"])
        orchestrate.run_experiment(control, store, progress=False)
        # The same controller at a second budget: the budget table's series and its figure.
        orchestrate.run_experiment(build_run_spec(["task=control", "agent=ppo", "agent.n_steps=200",
                                                   "agent.batch_size=50", "agent.n_epochs=2", "episodes=4",
                                                   "seeds.count=2", "n_jobs=1"]), store, progress=False)
        store.write_truth(find_trajectory_optimum(
            control.task, restarts=2, max_restarts=2, de_evaluations=600, switch_evaluations=100,
            period_evaluations=800))
        # A co-design experiment and its joint optimum (which weighs the stored results): the
        # codesign table and figures.
        from test_codesign import method_overrides

        from pogo_cli.core.truth import stored_or_found as joint_optimum

        codesign = build_run_spec([*method_overrides("as-action"), "seeds.count=2", "n_jobs=1"])
        orchestrate.run_experiment(codesign, store, progress=False)
        joint_optimum(codesign.task, store, outer_popsize=2, outer_generations=1, inner_evaluations=300,
                      polish_evaluations=2, finalists=1, outer_restarts=1, restarts=1, max_restarts=1,
                      de_evaluations=500, switch_evaluations=50, period_evaluations=200,
                      screen_evaluations=200, screened=1)
    finally:
        orchestrate.shutdown_workers()
        store.close()
    url = pg_server.create_database()
    src, dst = Store.open_existing(str(path)), Store.open(url)
    try:
        copy_database(src, dst)
    finally:
        src.close()
        dst.close()
    return str(path), url


def test_jsonb_really_reorders_the_stored_design(databases):
    from sqlalchemy import text

    _, url = databases
    store = Store.open_existing(url)
    try:
        with store.engine.connect() as conn:
            raw = conn.execute(text("SELECT design::text FROM optima WHERE space = 'codesign'")).scalar_one()
    finally:
        store.close()
    # The premise of this file: the server hands the keys back in another order.
    assert list(json.loads(raw)) != list(CODESIGN)


@pytest.mark.parametrize("name", build.TABLES)
@pytest.mark.parametrize("fmt", ["text", "csv", "json", "markdown", "latex"])
def test_every_table_is_the_same_on_both(databases, capsys, name, fmt):
    sqlite, postgres = (run_cli(capsys, "report", "--table", name, "--format", fmt, "--db", db)
                        for db in databases)
    assert sqlite == postgres
    assert sqlite[0] == 0, sqlite


def _signature(fig) -> list:
    """What a figure shows: every axes' texts, lines, collections and images."""
    shown = []
    for ax in fig.axes:
        shown.append(("title", ax.get_title(), ax.get_xlabel(), ax.get_ylabel()))
        legend = ax.get_legend()
        if legend is not None:
            shown.append(("legend", [t.get_text() for t in legend.get_texts()]))
        shown += [("text", t.get_text()) for t in ax.texts]
        shown += [("line", line.get_label(), np.asarray(line.get_xydata()).round(12).tolist())
                  for line in ax.lines]
        for collection in ax.collections:
            offsets = np.asarray(collection.get_offsets()).round(12).tolist()
            array = collection.get_array()
            values = None if array is None else np.asarray(array).round(12).tolist()
            shown.append(("collection", type(collection).__name__, offsets, values))
        shown += [("image", np.asarray(im.get_array()).round(12).tolist()) for im in ax.images]
    return shown


@pytest.mark.parametrize("name", build.FIGURES)
def test_every_figure_draws_the_same_on_both(databases, name):
    import matplotlib.pyplot as plt

    drawn = []
    for db in databases:
        data = build.ReportData(load([]), Store.open_existing(db))
        try:
            pairs = build.draw(name, data)
        except build.MissingData as exc:
            drawn.append(("missing", str(exc)))
            continue
        drawn.append([(stem, _signature(fig)) for stem, fig in pairs])
        for _, fig in pairs:
            plt.close(fig)
    assert drawn[0] == drawn[1]
    assert drawn[0][0] != "missing" or name in ("learner-ecdf", "learner-regret"), drawn[0]


def test_the_codesign_figure_draws_the_stored_design_on_postgresql(databases):
    import matplotlib.pyplot as plt

    _, url = databases
    (stem, fig), = build.draw("codesign-jump", build.ReportData(load([]), Store.open_existing(url)))
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert legend[0] == "co-designed: k 11520 N/m, pause 229 ms, strokes 8.0/8.0 mm (0.1396 m)"
    codesigned = fig.axes[0].lines[0].get_ydata()
    assert abs(codesigned.max() - 0.1396) < 1e-3  # the drawn jump is the quoted one
    plt.close(fig)


def test_pogo_optimum_prints_the_design_in_the_spaces_order_on_both(databases, capsys):
    outputs = []
    for db in databases:
        code, text_out, err = run_cli(capsys, "optimum", "space=codesign", "--db", db)
        assert (code, err) == (0, ""), err
        code, json_out, err = run_cli(capsys, "optimum", "space=codesign", "--format", "json", "--db", db)
        assert (code, err) == (0, ""), err
        outputs.append((text_out, json_out))
    assert outputs[0] == outputs[1]
    text_out, json_out = outputs[1]
    assert [line.split()[0] for line in text_out.splitlines()[1:]] == [
        "spring_k", "zeta", "pause", "stroke_down", "stroke_up", "max_height", "reward", "bounded:"]
    # 11520 N/m is the space's bound, not a physical limit; 8 mm strokes are the actuator's travel.
    assert text_out.splitlines()[-1] == ("bounded: on spring_k high (11520 N/m); the optimum of the bounded "
                                         "space, not a physical limit")
    assert list(json.loads(json_out)["design"]) == list(CODESIGN)
    assert json.loads(json_out)["design"] == CODESIGN


def test_a_stored_design_missing_a_variable_is_a_runtime_fault():
    from pogo_cli.errors import RuntimeFault

    narrow = load_problem(["space=narrow"])
    found = optimum(narrow, {"spring_k": 1.0}, 0.1, 0.1, "hand", 1, 0.0)
    with pytest.raises(RuntimeFault, match=r"variables \['spring_k'\], not the space's \['spring_k', 'zeta'\]"):
        found.values(["spring_k", "zeta"])
    assert optimum(narrow, {"zeta": 2.0, "spring_k": 1.0}, 0.1, 0.1, "hand", 1, 0.0).values(["spring_k", "zeta"]) == \
        [1.0, 2.0]


def test_no_message_prints_a_servers_password(pg_server, tmp_path, capsys):
    from pgserver import PASSWORD

    name = pg_server.create_database().rsplit("/", 1)[1]
    url = pg_server.password_url(name)
    assert run_cli(capsys, "run", "agent=random", "seeds.count=1", "episodes=3", "n_jobs=1", "--quiet",
                   "--db", url)[0] == 0
    source = str(tmp_path / "src.db")
    assert run_cli(capsys, "run", "agent=random", "seeds.count=1", "episodes=3", "n_jobs=1", "--quiet",
                   "--db", source)[0] == 0
    code, _, err = run_cli(capsys, "db", "copy", source, url)
    assert code == 2 and PASSWORD not in err and ":***@" in err, err
    assert err.endswith("the destination already holds pogo data; db copy writes only into an empty database\n")
