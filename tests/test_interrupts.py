"""A kill at any moment loses nothing committed; Ctrl-C says what is stored and exits 130."""

import os
import signal
import sqlite3
import subprocess
import sys
import time

import pytest

EPISODES = 400  # with the fused TD3 backend a seed takes over a second: a kill lands mid-run
ARGS = ["run", "seeds.count=3", f"episodes={EPISODES}", "n_jobs=1", "--quiet"]


#: pogo's entry point with every thread's stack dumped on SIGUSR1 (faulthandler), so that a run
#: that does not exit after its Ctrl-C shows where it waits (:func:`_communicate`).
_DUMPING = ("import faulthandler, runpy, signal, sys; faulthandler.register(signal.SIGUSR1, all_threads=True); "
            "sys.argv[0] = 'pogo'; runpy.run_module('pogo_cli.cli.main', run_name='__main__')")


def _pogo(db, *args):
    return subprocess.Popen([sys.executable, "-c", _DUMPING, *args, "--db", str(db)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _communicate(proc, timeout):
    """proc.communicate, but a run still going after ``timeout`` s fails the test with the stacks of
    its threads (and the processes of its group), then is killed."""
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        group = subprocess.run(["ps", "-o", "pid,ppid,stat,etime,args", "-g", str(proc.pid)],
                               capture_output=True, text=True).stdout
        os.kill(proc.pid, signal.SIGUSR1)
        time.sleep(2)
        os.killpg(proc.pid, signal.SIGKILL)
        _, err = proc.communicate()
        pytest.fail(f"pogo had not exited {timeout} s later; its process group:\n{group}\nits stderr, with the "
                    f"stacks of its threads:\n{err[-20000:]}")


def _stored_runs(db):
    if not db.exists():
        return 0
    try:
        conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
        try:
            return conn.execute("SELECT count(*) FROM runs").fetchone()[0]
        finally:
            conn.close()
    except sqlite3.OperationalError:
        return 0


def _wait_for_runs(db, proc, n, timeout=120):
    deadline = time.monotonic() + timeout
    while _stored_runs(db) < n:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no seed stored in time"
        time.sleep(0.2)


def _check_complete_runs(db):
    conn = sqlite3.connect(db)
    try:
        counts = conn.execute("SELECT r.seed, count(e.episode) FROM runs r LEFT JOIN episodes e "
                              "ON e.run_id = r.id GROUP BY r.id").fetchall()
    finally:
        conn.close()
    assert all(n == EPISODES for _, n in counts), counts
    return [seed for seed, _ in counts]


def test_sigkill_mid_run_loses_nothing_and_rerun_resumes(tmp_path):
    db = tmp_path / "kill.db"
    proc = _pogo(db, *ARGS)
    _wait_for_runs(db, proc, 1)
    time.sleep(0.5)  # kill while the next seed is mid-way
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    seeds = _check_complete_runs(db)
    assert 1 <= len(seeds) < 3
    rerun = _pogo(db, *ARGS)
    out, err = _communicate(rerun, 300)
    assert rerun.returncode == 0, err
    assert sorted(_check_complete_runs(db)) == [163, 1042, 7671]
    assert out.splitlines()[1].split()[:2] == ["narrow-height-td3", "3"]


def _group_alive(pgid):
    try:
        os.killpg(pgid, 0)
        return True
    except ProcessLookupError:
        return False


@pytest.mark.parametrize("sig,code,name,n_jobs", [(signal.SIGINT, 130, "SIGINT", 2),
                                                  (signal.SIGTERM, 143, "SIGTERM", 1)])
def test_interrupt_reports_what_is_stored(tmp_path, sig, code, name, n_jobs):
    db = tmp_path / "int.db"
    proc = _pogo(db, *ARGS[:3], f"n_jobs={n_jobs}", "--quiet")
    _wait_for_runs(db, proc, 1)
    if sig == signal.SIGINT:
        os.killpg(proc.pid, sig)  # as a terminal's Ctrl-C: the parent and its workers
    else:
        proc.send_signal(sig)
    out, err = _communicate(proc, 60)
    deadline = time.monotonic() + 20
    while _group_alive(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not _group_alive(proc.pid), "worker processes outlived pogo"
    stored = len(_check_complete_runs(db))
    assert proc.returncode == code, err
    assert out == ""
    assert err == (f"pogo: interrupted ({name}): {stored} of 3 seeds of narrow-height-td3 are stored "
                   f"in {db}; rerun the same command to resume\n")


@pytest.mark.slow  # 30 Ctrl-Cs at the last moment of a run: about a minute
def test_ctrl_c_as_the_run_finishes_prints_one_line_and_one_exit_code(tmp_path):
    # Ctrl-C around the moment the last seed is stored (committing, summarising,
    # shutting workers down, interpreter exit): either the run completed before the
    # signal (exit 0, no message) or it says so in one line and exits 130; never a
    # stray "Exception ignored in threading" traceback.
    args = ["run", "seeds.count=2", "episodes=5", "n_jobs=2", "--quiet"]
    start = time.monotonic()
    first = _pogo(tmp_path / "timing.db", *args)
    _communicate(first, 120)
    total = time.monotonic() - start
    outcomes = set()
    # The first two land well inside the run even where the machine's load makes the later runs
    # faster than the timing run; the others around its end.
    for i, fraction in enumerate((0.3, 0.5, 0.7, 0.8, 0.85, 0.9, 0.95, 1.0)):
        db = tmp_path / f"late{i}.db"
        proc = _pogo(db, *args)
        time.sleep(total * fraction)
        os.killpg(proc.pid, signal.SIGINT)
        out, err = _communicate(proc, 60)
        assert "Traceback" not in err and "Exception ignored" not in err, err
        if proc.returncode == 0:
            assert err == "" and out.splitlines()[1].startswith("narrow-height-td3"), (out, err)
        else:
            assert proc.returncode == 130, (proc.returncode, err)
            assert err.count("\n") == 1 and err.startswith("pogo: interrupted (SIGINT)"), err
        outcomes.add(proc.returncode)
    assert 130 in outcomes  # the signal did land while pogo was running
