import json
import subprocess
import sys

import pytest

from pogo_cli.physics.outcomes import NAMES
from pogo_cli.physics.params import Design
from pogo_cli.physics.simulator import Simulator

from clihelp import assert_simulate_text, assert_usage_error, run_cli
from presets import COMMAND, MODEL

#: The contract's outcome columns (docs/usage/simulate.md): the max height and eq. 4's four sums.
CONTRACT = ("max_height", "sum_x", "sum_xdot", "sum_xa", "sum_xadot")
#: The outcomes after the contract's columns: every other one of the registry, in its order.
OTHERS = ",".join(name for name in NAMES if name not in CONTRACT)


def test_json_output_matches_the_library(capsys):
    code, out, err = run_cli(capsys, "simulate", "--spring-k", "3600", "--zeta", "0.0075",
                             "--format", "json")
    assert code == 0 and err == ""
    data = json.loads(out)
    # The contract's keys first (docs/usage/simulate.md), then every other outcome (issue 15).
    assert list(data) == ["spring_k", "zeta", "max_height", "sums", *OTHERS.split(",")]
    jump = Simulator(MODEL, COMMAND).simulate(Design(3600.0, 0.0075))
    assert data["spring_k"] == 3600.0 and data["zeta"] == 0.0075
    assert data["max_height"] == jump.max_height
    assert data["sums"] == [float(s) for s in jump.sums]
    for name in OTHERS.split(","):
        assert data[name] == jump.outcomes[name]
    assert data["max_height"] == pytest.approx(0.11348221, abs=1e-8)


def test_text_output_is_exact(capsys):
    code, out, _ = run_cli(capsys, "simulate", "--spring-k", "3600", "--zeta", "0.0075")
    assert code == 0
    # The golden values; the lines, their order and padding follow the registry (physics.outcomes).
    assert_simulate_text(out, {
        "spring_k": "3600 N/m",
        "zeta": "0.0075",
        "max_height": "0.113482206 m",
        "sum_x": "55.0476455 m",
        "sum_xdot": "52.8293898 m/s",
        "sum_xa": "-0.719097669 m",
        "sum_xadot": "0.00712878541 m/s",
        "apex_time": "0.409 s",
        "energy": "0.44472729 J",
        "peak_power": "42.9299951 W",
        "max_compression": "0.008 m",
        "command_energy": "1.0142336 J",
    })


def test_csv_single_design(capsys):
    code, out, _ = run_cli(capsys, "simulate", "--spring-k", "3600", "--zeta", "0.0075", "--format", "csv")
    header, row, end = out.split("\n")
    assert header == ",".join(("spring_k", "zeta", *CONTRACT, OTHERS)) and end == ""
    assert row.startswith("3600.0,0.0075,0.1134822")


def test_paper_table_preset_jumps_about_18_mm(capsys):
    code, out, _ = run_cli(capsys, "simulate", "--spring-k", "5760", "--zeta", "0.01",
                           "--format", "json", "model=paper_table")
    assert code == 0
    assert json.loads(out)["max_height"] == pytest.approx(0.0180185, abs=1e-6)


def test_override_changes_the_model(capsys):
    _, out_ref, _ = run_cli(capsys, "simulate", "--spring-k", "3600", "--zeta", "0", "--format", "json")
    _, out_g, _ = run_cli(capsys, "simulate", "--spring-k", "3600", "--zeta", "0", "--format", "json",
                          "model.gravity=9.81")
    assert json.loads(out_g)["max_height"] < json.loads(out_ref)["max_height"]


def test_designs_file_round_trip(capsys, tmp_path):
    path = tmp_path / "designs.csv"
    path.write_text("spring_k,zeta,note\n3600,0.0075,a\n5760,0.01,b\n0,0,c\n")
    code, out, _ = run_cli(capsys, "simulate", "--designs", str(path), "--format", "csv")
    assert code == 0
    lines = out.splitlines()
    assert lines[0] == ",".join(("spring_k", "zeta", *CONTRACT, OTHERS))
    assert len(lines) == 4
    sim = Simulator(MODEL, COMMAND)
    for line, (k, z) in zip(lines[1:], [(3600.0, 0.0075), (5760.0, 0.01), (0.0, 0.0)]):
        values = [float(v) for v in line.split(",")]
        jump = sim.simulate(Design(k, z))
        assert values[:3] == [k, z, jump.max_height]
        assert values[3:7] == [float(s) for s in jump.sums]
        assert values[7:] == [jump.outcomes[n] for n in OTHERS.split(",")]  # batch == single, bit for bit
    code, out, _ = run_cli(capsys, "simulate", "--designs", str(path), "--format", "json")
    rows = json.loads(out)
    assert [r["spring_k"] for r in rows] == [3600.0, 5760.0, 0.0]
    assert list(rows[0]) == ["spring_k", "zeta", *CONTRACT, *OTHERS.split(",")]


@pytest.mark.parametrize("args,contains", [
    (("--spring-k", "nan", "--zeta", "0.01"), "--spring-k: must be finite"),
    (("--spring-k", "inf", "--zeta", "0.01"), "--spring-k: must be finite"),
    (("--spring-k", "-5", "--zeta", "0.01"), "--spring-k: must be >= 0"),
    (("--spring-k", "5", "--zeta", "-0.01"), "--zeta: must be >= 0"),
    (("--spring-k", "5", "--zeta", "nan"), "--zeta: must be finite"),
    (("--spring-k", "abc", "--zeta", "0.01"), "--spring-k"),
    (("--spring-k", "5"), "give --spring-k and --zeta"),
    (("--spring-k", "5", "--zeta", "0", "--bogus"), "No such option: --bogus"),
    (("--spring-k", "5", "--zeta", "0", "model=nope"), "model=nope: unknown model (valid: paper_table, reference)"),
    (("--spring-k", "5", "--zeta", "0", "model.mass=3"), "model.mass: unknown config key"),
    (("--spring-k", "5", "--zeta", "0", "model.gravity=-1"), "model.gravity: must be > 0"),
    (("--spring-k", "5", "--zeta", "0", "model.gravity=fast"), "model.gravity: expected a number"),
    (("--spring-k", "5", "--zeta", "0", "--format", "xml"), "--format"),
    (("--spring-k", "5", "--zeta", "0", "model="), "model="),
])
def test_bad_input_exits_2_with_one_line(capsys, args, contains):
    assert_usage_error(capsys, "simulate", *args, contains=contains)


@pytest.mark.parametrize("content,contains", [
    ("k,zeta\n1,2\n", "missing column spring_k"),
    ("spring_k\n1\n", "missing column zeta"),
    ("spring_k,zeta\n1,abc\n", "line 2: zeta: not a number"),
    ("spring_k,zeta\n1,0\nnan,0\n", "line 3: spring_k: must be finite, got nan"),
    ("spring_k,zeta\n-1,0\n", "line 2: spring_k: must be >= 0.0, got -1.0"),
    ("spring_k,zeta\n", "no designs"),
    ("", "the designs file is empty"),
])
def test_bad_designs_file_exits_2(capsys, tmp_path, content, contains):
    path = tmp_path / "d.csv"
    path.write_text(content)
    assert_usage_error(capsys, "simulate", "--designs", str(path), "--format", "csv", contains=contains)


def test_missing_designs_file(capsys, tmp_path):
    assert_usage_error(capsys, "simulate", "--designs", str(tmp_path / "none.csv"),
                       contains="cannot read designs file")


def test_designs_and_single_design_are_exclusive(capsys, tmp_path):
    path = tmp_path / "d.csv"
    path.write_text("spring_k,zeta\n1,0\n")
    assert_usage_error(capsys, "simulate", "--designs", str(path), "--spring-k", "1", "--zeta", "0",
                       contains="cannot be combined")


def test_help_does_not_import_torch():
    code = ("import sys\nfrom pogo_cli.cli.main import main\ntry:\n    main(['--help'])\n"
            "except SystemExit:\n    pass\nprint('TORCH' if 'torch' in sys.modules else 'NO-TORCH')\n"
            "print('NUMBA' if 'numba' in sys.modules else 'NO-NUMBA')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "NO-TORCH" in out and "NO-NUMBA" in out
    assert "Example" in out


def test_every_command_has_help_with_an_example(capsys):
    from typer.main import get_command

    from pogo_cli.cli.main import app

    group = get_command(app)
    names = sorted(group.commands)
    assert "simulate" in names
    for name in names:
        code, out, _ = run_cli(capsys, name, "--help")
        assert code == 0
        assert "Example" in out, name
        sub = group.commands[name]
        for subname in sorted(getattr(sub, "commands", {}) or {}):
            code, out, _ = run_cli(capsys, name, subname, "--help")
            assert code == 0 and "Example" in out, (name, subname)


def test_version(capsys):
    from pogo_cli import __version__

    assert run_cli(capsys, "--version") == (0, f"pogo {__version__}\n", "")
