"""`pogo report --table pareto` and the pareto figures: hand-computed cases, then the CLI end to end
on a small database (narrow space, random and nsga2, 3 seeds x 30 episodes, a coarse reference front)."""

import json
import shlex
import shutil
import sqlite3
from contextlib import closing
from functools import partial

import numpy as np
import pytest

from pogo_cli.cli.main import main
from pogo_cli.config import stored_configs
from pogo_cli.config.loader import load
from pogo_cli.config.loader import load_problem as load_problem
from pogo_cli.core import pareto
from pogo_cli.reports import build, figures
from pogo_cli.reports.pareto import (
    PARETO_COLUMNS,
    REGRET_FLOOR,
    ParetoExperiment,
    ParetoSeed,
    checkpoints,
    pareto_row,
    reference_text,
    regret_bands,
)
from pogo_cli.tasks.design.truth import optimum

from clihelp import assert_usage_error, run_cli

DIRECTIONS = ("maximize", "minimize")
NARROW_BEST = optimum(load_problem(["space=narrow"]), {"spring_k": 3605.291416357425, "zeta": 0.0},
                      0.11682895036833298, 0.11682895036833298, "hand", 10, 0.5)


# -- by hand -----------------------------------------------------------------------------------

def _hand_experiment(*points):
    # Maximise the first objective, minimise the second; reference point (0, 1); reference front
    # {(1, 0)}, of hypervolume 1 x 1 = 1.
    seeds = tuple(ParetoSeed(i + 1, np.array(p, dtype=float), float(i + 2)) for i, p in enumerate(points))
    return ParetoExperiment(1, "x", "random", "narrow", "two", ("a", "b"), DIRECTIONS, ("m", "J"), (0.0, 1.0),
                            np.array([[1.0, 0.0]]), seeds)


def test_pareto_row_by_hand():
    exp = _hand_experiment([[0.5, 0.5]],                       # HV 0.5 x 0.5 = 0.25: regret 0.75
                           [[1.0, 0.5], [0.5, 0.0], [0.4, 0.6]],  # 0.5 + 0.5 - 0.25 = 0.75: 0.25
                           [[np.nan, np.nan], [0.2, 0.9]])     # a failed evaluation; 0.02: 0.98
    row = pareto_row(exp)
    assert list(row) == PARETO_COLUMNS
    assert (row["seeds"], row["evaluations"], row["reference_point"]) == (3, 3, "a 0 m, b 1 J")
    assert row["reference_hypervolume"] == 1.0
    assert row["hypervolume_median"] == pytest.approx(0.25)
    assert row["relative_regret_median"] == pytest.approx(0.75)
    # Linear interpolation of the sorted regrets 0.25, 0.75, 0.98.
    assert (row["relative_regret_q25"], row["relative_regret_q75"]) == (pytest.approx(0.5), pytest.approx(0.865))
    assert row["front_points_median"] == 1.0  # 1, 2 and 1 non-dominated points
    assert row["s_per_seed"] == 3.0  # the median of 2, 3 and 4 s
    # IGD+ of seed 1 against (1, 0), each objective divided by the front's range (0: left at 1).
    assert row["igd_plus_median"] == pytest.approx(np.hypot(0.5, 0.5))


def test_regret_bands_follow_the_evaluations_and_floor_at_the_front():
    exp = _hand_experiment([[0.5, 0.5], [1.0, 0.0], [0.1, 0.1]], [[0.5, 0.5], [0.5, 0.5], [0.5, 0.5]])
    bands = regret_bands(exp)
    assert bands.evaluations.tolist() == [1, 2, 3]
    # Seed 1 reaches the front at its second evaluation (drawn at the floor); seed 2 never moves.
    np.testing.assert_allclose(bands["median"], [0.75, (0.75 + REGRET_FLOOR) / 2, (0.75 + REGRET_FLOOR) / 2])
    np.testing.assert_allclose(bands.q25.iloc[-1], REGRET_FLOOR + 0.25 * (0.75 - REGRET_FLOOR))
    grid = checkpoints(10_000)
    assert grid[0] == 1 and grid[-1] == 10_000 and 50 <= len(grid) <= 60 and (np.diff(grid) > 0).all()


def test_reference_text_leaves_out_dimensionless_units():
    assert reference_text(("height", "energy"), (0.0, 0.5), ("m", "J")) == "height 0 m, energy 0.5 J"
    assert reference_text(("a", "b"), (1.25, 2), ("-", "")) == "a 1.25, b 2"


def test_more_objectives_draw_a_projection_without_lines():
    front = np.array([[1.0, 0.0, 2.0], [0.5, -1.0, 1.0]])
    fig = figures.pareto_front(front, [front[:1]], front, ("b (J)", "a (m)"), "nsga2", "a 0 m", "t")
    ax = fig.axes[0]
    assert [line.get_linestyle() for line in (ax.lines[0], ax.lines[-1])] == ["None", "None"]
    np.testing.assert_array_equal(ax.lines[0].get_xydata(), front[:, [1, 0]])


def test_a_multi_objective_reward_off_its_preset_gets_a_command_that_composes_it():

    config = load(["space=narrow", "reward=height-energy"]).model_dump(mode="json")
    config["reward"]["objectives"][1]["reference"] = 0.7
    command = build.ReportData(load([]), None).optimum_command(config)
    assert command is not None and command.startswith("pogo optimum space=narrow reward=height-energy ")
    assert load_problem(shlex.split(command)[2:]).config_hash == stored_configs.design_problem(config).config_hash


def test_report_data_takes_the_validated_config():
    data = build.ReportData(load(["model=paper_table"]), None)
    assert data.physics[0].gravity == 9.81
    assert data.normalised("model") == load(["model=paper_table"]).model_dump(mode="json")["model"]


# -- end to end --------------------------------------------------------------------------------

def _pogo(*args: str) -> None:
    with pytest.raises(SystemExit) as info:
        main(list(args))
    assert info.value.code in (0, None), args


@pytest.fixture(scope="module")
def dbs(tmp_path_factory):
    """{"front": MO experiments 1 (random) and 2 (nsga2) and their reference front, "nofront": the
    same without the front, "mixed": the front's database plus 3, a TD3 narrow-height experiment
    (2 seeds x 4 episodes, with a hand-made optimum), and 4, a broad random one without a front}."""
    from pogo_cli.tasks.design import front

    root = tmp_path_factory.mktemp("pareto")
    paths = {name: root / f"{name}.db" for name in ("front", "nofront", "mixed")}
    db = str(paths["front"])
    for agent in ("random", "nsga2"):
        _pogo("run", "space=narrow", "reward=height-energy", f"agent={agent}", "seeds.count=3", "episodes=30",
              "n_jobs=1", "--db", db)
    with closing(sqlite3.connect(db)) as conn, conn:  # times that print the same on every machine
        conn.execute("UPDATE runs SET wall_s = 0.25 * id")
    shutil.copy(db, paths["nofront"])
    with pytest.MonkeyPatch.context() as patch:  # a coarse front: seconds, not minutes
        patch.setattr(front, "find_reference_front",
                      partial(front.find_reference_front, points=3, grid=41, popsize=5, maxiter=10))
        _pogo("optimum", "space=narrow", "reward=height-energy", "--db", db)
    shutil.copy(db, paths["mixed"])
    mixed = str(paths["mixed"])
    _pogo("run", "space=narrow", "reward=height", "agent=td3", "seeds.count=2", "episodes=4", "n_jobs=1",
          "--db", mixed)
    _pogo("run", "space=broad", "reward=height-energy", "agent=random", "seeds.count=1", "episodes=5",
          "n_jobs=1", "--db", mixed)
    from pogo_cli.store import Store

    store = Store.open(mixed)
    store.write_truth(NARROW_BEST)
    store.close()
    return paths


def _by_hand(db):
    """Per MO experiment of ``db``: its stored config, each seed's objectives and the stored front."""
    from pogo_cli.store import Store

    store = Store.open_existing(str(db))
    try:
        exps = store.experiments()
        long = store.episode_values(kinds=["objective"], finished_only=True)
        found = {}
        for _, exp in exps[exps.reward == "height-energy"].iterrows():
            problem = stored_configs.design_problem(exp.config)
            mine = long[long.experiment_id == exp.id]
            seeds = {int(run): g.pivot(index="episode", columns="name", values="value")[["height", "energy"]]
                     .to_numpy() for run, g in mine.groupby("run_id")}
            found[exp["name"]] = (exp.config, seeds, store.find_truth("front", problem.config_hash, names=problem.names,
                                                                      reward=problem.reward).front)
        return found
    finally:
        store.close()


def test_the_table_is_each_seeds_hypervolume_by_hand(dbs, capsys):
    code, out, err = run_cli(capsys, "report", "--table", "pareto", "--format", "json", "--db", str(dbs["front"]))
    assert code == 0, err
    rows = {row["experiment"]: row for row in json.loads(out)}
    assert list(rows) == ["narrow-height-energy-random", "narrow-height-energy-nsga2"]
    for name, (config, seeds, front) in _by_hand(dbs["front"]).items():
        reference = [o["reference"] for o in config["reward"]["objectives"]]
        row = rows[name]
        hv_ref = pareto.hypervolume(front.objectives, reference, DIRECTIONS)
        assert row["reference_hypervolume"] == hv_ref == front.hypervolume
        assert row["reference_point"] == f"height 0 m, energy {reference[1]:g} J"
        assert (row["space"], row["reward"], row["seeds"], row["evaluations"]) == ("narrow", "height-energy", 3, 30)
        volumes = sorted(pareto.hypervolume(p, reference, DIRECTIONS) for p in seeds.values())
        assert row["hypervolume_median"] == volumes[1]  # one seed's, exactly
        regrets = [(hv_ref - v) / hv_ref for v in volumes]
        assert row["relative_regret_median"] == regrets[1]
        assert row["relative_regret_q25"] == pytest.approx(np.percentile(regrets, 25), rel=1e-12)
        assert row["relative_regret_q75"] == pytest.approx(np.percentile(regrets, 75), rel=1e-12)
        assert 0 < row["relative_regret_median"] < 1
        spread = np.ptp(front.objectives, axis=0)
        igd = [pareto.igd_plus(p, front.objectives, DIRECTIONS, scale=spread) for p in seeds.values()]
        assert row["igd_plus_median"] == pytest.approx(np.median(igd), rel=1e-12)
        counts = [pareto.non_dominated(p, DIRECTIONS).sum() for p in seeds.values()]
        assert row["front_points_median"] == np.median(counts)
        runs = sorted(seeds)
        assert row["s_per_seed"] == 0.25 * runs[1]  # wall_s = 0.25 * run id, set above


def test_text_header_and_every_format(dbs, capsys):
    db = str(dbs["front"])
    code, text, err = run_cli(capsys, "report", "--table", "pareto", "--db", db)
    assert (code, err) == (0, "")
    assert text.splitlines()[0] == (
        "experiment                   space   reward         agent   seeds  evaluations  reference_point        "
        "   reference_hypervolume  hypervolume_median  relative_regret_median  relative_regret_q25  "
        "relative_regret_q75  igd_plus_median  front_points_median  s_per_seed")
    assert text.splitlines()[1].split()[:6] == ["narrow-height-energy-random", "narrow", "height-energy",
                                                "random", "3", "30"]
    _, csv_out, _ = run_cli(capsys, "report", "--table", "pareto", "--format", "csv", "--db", db)
    assert csv_out.splitlines()[0] == ",".join(PARETO_COLUMNS) and len(csv_out.splitlines()) == 3
    _, md, _ = run_cli(capsys, "report", "--table", "pareto", "--format", "markdown", "--db", db)
    assert md.splitlines()[0] == "| " + " | ".join(PARETO_COLUMNS) + " |"
    _, latex, _ = run_cli(capsys, "report", "--table", "pareto", "--format", "latex", "--db", db)
    assert latex.startswith("\\begin{tabular}") and "relative\\_regret\\_median" in latex


def test_the_front_figure_draws_the_stored_front(dbs):
    from pogo_cli.store import Store

    hand = _by_hand(dbs["front"])
    data = build.ReportData(load([]), Store.open_existing(str(dbs["front"])))
    pairs = dict(build.draw("pareto", data))
    assert list(pairs) == ["pareto-narrow-height-energy-random", "pareto-narrow-height-energy-nsga2"]
    for name, (config, seeds, front) in hand.items():
        ax = pairs[f"pareto-{name}"].axes[0]
        assert (ax.get_xlabel(), ax.get_ylabel()) == ("energy (J)", "height (m)")
        reference_line = ax.lines[0]
        assert reference_line.get_color() == "k"
        np.testing.assert_array_equal(reference_line.get_xdata(), front.objectives[:, 1])
        np.testing.assert_array_equal(reference_line.get_ydata(), front.objectives[:, 0])
        everything = np.vstack(list(seeds.values()))
        union = everything[pareto.non_dominated(everything, DIRECTIONS)]
        combined = ax.lines[-1]
        assert sorted(map(tuple, combined.get_xydata())) == sorted(map(tuple, union[:, [1, 0]]))
        assert len(ax.lines) == 2 + len(seeds)  # the front, one marker set per seed, the union
        legend = ax.get_legend()
        energy = config["reward"]["objectives"][1]["reference"]
        assert legend.get_title().get_text() == f"reference point: height 0 m, energy {energy:g} J"
        agent = name.rsplit("-", 1)[1]
        assert [t.get_text() for t in legend.get_texts()] == [
            f"reference front ({front.size} points)", "each seed's front (3 seeds)",
            f"{agent}: front of all seeds ({len(union)} points)"]
    assert data.described["pareto-narrow-height-energy-nsga2"].startswith(
        "experiment 2 narrow-height-energy-nsga2 (agent nsga2, 3 seeds x 30 evaluations) against the reference "
        "front of narrow space, reward height-energy")


def test_the_regret_figure_ends_at_the_tables_regret(dbs, capsys, tmp_path):
    from pogo_cli.store import Store

    data = build.ReportData(load([]), Store.open_existing(str(dbs["front"])))
    (stem, fig), = build.draw("pareto-regret", data)
    assert stem == "pareto-regret-narrow-height-energy"
    ax = fig.axes[0]
    assert (ax.get_xscale(), ax.get_yscale()) == ("log", "log")
    table = build.table("pareto", data).set_index("agent")
    medians = {line.get_label(): line for line in ax.lines if not line.get_label().startswith("_")}
    assert list(medians) == ["random", "nsga2"]
    for agent, line in medians.items():
        x, y = line.get_xdata(), line.get_ydata()
        assert x[0] == 1 and x[-1] == 30 and len(x) <= 60
        assert y[-1] == pytest.approx(max(table.loc[agent, "relative_regret_median"], REGRET_FLOOR), rel=1e-12)
        assert (np.diff(y) <= 1e-15).all()  # more evaluations never lose volume
    code, out, err = run_cli(capsys, "report", "--figure", "pareto-regret", "--out", str(tmp_path),
                             "--db", str(dbs["front"]))
    assert code == 0, err
    assert [p.rsplit("/", 1)[1] for p in out.splitlines()] == ["pareto-regret-narrow-height-energy.png",
                                                                "pareto-regret-narrow-height-energy.pdf"]
    assert err == ("figure pareto-regret-narrow-height-energy: narrow space, reward height-energy (reference "
                   f"front hypervolume {table.reference_hypervolume.iloc[0]:.9g}): experiments 1 "
                   "narrow-height-energy-random, 2 narrow-height-energy-nsga2\n")


def test_one_experiments_pareto_figure_by_its_documented_name(dbs, capsys, tmp_path):
    # docs/results/pareto.md: `pogo report --figure pareto-codesign-height-energy-nsga2`;
    # here the narrow space's.
    db = str(dbs["front"])
    code, out, err = run_cli(capsys, "report", "--figure", "pareto-narrow-height-energy-nsga2", "--out",
                             str(tmp_path), "--db", db)
    assert code == 0, err
    assert [p.rsplit("/", 1)[1] for p in out.splitlines()] == ["pareto-narrow-height-energy-nsga2.png",
                                                                "pareto-narrow-height-energy-nsga2.pdf"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pareto-narrow-height-energy-nsga2.pdf",
                                                          "pareto-narrow-height-energy-nsga2.png"]
    assert err.startswith("figure pareto-narrow-height-energy-nsga2: experiment 2 narrow-height-energy-nsga2 "
                          "(agent nsga2, 3 seeds x 30 evaluations) against the reference front of narrow space")
    assert err.count("\n") == 1
    # The per-case regret figure by its file's name too; a name no experiment has lists those there are.
    code, out, err = run_cli(capsys, "report", "--figure", "pareto-regret-narrow-height-energy", "--out",
                             str(tmp_path), "--db", db)
    assert code == 0, err
    assert out.splitlines()[0].endswith("/pareto-regret-narrow-height-energy.png")
    code, out, err = run_cli(capsys, "report", "--figure", "pareto-nope", "--out", str(tmp_path), "--db", db)
    assert (code, out) == (1, "")
    assert err == ("pogo: error: pareto-nope: no such figure in this database; it draws "
                   "pareto-narrow-height-energy-random, pareto-narrow-height-energy-nsga2\n")
    assert_usage_error(capsys, "report", "--figure", "paretox-narrow", "--db", db,
                       contains="--figure paretox-narrow: unknown figure (valid: jump-command,")


def test_a_missing_front_names_the_command(dbs, capsys, tmp_path):
    db = str(dbs["nofront"])
    why = ("no stored reference front for narrow-height-energy-random; run "
           "`pogo optimum space=narrow reward=height-energy`")
    code, out, err = run_cli(capsys, "report", "--table", "pareto", "--db", db)
    assert (code, out, err) == (1, "", f"pogo: error: pareto: {why}\n")
    code, out, err = run_cli(capsys, "report", "--figure", "pareto-regret", "--out", str(tmp_path), "--db", db)
    assert (code, out, err) == (1, "", f"pogo: error: pareto-regret: {why}\n")


@pytest.mark.slow  # every artefact of the mixed database: about 13 s
def test_all_on_a_mixed_database(dbs, capsys, tmp_path):
    db = str(dbs["mixed"])
    # The single-objective tables judge only the TD3 experiment, never a multi-objective one.
    code, out, err = run_cli(capsys, "report", "--table", "learners", "--format", "json", "--db", db)
    assert code == 0, err
    assert [row["experiment"] for row in json.loads(out)] == ["narrow-height-td3"]
    code, out, err = run_cli(capsys, "report", "--table", "learned-designs", "--format", "json", "--db", db)
    assert code == 0, err
    assert {row["experiment"] for row in json.loads(out)} == {"narrow-height-td3"}
    code, out, err = run_cli(capsys, "report", "--table", "pareto", "--format", "csv", "--db", db)
    assert code == 0
    assert [line.split(",")[0] for line in out.splitlines()[1:]] == ["narrow-height-energy-random",
                                                                     "narrow-height-energy-nsga2"]
    assert err == ("pareto: left out experiment 4 broad-height-energy-random, which has no stored reference "
                   "front; run `pogo optimum space=broad reward=height-energy` to include it\n")
    code, out, err = run_cli(capsys, "report", "--all", "--out", str(tmp_path), "--db", db)
    assert code == 0, err
    written = {p.rsplit("/", 1)[1] for p in out.splitlines()}
    assert {"pareto.csv", "pareto.md", "pareto.tex", "learners.csv", "learner-regret-narrow-height.png",
            "pareto-narrow-height-energy-random.png", "pareto-narrow-height-energy-nsga2.pdf",
            "pareto-regret-narrow-height-energy.png"} <= written
    assert not any(name.startswith("pareto-broad") or name.startswith("pareto-regret-broad") for name in written)
    assert err.count("pareto: left out experiment 4") == 1  # one note however many reports make it


def test_seeds_that_beat_the_reference_front_are_named(dbs, capsys, tmp_path):
    from pogo_cli.reports.pareto import beaten

    assert beaten(_hand_experiment([[0.5, 0.5]], [[1.0, -0.5]])) == [2]  # HV 1.5 > 1
    db = tmp_path / "poor.db"
    shutil.copy(dbs["front"], db)
    with closing(sqlite3.connect(db)) as conn, conn:  # a front of one point: every seed beats it
        conn.execute("DELETE FROM optimum_points WHERE point > 0")
        seeds = [s for (s,) in conn.execute("SELECT seed FROM runs WHERE experiment_id = 1 ORDER BY id")]
    code, out, err = run_cli(capsys, "report", "--table", "pareto", "--format", "json", "--db", str(db))
    assert code == 0
    rows = json.loads(out)
    assert all(row["relative_regret_q75"] < 0 for row in rows)
    assert err.splitlines()[0] == (
        f"pareto: experiment 1 narrow-height-energy-random: seeds {', '.join(map(str, seeds))} beat the stored "
        "reference front (negative hypervolume regret); run `pogo optimum space=narrow reward=height-energy "
        "--refresh` to search again")
