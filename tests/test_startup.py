"""Start-up and I/O (issue §2): the composed-config cache, and the whole-array CSV reader and writer.

Each fast path is checked against the slow one it replaces, which pogo keeps:
Hydra for the cache, the row-by-row reader for the designs file, the
row-by-row renderer for csv and json.
"""

import functools
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pogo_cli.cli import simulate as evaluate
from pogo_cli.config import loader as config
from pogo_cli.errors import UsageError
from pogo_cli.output import render_rows
from pogo_cli.resources import config_dir

from clihelp import run_cli

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    folder = tmp_path / "cache"
    monkeypatch.setenv("POGO_CACHE_DIR", str(folder))
    return folder


def _entries(cache: Path) -> list[Path]:
    return sorted((cache / "config").glob("*.json")) if (cache / "config").is_dir() else []


def _no_hydra(monkeypatch):
    def refuse(_overrides):
        raise AssertionError("Hydra composed although the cache holds this config")

    monkeypatch.setattr(config, "_hydra_compose", refuse)


# -- the composed-config cache ---------------------------------------------------

OVERRIDE_SETS = [
    [], ["space=broad"], ["model=paper_table", "reward=target", "reward.target_height=0.05"],
    ["agent=cmaes"], ["space=codesign"], ["seeds.count=3", "episodes=20", "n_jobs=1"],
    ["~space.zeta"], ["+seeds.extra=1"], ["name=my-run", "space.spring_k.high=9000.5"],
]


@pytest.mark.parametrize("overrides", OVERRIDE_SETS, ids=lambda o: " ".join(o) or "defaults")
def test_a_cached_config_is_what_hydra_composes(cache, monkeypatch, overrides):
    composed = config._hydra_compose(list(overrides))
    assert config._same(config.compose(overrides), composed)  # a miss: Hydra, then stored
    assert len(_entries(cache)) == 1
    _no_hydra(monkeypatch)
    assert config._same(config.compose(overrides), composed)  # a hit: the same config, types and order


def test_hit_miss_and_a_new_entry_per_override_set(cache, monkeypatch):
    config.compose(["space=broad"])
    config.compose(["space=broad"])
    assert len(_entries(cache)) == 1
    config.compose(["space=narrow"])
    config.compose(["space=broad", "episodes=5"])
    assert len(_entries(cache)) == 3
    # Hydra applies overrides in order (the last wins): the order is part of the key.
    assert config._cache_key(["episodes=5", "episodes=6"]) != config._cache_key(["episodes=6", "episodes=5"])
    _no_hydra(monkeypatch)
    assert config.compose(["space=broad", "episodes=5"])["episodes"] == 5


def _own_conf(tmp_path, monkeypatch) -> Path:
    conf = tmp_path / "conf"
    shutil.copytree(config_dir(), conf)
    monkeypatch.setattr(config, "config_dir", lambda: conf)
    return conf


def test_changing_a_conf_file_invalidates_the_cache(cache, tmp_path, monkeypatch):
    conf = _own_conf(tmp_path, monkeypatch)
    assert config.compose([])["episodes"] == 1000
    text = (conf / "config.yaml").read_text()
    (conf / "config.yaml").write_text(text.replace("episodes: 1000", "episodes: 321"))
    assert config.compose([])["episodes"] == 321
    narrow = conf / "space" / "narrow.yaml"
    narrow.write_text(narrow.read_text() + "\nextra_key: 7\n")
    assert config.compose([])["space"]["extra_key"] == 7
    # A new option of a group (a new file) is a new conf/ as well.
    (conf / "space" / "tiny.yaml").write_text(narrow.read_text())
    assert config.compose(["space=tiny"])["space"]["extra_key"] == 7
    assert len(_entries(cache)) == 4


def test_a_corrupt_entry_is_ignored_and_rewritten(cache):
    expected = config.compose(["space=broad"])
    (entry,) = _entries(cache)
    for junk in (b"", b"{not json", b"\xff\xfe", json.dumps({"format": 1, "key": "other", "config": {}}).encode(),
                 json.dumps([1, 2]).encode(), json.dumps({"format": 1, "key": entry.stem, "config": [1]}).encode()):
        entry.write_bytes(junk)
        assert config._same(config.compose(["space=broad"]), expected)
        assert json.loads(entry.read_text())["config"] == expected


def test_an_unwritable_cache_is_ignored(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    monkeypatch.setenv("POGO_CACHE_DIR", str(blocker / "cache"))  # under a file: even root cannot write
    expected = config._hydra_compose(["space=broad"])
    assert config._same(config.compose(["space=broad"]), expected)
    assert config._same(config.compose(["space=broad"]), expected)
    assert blocker.read_text() == "x"


def test_an_empty_cache_dir_turns_the_cache_off(tmp_path, monkeypatch):
    monkeypatch.setenv("POGO_CACHE_DIR", "")
    monkeypatch.chdir(tmp_path)
    assert config._cache_key([]) is None
    config.compose([])
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("overrides", [
    ["nosuch=1"], ["space=nope"], ["seeds.count=[1"], ["~nosuch"], ["space.zeta.low=${nosuch}"],
])
def test_failures_are_never_cached(cache, capsys, overrides):
    with pytest.raises(UsageError) as first:
        config.compose(overrides)
    with pytest.raises(UsageError) as second:
        config.compose(overrides)
    assert str(first.value) == str(second.value)
    assert _entries(cache) == []


def test_resolvers_and_hydra_overrides_are_never_cached(cache, monkeypatch):
    monkeypatch.setenv("POGO_TEST_NAME", "first")
    assert config.compose(["name=${oc.env:POGO_TEST_NAME}"])["name"] == "first"
    monkeypatch.setenv("POGO_TEST_NAME", "second")
    assert config.compose(["name=${oc.env:POGO_TEST_NAME}"])["name"] == "second"
    assert config._cache_key(["hydra.searchpath=[file:///tmp]"]) is None
    assert config._cache_key(["+hydra/launcher=basic"]) is None
    assert config._cache_key(["+space/../../elsewhere=x"]) is None
    assert config._cache_key(["space.zeta.low=0.001", "name=a/b"]) is not None
    assert _entries(cache) == []


def test_a_config_json_cannot_give_back_is_not_cached(cache):
    config._cache_write("k", {"a": float("nan")})
    config._cache_write("k", {1: "int key"})
    assert _entries(cache) == []
    assert not config._same({"a": 1}, {"a": 1.0}) and not config._same([0.0], [False])


def test_bad_overrides_say_the_same_with_and_without_the_cache(tmp_path, capsys, monkeypatch):
    commands = [["simulate", "--spring-k", "3600", "--zeta", "0", *o] for o in (
        ["episodes=0"], ["nosuch=1"], ["space=nope"], ["seeds.count=abc"], ["~space.nope"], ["n_jobs=-5"],
        ["model.spring_k=4000"])]
    said = {}
    for label, value in (("off", ""), ("miss", str(tmp_path / "c")), ("hit", str(tmp_path / "c"))):
        monkeypatch.setenv("POGO_CACHE_DIR", value)
        said[label] = [run_cli(capsys, *args) for args in commands]
    assert said["off"] == said["miss"] == said["hit"]
    assert all(code == 2 for code, _, _ in said["off"])


@pytest.mark.parametrize("args", [
    ["config", "show", "model=paper_table", "space=broad"],
    ["simulate", "--spring-k", "5760", "--zeta", "0.01", "model=paper_table", "--format", "json"],
    ["simulate", "--spring-k", "3600", "--zeta", "0.0075"],
])
def test_output_is_the_same_with_and_without_the_cache(tmp_path, capsys, monkeypatch, args):
    said = []
    for value in ("", str(tmp_path / "c"), str(tmp_path / "c")):
        monkeypatch.setenv("POGO_CACHE_DIR", value)
        said.append(run_cli(capsys, *args))
    assert said[0][0] == 0 and said[0] == said[1] == said[2]
    assert _entries(tmp_path / "c")


def test_a_cache_hit_imports_no_hydra(tmp_path):
    code = ("import sys; from pogo_cli.config import loader; loader.load(['space=broad']); "
            "print(sorted({'hydra', 'omegaconf'} & set(sys.modules)))")
    env = dict(os.environ, POGO_CACHE_DIR=str(tmp_path / "c"))
    said = [subprocess.run([sys.executable, "-c", code], env=env, cwd=REPO, capture_output=True, text=True,
                           timeout=120).stdout for _ in range(2)]
    assert said == ["['hydra', 'omegaconf']\n", "[]\n"]


def test_the_default_cache_dir_is_the_users(monkeypatch, tmp_path):
    from pogo_cli.resources import cache_dir

    monkeypatch.delenv("POGO_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cache_dir() == tmp_path / "pogo"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative")  # the XDG spec: ignore a relative path
    assert cache_dir() == Path.home() / ".cache" / "pogo"


def test_the_cache_keeps_a_bounded_number_of_entries(cache, monkeypatch):
    monkeypatch.setattr(config, "CACHE_ENTRIES", 4)
    for count in range(1, 10):
        config.compose([f"episodes={count}"])
        assert len(_entries(cache)) <= 4
    assert config.compose(["episodes=9"])["episodes"] == 9


# -- pogo --help imports nothing heavy -----------------------------------------------

def test_help_imports_no_numpy_numba_torch_or_hydra():
    # The console script leaves by os._exit; here it raises SystemExit instead, so that the
    # modules it imported can be listed after it.
    code = ("import os, sys; sys.argv = ['pogo', '--help']; os._exit = sys.exit\n"
            "from pogo_cli.entry import main\n"
            "try:\n    main()\nexcept SystemExit:\n    pass\n"
            "sys.stderr.write(repr(sorted(m for m in ('numpy', 'numba', 'torch', 'hydra', 'omegaconf', "
            "'pydantic', 'scipy') if m in sys.modules)))")
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert done.stderr == "[]"
    assert "simulate" in done.stdout


# -- the designs file: whole-array reader against the row-by-row one -----------------

def _read(reader, path, model):
    try:
        ks, zs = reader(path, model)
    except UsageError as exc:
        return "error", str(exc)
    return [repr(v) for v in ks.tolist()], [repr(v) for v in zs.tolist()]  # NaN equal to NaN, -0.0 not to 0.0


@functools.lru_cache(maxsize=None)
def _model(*overrides):
    from pogo_cli.config.schema import validate

    return validate(config._hydra_compose(list(overrides))).model


#: A model whose stiffest, most damped designs exceed the simulator's step budget.
COSTLY = ("model.duration=10", "model.spring_cubic=1e10", "model.compression_limit=0.1",
          "model.sample_interval=1e-5")


def _by_row(path, model):
    return evaluate._read_designs_by_row(path, evaluate._decode(path, path.read_bytes()), model)


CELLS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(min_value=0, max_value=2e4).map(repr),
    st.floats(min_value=0, max_value=0.05).map(lambda v: f"{v:.6g}"),
    st.integers(-5, 10**7).map(str),
    st.sampled_from(["", " ", "-0", "-0.0", "0", " 3600 ", "nan", "inf", "1e6", "1000000.0000001", "10",
                     "10.000001", "1_000", "abc", "\"3600\"", "\"1,5\"", "0x10", "\u00a05760", "\"a\nb\""]),
)
ROWS = st.lists(st.lists(CELLS, min_size=1, max_size=4), max_size=8)
HEADERS = st.sampled_from(["spring_k,zeta", "zeta,spring_k", "spring_k,zeta,note", " spring_k , zeta ",
                           "spring_k,zeta,zeta", "spring_k", "spring_k,zeta,,", "\ufeffspring_k,zeta"])


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(header=HEADERS, rows=ROWS, ends=st.sampled_from(["\n", "\r\n", "\r"]),
       blank=st.sampled_from(["", "\n", " , \n", ",,,\n"]))
def test_the_whole_array_reader_reads_what_the_row_by_row_one_reads(tmp_path, header, rows, ends, blank):
    model = _model()
    text = header + ends + ends.join(",".join(r) for r in rows) + (ends if rows else "") + blank
    path = tmp_path / "d.csv"
    path.write_bytes(text.encode("utf-8"))
    for m in (model, None):
        assert _read(evaluate.read_designs, path, m) == _read(_by_row, path, m)


@pytest.mark.parametrize("line,contains", [
    ("1e6,10", "line 5: spring_k: 1e+06 N/m with zeta 10 (and this model) needs"),  # over the step budget
    ("nan,0", "line 5: spring_k:"), ("3600,inf", "line 5: zeta:"), ("-1,0", "line 5: spring_k: must be >= 0"),
    ("3600", "line 5: 1 fields, the header has 2"), ("x,0", "line 5: spring_k: not a number: 'x'"),
    ("\"3600,0", "line 6: 1 fields, the header has 2"),  # a quoted field runs to the end of the file
    ("3600," + "9" * 200_000, "line 5: not valid CSV (field larger than field limit (131072))"),
])
def test_the_first_bad_row_is_named_as_before(tmp_path, line, contains):
    model = _model(*COSTLY)
    path = tmp_path / "d.csv"
    path.write_text(f"spring_k,zeta\n3600,0.0075\n\n5760,0.01\n{line}\n3600,0\n")
    with pytest.raises(UsageError) as fast:
        evaluate.read_designs(path, model)
    with pytest.raises(UsageError) as slow:
        _by_row(path, model)
    assert str(fast.value) == str(slow.value) and contains in str(fast.value)


def test_a_valid_file_takes_the_whole_array_path(tmp_path, monkeypatch):
    model = _model()
    path = tmp_path / "d.csv"
    rng = np.random.default_rng(3)
    ks, zs = rng.uniform(0, 11520, 500), rng.uniform(0, 0.02, 500)
    rows = "".join(f"{k!r},{z!r}\r\n" for k, z in zip(ks.tolist(), zs.tolist()))
    path.write_text("spring_k,zeta\n" + rows + "\n-0.0,-0.0\n")

    def refuse(*_args):
        raise AssertionError("read row by row")

    monkeypatch.setattr(evaluate, "_read_designs_by_row", refuse)
    got_k, got_z = evaluate.read_designs(path, model)
    assert got_k.tolist() == [*ks.tolist(), 0.0] and got_z.tolist() == [*zs.tolist(), 0.0]
    assert math.copysign(1, got_k[-1]) == 1.0  # -0.0 read as 0.0, as schema.Real makes it


# -- csv and json of a float array: whole-array writer against the row-by-row one -----

SPECIAL = [0.0, -0.0, math.nan, -math.nan, math.inf, -math.inf, 5e-324, -5e-324, 2.2250738585072014e-308,
           1.7976931348623157e308, 1e16, 1e15, 123456789012345678.0, 0.0001, 0.00001, 1e-5, 0.1, 1 / 3, -2.5,
           3600.0, 1.0142335999999998, 1e22, 9007199254740993.0]
VALUES = st.one_of(st.floats(), st.sampled_from(SPECIAL), st.floats(width=32))


@st.composite
def tables(draw):
    rows = draw(st.integers(0, 12))
    width = draw(st.integers(1, 5))
    columns = []
    for _ in range(width):  # a column of few distinct values exercises the once-per-value formatting
        pool = draw(st.lists(VALUES, min_size=1, max_size=3))
        few = draw(st.booleans())
        columns.append(draw(st.lists(st.sampled_from(pool) if few else VALUES, min_size=rows, max_size=rows)))
    dtype = draw(st.sampled_from([np.float64, np.float32]))
    with np.errstate(over="ignore"):
        return np.array(columns, dtype=dtype).T.reshape(rows, width)


NAMES = st.lists(st.sampled_from(["spring_k", "zeta", "a,b", "q\"uote", "100%", "%s", "é", "x y"]),
                 min_size=1, max_size=5)


@settings(max_examples=400, deadline=None)
@given(table=tables(), names=NAMES, fmt=st.sampled_from(["csv", "json", "text", "markdown"]),
       keep=st.booleans())
def test_the_array_writer_writes_the_bytes_of_the_row_by_row_one(table, names, fmt, keep):
    columns = (names * 5)[:table.shape[1]]
    rows = [tuple(row) for row in table.tolist()]
    assert render_rows(columns, table, fmt, keep_nonfinite=keep) == render_rows(columns, rows, fmt,
                                                                                keep_nonfinite=keep)


def test_the_array_writer_on_a_large_designs_table():
    rng = np.random.default_rng(7)
    n = 5000
    table = np.column_stack([rng.uniform(0, 11520, n), rng.uniform(0, 0.02, n), rng.normal(size=n) * 1e-3,
                             np.full(n, -0.7190976687337268), np.round(rng.uniform(0.3, 0.5, n), 3),
                             rng.choice([0.0, -0.0, 0.008, 1e-300, 1e300], n), 10.0 ** rng.integers(-320, 308, n)])
    columns = evaluate.COLUMNS[:table.shape[1]]
    rows = [tuple(row) for row in table.tolist()]
    for fmt in ("csv", "json"):
        assert render_rows(columns, table, fmt) == render_rows(columns, rows, fmt)


def test_simulate_designs_csv_and_json_are_the_row_by_row_bytes(tmp_path, capsys):
    path = tmp_path / "d.csv"
    rng = np.random.default_rng(11)
    ks, zs = rng.uniform(0, 11520, 64).tolist(), rng.uniform(0, 0.02, 64).tolist()
    path.write_text("spring_k,zeta\n" + "".join(f"{k!r},{z!r}\n" for k, z in zip(ks, zs)))
    rows = evaluate.evaluate_designs_file(path)
    for fmt in ("csv", "json"):
        code, out, err = run_cli(capsys, "simulate", "--designs", str(path), "--format", fmt)
        assert (code, err) == (0, "")
        assert out == render_rows(evaluate.COLUMNS, rows, fmt)
