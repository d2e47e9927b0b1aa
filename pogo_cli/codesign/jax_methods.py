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

import jax
import jax.numpy as jnp
import numpy as np

from pogo_cli.codesign.budget import StepLedger, rollout
from pogo_cli.learners import jax_ppo
from pogo_cli.learners.jax_control import _use_compilation_cache
from pogo_cli.physics.outcomes import NAMES
from pogo_cli.tasks.control.jax_env import ControlJaxEnv


class _Lanes:
    """The jitted functions of one problem: a Runner per (key, rollout parameters), a vmapped
    update of many Runners each on its own parameters, a fresh episode for every env of a Runner,
    and the policy's deterministic action."""

    def __init__(self, problem, hyper: jax_ppo.PPOHyper):
        centre = problem.task(problem.design(np.zeros(problem.dim)))
        self.template = ControlJaxEnv(centre, training=True)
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


def _feed(ledger: StepLedger, design, stream, lane: int, steps: int, n_envs: int, *, flush: bool = True) -> None:
    """Spend and record lane ``lane``'s first ``steps`` env steps of ``stream`` as BudgetedEnv
    (one env) or BudgetedVecEnv (several) would have: the finished episodes in the order the
    envs report them, then (``flush``) every episode in flight, cut by the limit, with its
    outcomes so far."""
    done, outcomes, returns, lengths = (part[lane] for part in stream)
    periods = steps // n_envs
    for t in range(periods):
        ledger.spend(n_envs)
        for e in np.flatnonzero(done[t]).tolist():
            ledger.record(design, _info(outcomes[t, e], returns[t, e], lengths[t, e]), "train")
    last = periods - 1
    for e in range(n_envs if flush else 0):
        if last >= 0 and not done[last, e] and lengths[last, e] > 0:
            ledger.record(design, _info(outcomes[last, e], returns[last, e], lengths[last, e]), "train")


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
    # The SeedResult and the final measurement are the SB3 path's (numba's closed loop); imported
    # here because pogo_cli.codesign.methods imports this module only inside a seed's training.
    from pogo_cli.codesign.methods import _seed_result, final_measurement

    _use_compilation_cache(jax)
    t0 = time.perf_counter()
    problem = spec.task
    s = problem.settings
    popsize = s.popsize or 4 + int(3 * math.log(problem.dim))
    n_envs = problem.base.settings.n_envs
    hyper = jax_ppo.PPOHyper.from_config(spec.agent, n_envs)
    rollout_size = hyper.rollout_size
    lanes = _Lanes(problem, hyper)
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
        results.append(_seed_result(spec, one.seed, one.ledger, design, replay, one.started, time.perf_counter() - t0))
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
    # The numba ControlEnv the SB3 path evaluates on (methods._control_env), from the evaluation start.
    from pogo_cli.codesign.methods import _control_env

    return _control_env(problem, design, training=False)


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
    # The SB3 path's designer step, final measurement and SeedResult: imported here because
    # pogo_cli.codesign.methods imports this module only inside a seed's training.
    from pogo_cli.codesign.methods import _seed_result, choose_design, final_measurement

    _use_compilation_cache(jax)
    t0 = time.perf_counter()
    problem = spec.task
    s = problem.settings
    n_envs = problem.base.settings.n_envs
    hyper = jax_ppo.PPOHyper.from_config(spec.agent, n_envs)
    lanes = _Lanes(problem, hyper)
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
        results.append(_seed_result(spec, one.seed, one.ledger, design, replay, one.started, time.perf_counter() - t0))
    return results
