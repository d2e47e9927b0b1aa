"""One ground truth (core.truth): every kind round-trips through Store.write_truth/find_truth, the
status words mean one thing each, a stored truth is replaced only by a better one, and `pogo optimum`
prints every kind exactly as before the four ground-truth modules became one
(tests/data/ground_truth_golden.json)."""

import dataclasses
import json
import math

import numpy as np
import pytest
from conftest import DATA

from pogo_cli.cli import main as cli
from pogo_cli.config.loader import load, load_problem
from pogo_cli.core import truth as core
from pogo_cli.core.truth import GroundTruth, stored_or_found
from pogo_cli.store import Store
from pogo_cli.tasks.codesign import truth as joint_truth
from pogo_cli.tasks.codesign.problem import CodesignProblem
from pogo_cli.tasks.control import truth as control_truth
from pogo_cli.tasks.control.task import ControlTask
from pogo_cli.tasks.design import front as design_front
from pogo_cli.tasks.design import truth as design_truth
from pogo_cli.tasks.design.problem import DesignProblem

from clihelp import run_cli

GOLDEN = json.loads((DATA / "ground_truth_golden.json").read_text())
TEXT = GOLDEN["golden"]

OPTIMUM = ["space=spring"]
FRONT = ["reward=height-energy"]
TRAJECTORY = ["task=control", "model.spring_k=3605", "model.zeta=0"]
JOINT = ["task=control", "codesign=nested", "space=spring"]


def _design_optimum(problem, evaluations=22154, wall_s=30.7) -> GroundTruth:
    """This search's optimum of a one-variable space at 3605.29 N/m, as today's simulator gives it."""
    found = design_truth.optimum(problem, {"spring_k": 3605.29}, 0.0, 0.0, design_truth.METHOD, evaluations, wall_s)
    return design_truth.current_value(problem, found)


def _front(problem) -> GroundTruth:
    return design_front.reference_front(problem, np.array([[3000.0, 0.0], [4000.0, 0.005], [5000.0, 0.01]]),
                                        np.array([[0.09, 0.1], [0.1, 0.2], [0.11, 0.35]]),
                                        "grid 21x21 + epsilon-constraint x2", 1234, 2.5)


def _trajectory(task) -> GroundTruth:
    commands = np.array(GOLDEN["trajectory_commands"])
    rollout = task.rollout(commands)
    value, height = rollout.episode_return, rollout.outcomes["max_height"]
    return control_truth.trajectory(task, commands, value, height, control_truth.METHOD + " (4; best: restart 2: x)",
                                    123456, 45.6, (value, value - 1e-4, value - 3e-4, 0.01), (height, 0.2, 0.19, 0.01))


def _joint(problem) -> GroundTruth:
    commands = np.array(GOLDEN["joint_commands"])
    rollout = problem.task(np.array([11520.0])).rollout(commands)
    value, height = rollout.episode_return, rollout.outcomes["max_height"]
    return joint_truth.joint(problem, [11520.0], commands, value, height,
                             joint_truth.METHOD + " (40 designs, 4 final restarts)", 99999, 12.5,
                             (value, value - 2e-3), (height, 0.25), (value, value - 1e-5, value - 2e-5),
                             (height, 0.3, 0.29))


@pytest.fixture(scope="module")
def records():
    """One record of each kind, and the problem each is the truth of."""
    spring = load_problem(OPTIMUM)
    many = load_problem(FRONT)
    task = ControlTask.from_config(load(TRAJECTORY))
    codesign = CodesignProblem.from_config(load(JOINT))
    return {"optimum": (spring, _design_optimum(spring)), "front": (many, _front(many)),
            "trajectory": (task, _trajectory(task)), "joint": (codesign, _joint(codesign))}


def _lookup(kind, problem) -> dict:
    return {"optimum": design_truth.lookup, "front": design_truth.lookup, "trajectory": control_truth.lookup,
            "joint": joint_truth.lookup}[kind](problem)


def _same(a: GroundTruth, b: GroundTruth) -> None:
    for f in dataclasses.fields(GroundTruth):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "commands" and x is not None:
            np.testing.assert_array_equal(x, y)
        elif f.name == "front" and x is not None:
            assert (x.names, x.objective_names, x.directions, x.reference) == \
                (y.names, y.objective_names, y.directions, y.reference)
            np.testing.assert_array_equal(x.designs, y.designs)
            np.testing.assert_array_equal(x.objectives, y.objectives)
        else:
            assert x == y, f.name


@pytest.mark.parametrize("kind", core.KINDS)
def test_every_kind_round_trips_through_the_store(kind, records, tmp_path):
    problem, truth = records[kind]
    store = Store.open(str(tmp_path / "t.db"))
    try:
        assert store.find_truth(**_lookup(kind, problem)) is None
        assert store.write_truth(truth)
        assert not store.write_truth(truth)  # one per problem: the stored one stands
        found = store.find_truth(**_lookup(kind, problem))
        _same(found, truth)
        assert found.kind == kind and found.config_hash == problem.config_hash
        # The stored truth is reused as it is: no search runs.
        again, status = stored_or_found(problem, store, searches=_NoSearch(kind, problem))
        assert status == "reused"
        _same(again, truth)
    finally:
        store.close()


class _NoSearch:
    """A truth module whose search must not run (the stored truth is reused)."""

    def __init__(self, kind, problem):
        self.kind, self.problem = kind, problem

    def lookup(self, task):
        return _lookup(self.kind, task)

    def reusable(self, task, stored):
        return True

    def search(self, task, **search):
        raise AssertionError("searched")

    def settle(self, task, store, stored, fresh):
        raise AssertionError("settled")


def test_uncertainty_and_current_are_the_records_own(records):
    _, trajectory = records["trajectory"]
    assert trajectory.uncertainty == pytest.approx(3e-4) and trajectory.agreeing == 3 and trajectory.current
    assert trajectory.height_uncertainty == pytest.approx(0.2 - trajectory.height)  # the best 3's heights
    _, joint = records["joint"]
    assert joint.uncertainty == pytest.approx(2e-3) and joint.current
    assert joint.height_uncertainty == pytest.approx(0.3 - joint.height)  # its design's trajectory restarts
    _, optimum = records["optimum"]
    assert math.isnan(optimum.uncertainty) and optimum.current
    older = dataclasses.replace(trajectory, method="cma-es ipop (best: x)", restart_values=(), restart_heights=())
    assert not older.current and math.isnan(older.uncertainty)
    assert set(core.STATUSES) == {"reused", "stored", "replaced", "kept", "refreshed"}
    with pytest.raises(ValueError, match="kind"):
        dataclasses.replace(optimum, kind="guess")


class _Fixed:
    """A truth module of the design task whose search finds ``found`` (real settle rules)."""

    def __init__(self, found):
        self.found = found

    lookup = staticmethod(design_truth.lookup)
    reusable = staticmethod(design_truth.reusable)
    settle = staticmethod(design_truth.settle)

    def search(self, task, **search):
        return self.found


def test_the_status_words_and_replace_only_if_better(records, tmp_path):
    problem, best = records["optimum"]
    store = Store.open(str(tmp_path / "t.db"))
    try:
        assert stored_or_found(problem, store, searches=_Fixed(best)) == (best, "stored")
        assert stored_or_found(problem, store, searches=_Fixed(best))[1] == "reused"  # no search
        # Better by round-off only (1e-13 relative): the stored one stands.
        close = dataclasses.replace(best, value=best.value * (1 + 1e-13), method="hand")
        found, status = stored_or_found(problem, store, refresh=True, searches=_Fixed(close))
        assert status == "kept" and found.value == best.value
        # Better by more than 1e-12 relative: replaced (a method pogo does not know is never stale).
        better = dataclasses.replace(close, value=best.value * (1 + 1e-9))
        assert stored_or_found(problem, store, refresh=True, searches=_Fixed(better)) == (better, "replaced")
        assert store.find_truth(**design_truth.lookup(problem)).value == better.value
        # A candidate another method found is searched again rather than reused.
        found, status = stored_or_found(problem, store, searches=_Fixed(best))
        assert status == "kept" and found.method == "hand"
        # The stored optimum, stale under today's physics: refreshed with the better of its design today
        # and the search (here its own design: the search's method, today's value).
        store.write_truth(dataclasses.replace(best, value=best.value + 1e-6, height=best.height + 1e-6), replace=True)
        worse = dataclasses.replace(best, value=best.value / 2)
        found, status = stored_or_found(problem, store, searches=_Fixed(worse))
        assert status == "refreshed" and found.value == best.value and found.method == design_truth.METHOD
    finally:
        store.close()


def test_a_better_front_replaces_the_stored_one_and_a_worse_is_kept(records, tmp_path):
    problem, front = records["front"]
    smaller = design_front.reference_front(problem, front.front.designs[:2], front.front.objectives[:2], "hand", 1, 0.0)
    searches = _Fixed(smaller)
    store = Store.open(str(tmp_path / "t.db"))
    try:
        assert stored_or_found(problem, store, searches=searches) == (smaller, "stored")
        assert stored_or_found(problem, store, searches=searches)[1] == "reused"
        searches.found = front
        assert stored_or_found(problem, store, refresh=True, searches=searches) == (front, "replaced")
        searches.found = smaller
        found, status = stored_or_found(problem, store, refresh=True, searches=searches)
        assert status == "kept" and found.front.size == 3
    finally:
        store.close()


def test_a_trajectory_search_replaces_a_worse_stored_optimum_only(records, tmp_path, monkeypatch):
    task, best = records["trajectory"]
    store = Store.open(str(tmp_path / "t.db"))
    try:
        worse = dataclasses.replace(best, value=best.value - 1e-3)
        monkeypatch.setattr(control_truth, "find_trajectory_optimum", lambda task, **_: worse)
        assert stored_or_found(task, store, refresh=True) == (worse, "stored")
        monkeypatch.setattr(control_truth, "find_trajectory_optimum", lambda task, **_: best)
        assert stored_or_found(task, store, refresh=True) == (best, "replaced")
        monkeypatch.setattr(control_truth, "find_trajectory_optimum", lambda task, **_: worse)
        found, status = stored_or_found(task, store, refresh=True)
        assert status == "kept" and found.value == best.value
    finally:
        store.close()


@pytest.fixture(scope="module")
def golden_db(records, tmp_path_factory):
    """A database holding every record (the design optimum is also the joint one's stutter reference)."""
    path = tmp_path_factory.mktemp("golden") / "g.db"
    store = Store.open(str(path))
    for _, truth in records.values():
        assert store.write_truth(truth)
    assert DesignProblem.from_config(load(JOINT)).config_hash == records["optimum"][0].config_hash
    store.close()
    return str(path)


@pytest.mark.parametrize("kind, overrides", [("optimum", OPTIMUM), ("front", FRONT), ("trajectory", TRAJECTORY),
                                             ("joint", JOINT)])
def test_pogo_optimum_prints_every_kind_as_before(kind, overrides, golden_db, capsys):
    code, out, err = run_cli(capsys, "optimum", *overrides, "--db", golden_db)
    assert (code, err, out) == (0, "", TEXT[f"{kind}_text"])
    code, out, err = run_cli(capsys, "optimum", *overrides, "--db", golden_db, "--format", "json")
    assert (code, err, out) == (0, "", TEXT[f"{kind}_json"])


def test_every_status_and_uncertainty_line_reads_as_before(records, golden_db):
    store = Store.open(golden_db)
    try:
        spring, optimum = records["optimum"]
        for status in ("stored", "replaced", "kept", "refreshed"):
            assert cli._truth_text(spring, optimum, status) == TEXT[f"optimum_{status}"]
        many, front = records["front"]
        for status in ("stored", "replaced", "kept"):
            assert cli._truth_text(many, front, status) == TEXT[f"front_{status}"]
        codesign = load_problem(["space=codesign"])
        design = {"spring_k": 11520.0, "zeta": 0.0, "pause": 0.229, "stroke_down": 0.008, "stroke_up": 0.012}
        bounded = design_truth.optimum(codesign, design, 0.14, 0.14, "hand", 10, 0.5)
        assert cli._truth_text(codesign, bounded, "reused") == TEXT["optimum_bounded"]
        cfg = load(TRAJECTORY)
        beside = control_truth.ground_truth(cfg, store)
        for status in ("stored", "replaced", "kept"):
            assert cli._truth_text(cfg, beside.optimum, status, beside) == TEXT[f"trajectory_{status}"]
        task, _ = records["trajectory"]
        older = control_truth.trajectory(task, beside.optimum.commands, 0.1, 0.1, "cma-es ipop (best: x)", 1, 0.0)
        beside_older = dataclasses.replace(beside, optimum=older)  # its gain is the older one's
        assert cli._truth_text(cfg, older, "reused", beside_older) == TEXT["trajectory_older_text"]
        assert json.dumps(cli._truth_json(cfg, older, "reused", beside_older)) == TEXT["trajectory_older_json"]
        one = control_truth.trajectory(task, beside.optimum.commands, 0.1, 0.1, control_truth.METHOD + " (1)", 1, 0.0,
                                       (0.1,), (0.1,))
        assert cli._truth_text(cfg, one, "reused", dataclasses.replace(beside, optimum=one)) == \
            TEXT["trajectory_one_text"]
        cfg = load(JOINT)
        beside = joint_truth.ground_truth(cfg, store)
        assert cli._truth_text(cfg, beside.optimum, "kept", beside) == TEXT["joint_kept_text"]
        outer = dataclasses.replace(beside.optimum, trajectory_values=(), trajectory_heights=())
        assert cli._truth_text(cfg, outer, "reused", beside) == TEXT["joint_outer_text"]
    finally:
        store.close()
