"""The interactive figures of `pogo report --html` (reports.interactive) on a database of every kind
of experiment: which figures there are, that each trace names its experiment, the subsampling
bounds against the stored values, the parallel coordinates' axes, the Pareto hover text."""

import json
from datetime import datetime, timezone
from functools import partial

import numpy as np
import plotly.graph_objects as go
import pytest
from test_codesign import method_overrides

from pogo_cli.cli.main import main
from pogo_cli.config.loader import load
from pogo_cli.core import pareto as pareto_core
from pogo_cli.core.results import SeedResult
from pogo_cli.experiments.spec import build_run_spec
from pogo_cli.reports import build
from pogo_cli.reports.interactive import (
    PARCOORDS_EPISODES,
    SEED_POINTS,
    TRAJECTORY_POINTS,
    display_values,
    interactive_figures,
    strided,
)
from pogo_cli.store import Store

from fixture_db import CONTROL_COMMANDS, add_controller
from fixture_db import build as build_design_db

#: The long experiment: more episodes per seed than a curve shows (not a multiple of the stride).
LONG, LONG_EPISODES, LONG_SEEDS = "long-random", 1234, 2
CODESIGN = method_overrides("as-action")


def _pogo(*args: str) -> None:
    with pytest.raises(SystemExit) as info:
        main(list(args))
    assert info.value.code in (0, None), args


@pytest.fixture(scope="module")
def mixed_db(tmp_path_factory):
    """tests/fixture_db.py's three TD3 experiments (3 seeds x 5 episodes) and controller (2 seeds,
    with its trajectory optimum); a random one of LONG_EPISODES episodes x 2 seeds; a
    multi-objective random one (2 seeds x 20) with a coarse reference front; an as-action
    co-design one (2 seeds) with a synthetic joint optimum above it."""
    from pogo_cli.tasks.codesign.problem import CodesignProblem
    from pogo_cli.tasks.codesign.truth import joint
    from pogo_cli.tasks.design import front

    db = str(tmp_path_factory.mktemp("interactive") / "mixed.db")
    store = build_design_db(db)
    add_controller(store)
    spec = build_run_spec(["space=narrow", "reward=height", "agent=random", f"seeds.count={LONG_SEEDS}",
                           f"episodes={LONG_EPISODES}", f"name={LONG}"])
    record = store.open_experiment(spec)
    rng = np.random.default_rng(1)
    now = datetime(2026, 1, 1, tzinfo=timezone.utc)
    n = LONG_EPISODES
    for seed in spec.seeds:
        heights = rng.uniform(0.05, 0.12, n)
        sums = np.column_stack([heights * 500, heights * 400, np.full(n, -0.719), np.full(n, 0.007)])
        design = np.column_stack([rng.uniform(2000, 8000, n), rng.uniform(0, 0.02, n)])
        store.write_seed(record.id, SeedResult(seed, ("spring_k", "zeta"), design, heights, heights.copy(), sums,
                                               now, now, 1.0))
    store.close()
    _pogo("run", "space=narrow", "reward=height-energy", "agent=random", "seeds.count=2", "episodes=20", "n_jobs=1",
          "--quiet", "--db", db)
    with pytest.MonkeyPatch.context() as patch:  # a coarse front: seconds, not minutes
        patch.setattr(front, "find_reference_front",
                      partial(front.find_reference_front, points=3, grid=41, popsize=5, maxiter=10))
        _pogo("optimum", "space=narrow", "reward=height-energy", "--db", db)
    _pogo("run", *CODESIGN, "seeds.count=2", "n_jobs=1", "--quiet", "--db", db)
    store = Store.open(db)
    try:
        problem = CodesignProblem.from_config(load(CODESIGN))
        top = 1.005 * float(store.episode_values(kinds=["outcome"], names=["max_height"]).value.max())
        assert store.write_truth(joint(problem, np.array([5760.0, 0.01]), np.zeros(100), top, top, "test", 1, 0.0,
                                       (top, top), (top, top)))
    finally:
        store.close()
    return db


def _data(db) -> build.ReportData:
    return build.ReportData(load([]), Store.open_existing(db))


@pytest.fixture(scope="module")
def made(mixed_db):
    """(the figures by id, the stored experiments, the ReportData they came from)."""
    data = _data(mixed_db)
    figures = interactive_figures(data)
    ids = [f.id for f in figures]
    assert len(ids) == len(set(ids))
    return {f.id: f for f in figures}, data.all_experiments, data


def _id_of(experiments, name: str) -> int:
    return int(experiments[experiments.name == name].id.iloc[0])


def test_each_kind_of_experiment_gets_its_figures(made):
    figures, exps, data = made
    design = data.experiments
    sections = {f.section for f in figures.values()}
    assert sections == {"paper", "learners", "pareto", "controllers", "codesign"}
    paper = set(data.paper_learner_experiments.id)
    for exp_id in design.id:
        section = "paper" if exp_id in paper else "learners"
        assert figures[f"interactive-height-e{exp_id}"].section == section
        assert figures[f"interactive-parcoords-e{exp_id}"].section == section
    assert len(paper) == 3 and len(design) == 5
    multi = _id_of(exps, "narrow-height-energy-random")
    assert figures[f"interactive-pareto-e{multi}"].section == "pareto"
    controller = int(data.control_experiments.id.iloc[0])
    assert figures[f"interactive-control-e{controller}"].section == "controllers"
    assert [f.section for f in figures.values()].count("codesign") == 1
    assert [f.section for f in figures.values()].count("pareto") == 1
    for figure in figures.values():
        assert figure.title and figure.caption and figure.figure["layout"]["hovermode"] == "closest"


def test_every_figure_is_json_and_valid_plotly(made):
    figures, _, _ = made
    for figure in figures.values():
        text = json.dumps(figure.figure, allow_nan=False)  # JSON.parse reads no NaN
        assert json.loads(text) == figure.figure
        go.Figure(figure.figure)  # every property is plotly's (raises on a misspelt one)


def test_every_experiment_trace_names_an_experiment_of_the_database(made):
    figures, exps, data = made
    names = set(exps.name)
    runs = data.store.finished_runs().merge(exps[["id", "name"]], left_on="experiment_id", right_on="id")
    seeds = {name: set(group.seed) for name, group in runs.groupby("name")}
    unowned = []
    for figure in figures.values():
        for trace in figure.figure["data"]:
            meta = trace.get("meta")
            if meta is None:
                unowned.append(trace["name"])
                continue
            assert meta["experiment"] in names
            if trace["type"] != "parcoords":  # which has no legend
                assert trace["legendgroup"] == meta["experiment"]
            assert meta["seed"] is None or meta["seed"] in seeds[meta["experiment"]]
    # Only the references belong to no experiment: optima, the stutter, the reference front.
    assert unowned and all(n.startswith(("trajectory optimum", "stutter command", "reference front", "joint optimum"))
                           for n in unowned), unowned


def _stored_heights(data, exp_id) -> dict:
    long = data.store.episode_values([exp_id], kinds=["outcome"], names=["max_height"], finished_only=True)
    return {int(seed): g.sort_values("episode").value.to_numpy() for seed, g in long.groupby("seed")}


def test_height_curves_keep_at_most_400_points_per_seed_and_the_last_episode(made):
    figures, exps, data = made
    exp_id = _id_of(exps, LONG)
    stored = _stored_heights(data, exp_id)
    traces = figures[f"interactive-height-e{exp_id}"].figure["data"]
    seeds = [t for t in traces if t["meta"]["seed"] is not None]
    assert sorted(t["meta"]["seed"] for t in seeds) == sorted(stored) and len(seeds) == LONG_SEEDS
    for trace in seeds:
        x = np.array(trace["x"])
        assert 300 < len(x) <= SEED_POINTS and len(trace["y"]) == len(x)
        assert x[0] == 0 and x[-1] == LONG_EPISODES - 1 and (np.diff(x) > 0).all()
        # Evenly strided: gaps of the stride, rounded either way.
        assert set(np.diff(x)) <= {LONG_EPISODES // SEED_POINTS, LONG_EPISODES // SEED_POINTS + 1}
        np.testing.assert_allclose(trace["y"], stored[trace["meta"]["seed"]][x], rtol=5e-6)
        assert f"seed {trace['meta']['seed']}" in trace["hovertemplate"] and "episode %{x}" in trace["hovertemplate"]
    median, = [t for t in traces if t["meta"]["seed"] is None]
    x = np.array(median["x"])
    assert x[-1] == LONG_EPISODES - 1 and len(x) <= SEED_POINTS
    np.testing.assert_allclose(median["y"], np.median(np.vstack(list(stored.values())), axis=0)[x], rtol=5e-6)
    # A short experiment keeps every episode.
    short = _id_of(exps, "narrow-height-td3")
    stored = _stored_heights(data, short)
    for trace in figures[f"interactive-height-e{short}"].figure["data"]:
        if trace["meta"]["seed"] is not None:
            assert trace["x"] == list(range(5))
            np.testing.assert_allclose(trace["y"], stored[trace["meta"]["seed"]], rtol=5e-6)


def test_parallel_coordinates_show_only_what_varies(made):
    figures, exps, data = made
    for exp_id in data.experiments.id:
        trace, = figures[f"interactive-parcoords-e{exp_id}"].figure["data"]
        labels = [d["label"] for d in trace["dimensions"]]
        assert labels[:3] == ["spring_k (N/m)", "zeta", "max_height (m)"]
        # The fixture's last two sums are constant (-0.719 m, 0.007 m/s in every episode).
        assert not any(label.startswith(("sum_xa ", "sum_xadot ")) for label in labels)
        lines = {len(d["values"]) for d in trace["dimensions"]}
        assert len(lines) == 1 and lines.pop() <= PARCOORDS_EPISODES
        for dimension in trace["dimensions"]:
            values = [v for v in dimension["values"] if v is not None]
            assert min(values) < max(values), dimension["label"]
    # The long experiment: an equal share per seed, each seed's last episode among them.
    exp_id = _id_of(exps, LONG)
    trace, = figures[f"interactive-parcoords-e{exp_id}"].figure["data"]
    heights = next(d["values"] for d in trace["dimensions"] if d["label"] == "max_height (m)")
    assert len(heights) == PARCOORDS_EPISODES
    stored = _stored_heights(data, exp_id)
    per_seed = PARCOORDS_EPISODES // LONG_SEEDS
    runs = data.store.finished_runs()
    in_run_order = runs[runs.experiment_id == exp_id].sort_values("run_id").seed
    for index, seed in enumerate(in_run_order):
        mine = heights[index * per_seed:(index + 1) * per_seed]
        at = strided(LONG_EPISODES, per_seed)
        assert at[-1] == LONG_EPISODES - 1
        np.testing.assert_allclose(mine, stored[seed][at], rtol=5e-6)
    # The multi-objective experiment's outcomes that vary are axes too, with their units.
    multi = _id_of(exps, "narrow-height-energy-random")
    labels = [d["label"] for d in figures[f"interactive-parcoords-e{multi}"].figure["data"][0]["dimensions"]]
    assert {"energy (J)", "objective energy (J)", "objective height (m)"} <= set(labels)


def test_the_pareto_figure_gives_each_points_design(made):
    figures, exps, data = made
    exp_id = _id_of(exps, "narrow-height-energy-random")
    traces = figures[f"interactive-pareto-e{exp_id}"].figure["data"]
    layout = figures[f"interactive-pareto-e{exp_id}"].figure["layout"]
    assert (layout["xaxis"]["title"]["text"], layout["yaxis"]["title"]["text"]) == ("energy (J)", "height (m)")
    case, = data.pareto_cases.values()
    exp, = case
    for trace in traces:
        assert trace["text"] and len(trace["text"]) == len(trace["x"]) == len(trace["y"])
        for text, energy, height in zip(trace["text"], trace["x"], trace["y"]):
            assert "spring_k = " in text and " N/m" in text and "zeta = " in text
            assert f"height = {height:.6g} m" in text and f"energy = {energy:.6g} J" in text
    combined, = [t for t in traces if t["name"].startswith("front of all")]
    points = np.vstack([s.points for s in exp.seeds])
    expected = points[pareto_core.non_dominated(points, exp.directions)]
    expected = expected[np.argsort(expected[:, 1], kind="stable")]
    np.testing.assert_allclose(combined["x"], expected[:, 1], rtol=5e-6)
    np.testing.assert_allclose(combined["y"], expected[:, 0], rtol=5e-6)
    reference, = [t for t in traces if t["name"] == "reference front"]
    assert len(reference["x"]) == len(exp.front)
    seeds = [t for t in traces if t.get("meta") and t["meta"]["seed"] is not None]
    assert sorted(t["meta"]["seed"] for t in seeds) == sorted(s.seed for s in exp.seeds)


def test_the_controller_figure_draws_each_stored_rollout_beside_the_optimum_and_the_stutter(made):
    figures, _, data = made
    exp, = data.controller_cases("controllers")
    traces = figures[f"interactive-control-e{exp.experiment_id}"].figure["data"]
    names = [t["name"] for t in traces]
    assert names[-2].startswith("trajectory optimum") and names[-1].startswith("stutter command")
    long = data.store.rollout_values([exp.experiment_id])
    stored_x = {int(seed): g[(g.kind == "sample") & (g.name == "x")].sort_values("index").value.to_numpy()
                for seed, g in long.groupby("seed")}
    seeds = traces[:-2]
    assert sorted(t["meta"]["seed"] for t in seeds) == sorted(stored_x) and len(seeds) == len(CONTROL_COMMANDS)
    for trace in traces:
        assert len(trace["x"]) <= TRAJECTORY_POINTS and (np.diff(trace["x"]) > 0).all()
    for trace in seeds:  # each rollout's peak is kept
        assert max(trace["y"]) == pytest.approx(stored_x[trace["meta"]["seed"]].max(), rel=5e-6)
    stutter = exp.task.stutter_rollout(exp.command).outcomes["max_height"]
    assert max(traces[-1]["y"]) == pytest.approx(stutter, rel=5e-6)
    assert max(traces[-2]["y"]) == pytest.approx(exp.optimum.height, rel=5e-6)


def test_the_codesign_figure_is_each_seeds_final_design(made):
    figures, _, data = made
    (key, case), = data.codesign_cases("codesign").items()
    exp, = case
    figure = figures[f"interactive-codesign-{key[:12]}"].figure
    trace = next(t for t in figure["data"] if t.get("meta"))
    assert trace["meta"] == {"experiment": exp.name, "seed": None}
    np.testing.assert_allclose(trace["x"], exp.designs[:, 0], rtol=5e-6)
    np.testing.assert_allclose(trace["y"], exp.designs[:, 1], rtol=5e-6)
    for text, seed, height in zip(trace["text"], exp.seeds, exp.heights):
        assert f"seed {seed}" in text and f"final max height = {height:.6g} m" in text
    assert figure["layout"]["xaxis"]["title"]["text"] == "spring_k (N/m)"


def test_a_database_of_design_runs_only_gets_their_figures(tmp_path):
    build_design_db(tmp_path / "design.db").close()
    figures = interactive_figures(_data(str(tmp_path / "design.db")))
    assert {f.section for f in figures} == {"paper"} and len(figures) == 6
    assert interactive_figures(build.ReportData(load([]), None)) == []


def test_display_values_round_to_six_significant_digits():
    values = display_values([0.1234567891, 123456789.0, -0.000012345678, 0.0, np.nan, np.inf, 5760.0])
    assert values == [0.123457, 123457000.0, -1.23457e-05, 0.0, None, None, 5760.0]
    assert json.dumps(values) == "[0.123457, 123457000.0, -1.23457e-05, 0.0, null, null, 5760.0]"


def test_strided_keeps_the_ends_and_the_peak():
    at = strided(1234, 400)
    assert len(at) == 400 and at[0] == 0 and at[-1] == 1233
    assert strided(7, 400).tolist() == list(range(7))
    peak = strided(1000, 10, keep=[501])
    assert 501 in peak and len(peak) <= 10 and peak[0] == 0 and peak[-1] == 999
