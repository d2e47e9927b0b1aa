"""What can be known before any work starts is checked before anything is created (issue 14).

Dask addresses that cannot work are usage errors; a scheduler that does not
answer is one line before the database exists; a PostgreSQL server that
cannot be reached is one line naming its problem, password hidden, on every
command; learner settings Optuna refuses are usage errors on `run` and
`config show`; Optuna says nothing on stderr.
"""

import socket
import subprocess
import sys

import pytest

from clihelp import assert_usage_error, run_cli

POGO = [sys.executable, "-m", "pogo_cli.cli.main"]
TINY = ("agent=random", "episodes=3", "seeds.count=1", "n_jobs=1", "--quiet")


def _closed_port() -> int:
    """A local port with nothing listening on it (bound, then released)."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


# -- Dask addresses -----------------------------------------------------------

USE_TCP = "use tcp://HOST:PORT"


@pytest.mark.parametrize("address, message", [
    ("tcp://127.0.0.1", "launcher.address: no port in 'tcp://127.0.0.1'; give tcp://HOST:PORT"),
    ("inproc://x", f"launcher.address: inproc:// reaches only a scheduler inside this process; {USE_TCP}"),
    ("tls://127.0.0.1:8786",
     f"launcher.address: tls:// needs TLS certificates, which pogo does not configure; {USE_TCP}"),
    ("ucx://127.0.0.1:8786",
     f"launcher.address: ucx:// needs UCX (the distributed-ucxx package), which is not installed; {USE_TCP}"),
    ("tcp://127.0.0.1:99999", "launcher.address: the port must be 1-65535, got '99999'"),
    ("tcp://127.0.0.1:0", "launcher.address: the port must be 1-65535, got '0'"),
    ("tcp://h:port", "launcher.address: the port must be 1-65535, got 'port'"),
    ("tcp://::1:8786", "launcher.address: an IPv6 address goes in brackets, e.g. tcp://[::1]:8786"),
    ("'tcp://[zz]:8786'", "launcher.address: not an IPv6 address in brackets: [zz]"),
    ("tcp://999.1.1.1:8786", "launcher.address: '999.1.1.1' is not an IPv4 address"),
    ("ws://h:8786", f"launcher.address: unknown protocol ws://; {USE_TCP}"),
    ("localhost:8786", "launcher.address: expected tcp://HOST:PORT, got 'localhost:8786'"),
])
def test_a_dask_address_that_cannot_work_exits_2_on_run_and_config_show(capsys, tmp_path, address, message):
    db = tmp_path / "x.db"
    args = ("launcher=dask", f"launcher.address={address}")
    err = assert_usage_error(capsys, "run", *TINY, *args, "--db", str(db), contains=message)
    assert err.startswith(f"pogo: error: {message}")
    assert not db.exists() and not tmp_path.joinpath("x.db-wal").exists()
    assert_usage_error(capsys, "config", "show", *args, contains=message)


@pytest.mark.parametrize("address", ["'tcp://[::1]:8786'", "tcp://scheduler-01.example.org:8786",
                                     "tcp://sched_a:1", "tcp://10.0.0.7:65535", "TCP://localhost:8786"])
def test_ipv6_addresses_and_host_names_are_accepted(capsys, address):
    code, out, err = run_cli(capsys, "config", "show", "launcher=dask", f"launcher.address={address}")
    assert (code, err) == (0, "")
    assert f"address: {address.strip(chr(39))}" in out


def test_an_unreachable_scheduler_stops_run_before_the_database_exists(capsys, tmp_path):
    db = tmp_path / "tmp" / "x.db"
    address = f"tcp://127.0.0.1:{_closed_port()}"
    code, out, err = run_cli(capsys, "run", *TINY, "launcher=dask", f"launcher.address={address}",
                             "launcher.connect_timeout_s=1", "--db", str(db))
    assert (code, out) == (1, "")
    assert err.startswith(f"pogo: error: launcher.address {address}: no Dask scheduler answered within 1 s")
    assert err.count("\n") == 1
    assert not db.exists() and not db.parent.exists()


def test_no_client_traceback_at_exit_on_any_connect_failure(tmp_path):
    # In a fresh interpreter, so that what Client.__del__ would print at exit is seen: a refused
    # port through `pogo run`, and (below the schema, which refuses it) a Client constructor
    # that fails at once (tls:// without certificates).
    port = _closed_port()
    run = subprocess.run([*POGO, "run", *TINY, "launcher=dask", f"launcher.address=tcp://127.0.0.1:{port}",
                          "launcher.connect_timeout_s=1", "--db", str(tmp_path / "x.db")],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 1 and run.stdout == ""
    assert run.stderr.count("\n") == 1 and "Traceback" not in run.stderr, run.stderr
    assert not (tmp_path / "x.db").exists()
    script = ("from pogo_cli.errors import RuntimeFault\n"
              "from pogo_cli.experiments.launchers.dask import connect\n"
              "try:\n    connect('tls://127.0.0.1:%d', 1)\n"
              "except RuntimeFault as exc:\n    print(exc)\n" % port)
    direct = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert direct.returncode == 0 and direct.stderr == "", direct.stderr
    assert direct.stdout.startswith(f"launcher.address tls://127.0.0.1:{port}: cannot connect to the Dask "
                                    "scheduler (TypeError: TLS expects")


# -- PostgreSQL servers that cannot be reached ---------------------------------------------

@pytest.fixture(params=["password", "database", "refused", "host"])
def unreachable(request, pg_server):
    """(URL, the one line every command prints for it)."""
    where = f"127.0.0.1:{pg_server.port}"
    if request.param == "password":
        url = pg_server.password_url("postgres", password="wrong-password")
        shown = url.replace("wrong-password", "***")
        reason = 'password authentication failed for user "pogo_password" (check the user and password in the URL)'
    elif request.param == "database":
        url = shown = pg_server.url("no_such_database")
        reason = (f'database "no_such_database" does not exist on {where} '
                  "(create it first, e.g. createdb no_such_database)")
    elif request.param == "refused":
        port = _closed_port()
        url = f"postgresql+psycopg://pogo:secret@127.0.0.1:{port}/x"
        shown = f"postgresql+psycopg://pogo:***@127.0.0.1:{port}/x"
        reason = f"connection refused (is the server running on 127.0.0.1:{port}?)"
    else:
        url = "postgresql+psycopg://pogo:secret@nonexistent.invalid:5432/x"
        shown = "postgresql+psycopg://pogo:***@nonexistent.invalid:5432/x"
        reason = 'could not translate host name "nonexistent.invalid" to an address (is the host name right?)'
    return url, f"pogo: error: {shown}: cannot connect: {reason}\n"


def test_the_password_role_logs_in_with_its_password(pg_server, capsys):
    code, out, err = run_cli(capsys, "db", "current", "--db", pg_server.password_url("postgres"))
    assert (code, err) == (0, "") and out.startswith("none (no pogo schema")


@pytest.mark.parametrize("command", ["run", "sql", "report", "db current", "db copy SRC", "db copy DST"])
def test_a_server_that_cannot_be_reached_is_one_line_on_every_command(unreachable, command, capsys, tmp_path):
    url, line = unreachable
    local = tmp_path / "local.db"
    if command == "db copy DST":
        from pogo_cli.store import Store

        Store.open(str(local)).close()  # an empty pogo database to copy from
    args = {"run": ["run", *TINY, "--db", url],
            "sql": ["sql", "SELECT 1", "--db", url],
            "report": ["report", "--table", "learners", "--db", url],
            "db current": ["db", "current", "--db", url],
            "db copy SRC": ["db", "copy", url, str(local)],
            "db copy DST": ["db", "copy", str(local), url]}[command]
    code, out, err = run_cli(capsys, *args)
    assert (code, out, err) == (1, "", line)
    assert "secret" not in err and "wrong-password" not in err
    if command == "db copy SRC":
        assert not local.exists()


# -- learner settings Optuna refuses -------------------------------------------------

@pytest.mark.parametrize("overrides, message", [
    (("agent=tpe", "agent.multivariate=false", "agent.group=true"),
     "agent.group: needs agent.multivariate=true (Optuna's TPESampler groups the variables of one "
     "multivariate density)"),
    (("agent=cmaes", "agent.lr_adapt=true", "agent.use_separable_cma=true"),
     "agent.lr_adapt: cannot be combined with agent.use_separable_cma=true (Optuna's CmaEsSampler "
     "refuses it); set one of them to false"),
    (("agent=cmaes", "agent.lr_adapt=true", "agent.with_margin=true"),
     "agent.lr_adapt: cannot be combined with agent.with_margin=true (Optuna's CmaEsSampler refuses it); "
     "set one of them to false"),
    (("agent=cmaes", "agent.with_margin=true", "agent.use_separable_cma=true"),
     "agent.with_margin: cannot be combined with agent.use_separable_cma=true (Optuna's CmaEsSampler "
     "refuses it); set one of them to false"),
])
def test_learner_settings_optuna_refuses_exit_2_on_run_and_config_show(capsys, tmp_path, overrides, message):
    db = tmp_path / "x.db"
    args = ("episodes=3", "seeds.count=1", "n_jobs=1", "--quiet", *overrides)
    assert assert_usage_error(capsys, "run", *args, "--db", str(db)) == f"pogo: error: {message}\n"
    assert not db.exists()
    assert assert_usage_error(capsys, "config", "show", *overrides) == f"pogo: error: {message}\n"


def test_the_allowed_combinations_still_validate(capsys):
    for overrides in (("agent=tpe", "agent.group=true"), ("agent=cmaes", "agent.lr_adapt=true"),
                      ("agent=cmaes", "agent.use_separable_cma=true"), ("agent=cmaes", "agent.with_margin=true")):
        assert run_cli(capsys, "config", "show", *overrides)[0] == 0


def test_any_sampler_constructor_error_is_a_usage_error_before_the_database(capsys, tmp_path, monkeypatch):
    from pogo_cli.learners import samplers

    def refuse(settings, *args, **kwargs):
        raise ValueError("a setting\nthis Optuna refuses")

    monkeypatch.setattr(samplers, "make_sampler", refuse)
    db = tmp_path / "x.db"
    expected = "pogo: error: agent=tpe: Optuna refuses these settings (ValueError: a setting this Optuna refuses)\n"
    assert assert_usage_error(capsys, "run", "agent=tpe", "episodes=3", "seeds.count=1", "--quiet",
                              "--db", str(db)) == expected
    assert not db.exists()
    assert assert_usage_error(capsys, "config", "show", "agent=tpe") == expected
    # pogo's own grid has no Optuna sampler; TD3 is checked by the schema alone.
    assert run_cli(capsys, "config", "show", "agent=grid")[0] == 0
    assert run_cli(capsys, "config", "show", "agent=td3")[0] == 0


# -- Optuna says nothing on stderr --------------------------------------------------------

def test_optuna_warnings_do_not_reach_stderr_even_from_loky_workers(tmp_path):
    # CMA-ES with no startup trial samples its first design "independently", which Optuna logs
    # as a warning in each worker; two seeds on n_jobs=2 run in loky worker processes.
    run = subprocess.run([*POGO, "run", "agent=cmaes", "agent.n_startup_trials=0", "episodes=5",
                          "seeds.count=2", "n_jobs=2", "--quiet", "--db", str(tmp_path / "q.db")],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stderr == ""
    assert run.stdout.splitlines()[1].startswith("narrow-height-cmaes      2")
