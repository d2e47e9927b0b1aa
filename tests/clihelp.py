"""Running the pogo CLI in-process and capturing exactly what a user sees."""

from __future__ import annotations

import pytest

from pogo_cli.cli.main import main


def run_cli(capsys, *args: str) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) of ``pogo ARGS``."""
    capsys.readouterr()
    with pytest.raises(SystemExit) as info:
        main(list(args))
    out, err = capsys.readouterr()
    code = info.value.code
    return (0 if code is None else int(code)), out, err


def assert_usage_error(capsys, *args: str, contains: str = "") -> str:
    """The command exits 2 with exactly one line on stderr, no traceback, nothing on stdout."""
    code, out, err = run_cli(capsys, *args)
    assert code == 2, (code, out, err)
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("pogo: error: "), err
    assert "Traceback" not in err
    assert contains in err, err
    return err


def assert_simulate_text(out: str, golden: dict[str, str]) -> None:
    """``pogo simulate``'s text output: one line per column of ``cli.simulate.COLUMNS`` (the
    design, then every outcome of the registry, physics.outcomes), padded to the longest name, each
    ``golden[name]`` exactly ("0.409 s"); a column without a golden value (an outcome added since)
    a finite number in its unit."""
    import math

    from pogo_cli.cli.simulate import COLUMNS, UNITS

    width = max(map(len, COLUMNS))
    lines = out.split("\n")
    assert lines[-1] == "" and [line.split()[0] for line in lines[:-1]] == list(COLUMNS), out
    assert set(golden) <= set(COLUMNS), sorted(set(golden) - set(COLUMNS))
    for name, line in zip(COLUMNS, lines):
        if name in golden:
            assert line == f"{name.ljust(width)}  {golden[name]}", (name, line)
        else:
            unit = "" if UNITS[name] in ("", "-") else UNITS[name]
            value = line[width + 2:].removesuffix(unit).rstrip()
            assert line == f"{name.ljust(width)}  {value} {unit}".rstrip() and math.isfinite(float(value)), line
