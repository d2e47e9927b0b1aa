"""Reports keyed by experiment: every variable, with the optimum beside it; per-variable curves."""

import math

import pytest

from pogo_cli.config.loader import load
from pogo_cli.config.loader import load_problem as load_problem
from pogo_cli.tasks.design.truth import optimum

import fixture_db
from clihelp import run_cli


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    path = tmp_path_factory.mktemp("designs") / "fixture.db"
    store = fixture_db.build(path)
    # A hand-made optimum for the narrow space with the max-height reward only.
    store.write_truth(optimum(load_problem(["space=narrow"]), {"spring_k": 3605.0, "zeta": 0.0}, 0.1168, 0.1168,
                              "hand", 10, 0.5))
    store.close()
    return path


def test_learned_designs_table_has_every_variable_and_the_optimum(db, capsys):
    code, out, err = run_cli(capsys, "report", "--table", "learned-designs", "--format", "csv", "--db", str(db))
    assert (code, err) == (0, "")
    rows = [line.split(",") for line in out.splitlines()]
    header, body = rows[0], rows[1:]
    assert header[:8] == ["experiment_id", "experiment", "space", "reward", "agent", "seeds", "variable", "unit"]
    col = {name: i for i, name in enumerate(header)}
    narrow_k = next(r for r in body if r[col["experiment"]] == "narrow-height-td3" and r[col["variable"]] == "spring_k")
    assert float(narrow_k[col["mean"]]) == pytest.approx(3620.0)
    assert float(narrow_k[col["std"]]) == pytest.approx(math.sqrt(800 / 3))
    assert float(narrow_k[col["optimum"]]) == 3605.0
    assert float(narrow_k[col["regret"]]) == pytest.approx(0.1168 - 0.1165)
    assert float(narrow_k[col["relative_regret"]]) == pytest.approx((0.1168 - 0.1165) / 0.1168)
    # The narrow optimum is for the height reward: the target experiment of the same space has none.
    target = [r for r in body if r[col["experiment"]] == "narrow-target-td3"]
    assert len(target) == 2 and all(r[col["optimum"]] == "" for r in target)
    assert len(body) == 6  # three experiments x two variables


def test_variable_curves_one_file_per_experiment(db, capsys, tmp_path):
    code, out, err = run_cli(capsys, "report", "--figure", "variables-vs-episode", "--out", str(tmp_path),
                             "--db", str(db))
    assert code == 0, err
    names = sorted(p.name for p in tmp_path.iterdir())
    assert "variables-vs-episode-narrow-height-td3.png" in names and len(names) == 6


def test_codesign_jump_needs_both_optima_and_names_the_command(db, capsys, tmp_path):
    code, out, err = run_cli(capsys, "report", "--figure", "codesign-jump", "--out", str(tmp_path),
                             "--db", str(db))
    assert code == 1
    assert err == ("pogo: error: codesign-jump: no stored optimum of space=codesign; run "
                   "`pogo optimum space=codesign`\n")


def test_codesign_jump_draws_the_co_designed_command_against_the_papers(capsys, tmp_path):
    path = tmp_path / "o.db"
    store = fixture_db.build(path)
    store.write_truth(optimum(load_problem(["space=narrow"]), {"spring_k": 3605.0, "zeta": 0.0}, 0.1168, 0.1168,
                              "hand", 10, 0.5))
    store.write_truth(optimum(load_problem(["space=codesign"]),
                              {"spring_k": 11520.0, "zeta": 0.0, "pause": 0.229, "stroke_down": 0.008,
                               "stroke_up": 0.008}, 0.1396, 0.1396, "hand", 10, 0.5))
    store.close()
    code, out, err = run_cli(capsys, "report", "--figure", "codesign-jump", "--out", str(tmp_path / "f"),
                             "--db", str(path))
    assert (code, err) == (0, "")
    assert out.splitlines() == [str(tmp_path / "f" / "codesign-jump.png"), str(tmp_path / "f" / "codesign-jump.pdf")]


def test_nothing_is_mixed_across_models(capsys, tmp_path):
    from datetime import datetime, timezone

    import numpy as np

    from pogo_cli.core.results import SeedResult
    from pogo_cli.experiments.spec import build_run_spec
    from pogo_cli.reports.build import ReportData
    from pogo_cli.store import Store

    path = tmp_path / "m.db"
    store = Store.open(str(path))
    t = datetime(2026, 1, 1, tzinfo=timezone.utc)
    for overrides, height in ((["seeds.count=1", "episodes=2"], 0.116),
                              (["seeds.count=1", "episodes=2", "model=paper_table"], 0.018)):
        spec = build_run_spec(overrides)
        record = store.open_experiment(spec)
        store.write_seed(record.id, SeedResult(spec.seeds[0], ("spring_k", "zeta"), np.tile([3600.0, 0.0], (2, 1)),
                                               np.full(2, height),
                                               np.full(2, height), np.zeros((2, 4)), t, t, 1.0))
    store.close()
    for model in ("reference", "paper_table"):
        code, _, err = run_cli(capsys, "sweep", "space=narrow", f"model={model}", "--resolution", "5",
                               "--db", str(path))
        assert code == 0, err
    code, out, _ = run_cli(capsys, "report", "--table", "learned-params", "--format", "csv", "--db", str(path))
    rows = [line.split(",") for line in out.splitlines()[1:]]
    assert [r[0] for r in rows] == ["narrow-height-td3", "narrow-height-td3"]
    assert rows[0][6] == "3620.0" and rows[1][6] == ""  # the paper's values only for the paper's case
    reference = ReportData(load([]), Store.open_existing(str(path))).sweep("narrow")
    paper_table = ReportData(load(["model=paper_table"]), Store.open_existing(str(path))).sweep("narrow")
    assert reference.height.max() > 0.1 > paper_table.height.max()
