"""Ctrl-C and SIGTERM at any moment: exactly one line on stderr and exit 130 or 143.

The moments are counted from when pogo's handler is in place (read from
/proc: SIGTERM becomes a caught signal only then), so the test does not
depend on how fast this machine starts Python. Before that, for the few
milliseconds in which the interpreter itself starts, no pogo code runs.
"""

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

ENTRY = [sys.executable, "-m", "pogo_cli.entry"]
SIGTERM_BIT = 1 << (signal.SIGTERM - 1)


def _caught(pid: int) -> int:
    with open(f"/proc/{pid}/status") as handle:
        for line in handle:
            if line.startswith("SigCgt:"):
                return int(line.split()[1], 16)
    return 0


def _start(args, db):
    proc = subprocess.Popen([*ENTRY, *args, "--db", str(db)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 60
    while not _caught(proc.pid) & SIGTERM_BIT:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "pogo never installed its signal handler"
        time.sleep(0.001)
    return proc


def _group_alive(pgid):
    try:
        os.killpg(pgid, 0)
        return True
    except ProcessLookupError:
        return False


RUN = ["run", "agent=cmaes", "episodes=300", "seeds.count=6", "n_jobs=2", "--quiet"]


@pytest.mark.parametrize("sig,code,to_group", [(signal.SIGINT, 130, True), (signal.SIGTERM, 143, False)])
def test_a_signal_at_any_moment_gives_one_line_and_its_exit_code(tmp_path, sig, code, to_group):
    name = signal.Signals(sig).name
    outcomes = []
    delays = (0.0, 0.05, 0.2, 0.6, 1.3, 2.5) if to_group else (0.0, 0.3, 1.3)
    for i, delay in enumerate(delays):
        db = tmp_path / f"s{i}.db"
        proc = _start(RUN, db)
        time.sleep(delay)
        if to_group:  # as a terminal's Ctrl-C: pogo and its worker processes
            os.killpg(proc.pid, sig)
        else:
            proc.send_signal(sig)
        out, err = proc.communicate(timeout=120)
        deadline = time.monotonic() + 20
        while _group_alive(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not _group_alive(proc.pid), "worker processes outlived pogo"
        outcomes.append(proc.returncode)
        if proc.returncode == 0:  # the run was over before the signal landed
            assert err == "" and out, (delay, out, err)
            continue
        assert proc.returncode == code, (delay, proc.returncode, err)
        assert err.count("\n") == 1 and err.startswith(f"pogo: interrupted ({name})"), (delay, err)
        assert out == ""
    assert outcomes.count(code) >= len(delays) - 1, outcomes


def test_other_commands_say_one_line_too(tmp_path):
    proc = _start(["optimum", "space=codesign"], tmp_path / "o.db")
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert (proc.returncode, out, err) == (130, "", "pogo: interrupted (SIGINT)\n")


def test_a_stop_swallowed_by_a_weakref_callback_is_raised_again(tmp_path):
    # Python runs a signal handler between bytecodes, possibly inside a weakref
    # callback, where an exception is only printed as "Exception ignored in"
    # and lost: the 2-in-46 lost Ctrl-C of issue 14. Here the signal is sent
    # from inside such a callback, so the handler certainly raises there.
    script = tmp_path / "swallow.py"
    script.write_text(textwrap.dedent("""
        import os, signal, sys, time, weakref
        from pogo_cli import signals

        signals.install()

        class Thing:
            pass

        def callback(_ref):
            os.kill(os.getpid(), signal.SIGINT)
            sum(range(1000))  # the handler runs here, inside the callback

        thing = Thing()
        ref = weakref.ref(thing, callback)
        try:
            del thing
            deadline = time.monotonic() + 5  # the program goes on after the callback
            while time.monotonic() < deadline:
                pass
            print("not stopped")
        except signals.Stop as stop:
            print("stopped by", stop.signal_name, "received", signals.received())
    """))
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60)
    assert (done.returncode, done.stdout, done.stderr) == (0, "stopped by SIGINT received SIGINT\n", "")


def test_a_swallowed_stop_is_still_caught_at_the_next_safe_point():
    from pogo_cli import signals

    signals.reset()
    try:
        signals._received = "SIGTERM"  # as if the handler ran and its raise was swallowed
        with pytest.raises(signals.Stop) as info:
            signals.check()
        assert info.value.signal_name == "SIGTERM"
    finally:
        signals.reset()
    signals.check()  # nothing received: a no-op


def test_workers_are_spawned_with_sigint_blocked(tmp_path):
    script = tmp_path / "mask.py"
    script.write_text(textwrap.dedent("""
        import os, signal, time
        from joblib import Parallel, delayed
        from pogo_cli.experiments.launchers.local import _spawn_workers_deaf_to_sigint

        def blocked(_):
            return signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, set())

        _spawn_workers_deaf_to_sigint()
        _spawn_workers_deaf_to_sigint()  # idempotent
        print(Parallel(n_jobs=2, backend="loky")(delayed(blocked)(i) for i in range(4)),
              signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, set()))
    """))
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    assert done.stdout == "[True, True, True, True] False\n", done.stderr


def test_stopping_workers_after_an_interrupted_import_imports_nothing(tmp_path):
    # A SIGTERM that lands while joblib's loky is being imported leaves it partly
    # initialised; the interrupt's clean-up must not import it again (CI saw
    # "ImportError: cannot import name ... from partially initialized module").
    script = tmp_path / "stop.py"
    script.write_text(textwrap.dedent("""
        import sys
        from pogo_cli.experiments import orchestrate

        orchestrate.shutdown_workers()
        print("joblib.externals.loky.reusable_executor" in sys.modules)
    """))
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60)
    assert (done.returncode, done.stdout, done.stderr) == (0, "False\n", "")


def test_a_library_log_record_about_a_stop_prints_nothing_others_print_as_before(capsys):
    """SQLAlchemy's pool logs "Exception closing connection" with the traceback when a Ctrl-C
    lands in its close, then re-raises: pogo reports the interrupt, the log record is dropped."""
    import logging

    from pogo_cli import signals

    signals.quiet_logged_stops()
    signals.quiet_logged_stops()  # idempotent: one handler
    logger = logging.getLogger("sqlalchemy.pool.impl.QueuePool")
    assert sum(getattr(h, "_pogo_stop_filter", False) for h in logging.getLogger("sqlalchemy").handlers) == 1
    try:
        raise signals.Stop("SIGINT")
    except signals.Stop:
        logger.error("Exception closing connection <x>", exc_info=True)
    try:
        raise ValueError("disk full")
    except ValueError:
        logger.error("Exception closing connection <y>", exc_info=True)
    err = capsys.readouterr().err
    assert "<x>" not in err and "Stop" not in err
    assert err.startswith("Exception closing connection <y>\nTraceback (most recent call last):")
    assert err.rstrip().endswith("ValueError: disk full")


@pytest.mark.parametrize("fault", [RuntimeError("SchemaError: ... Stop: SIGINT"), BrokenPipeError(), None])
def test_a_stop_a_library_turned_into_another_error_is_still_an_interrupt(capsys, monkeypatch, fault):
    # pydantic-core catches the Stop raised while it builds a model's validator and raises a
    # SchemaError that only names it (CI, stop 35): once a signal has come, pogo says it was stopped.
    from pogo_cli import errors, signals
    from pogo_cli.cli import main as cli_main

    def wrapped(_app):
        signals._received = "SIGINT"  # what the handler records before it raises its Stop
        raise fault if fault is not None else errors.UsageError("a usage error raised on the way out")

    monkeypatch.setattr(cli_main.typer.main, "get_command", wrapped)
    assert _main_in_process(capsys, monkeypatch) == (130, "pogo: interrupted (SIGINT)\n")


def test_a_stop_while_another_error_is_reported_is_the_interrupt(capsys, monkeypatch):
    # The first Ctrl-C lands in the handler that reports an internal error (it imports SQLAlchemy to
    # tell a lock from a bug): the Stop leaves that handler, and pogo says it was stopped.
    from pogo_cli import signals
    from pogo_cli.cli import main as cli_main
    from pogo_cli.store import db

    def fails(_app):
        raise RuntimeError("a bug")

    def stopped(_exc):
        signals._received = "SIGTERM"
        raise signals.Stop("SIGTERM")

    monkeypatch.setattr(cli_main.typer.main, "get_command", fails)
    monkeypatch.setattr(db, "is_locked", stopped)
    monkeypatch.delenv("POGO_DEBUG", raising=False)
    assert _main_in_process(capsys, monkeypatch) == (143, "pogo: interrupted (SIGTERM)\n")


def _main_in_process(capsys, monkeypatch) -> tuple[int, str]:
    """(exit code, stderr) of pogo's console entry point run in this process, pytest's own signal
    handlers kept, the recorded signal forgotten afterwards."""
    from pogo_cli import signals
    from pogo_cli.cli import main as cli_main

    monkeypatch.setattr(signals, "ignore", lambda: None)
    try:
        with pytest.raises(SystemExit) as leaving:
            cli_main.main(["list"])
    finally:
        signals.reset()
    return leaving.value.code, capsys.readouterr().err
