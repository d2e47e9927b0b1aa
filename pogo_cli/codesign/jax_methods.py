"""The co-design methods on the JAX path (agent=ppo agent.backend=jax): the PPO controllers of a
batch of seeds trained as lanes of one vmapped update (pogo_cli.learners.jax_ppo over
pogo_cli.tasks.control.jax_env), each lane its own design's rollout parameters, networks,
optimiser state, envs and key. Registered in pogo_cli.codesign.CODESIGN_METHODS (``jax``).

- ``nested``: every seed's CMA-ES generation trains its candidates side by side (each a fresh
  controller on its own design, so training them together changes nothing but the time); the
  seeds run their generations in lockstep.
- ``alternating``: the seeds' controllers train chunk by chunk side by side; between chunks each
  seed's design learner spends its rollouts of its frozen controller on the host.

Each is the SB3 path's method (pogo_cli.codesign.methods), step for step. What stays on the
host, in the SB3 path's order: each seed's random stream, its design learner (the ``cmaes``
package's asks and tells, or codesign.designer's search) and its
:class:`~pogo_cli.codesign.budget.StepLedger`, fed lane by lane: the training episodes the lane
finished (in the order a VecEnv reports them), the ones a chunk's end cut (their outcomes so
far), then the design rollouts. A controller stops as SB3's PPO does under the ledger: at its
chunk's last step, with the policy of its last rollout finished before it (a rollout the limit
ends or cuts is never learned from), its envs where the limit left them.

What is judged is the numba core, closed loop: every design-evaluation rollout and the final
measurement run the policy's deterministic action on the numba ``ControlEnv``, as the SB3 path
does; only the training episodes are the JAX physics' (which agrees with the numba core to
1e-9, tests/test_jax_physics.py).
"""

from __future__ import annotations

import math
import time
from datetime import datetime, timezone
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from pogo_cli.codesign.budget import StepLedger, rollout
from pogo_cli.codesign.methods import choose_design, codesign_seed_result, control_env, final_measurement
from pogo_cli.learners import jax_ppo
from pogo_cli.learners.jax_control import _use_compilation_cache
from pogo_cli.physics.outcomes import NAMES
from pogo_cli.tasks.control.jax_env import ControlJaxEnv


class _Lanes:
    """The jitted functions of one problem: a Runner per (key, rollout parameters), a vmapped
    update of many Runners each on its own parameters, a fresh episode for every env of a Runner,
    and the policy's deterministic action."""

    def __init__(self, problem, hyper: jax_ppo.PPOHyper, physics: str):
        centre = problem.task(problem.design(np.zeros(problem.dim)))
        self.template = ControlJaxEnv(centre, training=True, physics=physics)
        self.hyper = hyper
        _, _, self.network = jax_ppo.make(self.template, hyper)

        def lane_init(key, params):
            return jax_ppo.make(self.template.with_params(params), hyper)[0](key)

        def lane_update(runner, params, snapshot_at):
            return jax_ppo.make(self.template.with_params(params), hyper)[1].until(runner, snapshot_at)

        def restart(runner, params):
            env = self.template.with_params(params)
            key, k_env = jax.random.split(runner.key)
            env_state, obs = jax.vmap(env.reset)(jax.random.split(k_env, hyper.n_envs))
            return runner._replace(env_state=env_state, obs=obs, key=key)

        # Initialised one lane at a time, never vmapped: jax_control.init_seeds says why.
        self._init = jax.jit(lane_init)
        self.update = jax.jit(jax.vmap(lane_update))
        self.restart = jax.jit(jax.vmap(restart))
        self._act = jax.jit(lambda params, obs: jax_ppo.deterministic_actions(self.network, params, obs))

    def runners(self, seeds, params: np.ndarray):
        """Fresh Runners, one per controller seed (a PRNGKey's seed), each on its row of ``params``
        (the rollout parameters of its design), stacked along a leading lane axis."""
        return _stack([self._init(jax.random.PRNGKey(seed), jnp.asarray(p)) for seed, p in zip(seeds, params)])

    def predictor(self, params):
        """observation -> action (1,) in [-1, 1]: SB3's ``predict(deterministic=True)`` of a lane."""
        return lambda observation: np.asarray(self._act(params, jnp.asarray(observation, jnp.float32)))


def _stack(trees):
    return jax.tree_util.tree_map(lambda *leaves: jnp.stack(leaves), *trees)


def _select(lanes, new, old):
    """``new``'s lanes where ``lanes`` (a bool per lane) holds, else ``old``'s (stacked pytrees)."""
    return jax.tree_util.tree_map(lambda a, b: jnp.where(lanes.reshape(-1, *[1] * (a.ndim - 1)), a, b), new, old)


def _lane(tree, i: int):
    return jax.tree_util.tree_map(lambda x: x[i], tree)


def _train(lanes: _Lanes, runner, params: jax.Array, limits):
    """Run every lane's PPO to its limit (env steps; ``limits`` one per lane), in whole rollouts
    to the largest: (the Runners after 0, 1, ... updates, the envs' (state, observation) at each
    lane's limit, the steps' stream (done, outcomes, returns, lengths), each (lanes, rollouts *
    n_steps, n_envs)). What a lane keeps of it is :func:`_learned`'s."""
    hyper = lanes.hyper
    limits = np.asarray(limits, dtype=np.int64)
    rollouts = math.ceil(int(limits.max()) / hyper.rollout_size)
    at_limit = None
    runners, stream = [runner], []
    for k in range(rollouts):
        # The vector step (of n_envs env steps) of this rollout that ends each lane's budget.
        step = jnp.asarray(limits // hyper.n_envs - k * hyper.n_steps, jnp.int32)
        runner, (done, episode), snapshot = lanes.update(runner, params, step)
        inside = jnp.asarray((limits > k * hyper.rollout_size) & (limits <= (k + 1) * hyper.rollout_size))
        at_limit = snapshot if at_limit is None else _select(inside, snapshot, at_limit)
        runners.append(runner)
        stream.append((np.asarray(done), np.asarray(episode.outcomes), np.asarray(episode.episode_return),
                       np.asarray(episode.steps)))
    joined = tuple(np.concatenate([part[i] for part in stream], axis=1) for i in range(4))
    return runners, at_limit, joined


def _learned(runners, at_limit, lane: int, steps: int, rollout_size: int):
    """Lane ``lane``'s Runner at its limit of ``steps`` env steps, as SB3's PPO under the ledger
    leaves it: rollout k is learned from only if its last step comes before the limit (the
    ledger's callback stops collection at the limit's step, before the rollout is complete), so
    ceil(steps / rollout_size) - 1 updates are made; the envs are where the limit left them."""
    updates = max(math.ceil(steps / rollout_size) - 1, 0)
    learned = _lane(runners[updates], lane)
    env_state, obs = _lane(at_limit, lane)
    return learned._replace(env_state=env_state, obs=obs, key=_lane(runners[-1], lane).key)


def _feed(ledger: StepLedger, design, stream, lane: int, steps: int, n_envs: int, *, flush: bool = True,
          design_of=None) -> None:
    """Spend and record lane ``lane``'s first ``steps`` env steps of ``stream`` as BudgetedEnv
    (one env) or BudgetedVecEnv (several) would have: the finished episodes in the order the
    envs report them, then (``flush``) every episode in flight, cut by the limit, with its
    outcomes so far. Each is recorded with ``design``, or ``design_of(t, e, cut)`` (the design of
    env e's episode at vector step t, which also sets the method's current estimate on the
    ledger; ``cut``: the episode is one the limit cut)."""
    done, outcomes, returns, lengths = (part[lane] for part in stream[:4])
    periods = steps // n_envs
    spent = ledger.spent
    for t, e in np.argwhere(done[:periods]).tolist():
        ledger.spend(spent + (t + 1) * n_envs - ledger.spent)
        ledger.record(design if design_of is None else design_of(t, e, False),
                      _info(outcomes[t, e], returns[t, e], lengths[t, e]), "train")
    ledger.spend(spent + periods * n_envs - ledger.spent)
    last = periods - 1
    for e in range(n_envs if flush and last >= 0 else 0):
        if not done[last, e] and lengths[last, e] > 0:
            ledger.record(design if design_of is None else design_of(last, e, True),
                          _info(outcomes[last, e], returns[last, e], lengths[last, e]), "train")


def _info(outcomes, episode_return, steps) -> dict:
    return {"outcomes": dict(zip(NAMES, outcomes.tolist())), "episode_return": float(episode_return),
            "episode_steps": int(steps)}


class _NestedSeed:
    """One seed's host side: its random stream, CMA-ES, ledger and best candidate so far."""

    def __init__(self, problem, seed: int, popsize: int, sigma0: float):
        # cmaes (1.4 s: it imports scipy.stats) only for the nested method, as methods.train_nested.
        from cmaes import CMA

        self.seed = seed
        self.started = datetime.now(timezone.utc)
        self.rng = np.random.default_rng(seed)
        self.optimizer = CMA(mean=np.zeros(problem.dim), sigma=float(sigma0),
                             bounds=np.tile([-1.0, 1.0], (problem.dim, 1)), population_size=popsize,
                             seed=int(self.rng.integers(2**31 - 1)))
        self.ledger = StepLedger(problem.budget, problem.dim)
        self.finished = False
        self.best = {"value": -math.inf, "design": problem.design(np.zeros(problem.dim)), "runner": None,
                     "params": None}
        self.ledger.current = lambda: self.best["design"]


def train_nested(spec, seeds) -> list:
    """Train codesign=nested with JAX PPO controllers for each of ``seeds``, every generation's
    candidates of every seed vmapped together; SeedResults in the order of ``seeds``."""
    _use_compilation_cache(jax)
    t0 = time.perf_counter()
    problem = spec.task
    s = problem.settings
    popsize = s.popsize or 4 + int(3 * math.log(problem.dim))
    n_envs = problem.base.settings.n_envs
    hyper = jax_ppo.PPOHyper.from_config(spec.agent, n_envs)
    rollout_size = hyper.rollout_size
    lanes = _Lanes(problem, hyper, spec.agent.physics)
    batch = [_NestedSeed(problem, int(seed), popsize, s.sigma0) for seed in seeds]
    per_candidate = s.inner_steps + problem.episode_steps
    # Every generation is padded to one width (copies of its first lane, thrown away), so the
    # update compiles once; a batch of one lane would compile otherwise (jax_control.train_seeds).
    width = max(len(batch) * popsize, 2)
    while True:
        # Each seed asks as many candidates as its budget holds, up to a generation, as
        # methods.train_nested does before each candidate (an evaluation never spends more than
        # an episode, so what fits at the generation's start still fits when its turn comes).
        plan = []
        for one in batch:
            count = 0
            while not one.finished and count < popsize and \
                    one.ledger.remaining - count * per_candidate >= per_candidate:
                count += 1
            if count:
                plan.append((one, count))
            else:
                one.finished = True
        if not plan:
            break
        lanes_of, units, designs, params, controller_seeds = [], [], [], [], []
        for one, count in plan:
            for _ in range(count):
                unit = one.optimizer.ask()
                design = problem.design(unit)
                lanes_of.append(one)
                units.append(unit)
                designs.append(design)
                params.append(np.asarray(problem.task(design).rollout_params))
                controller_seeds.append(int(one.rng.integers(2**31 - 1)))
        padded = params + [params[0]] * (width - len(params))
        seeds_padded = controller_seeds + [controller_seeds[0]] * (width - len(controller_seeds))
        stacked = jnp.asarray(np.stack(padded))
        runners, at_limit, stream = _train(lanes, lanes.runners(seeds_padded, padded), stacked,
                                           [s.inner_steps] * width)
        told = {id(one): [] for one, _ in plan}
        for lane, one in enumerate(lanes_of):
            design = designs[lane]
            _feed(one.ledger, design, stream, lane, s.inner_steps, n_envs)
            trained = _learned(runners, at_limit, lane, s.inner_steps, rollout_size)
            info = rollout(lanes.predictor(trained.params), _eval_env(problem, design), one.ledger, design)
            if info["episode_return"] > one.best["value"]:
                one.best.update(value=info["episode_return"], design=design, runner=trained, params=params[lane])
            told[id(one)].append((units[lane], -float(info["episode_return"])))  # cmaes minimises
        for one, count in plan:
            if count < popsize:
                one.finished = True  # the budget ends inside a generation: CMA-ES learns no more
            else:
                one.optimizer.tell(told[id(one)])
    for one in batch:
        if one.best["runner"] is None:
            raise RuntimeError("nested: the budget holds no candidate")
    _train_best_further(lanes, batch, problem, n_envs, rollout_size)
    results = []
    for one in batch:
        design, replay = final_measurement(spec, one.best["design"], lanes.predictor(one.best["runner"].params))
        wall_s = time.perf_counter() - t0
        results.append(codesign_seed_result(spec, one.seed, one.ledger, design, replay, one.started, wall_s))
    return results


def _train_best_further(lanes: _Lanes, batch, problem, n_envs: int, rollout_size: int) -> None:
    """The steps too few for another candidate train each seed's best controller further, from a
    fresh episode on its design (methods.train_nested: _switch_design, then learn), all seeds'
    in one vmapped call."""
    more = [one for one in batch if one.ledger.remaining > 0]
    if not more:
        return
    width = max(len(more), 2)
    padded = more + [more[0]] * (width - len(more))
    params = jnp.asarray(np.stack([one.best["params"] for one in padded]))
    runner = lanes.restart(_stack([one.best["runner"] for one in padded]), params)
    limits = [one.ledger.remaining for one in padded]
    runners, at_limit, stream = _train(lanes, runner, params, limits)
    for lane, one in enumerate(more):
        steps = limits[lane]
        _feed(one.ledger, one.best["design"], stream, lane, steps, n_envs)
        one.best["runner"] = _learned(runners, at_limit, lane, steps, rollout_size)


def _eval_env(problem, design):
    # The numba ControlEnv the SB3 path evaluates on, from the evaluation start.
    return control_env(problem, design, training=False)


# -- alternating ---------------------------------------------------------------------------

class _AlternatingSeed:
    """One seed's host side: its random stream (a designer seed per design update), its ledger,
    its current design and what its controller does next (``train``: a chunk of ``design_every``;
    ``last``: the steps too few for a design update, on from where the chunk left the envs)."""

    def __init__(self, problem, seed: int, apart):
        self.seed = seed
        self.started = datetime.now(timezone.utc)
        self.rng = np.random.default_rng(seed)
        self.ledger = StepLedger(problem.budget, problem.dim, apart)
        self.design = problem.design(np.zeros(problem.dim))
        self.ledger.current = lambda: self.design
        self.next = "train"


def train_alternating(spec, seeds) -> list:
    """Train codesign=alternating with a JAX PPO controller for each of ``seeds`` (the seeds'
    controllers vmapped together, chunk by chunk); SeedResults in the order of ``seeds``.

    methods.train_alternating's loop per seed: the controller trains ``design_every`` env steps
    on the current design, then (while a design update and training after it fit the budget) a
    fresh design learner spends ``designer_evaluations`` rollouts of the frozen controller (the
    numba core, closed loop) and its best design becomes the current one, the envs starting
    fresh episodes on it; the steps too few for another update train on from where they were."""
    _use_compilation_cache(jax)
    t0 = time.perf_counter()
    problem = spec.task
    s = problem.settings
    n_envs = problem.base.settings.n_envs
    hyper = jax_ppo.PPOHyper.from_config(spec.agent, n_envs)
    lanes = _Lanes(problem, hyper, spec.agent.physics)
    apart = ("evaluation",) if s.designer_budget == "apart" else ()
    update_cost = s.update_cost * problem.episode_steps  # 0 when the designer's rollouts are apart
    batch = [_AlternatingSeed(problem, int(seed), apart) for seed in seeds]
    # A batch of one lane would compile otherwise (jax_control.train_seeds): a twin, thrown away.
    padded = batch + [batch[0]] * (max(len(batch), 2) - len(batch))
    params = np.stack([np.asarray(problem.task(one.design).rollout_params) for one in padded])
    runner = lanes.runners([one.seed for one in padded], params)
    while any(one.next != "done" for one in batch):
        limits = [0 if one.next == "done" else
                  min(s.design_every, one.ledger.remaining) if one.next == "train" else one.ledger.remaining
                  for one in padded]
        runners, at_limit, stream = _train(lanes, runner, jnp.asarray(params), limits)
        kept, fresh = [], np.zeros(len(padded), dtype=bool)
        for lane, one in enumerate(padded):
            if lane >= len(batch) or limits[lane] == 0:
                kept.append(_lane(runners[0], lane))
                continue
            last = one.next == "last" or one.ledger.remaining - limits[lane] <= update_cost
            continues = one.next == "train" and last and one.ledger.remaining - limits[lane] > 0
            _feed(one.ledger, one.design, stream, lane, limits[lane], n_envs, flush=not continues)
            trained = _learned(runners, at_limit, lane, limits[lane], rollout_size=hyper.rollout_size)
            kept.append(trained)
            if continues:
                one.next = "last"
            elif last:
                one.next, one.controller = "done", trained
            else:
                one.design = choose_design(problem, s.designer, lanes.predictor(trained.params), one.ledger,
                                           one.design, s.designer_evaluations, int(one.rng.integers(2**31 - 1)))
                params[lane] = problem.task(one.design).rollout_params
                fresh[lane] = True
        runner = _stack(kept)
        if fresh.any():  # fresh episodes on the new designs (methods._switch_design)
            restarted = lanes.restart(runner, jnp.asarray(params))
            runner = _select(jnp.asarray(fresh), restarted, runner)
    results = []
    for one in batch:
        design, replay = final_measurement(spec, one.design, lanes.predictor(one.controller.params))
        wall_s = time.perf_counter() - t0
        results.append(codesign_seed_result(spec, one.seed, one.ledger, design, replay, one.started, wall_s))
    return results


# -- distribution ----------------------------------------------------------------------------

def distribution_step(mean, log_std, samples, returns, learning_rate: float, min_std: float):
    """pogo_cli.codesign.methods.distribution_step in JAX (the same operations; jittable): one
    natural-gradient step of the Gaussian over the normalised design from ``samples`` (n, d) and
    their ``returns`` (n,); equal returns leave it where it is."""
    spread = returns.std()
    advantage = (returns - returns.mean()) / jnp.where(spread > 0.0, spread, 1.0)
    std = jnp.exp(log_std)
    eps = (samples - mean) / std
    new_mean = mean + learning_rate * std * (advantage[:, None] * eps).mean(axis=0)
    new_log_std = log_std + learning_rate * (advantage[:, None] * (eps ** 2 - 1.0)).mean(axis=0) / 2.0
    # Equal returns carry no direction; tested as equality, since the two libraries' std of equal
    # values can differ in rounding (numpy's 0, XLA's 1e-17).
    moved = (spread > 0.0) & jnp.any(returns != returns[0])
    return (jnp.where(moved, jnp.clip(new_mean, -1.0, 1.0), mean),
            jnp.where(moved, jnp.maximum(new_log_std, math.log(min_std)), log_std))


class DistributionState(NamedTuple):
    """A seed's envs and its design distribution: each env's physics state, rollout parameters
    and drawn point (normalised, unclipped: the distribution's sample); the Gaussian's mean and
    log-std (d,); the finished episodes not yet learned from (their points and returns)."""

    physics: Any
    params: jax.Array
    z: jax.Array
    mean: jax.Array
    log_std: jax.Array
    batch_z: jax.Array
    batch_return: jax.Array
    count: jax.Array


class DistributionEpisode(NamedTuple):
    """An env's step record (:class:`~pogo_cli.tasks.control.jax_env.Episode`'s fields), with the
    point its episode was drawn at and the distribution's mean when the episode was recorded."""

    outcomes: jax.Array
    episode_return: jax.Array
    steps: jax.Array
    z: jax.Array
    current: jax.Array


class DistributionVecEnv:
    """codesign=distribution's ``num_envs`` training envs as one vector env (jax_ppo's protocol):
    each episode's design is drawn from the seed's Gaussian, N(mean, exp(log_std)^2), and every
    ``update_episodes`` finished episodes (in the order the envs finish them) move it by
    :func:`distribution_step`, as methods.train_distribution does. With several envs, the envs that
    finish at one step draw their next designs before that step's episodes update the
    distribution (BudgetedVecEnv draws inside the vector step); with one, after (BudgetedEnv draws
    at the reset that follows). The observation is ControlEnv's with the drawn point, clipped to
    [-1, 1], appended (control.observe_design)."""

    def __init__(self, problem, num_envs: int, physics: str):
        # The CodesignProblem's parameters of a design in jitted code (a JAX module: the worker's).
        from pogo_cli.tasks.codesign.jax_design import DesignParams

        s = problem.settings
        centre = problem.task(problem.design(np.zeros(problem.dim)))
        self.control = ControlJaxEnv(centre, training=True, physics=physics)  # its observation without the design
        self.design_params = DesignParams(problem)
        self.num_envs = int(num_envs)
        self.dim = problem.dim
        self.observation_size = self.control.observation_size + self.dim
        self._update_episodes = int(s.update_episodes)
        self._learning_rate = float(s.learning_rate)
        self._min_std = float(s.min_std)
        self._init_log_std = math.log(s.init_std)
        self._draw_first = self.num_envs > 1

    def _observe(self, physics_state, z):
        unit = jnp.clip(z.astype(jnp.float32), -1.0, 1.0)
        return jnp.concatenate([self.control.observation(physics_state), unit])

    def _draw(self, key, mean, log_std):
        z = mean + jnp.exp(log_std) * jax.random.normal(key, (self.num_envs, self.dim), jnp.float64)
        return z, jax.vmap(self.design_params)(z)[1]

    def _start(self, keys, params):
        return jax.vmap(lambda key, p: self.control.with_params(p).reset(key))(keys, params)[0]

    def reset(self, key):
        k_draw, k_env = jax.random.split(key)
        mean = jnp.zeros(self.dim, jnp.float64)
        log_std = jnp.full(self.dim, self._init_log_std, jnp.float64)
        z, params = self._draw(k_draw, mean, log_std)
        physics_state = self._start(jax.random.split(k_env, self.num_envs), params)
        state = DistributionState(physics_state, params, z, mean, log_std,
                                  jnp.zeros((self._update_episodes, self.dim), jnp.float64),
                                  jnp.zeros(self._update_episodes, jnp.float64), jnp.asarray(0, jnp.int32))
        return state, jax.vmap(self._observe)(physics_state, z)

    def step(self, key, state: DistributionState, actions):
        k_draw, k_env = jax.random.split(key)
        after, reward, done, episode = jax.vmap(lambda s, p, a: self.control.with_params(p).advance(s, a))(
            state.physics, state.params, actions)
        drawn_before = self._draw(k_draw, state.mean, state.log_std)

        def learn(carry, finished):
            mean, log_std, batch_z, batch_return, count = carry
            ended, z, episode_return = finished
            current = mean  # the ledger's estimate as this episode is recorded, before it is learned from
            batch_z2 = batch_z.at[count].set(z)
            batch_return2 = batch_return.at[count].set(episode_return)
            full = count + 1 == self._update_episodes
            stepped = distribution_step(mean, log_std, batch_z2, batch_return2, self._learning_rate, self._min_std)
            mean = jnp.where(ended & full, stepped[0], mean)
            log_std = jnp.where(ended & full, stepped[1], log_std)
            batch_z = jnp.where(ended, batch_z2, batch_z)
            batch_return = jnp.where(ended, batch_return2, batch_return)
            count = jnp.where(ended, jnp.where(full, 0, count + 1), count)
            return (mean, log_std, batch_z, batch_return, count), current

        (mean, log_std, batch_z, batch_return, count), current = jax.lax.scan(
            learn, (state.mean, state.log_std, state.batch_z, state.batch_return, state.count),
            (done, state.z, episode.episode_return))
        z_next, params_next = drawn_before if self._draw_first else self._draw(k_draw, mean, log_std)
        fresh = self._start(jax.random.split(k_env, self.num_envs), params_next)
        physics_state = jax.tree_util.tree_map(
            lambda new, old: jnp.where(done.reshape(-1, *[1] * (new.ndim - 1)), new, old), fresh, after)
        z = jnp.where(done[:, None], z_next, state.z)
        params = jnp.where(done[:, None], params_next, state.params)
        record = DistributionEpisode(episode.outcomes, episode.episode_return, episode.steps, state.z, current)
        state = DistributionState(physics_state, params, z, mean, log_std, batch_z, batch_return, count)
        return state, jax.vmap(self._observe)(physics_state, z), reward, done, record


def train_distribution(spec, seeds) -> list:
    """Train codesign=distribution with a JAX PPO controller for each of ``seeds``: each seed's
    design distribution, envs and policy in one jitted loop (:class:`DistributionVecEnv` under
    jax_ppo), the seeds vmapped; SeedResults in the order of ``seeds``."""
    _use_compilation_cache(jax)
    t0 = time.perf_counter()
    started = datetime.now(timezone.utc)
    problem = spec.task
    n_envs = problem.base.settings.n_envs
    hyper = jax_ppo.PPOHyper.from_config(spec.agent, n_envs)
    env = DistributionVecEnv(problem, n_envs, spec.agent.physics)
    init, update, network = jax_ppo.make(env, hyper)
    seeds = [int(seed) for seed in seeds]
    padded = seeds + seeds[:max(len(seeds), 2) - len(seeds)]  # a twin for one (jax_control.train_seeds)
    one_init = jax.jit(init)  # one seed at a time (jax_control.init_seeds says why)
    runner = _stack([one_init(jax.random.PRNGKey(seed)) for seed in padded])
    step = jax.jit(jax.vmap(update.until))
    act = jax.jit(lambda params, obs: jax_ppo.deterministic_actions(network, params, obs))
    ledgers = [StepLedger(problem.budget, problem.dim) for _ in seeds]
    estimates = [{"unit": np.zeros(problem.dim)} for _ in seeds]
    for ledger, estimate in zip(ledgers, estimates):
        ledger.current = lambda estimate=estimate: problem.design(estimate["unit"])
    budget = problem.budget
    rollouts = math.ceil(budget / hyper.rollout_size)
    learned = runner  # the Runner after the updates SB3 makes: all but the last rollout's
    for k in range(rollouts):
        limit_step = budget // n_envs - k * hyper.n_steps  # the vector step of this rollout the budget ends at
        before = runner
        runner, (done, record), snapshot = step(runner, jnp.full(len(padded), limit_step, jnp.int32))
        if k < rollouts - 1:
            learned = runner
        else:
            learned = before._replace(env_state=snapshot[0], obs=snapshot[1])
        part = (np.asarray(done), np.asarray(record.outcomes), np.asarray(record.episode_return),
                np.asarray(record.steps))
        z, current = np.asarray(record.z), np.asarray(record.current)
        steps = min(hyper.rollout_size, budget - k * hyper.rollout_size)
        last = k == rollouts - 1
        final_mean = np.asarray(learned.env_state.mean)
        for lane, (ledger, estimate) in enumerate(zip(ledgers, estimates)):
            def design_of(t, e, cut, lane=lane, estimate=estimate, z=z, current=current, final_mean=final_mean):
                # A cut episode is recorded at the budget's end (BudgetedEnv.flush), when the
                # estimate is the distribution's final mean.
                estimate["unit"] = final_mean[lane] if cut else current[lane, t, e]
                return problem.design(z[lane, t, e])

            _feed(ledger, None, part, lane, steps, n_envs, flush=last, design_of=design_of)
    results = []
    final = learned.env_state  # the distribution where the budget left it
    for lane, (seed, ledger) in enumerate(zip(seeds, ledgers)):
        mean = np.asarray(final.mean[lane])
        design, replay = final_measurement(spec, problem.design(mean),
                                           _predictor(act, _lane(learned.params, lane)))
        results.append(codesign_seed_result(spec, seed, ledger, design, replay, started, time.perf_counter() - t0))
    return results


def _predictor(act, params):
    """observation -> action (1,) in [-1, 1] of a policy's ``params`` (SB3's deterministic predict)."""
    return lambda observation: np.asarray(act(params, jnp.asarray(observation, jnp.float32)))


# -- design as action ---------------------------------------------------------------------------

class AsActionState(NamedTuple):
    """An as-action env: its physics state and rollout parameters (the chosen design's; the
    centre's before the choice), the chosen point (normalised, float64; observed as float32), whether the
    next step is the design step, and the episode's env steps so far (the design step included)."""

    physics: Any
    params: jax.Array
    point: jax.Array
    choosing: jax.Array
    steps: jax.Array


class AsActionEpisode(NamedTuple):
    """An as-action env's step record: :class:`~pogo_cli.tasks.control.jax_env.Episode`'s fields
    (a design step's: no outcomes, return 0, 1 step), and the episode's chosen point."""

    outcomes: jax.Array
    episode_return: jax.Array
    steps: jax.Array
    point: jax.Array


class AsActionEnv:
    """methods.DesignAsActionEnv in JAX (jax_ppo's single-env protocol): step 0 of each episode
    reads the design part of the action (the command first, then the d design variables, all in
    [-1, 1]), simulates nothing, rewards 0 and counts as an env step; the control task runs on
    that design after it. The observation is ControlEnv's, then the chosen point (0 before the
    choice), then 1 at the design step and 0 after."""

    def __init__(self, problem, physics: str):
        # The CodesignProblem's parameters of a design in jitted code (a JAX module: the worker's).
        from pogo_cli.tasks.codesign.jax_design import DesignParams

        self.problem = problem
        self.control = ControlJaxEnv(problem.base, training=True, physics=physics)
        self.design_params = DesignParams(problem)
        self.dim = problem.dim
        self._observe_design = bool(problem.base.settings.observe_design)
        self._control_size = self.control.observation_size + (self.dim if self._observe_design else 0)
        self.observation_size = self._control_size + self.dim + 1
        self.action_size = 1 + self.dim

    def _observe(self, physics_state, point, choosing):
        unit = point.astype(jnp.float32)
        control = self.control.observation(physics_state)
        if self._observe_design:  # ControlEnv's own design observation (control.observe_design)
            control = jnp.concatenate([control, unit])
        control = jnp.where(choosing, jnp.zeros_like(control), control)
        return jnp.concatenate([control, unit, jnp.where(choosing, 1.0, 0.0).astype(jnp.float32)[None]])

    def reset(self, key):
        params = self.control.params
        physics_state, _ = self.control.reset(key)
        point = jnp.zeros(self.dim, jnp.float64)
        state = AsActionState(physics_state, params, point, jnp.asarray(True), jnp.asarray(0, jnp.int32))
        return state, self._observe(physics_state, point, state.choosing)

    def step(self, key, state: AsActionState, action):
        k_start, k_reset = jax.random.split(key)
        a = jnp.clip(jnp.asarray(action, jnp.float32).astype(jnp.float64), -1.0, 1.0)
        steps = state.steps + 1
        # The design step: the design of the action's design part, a fresh episode on it.
        _, chosen_params = self.design_params(a[1:])
        started, _ = self.control.with_params(chosen_params).reset(k_start)
        # A control step on the chosen design.
        after, reward, done, episode = self.control.with_params(state.params).advance(state.physics, a[:1])
        choosing = state.choosing
        done = ~choosing & done
        physics_state = jax.tree_util.tree_map(lambda new, old: jnp.where(choosing, new, old), started, after)
        params = jnp.where(choosing, chosen_params, state.params)
        point = jnp.where(choosing, a[1:], state.point)
        # A design step's record is an episode cut right after it: nothing simulated, one step spent.
        outcomes = jnp.where(choosing, jnp.zeros_like(episode.outcomes), episode.outcomes)
        episode_return = jnp.where(choosing, 0.0, episode.episode_return)
        record = AsActionEpisode(outcomes, episode_return, steps, point)
        fresh, fresh_obs = self.reset(k_reset)
        going = AsActionState(physics_state, params, point, jnp.asarray(False), steps)
        next_state = jax.tree_util.tree_map(lambda new, old: jnp.where(done, new, old), fresh, going)
        obs = jnp.where(done, fresh_obs, self._observe(physics_state, point, jnp.asarray(False)))
        return next_state, obs, jnp.where(choosing, 0.0, reward), done, record

    def first_observation(self):
        """The design step's observation (the same at every episode's start)."""
        return self._observe(self.control.reset(jax.random.PRNGKey(0))[0], jnp.zeros(self.dim, jnp.float64),
                             jnp.asarray(True))


def train_as_action(spec, seeds) -> list:
    """Train codesign=as-action with a JAX PPO policy for each of ``seeds`` (:class:`AsActionEnv`
    under jax_ppo, the seeds vmapped); SeedResults in the order of ``seeds``."""
    _use_compilation_cache(jax)
    t0 = time.perf_counter()
    started = datetime.now(timezone.utc)
    problem = spec.task
    n_envs = problem.base.settings.n_envs
    hyper = jax_ppo.PPOHyper.from_config(spec.agent, n_envs)
    env = AsActionEnv(problem, spec.agent.physics)
    init, update, network = jax_ppo.make(env, hyper)
    seeds = [int(seed) for seed in seeds]
    padded = seeds + seeds[:max(len(seeds), 2) - len(seeds)]  # a twin for one (jax_control.train_seeds)
    one_init = jax.jit(init)  # one seed at a time (jax_control.init_seeds says why)
    runner = _stack([one_init(jax.random.PRNGKey(seed)) for seed in padded])
    step = jax.jit(jax.vmap(update.until))
    act = jax.jit(lambda params, obs: jax_ppo.deterministic_actions(network, params, obs))
    choose = jax.jit(jax.vmap(lambda params: jax_ppo.deterministic_actions(network, params, env.first_observation())))
    ledgers = [StepLedger(problem.budget, problem.dim) for _ in seeds]
    estimates = [{"unit": np.zeros(problem.dim)} for _ in seeds]
    for ledger, estimate in zip(ledgers, estimates):
        # Its current design: what the deterministic policy would choose now (methods.train_as_action).
        ledger.current = lambda estimate=estimate: problem.design(estimate["unit"])
    budget = problem.budget
    rollouts = math.ceil(budget / hyper.rollout_size)
    learned = runner
    for k in range(rollouts):
        limit_step = budget // n_envs - k * hyper.n_steps
        before = runner
        policy_units = np.asarray(choose(runner.params))[:, 1:]  # the policy that collects this rollout
        runner, (done, record), snapshot = step(runner, jnp.full(len(padded), limit_step, jnp.int32))
        learned = runner if k < rollouts - 1 else before._replace(env_state=snapshot[0], obs=snapshot[1])
        last = k == rollouts - 1
        final_units = np.asarray(choose(learned.params))[:, 1:]
        chosen_points = np.asarray(record.point)  # each step's episode's chosen point
        part = (np.asarray(done), np.asarray(record.outcomes), np.asarray(record.episode_return),
                np.asarray(record.steps))
        steps = min(hyper.rollout_size, budget - k * hyper.rollout_size)
        for lane, (ledger, estimate) in enumerate(zip(ledgers, estimates)):
            def design_of(t, e, cut, lane=lane, estimate=estimate, chosen=chosen_points[lane],
                          policy=policy_units[lane], final=final_units[lane]):
                # A cut episode is recorded after the training (BudgetedEnv.flush), with the final policy.
                estimate["unit"] = final if cut else policy
                return problem.design(chosen[t, e])

            _feed(ledger, None, part, lane, steps, n_envs, flush=last, design_of=design_of)
    results = []
    for lane, (seed, ledger) in enumerate(zip(seeds, ledgers)):
        design, replay = final_measurement(spec, None, _predictor(act, _lane(learned.params, lane)))
        results.append(codesign_seed_result(spec, seed, ledger, design, replay, started, time.perf_counter() - t0))
    return results
