"""Hostile input: every bad input gets one line and exit 2 (or 1 for runtime faults), and nothing
already stored is created, lost or changed."""

import os
import shutil
import subprocess
import sys
import tempfile
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pytest

from pogo_cli.config.loader import expand_multirun
from pogo_cli.core.results import SeedResult
from pogo_cli.errors import RuntimeFault, UsageError
from pogo_cli.experiments import orchestrate
from pogo_cli.experiments.spec import build_run_spec
from pogo_cli.store import Store

import fixture_db
from clihelp import assert_usage_error, run_cli

LONG = "a" * 300


def _files(folder: Path) -> list[str]:
    return sorted(os.listdir(folder))


def _result(seed, episodes=3, height=0.1):
    t = datetime(2026, 1, 1, tzinfo=timezone.utc)
    return SeedResult(seed, ("spring_k", "zeta"), np.tile([3600.0, 0.0], (episodes, 1)), np.full(episodes, height),
                      np.full(episodes, height), np.zeros((episodes, 4)), t, t, 1.0)


def _snapshot(path: Path) -> bytes:
    return path.read_bytes()


# -- 1. silent loss ------------------------------------------------------------------

def test_a_space_outside_the_simulators_range_is_refused_before_any_work(capsys, tmp_path):
    db = tmp_path / "sub" / "x.db"
    assert_usage_error(capsys, "run", "space.spring_k.low=1e300", "space.spring_k.high=1e308",
                       "--db", str(db), contains="space.spring_k.low: must be <= 1000000.0, got 1e+300")
    assert _files(tmp_path) == []


def test_a_non_finite_result_is_a_runtime_fault_and_keeps_stored_seeds(tmp_path):
    store = Store.open(str(tmp_path / "x.db"))
    spec = build_run_spec(["seeds.count=3", "episodes=3"])

    def runner(spec, seeds):
        yield _result(seeds[0])
        yield _result(seeds[1], height=float("nan"))
        yield _result(seeds[2])

    with pytest.raises(RuntimeFault, match=r"seed 7671: episode 0 has a non-finite max_height; nothing "
                                           r"of this seed was stored \(1 of 3 seeds are stored\)"):
        orchestrate.run_experiment(spec, store, progress=False, runner=runner)
    assert store.seed_counts(spec) == (1, 3)
    store.close()


def test_a_failed_insert_is_never_taken_for_a_duplicate(tmp_path):
    store = Store.open(str(tmp_path / "x.db"))
    spec = build_run_spec(["seeds.count=1", "episodes=3"])
    record = store.open_experiment(spec)
    assert store.write_seed(record.id, _result(1042)) is True
    assert store.write_seed(record.id, _result(1042)) is False  # a true duplicate
    with pytest.raises(RuntimeFault, match="seed 5: could not be stored .*IntegrityError"):
        store.write_seed(record.id + 99, _result(5))  # no such experiment: a foreign-key failure
    assert store.count_runs(record.id) == 1
    store.close()


# -- 3. clear messages for bad input, nothing created ----------------------------------

@pytest.mark.parametrize("overrides,contains", [
    (["model.duration=1e308"], "model.duration: must be <= 10.0, got 1e+308"),
    (["model.sample_interval=1e-320"], "model.sample_interval: must be >= 1e-05, got 1e-320"),
    (["episodes=1e30"], "episodes: must be <= 1000000, got 1e+30"),
    (["agent.batch_size=100000000"], "agent.batch_size: must be <= 65536, got 100000000"),
    (["agent.net_arch=[100000]"], "agent.net_arch.0: must be <= 4096, got 100000"),
    (["agent.net_arch=[1,1,1,1,1,1,1,1,1]"], "agent.net_arch: must have at most 8 item(s)"),
    (["n_jobs=-5"], "n_jobs: must be >= 1, got -5"),
    (["model.rod_mass='0.175'"], "model.rod_mass: expected a number, got '0.175'"),
    (["episodes=true"], "episodes: expected an integer, got True"),
    (["~model.gravity"], "model.gravity: missing"),
    (["env.observation=series", "episodes=200000"], "episodes: a replay buffer of 6.0 GiB"),
    ([f"{LONG}=1"], "aaaaaaaaaa... (300 characters): unknown config key (too long to be one)"),
    ([f"model.{LONG}=1"], "(306 characters): unknown config key (too long to be one)"),
    ([f"+{LONG}=1"], "(300 characters): unknown config key (too long to be one)"),
    ([f"space={LONG}"], "(300 characters): unknown space (valid: broad, codesign, crawlab, narrow, spring)"),
    (["space=glob(*)"], "space=glob(*): a sweep; use -m/--multirun"),
])
def test_bad_values_exit_2_and_create_nothing(capsys, tmp_path, monkeypatch, overrides, contains):
    monkeypatch.chdir(tmp_path)
    assert_usage_error(capsys, "run", *overrides, "--db", str(tmp_path / "sub" / "x.db"), contains=contains)
    assert _files(tmp_path) == []


@pytest.mark.parametrize("db,contains", [
    (f"/tmp/{LONG}/x.db", "--db: a path component is 300 bytes, longer than the file system allows (255)"),
    (f"{LONG}.db", "--db: a path component is 303 bytes"),
    ("/tmp/" + "/".join(["b" * 200] * 25) + "/x.db", "--db: the path is longer than the file system allows"),
    ("foo://x", "--db: unknown database URL scheme 'foo'"),
    ("mysql+nodriver://u@h/db", "--db: unknown database URL scheme 'mysql+nodriver'"),
    ("postgresql+psycopg2://u@h/db", "--db: the database driver for 'postgresql+psycopg2' is not installed"),
    ("sqlite://", "--db sqlite://: an in-memory database would lose every result"),
    ("sqlite:///:memory:", "an in-memory database would lose every result"),
])
def test_bad_database_locations_exit_2(capsys, tmp_path, monkeypatch, db, contains):
    monkeypatch.chdir(tmp_path)
    assert_usage_error(capsys, "run", "seeds.count=1", "episodes=2", "--db", db, contains=contains)
    assert _files(tmp_path) == []


def test_simulate_validates_the_whole_config(capsys):
    assert_usage_error(capsys, "simulate", "--spring-k", "3600", "--zeta", "0", "n_jobs=-5",
                       contains="n_jobs: must be >= 1, got -5")
    assert_usage_error(capsys, "simulate", "--spring-k", "3600", "--zeta", "0", "agent.tau=7",
                       contains="agent.tau: must be <= 1.0, got 7")


def test_sweep_and_report_validate_the_whole_config(capsys, tmp_path):
    assert_usage_error(capsys, "sweep", "episodes=0", "--db", str(tmp_path / "x.db"),
                       contains="episodes: must be >= 1, got 0")
    assert_usage_error(capsys, "report", "--table", "model-params", "seeds.count=0",
                       contains="seeds.count: must be >= 1, got 0")
    assert _files(tmp_path) == []


def _designs(tmp_path, data: bytes) -> Path:
    path = tmp_path / "d.csv"
    path.write_bytes(data)
    return path


@pytest.mark.parametrize("data,contains", [
    ("spring_k,zeta\n3600,0\n".encode("utf-16"), "is UTF-16 text; save it as UTF-8"),
    (b"spring_k,zeta\n3600,0\n\xe9\n", "not UTF-8 text (byte 22 is 0xe9); save it as UTF-8"),
    (b"spring_k,zeta,zeta\n3600,0,0\n", "duplicate column zeta in the header"),
    (b"", "the designs file is empty"),
    (b"\n\n  \n", "the designs file is empty"),
    (b"spring_k,zeta\n3600\n", "line 2: 1 fields, the header has 2"),
    (b"spring_k,zeta\n3600,0\x00\n", "contains NUL bytes"),
    (b"spring_k,zeta\n1e10,0\n", "line 2: spring_k: must be <= 1000000.0, got 10000000000.0"),
    (b"spring_k,zeta\n5760,1e6\n", "line 2: zeta: must be <= 10.0, got 1000000.0"),
])
def test_bad_designs_files_exit_2(capsys, tmp_path, data, contains):
    assert_usage_error(capsys, "simulate", "--designs", str(_designs(tmp_path, data)), "--format", "csv",
                       contains=contains)


def test_a_utf8_byte_order_mark_simply_works(capsys, tmp_path):
    plain = _designs(tmp_path, b"spring_k,zeta\n3600,0.0075\n")
    code, expected, err = run_cli(capsys, "simulate", "--designs", str(plain), "--format", "csv")
    assert code == 0, err
    with_bom = tmp_path / "bom.csv"
    with_bom.write_bytes(b"\xef\xbb\xbfspring_k,zeta\r\n3600,0.0075\r\n")
    assert run_cli(capsys, "simulate", "--designs", str(with_bom), "--format", "csv") == (0, expected, "")


@pytest.mark.parametrize("make_out,contains", [
    (lambda tmp: (tmp / "file.txt").write_text("x") and tmp / "file.txt", "is a file, not a directory"),
    (lambda tmp: (tmp / "file.txt").write_text("x") and tmp / "file.txt" / "figs", "is a file, not a directory"),
    (lambda tmp: Path("/sys/pogo-figures"), "cannot create it in /sys"),
    (lambda tmp: Path("/sys"), "the directory is not writable"),
    (lambda tmp: tmp / LONG, "--out: a path component is longer than the file system allows"),
])
def test_an_unwritable_out_exits_2_and_draws_nothing(capsys, tmp_path, make_out, contains):
    out = make_out(tmp_path)
    before = _files(tmp_path)
    assert_usage_error(capsys, "report", "--figure", "jump-command", "--out", str(out), contains=contains)
    assert_usage_error(capsys, "report", "--all", "--out", str(out), contains=contains)
    assert _files(tmp_path) == before


def test_glob_sweeps_choose_group_options():
    assert expand_multirun(["space=glob(*)", "reward=glob(*,exclude=[target,efficiency,height-energy,power])"]) == [
        ["space=broad", "reward=height"], ["space=codesign", "reward=height"], ["space=crawlab", "reward=height"],
        ["space=narrow", "reward=height"], ["space=spring", "reward=height"]]
    assert expand_multirun(["space=glob(n*)", "episodes=range(1,3)"]) == [
        ["space=narrow", "episodes=1"], ["space=narrow", "episodes=2"]]
    with pytest.raises(UsageError, match=r"^episodes=glob\(\*\): glob\(\) chooses options of a config "
                                         r"group \(model, command, space, reward, agent, launcher, control, task, "
                                         r"codesign, agent_task\), and episodes is not one$"):
        expand_multirun(["episodes=glob(*)"])
    with pytest.raises(UsageError, match=r"^space=glob\(z\*\): matches no space "
                                         r"\(valid: broad, codesign, crawlab, narrow, spring\)$"):
        expand_multirun(["space=glob(z*)"])


def test_glob_multirun_from_the_cli_validates_every_expansion(capsys, tmp_path):
    assert_usage_error(capsys, "run", "-m", "space=glob(*)", "episodes=0", "--db", str(tmp_path / "x.db"),
                       contains="episodes: must be >= 1, got 0")
    assert _files(tmp_path) == []


# -- a finished database in a read-only folder; reads create no file -------------------

def _as_nobody(args, cwd):
    """Run pogo as an unprivileged user (root ignores folder permissions)."""
    prefix = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups"] if os.geteuid() == 0 else []
    env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(cwd).parent / "numba-cache"), HOME=str(cwd))
    return subprocess.run(prefix + [sys.executable, "-m", "pogo_cli.cli.main", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


def _closed_to_others(paths) -> list[tuple[Path, int]]:
    """The folders above ``paths`` (the checkout, its virtual environment, the interpreter) that
    another user may not enter, with their modes: a checkout made in ``mktemp -d`` (mode 700)."""
    closed = {}
    for path in paths:
        for folder in Path(path).resolve().parents:
            mode = folder.stat().st_mode
            if not mode & 0o001:
                closed[folder] = mode & 0o7777
    return sorted(closed.items())


@pytest.fixture
def readonly_db():
    # The unprivileged user must reach the interpreter, the virtual environment and the
    # checkout: folders above them that only their owner may enter are opened for traversal
    # alone (o+x: no listing, no writing) while the test runs, and closed again after it.
    opened = _closed_to_others([sys.executable, sys.prefix, Path(__file__).resolve().parent.parent]) \
        if os.geteuid() == 0 else []
    for folder, mode in opened:
        os.chmod(folder, mode | 0o001)
    try:
        yield from _readonly_db()
    finally:
        for folder, mode in opened:
            os.chmod(folder, mode)


def _readonly_db():
    # Outside pytest's tmp tree, whose root folder only its owner may enter.
    top = Path(tempfile.mkdtemp(prefix="pogo-ro-"))
    os.chmod(top, 0o755)
    folder = top / "ro"
    folder.mkdir()
    fixture_db.build(folder / "pogo.db").close()
    (top / "numba-cache").mkdir()
    os.chmod(top / "numba-cache", 0o777)
    os.chmod(folder, 0o555)
    yield folder / "pogo.db"
    os.chmod(folder, 0o755)
    shutil.rmtree(top)


def test_a_finished_database_in_a_read_only_folder_can_be_read(readonly_db):
    folder = readonly_db.parent
    before = _snapshot(readonly_db)
    for args in (["sql", "SELECT count(*) AS n FROM v_learned_designs"],
                 ["db", "current"],
                 ["report", "--table", "learned-params", "--format", "csv"]):
        done = _as_nobody([*args, "--db", str(readonly_db)], cwd=folder)
        assert done.returncode == 0, (args, done.stderr)
        assert done.stderr == ""
    assert _as_nobody(["sql", "SELECT count(*) AS n FROM v_learned_designs", "--db", str(readonly_db)],
                      cwd=folder).stdout == "n\n9\n"
    assert _files(folder) == ["pogo.db"]
    assert _snapshot(readonly_db) == before


@pytest.mark.parametrize("args", [
    ["sql", "SELECT count(*) FROM runs"],
    ["db", "current"],
    ["report", "--table", "learned-params"],
    ["report", "--table", "hyperparameters", "--format", "json"],
])
def test_reading_commands_create_no_file_beside_the_database(capsys, tmp_path, args):
    for source in ("fixture", "release-0.1.0"):
        folder = tmp_path / source
        folder.mkdir()
        db = folder / "pogo.db"
        if source == "fixture":
            fixture_db.build(db).close()
        else:  # a WAL-mode file as release 0.1.0 left it
            shutil.copy(Path(__file__).parent / "assets" / "pogo-0.1.0.db", db)
            if args[0] == "report":
                continue  # 0.1.0's schema needs `pogo db upgrade` before a report
        before = _snapshot(db)
        code, _, err = run_cli(capsys, *args, "--db", str(db))
        assert code == 0, err
        assert _files(folder) == ["pogo.db"], (source, args)
        assert _snapshot(db) == before


# -- 7. no litter ---------------------------------------------------------------------

def test_training_leaves_nothing_in_the_temp_directory(tmp_path):
    private = tmp_path / "tmp"
    private.mkdir()
    env = dict(os.environ, TMPDIR=str(private))
    done = subprocess.run([sys.executable, "-m", "pogo_cli.cli.main", "run", "seeds.count=2", "episodes=3",
                           "n_jobs=2", "--quiet", "--db", str(tmp_path / "x.db")],
                          env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert [p for p in _files(private) if p.startswith("SB3-")] == []
    # torch keeps one compile cache per user there (not per seed, and reused by every run).
    assert [p for p in _files(private) if not p.startswith("torchinductor_")] == []
