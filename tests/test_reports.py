import csv
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from pogo_cli.config.loader import load
from pogo_cli.reports import build as reports
from pogo_cli.reports import tables

import fixture_db
from clihelp import assert_usage_error, run_cli
from presets import COMMAND, MODEL


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    path = tmp_path_factory.mktemp("reports") / "fixture.db"
    store = fixture_db.build(path)
    fixture_db.add_controller(store)  # the control figures
    from pogo_cli.experiments.sweep import run_sweep, sweep_spec

    for space in ("narrow", "broad"):
        run_sweep(sweep_spec([f"space={space}"], 11), store)
    store.close()
    return path


def _std(values):
    m = sum(values) / len(values)
    return math.sqrt(sum((v - m) ** 2 for v in values) / len(values))


def test_learned_params_csv_matches_hand_computation(db, capsys):
    code, out, err = run_cli(capsys, "report", "--table", "learned-params", "--format", "csv", "--db", str(db))
    assert code == 0 and err == ""
    lines = out.splitlines()
    assert lines[0] == ",".join(tables.LEARNED_COLUMNS)
    assert len(lines) == 4
    first = lines[1].split(",")
    assert first[:4] == ["narrow-height-td3", "narrow", "height", "3"]
    values = [float(v) for v in first[4:]]
    assert values[0] == pytest.approx(3620.0, rel=1e-15)
    assert values[1] == pytest.approx(_std([3600, 3620, 3640]), rel=1e-12)
    assert values[1] == pytest.approx(16.329931618554522, rel=1e-12)
    assert values[2:4] == [3620.0, 38.2]  # the paper's Table II
    assert values[4] == pytest.approx(0.001) and values[5] == pytest.approx(_std([0, 0.001, 0.002]))
    assert values[6:8] == [3.37e-4, 2.11e-3]
    assert values[8] == pytest.approx(0.1165) and values[9] == pytest.approx(_std([0.116, 0.1165, 0.117]))
    assert values[10:12] == [0.11645, 0.00082]
    target = lines[2].split(",")
    assert target[:3] == ["narrow-target-td3", "narrow", "target"]
    assert float(target[4]) == 8000.0 and float(target[5]) == pytest.approx(_std([7000, 8000, 9000]))


def test_learned_params_json_has_stable_keys(db, capsys):
    code, out, _ = run_cli(capsys, "report", "--table", "learned-params", "--format", "json", "--db", str(db))
    rows = json.loads(out)
    assert [list(r) for r in rows] == [tables.LEARNED_COLUMNS] * 3
    assert rows[2]["experiment"] == "broad-height-td3" and rows[2]["paper_spring_k_mean"] == 3550.0


def test_learned_params_text_and_latex_render(db, capsys):
    _, text, _ = run_cli(capsys, "report", "--table", "learned-params", "--db", str(db))
    assert text.splitlines()[1].split()[:5] == ["narrow-height-td3", "narrow", "height", "3", "3620"]
    _, latex, _ = run_cli(capsys, "report", "--table", "learned-params", "--format", "latex", "--db", str(db))
    assert latex.startswith("\\begin{tabular}") and "narrow-height-td3" in latex
    _, md, _ = run_cli(capsys, "report", "--table", "learned-params", "--format", "markdown", "--db", str(db))
    assert md.splitlines()[0].startswith("| experiment | space | reward | seeds |")


def test_hyperparameters_table_comes_from_stored_configs(db, capsys):
    code, out, _ = run_cli(capsys, "report", "--table", "hyperparameters", "--format", "csv", "--db", str(db))
    header, *body = list(csv.reader(io.StringIO(out)))
    assert header == ["hyperparameter", "paper", "narrow-height-td3", "narrow-target-td3", "broad-height-td3"]
    rows = {row[0]: row[1:] for row in body}
    assert rows["learning_rate"] == ["0.001", "0.001", "0.001", "0.001"]
    assert rows["batch_size"] == ["100 transitions", "100", "100", "100"]
    assert rows["net_arch"][1:] == ["[400, 300]"] * 3
    assert rows["train_freq"] == ["1:episode"] * 4
    assert rows["init_obs_dim"][1:] == ["4004"] * 3
    assert rows["seeds"][1:] == ["3 (base 70504)"] * 3
    assert rows["episodes"][1:] == ["5"] * 3


def test_model_params_table_of_each_preset(capsys):
    code, out, _ = run_cli(capsys, "report", "--table", "model-params", "--format", "csv")
    rows = {line.split(",")[1]: line.split(",") for line in out.splitlines()[1:]}
    assert rows["g"][2] == "2.70756" and rows["(xddot_a)_max"][2] == "63.2"
    assert rows["m_t"][2] == repr(0.175 + 1.003)
    _, out, _ = run_cli(capsys, "report", "--table", "model-params", "--format", "csv", "model=paper_table")
    rows = {line.split(",")[1]: line.split(",") for line in out.splitlines()[1:]}
    assert rows["g"][2] == "9.81" and rows["(xdot_a)_max"][2] == "1.0"
    frame = tables.model_params(MODEL, COMMAND)
    assert list(frame.columns) == ["parameter", "symbol", "value", "unit"]


EXPECTED_AXES = {
    "jump-command": ("Time (s)", "Actuator acceleration (m/s$^2$)", "Jumping Command"),
    "stutter-jump": ("Time (s)", "Position (m)", "Example Stutter Jump"),
    "design-space-narrow": ("Spring constant (N/m)", "Damping ratio $\\zeta$",
                            "Jumping Performance of Narrow Design Space"),
    "design-space-broad": ("Spring constant (N/m)", "Damping ratio $\\zeta$",
                           "Jumping Performance of Broad Design Space"),
    "height-vs-time": ("Time (s)", "Height (m)", "Height vs Time of Average Optimal Designs"),
}


@pytest.mark.parametrize("name", [f for f in reports.FIGURES  # these need optima (test_truth, test_learners_report)
                                  if f not in ("codesign-jump", "learner-regret", "learner-ecdf",  # or fronts
                                               "pareto", "pareto-regret",  # (test_report_pareto)
                                               # or co-design runs and a joint optimum (test_codesign_reports)
                                               "codesign-designs", "codesign-heights", "codesign-trajectory",
                                               # or runs at two budgets (test_budget_report)
                                               "regret-vs-budget")])
def test_every_figure_renders_from_fixtures(db, capsys, tmp_path, name):
    code, out, err = run_cli(capsys, "report", "--figure", name, "--out", str(tmp_path), "--db", str(db))
    assert code == 0, err
    paths = [Path(p) for p in out.splitlines()]
    assert paths and all(p.parent == tmp_path for p in paths)
    assert {p.suffix for p in paths} == {".png", ".pdf"}
    for p in paths:
        assert p.stat().st_size > 5000
        if p.suffix == ".png":
            assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        else:
            assert p.read_bytes()[:5] == b"%PDF-"
    if name in reports.CURVE_FIGURES:
        assert sorted(p.stem for p in paths) == sorted([f"{name}-broad"] * 2 + [f"{name}-narrow"] * 2)


@pytest.mark.parametrize("name", sorted(EXPECTED_AXES))
def test_figure_axes_labels_and_titles(db, name):
    from pogo_cli.store import Store

    data = reports.ReportData(load([]), Store.open_existing(str(db)))
    ((stem, fig),) = reports.draw(name, data)
    ax = fig.axes[0]
    xlabel, ylabel, title = EXPECTED_AXES[name]
    assert ax.get_xlabel() == xlabel and ax.get_ylabel() == ylabel
    assert ax.get_title().startswith(title)
    if name.startswith("design-space") or name == "height-vs-time":
        assert ax.get_legend() is not None


def test_learning_curve_is_mean_and_std_over_seeds(db):
    from pogo_cli.store import Store

    data = reports.ReportData(load([]), Store.open_existing(str(db)))
    curves = data.curves
    last = curves[(curves.space == "narrow") & (curves.reward_name == "height") & (curves.episode == 4)]
    assert last.spring_k_mean.item() == pytest.approx(3620.0)
    assert last.spring_k_std.item() == pytest.approx(_std([3600, 3620, 3640]))
    pairs = reports.draw("height-vs-episode", data)
    narrow = dict(pairs)["height-vs-episode-narrow"]
    lines = narrow.axes[0].get_lines()
    assert len(lines) == 2  # one mean line per reward
    np.testing.assert_allclose(lines[0].get_ydata()[-1], 0.1165)
    assert narrow.axes[0].get_xlabel() == "Episode" and narrow.axes[0].get_ylabel() == "Height (m)"


def test_missing_data_names_the_command(capsys, tmp_path):
    empty = tmp_path / "empty.db"
    code, out, err = run_cli(capsys, "report", "--figure", "design-space-broad", "--db", str(empty))
    assert (code, out) == (1, "")
    assert err == ("pogo: error: design-space-broad: no pogo database yet; run "
                   "`pogo run -m space=narrow,broad reward=height,target` first\n")
    store = fixture_db.build(tmp_path / "nosweep.db")
    store.close()
    code, _, err = run_cli(capsys, "report", "--figure", "design-space-broad", "--db", str(tmp_path / "nosweep.db"))
    assert code == 1
    assert err == ("pogo: error: design-space-broad: no sweep of the broad space; run "
                   "`pogo sweep space=broad`\n")


NO_CONTROLLERS = "no finished controller runs in the database; run `pogo run task=control agent=td3`"
NO_CODESIGN = "no finished co-design runs in the database; run `pogo run task=control codesign=alternating`"
NO_BUDGET = ("no finished controller or co-design runs in the database; run `pogo run task=control agent=td3` or "
             "`pogo run task=control codesign=alternating`")
NO_TWIN = ("no TD3 experiment has an agent.backend=sb3 twin (the same config with another backend); run "
           "e.g. `pogo run agent.backend=sb3 name=narrow-height-td3-sb3`")


def test_all_draws_what_it_can_and_lists_what_it_skipped(capsys, tmp_path):
    store = fixture_db.build(tmp_path / "partial.db")
    store.close()
    out_dir = tmp_path / "figs"
    code, out, err = run_cli(capsys, "report", "--all", "--out", str(out_dir), "--db", str(tmp_path / "partial.db"))
    assert code == 0
    no_optimum = ("no stored optimum for narrow-height-td3; run `pogo optimum space=narrow reward=height` "
                  "with its model and command overrides")
    no_front = f"no finished multi-objective runs in the database; run `{reports.RUN_PARETO}`"
    assert err == (f"skipped table learners: {no_optimum}\n"
                   f"skipped table pareto: {no_front}\n"
                   f"skipped table backends: {NO_TWIN}\n"
                   f"skipped table controllers: {NO_CONTROLLERS}\n"
                   f"skipped table codesign: {NO_CODESIGN}\n"
                   f"skipped table budget: {NO_BUDGET}\n"
                   "skipped figure design-space-narrow: no sweep of the narrow space; run `pogo sweep space=narrow`\n"
                   "skipped figure design-space-broad: no sweep of the broad space; run `pogo sweep space=broad`\n"
                   "figure variables-vs-episode-narrow-height-td3: experiment 1 narrow-height-td3 (agent td3, "
                   "3 seeds x 5 episodes)\n"
                   "figure variables-vs-episode-narrow-target-td3: experiment 2 narrow-target-td3 (agent td3, "
                   "3 seeds x 5 episodes)\n"
                   "figure variables-vs-episode-broad-height-td3: experiment 3 broad-height-td3 (agent td3, "
                   "3 seeds x 5 episodes)\n"
                   "skipped figure codesign-jump: no stored optimum of space=codesign; run "
                   "`pogo optimum space=codesign`\n"
                   f"skipped figure learner-regret: {no_optimum}\n"
                   f"skipped figure learner-ecdf: {no_optimum}\n"
                   f"skipped figure pareto: {no_front}\n"
                   f"skipped figure pareto-regret: {no_front}\n"
                   f"skipped figure control-learning-curves: {NO_CONTROLLERS}\n"
                   f"skipped figure control-trajectories: {NO_CONTROLLERS}\n"
                   f"skipped figure codesign-designs: {NO_CODESIGN}\n"
                   f"skipped figure codesign-heights: {NO_CODESIGN}\n"
                   f"skipped figure codesign-trajectory: {NO_CODESIGN}\n"
                   f"skipped figure regret-vs-budget: {NO_BUDGET}\n")
    written = {Path(p).name for p in out.splitlines()}
    assert {"learned-params.csv", "learned-params.md", "learned-params.tex", "model-params.csv",
            "jump-command.png", "height-vs-time.pdf", "zeta-vs-episode-broad.png"} <= written
    # 4 tables x 3 formats; figures x 2 formats: 4 command/jump figures, 4 curves x 2 spaces,
    # height-vs-time, one variables-vs-episode per experiment (3).
    assert len(written) == 12 + 2 * (4 + 4 * 2 + 1 + 3)


@pytest.mark.parametrize("args,contains", [
    ((), "give exactly one of --table NAME, --figure NAME, --all or --html FILE.html"),
    (("--table", "learned-params", "--all"), "give exactly one"),
    (("--table", "table-iii"), "--table table-iii: unknown table (valid: learned-params, hyperparameters, "
                               "model-params, learned-designs, learners, pareto, backends, controllers, codesign, "
                               "budget)"),
    (("--figure", "fig-99"), "--figure fig-99: unknown figure (valid: jump-command,"),
    (("--table", "model-params", "--format", "xlsx"), "--format"),
    (("--table", "model-params", "model=nope"), "model=nope: unknown model"),
])
def test_report_usage_errors(capsys, args, contains):
    assert_usage_error(capsys, "report", *args, contains=contains)


def test_load_episodes_for_notebooks(db):
    from pogo_cli.data import EPISODE_COLUMNS, load_episodes, load_learned_designs

    frame = load_episodes(str(db))
    # 3 design experiments x 3 seeds x 5 episodes, and the controller's 2 seeds x 3 episodes.
    assert list(frame.columns) == EPISODE_COLUMNS and len(frame) == 3 * 3 * 5 + 2 * 3
    assert set(frame[frame.space == "control-pogo"].agent) == {"ppo"}
    one = load_episodes(str(db), experiment="broad-height-td3")
    assert len(one) == 15 and set(one.space) == {"broad"}
    assert one.sum_x.iloc[-1] == pytest.approx(0.1134 * 500)  # seed 7671 sorts last
    learned = load_learned_designs(str(db))
    # Every finished design-task run's last episode, as v_learned_designs: the 9 design runs
    # (episode 4); not the controller's 2, whose last episode is a training episode.
    assert len(learned) == 9 and set(learned.episode) == {4}
    assert "control-pogo" not in set(learned.space)
