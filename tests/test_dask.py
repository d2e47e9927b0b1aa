"""launcher=dask on a real Dask LocalCluster of 2 worker processes: same rows as a local run,
a seed that kills its workers is reported while the others land, a seed arriving twice is stored once."""

import os
import sqlite3

import pytest

from clihelp import assert_usage_error, run_cli

distributed = pytest.importorskip("distributed")  # a pinned dependency: present wherever pogo is

KILLER_SEED = 163  # the third trial seed


@pytest.fixture(scope="module")
def cluster():
    import dask

    # A task is given up after its third worker dies (Dask's default is four). One task per
    # worker thread at a time (worker-saturation 1.0): a dying worker then holds only the
    # seed that killed it, and no innocent seed queued behind it is counted as a suspect.
    with dask.config.set({"distributed.scheduler.allowed-failures": 2,
                          "distributed.scheduler.worker-saturation": 1.0}):
        with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                      dashboard_address=None, silence_logs=50) as local:
            yield local


def _rows(db, name):
    with sqlite3.connect(db) as conn:
        return conn.execute(
            "SELECT r.seed, e.episode, e.spring_k, e.zeta, e.height, e.reward, e.sum_x, e.sum_xdot, "
            "e.sum_xa, e.sum_xadot FROM episodes e JOIN runs r ON r.id = e.run_id JOIN experiments x "
            "ON x.id = r.experiment_id WHERE x.name = ? ORDER BY r.seed, e.episode", (name,)).fetchall()


@pytest.mark.parametrize("agent", ["td3", "cmaes", "ppo", pytest.param("ppo-jax", marks=pytest.mark.slow)])
def test_dask_gives_the_rows_of_a_local_run(cluster, capsys, tmp_path, agent):
    # ppo-jax: PPO on JAX, whose three seeds train as one vmapped batch in one Dask task.
    backend = ["agent.backend=jax"] if agent == "ppo-jax" else []
    agent = agent.removesuffix("-jax")
    args = [f"agent={agent}", *backend, "seeds.count=3", "episodes=12", "--quiet"]
    if agent == "td3":
        args.append("agent.learning_starts=6")
    if agent == "ppo":  # a controller (task=control): 12 episodes of 100 steps
        args += ["task=control", "agent.n_steps=200", "agent.batch_size=50", "agent.n_epochs=2"]
    local, remote = str(tmp_path / "local.db"), str(tmp_path / "dask.db")
    assert run_cli(capsys, "run", *args, "n_jobs=2", "--db", local)[0] == 0
    code, out, err = run_cli(capsys, "run", *args, "launcher=dask",
                             f"launcher.address={cluster.scheduler_address}", "--db", remote)
    assert code == 0, err
    name = "control-pogo-max_height-ppo" if agent == "ppo" else f"narrow-height-{agent}"
    rows = _rows(remote, name)
    assert len(rows) == 3 * 12 and rows == _rows(local, name)
    if agent == "ppo":  # and the same evaluation rollouts
        query = "SELECT seed, kind, name, idx, value FROM v_rollout_values ORDER BY seed, kind, name, idx"
        with sqlite3.connect(remote) as a, sqlite3.connect(local) as b:
            assert a.execute(query).fetchall() == b.execute(query).fetchall()
    # The launcher is not part of the identity: the local command resumes the Dask run.
    code, out, _ = run_cli(capsys, "run", *args, "--db", remote)
    assert code == 0 and _rows(remote, name) == rows


@pytest.mark.parametrize("method", ["nested", pytest.param("distribution", marks=pytest.mark.slow)])
def test_a_jax_codesign_batch_on_dask_gives_the_rows_of_a_local_run(cluster, capsys, tmp_path, method):
    """A co-design method on the JAX path: its two seeds train as one vmapped batch in one Dask task."""
    args = ["task=control", f"codesign={method}", "agent.backend=jax", "codesign.steps=1200", "agent.n_steps=200",
            "agent.batch_size=50", "agent.n_epochs=2", "agent.net_arch=[16,16]", "seeds.count=2", "--quiet",
            *(["codesign.inner_steps=300"] if method == "nested" else ["codesign.update_episodes=3"])]
    local, remote = str(tmp_path / "local.db"), str(tmp_path / "dask.db")
    assert run_cli(capsys, "run", *args, "--db", local)[0] == 0
    code, _, err = run_cli(capsys, "run", *args, "launcher=dask", f"launcher.address={cluster.scheduler_address}",
                           "--db", remote)
    assert code == 0, err
    name = f"codesign-{method}-narrow-pogo-ppo"
    rows = _rows(remote, name)
    assert len(rows) == 2 * 12 and rows == _rows(local, name)
    query = "SELECT seed, kind, name, idx, value FROM v_rollout_values ORDER BY seed, kind, name, idx"
    with sqlite3.connect(remote) as a, sqlite3.connect(local) as b:
        assert a.execute(query).fetchall() == b.execute(query).fetchall()


def kill_one_seed(spec, seed):
    """A task that kills its worker process for one seed, and trains the others."""
    if seed == KILLER_SEED:
        os._exit(17)
    from pogo_cli.experiments.launchers.dask import train_on_worker

    return train_on_worker(spec, seed)


def test_a_seed_that_kills_its_workers_is_reported_and_the_others_land(cluster, tmp_path):
    from functools import partial

    from pogo_cli.errors import RuntimeFault
    from pogo_cli.experiments.launchers.dask import run_seeds
    from pogo_cli.experiments.orchestrate import run_experiment
    from pogo_cli.experiments.spec import build_run_spec
    from pogo_cli.store import Store

    spec = build_run_spec(["agent=random", "seeds.count=4", "episodes=10", "launcher=dask",
                           f"launcher.address={cluster.scheduler_address}"])
    assert KILLER_SEED in spec.seeds
    store = Store.open(str(tmp_path / "k.db"))
    try:
        with pytest.raises(RuntimeFault) as failed:
            run_experiment(spec, store, progress=False, runner=partial(run_seeds, task=kill_one_seed))
        assert store.seed_counts(spec) == (3, 4)
    finally:
        store.close()
    message = str(failed.value)
    assert message.startswith(f"narrow-height-random: 1 seed(s) failed ({KILLER_SEED}; seed {KILLER_SEED}: "
                              "KilledWorker: its task killed the workers that ran it")
    assert message.endswith("3 of 4 seeds are stored; rerun the same command to retry the failed ones")


def test_a_seed_that_arrives_twice_is_stored_once(tmp_path):
    from pogo_cli.experiments.launchers import train_seed
    from pogo_cli.experiments.orchestrate import run_experiment
    from pogo_cli.experiments.spec import build_run_spec
    from pogo_cli.store import Store

    spec = build_run_spec(["agent=random", "seeds.count=2", "episodes=10"])
    results = [train_seed(spec, s) for s in spec.seeds]
    # A worker lost after finishing a seed: the seed is computed again and delivered twice.
    twice = lambda spec, seeds: iter([results[0], results[0], results[1]])  # noqa: E731
    store = Store.open(str(tmp_path / "t.db"))
    try:
        outcome = run_experiment(spec, store, progress=False, runner=twice)
    finally:
        store.close()
    assert (outcome.stored, outcome.trained) == (2, 3)
    with sqlite3.connect(tmp_path / "t.db") as conn:
        assert conn.execute("SELECT count(*) FROM runs").fetchone() == (2,)
        assert conn.execute("SELECT count(*) FROM episodes").fetchone() == (20,)


@pytest.mark.parametrize("args,contains", [
    (("launcher=dask",), "launcher.address: required with launcher=dask"),
    (("launcher=dask", "launcher.address=localhost:8786"), "launcher.address: "),
    (("launcher=dask", "launcher.address=tcp://h:1", "launcher.connect_timeout_s=0"), "launcher.connect_timeout_s"),
    (("launcher=slurm",), "launcher=slurm: unknown launcher (valid: dask, local)"),
])
def test_bad_launcher_settings_exit_2(capsys, args, contains):
    assert_usage_error(capsys, "run", *args, contains=contains)


def test_an_unreachable_scheduler_is_a_runtime_fault(capsys, tmp_path):
    code, out, err = run_cli(capsys, "run", "agent=random", "seeds.count=1", "episodes=5", "--quiet",
                             "launcher=dask", "launcher.address=tcp://127.0.0.1:9",
                             "launcher.connect_timeout_s=1", "--db", str(tmp_path / "u.db"))
    assert (code, out) == (1, "")
    assert err.startswith("pogo: error: launcher.address tcp://127.0.0.1:9: no Dask scheduler answered "
                          "within 1 s") and err.count("\n") == 1
