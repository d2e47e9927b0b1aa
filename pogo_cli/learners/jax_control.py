"""PPO on the control task in JAX (agent=ppo agent.backend=jax): many seeds in one process.

The seeds of one call are vmapped together (pogo_cli.learners.jax_ppo over
pogo_cli.tasks.control.jax_env), one jitted update for all of them at a time. Each seed
stops as SB3's PPO does: at its budget's last finished episode (``episodes``), with the
policy that collected that rollout (the rollout's partial update is never made); seeds that
are done keep computing in the batch until the last one is, and what they compute then is
thrown away. Every finished episode is recorded in the order the envs finished it.

The env steps agent.physics: the numba core itself through XLA's FFI (``numba``, the default,
CPU only: the numba env's transitions bit for bit) or its XLA mirror (``jax``, any device).

What is judged is the numba core's simulation: the final policy runs deterministically from
the evaluation start in the JAX env, its commands are replayed by ``ControlTask.rollout``,
and that rollout is the seed's recommendation. On the mirror, the JAX figures of the same
rollout are stored beside it (kind ``backend_outcome``); where they disagree by more than the agreement of
the two physics (1e-9, tests/test_jax_physics.py), a RuntimeWarning names the seed, the outcome
and both figures, and the seed is still stored: what it is judged by is the numba figure, and a
batch of seeds (an hour's training at 750,000 steps) is not thrown away for a mirror's last
digits. tests/assets/jax_disagreement_commands.csv holds the one sequence seen so far to do so.

JAX is imported only when a seed trains, in the worker (its import and first compile cost
seconds); the worker never touches the database.
"""

from __future__ import annotations

import contextlib
import time
import warnings

import numpy as np

from pogo_cli.learners.control_log import ControlEpisodeLog, seed_result
from pogo_cli.physics.outcomes import NAMES
from pogo_cli.resources import cache_dir

#: How far the JAX and numba figures of the evaluation rollout may differ: max height and energy
#: absolute (m, J), the others relative (tests/test_jax_physics.py shows far less).
AGREEMENT = 1e-9


def train_seed(spec, seed: int):
    """One seed (a batch of one): see :func:`train_seeds`."""
    return train_seeds(spec, [seed])[0]


def train_seeds(spec, seeds) -> list:
    """Train PPO for ``spec.episodes`` episodes on each of ``seeds``, vmapped in this process;
    SeedResults in the order of ``seeds``."""
    # JAX (with its compiler) only when seeds train, in the worker: the parent never loads it.
    import jax

    with on_physics_device(jax, spec.agent.physics):
        return _train_seeds(jax, spec, seeds)


def on_physics_device(jax, physics: str):
    """A context that runs JAX where agent.physics ``physics`` can step: on the CPU for the numba
    core (its FFI handlers are the CPU's), on JAX's default device (a GPU where present) for its mirror."""
    if physics == "numba":
        return jax.default_device(jax.devices("cpu")[0])
    return contextlib.nullcontext()


def _train_seeds(jax, spec, seeds) -> list:
    # The JAX modules import jax at their import: in the worker only, as above.
    from pogo_cli.learners import jax_ppo
    from pogo_cli.tasks.control.jax_env import ControlJaxEnv

    _use_compilation_cache(jax)
    t0 = time.perf_counter()
    task = spec.task
    wanted = [int(s) for s in seeds]
    # XLA compiles a batch of one lane otherwise than a wider one (it drops the size-1 axis), and
    # the lane's bits then differ; every width from two on gives each lane the same bits
    # (tests/test_jax_ppo.py). A seed alone gets a twin lane, so it trains as in any batch and
    # resumes to the same result.
    seeds = wanted * 2 if len(wanted) == 1 else wanted
    design_obs = np.zeros(2, np.float32) if task.settings.observe_design else None
    env = ControlJaxEnv(task, training=True, design_obs=design_obs, physics=spec.agent.physics)
    hyper = jax_ppo.PPOHyper.from_config(spec.agent, task.settings.n_envs)
    init, update, network = jax_ppo.make(env, hyper)
    runner = init_seeds(init, seeds)
    step = jax.jit(jax.vmap(update))
    logs = [ControlEpisodeLog(spec.episodes) for _ in seeds]
    final = [None] * len(seeds)
    while not all(log.full for log in logs):
        before = runner.params
        runner, (done, episode) = step(runner)
        done = np.asarray(done)  # (seeds, n_steps, n_envs)
        outcomes = np.asarray(episode.outcomes)
        returns = np.asarray(episode.episode_return)
        lengths = np.asarray(episode.steps)
        for s, log in enumerate(logs):
            if log.full:
                continue
            # Step by step, env by env: the order a VecEnv's infos report finished episodes in.
            for t, e in np.argwhere(done[s]):
                log.add({"outcomes": dict(zip(NAMES, outcomes[s, t, e].tolist())),
                         "episode_return": float(returns[s, t, e]), "episode_steps": int(lengths[s, t, e])})
                if log.full:
                    final[s] = jax.tree_util.tree_map(lambda x, s=s: x[s], before)
                    break
    evaluate = jax.jit(_evaluation(task, network, spec.agent.physics))
    results = []
    for seed, log, params in zip(seeds, logs, final):
        commands, n_steps, jax_outcomes, jax_return = (np.asarray(x) for x in evaluate(params))
        rollout = task.rollout(commands[:int(n_steps)])
        if env.physics_name == "numba":
            # The env stepped the core itself: its figures are the rollout's, with nothing to compare.
            results.append(seed_result(seed, task, log, rollout, time.perf_counter() - t0))
            continue
        mirror = dict(zip(NAMES, jax_outcomes.tolist()))
        for disagreement in disagreements(rollout, mirror, float(jax_return)):
            warnings.warn(f"seed {seed}: {disagreement} (the numba figure is the one stored and judged; "
                          "please report it)", RuntimeWarning, stacklevel=1)
        results.append(seed_result(seed, task, log, rollout, time.perf_counter() - t0, backend_outcomes=mirror))
    return results[:len(wanted)]


def init_seeds(init, seeds):
    """The Runners of ``seeds``, stacked along a leading seed axis, as ``jax.jit(jax.vmap(init))``
    gives them (bit for bit, checked on all 88 leaves of three seeds), one seed at a time.

    Not vmapped because that deadlocks XLA's CPU runtime: the networks' orthogonal initialisation
    takes a QR factorisation per layer; vmapped, each is a batched LAPACK call that splits its batch
    over the intra-op thread pool and blocks its pool thread until the parts are done. With two
    such calls running at once on a two-thread pool (this machine's), both threads wait for work
    that only they could do, and the run hangs for ever (gdb: both ``tf_XLAEigen`` threads in
    ``jax::ParallelBatchMap``). A QR of one matrix runs on its own thread."""
    # JAX only in the worker, as train_seeds.
    import jax
    import jax.numpy as jnp

    one = jax.jit(init)
    runners = [one(jax.random.PRNGKey(seed)) for seed in seeds]
    return jax.tree_util.tree_map(lambda *leaves: jnp.stack(leaves), *runners)


def _use_compilation_cache(jax) -> None:
    """Keep XLA's compiled programs in pogo's cache folder (resources.cache_dir()/jax): the env
    and the update take tens of seconds to compile, and a later process of the same shapes then
    loads them instead. POGO_CACHE_DIR= (empty) turns it off, as for every cache of pogo."""
    folder = cache_dir()
    if folder is None or jax.config.jax_compilation_cache_dir:
        return
    jax.config.update("jax_compilation_cache_dir", str(folder / "jax"))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


def _evaluation(task, network, physics: str):
    """params -> (commands m/s^2 (steps,), the episode's length, its outcomes and return on the env's
    ``physics``): the policy's mean action from the evaluation start, as SB3's
    predict(deterministic=True)."""
    # JAX only in the worker, as train_seeds.
    import jax
    import jax.numpy as jnp

    # The JAX modules import jax at their import: in the worker only, as above.
    from pogo_cli.learners.jax_ppo import deterministic_actions
    from pogo_cli.tasks.control.jax_env import ControlJaxEnv

    design_obs = np.zeros(2, np.float32) if task.settings.observe_design else None
    env = ControlJaxEnv(task, training=False, design_obs=design_obs, physics=physics)
    physics = env.physics

    def run(params):
        state = physics.reset(env.params, task.settings.actuator_start, env.steps)

        def period(state, _):
            action = deterministic_actions(network, params, env.observation(state))
            command = jnp.clip(action[0].astype(jnp.float64), -1.0, 1.0) * task.accel_max
            was_done = state.done
            state, _, _ = physics.step(state, env.params, command)
            return state, (command, ~was_done)

        state, (commands, live) = jax.lax.scan(period, state, None, length=env.steps)
        return commands, live.sum(), physics.outcomes(state, env.params), state.episode_return

    return run


def disagreements(rollout, mirror: dict[str, float], mirror_return: float) -> list[str]:
    """Where the JAX figures of a rollout (``mirror``, physics.outcomes.NAMES' units; its return in
    the reward's) differ from the numba core's ``rollout`` by more than :data:`AGREEMENT` (max height
    m and energy J absolute, the others relative): one phrase each, naming both figures."""
    found = []
    for name, value in rollout.outcomes.items():
        scale = 1.0 if name in ("max_height", "energy") else max(1.0, abs(value))
        if not abs(mirror[name] - value) <= AGREEMENT * scale:
            found.append(f"the JAX physics gives {name} {mirror[name]!r} where the numba core gives {value!r}")
    if not abs(mirror_return - rollout.episode_return) <= AGREEMENT * max(1.0, abs(rollout.episode_return)):
        found.append(f"the JAX return {mirror_return!r} is not the numba core's {rollout.episode_return!r}")
    return found
