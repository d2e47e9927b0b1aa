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
