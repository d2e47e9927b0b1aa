"""Property-based: random overrides and designs never give a traceback or a non-finite output."""

import json
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pogo_cli.config.loader import _leaf_keys, compose, validate
from pogo_cli.errors import UsageError

from clihelp import run_cli

KEYS = sorted(_leaf_keys(compose([]))) + ["space", "reward", "model", "agent", "command", "nope",
                                          "model.nope", "seeds"]

finite_or_not = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-1e6, max_value=1e6),
    st.sampled_from([0.0, -0.0, 1e-320, 5e-324, 1e308, 1.7976931348623157e308, 1e-5, 0.1, 10.0]),
)
values = st.one_of(
    finite_or_not.map(repr),
    st.integers(min_value=-(2**70), max_value=2**70).map(str),
    st.sampled_from(["true", "null", "[]", "[1,2]", "[400,300]", "{}", "'x'", "abc", "", "narrow",
                     "paper_table", "target", "[1,episode]", "1e30", "nan", "-inf", "0x10"]),
    st.text(alphabet=st.characters(codec="utf-8", exclude_categories=["Cs"]), max_size=12),
)
overrides = st.lists(st.one_of(st.tuples(st.sampled_from(KEYS), values).map(lambda kv: f"{kv[0]}={kv[1]}"),
                               st.sampled_from(KEYS).map(lambda key: f"~{key}"),
                               st.tuples(st.sampled_from(KEYS), values).map(lambda kv: f"+{kv[0]}={kv[1]}")),
                     max_size=4)
SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


@pytest.mark.slow  # 150 composed configs: about 30 s
@SETTINGS
@given(overrides)
def test_validation_either_accepts_or_names_a_key(items):
    try:
        config = validate(compose(items))
    except UsageError as exc:
        message = str(exc)
        assert "\n" not in message.strip() and message.strip(), message
        return
    dumped = json.dumps(config.model_dump(mode="json"), allow_nan=False)  # raises on NaN/inf
    assert dumped


def _finite_json(node):
    if isinstance(node, float):
        assert math.isfinite(node)
    elif isinstance(node, dict):
        for value in node.values():
            _finite_json(value)
    elif isinstance(node, list):
        for value in node:
            _finite_json(value)


@pytest.mark.slow  # 150 simulations through the CLI: about 20 s
@SETTINGS
@given(spring_k=finite_or_not, zeta=finite_or_not,
       items=st.lists(st.sampled_from(["model=paper_table", "model.sample_interval=0.01",
                                       "model.duration=0.5", "model.spring_cubic=0", "command.pause=0",
                                       "command.stroke_up=0.5", "n_jobs=0", "space=broad"]),
                      max_size=3, unique=True))
def test_simulate_prints_finite_json_or_one_line(capsys, spring_k, zeta, items):
    code, out, err = run_cli(capsys, "simulate", "--spring-k", repr(spring_k), "--zeta", repr(zeta),
                             "--format", "json", *items)
    assert "Traceback" not in err and "internal error" not in err, err
    if code == 0:
        assert err == ""
        assert "NaN" not in out and "Infinity" not in out
        _finite_json(json.loads(out))
    else:
        assert code == 2 and out == "" and err.count("\n") == 1, (code, out, err)


cell = st.one_of(finite_or_not.map(repr), st.integers(-(2**40), 2**40).map(str),
                 st.text(alphabet=st.characters(codec="utf-8", exclude_categories=["Cs"]), max_size=8))
rows = st.lists(st.lists(cell, min_size=0, max_size=3), max_size=6)
headers = st.sampled_from(["spring_k,zeta", "zeta,spring_k", "spring_k,zeta,note", "\ufeffspring_k,zeta",
                           "spring_k", "spring_k,zeta,zeta", ""])


@SETTINGS
@given(header=headers, body=rows, newline=st.sampled_from(["\n", "\r\n"]))
def test_designs_files_give_finite_csv_or_one_line(capsys, tmp_path_factory, header, body, newline):
    path = tmp_path_factory.mktemp("csv") / "d.csv"
    lines = [header] + [",".join(r) for r in body]
    path.write_text(newline.join(lines) + newline, encoding="utf-8")
    code, out, err = run_cli(capsys, "simulate", "--designs", str(path), "--format", "json")
    assert "Traceback" not in err and "internal error" not in err, err
    if code == 0:
        assert "NaN" not in out and "Infinity" not in out
        _finite_json(json.loads(out))
    else:
        assert code == 2 and out == "" and err.count("\n") == 1, (code, out, err)
