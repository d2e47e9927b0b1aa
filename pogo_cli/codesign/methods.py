"""The four concurrent-design methods, each ``train(spec, seed) -> SeedResult`` on one equal budget.

Every method starts at the centre of the normalised design space, spends its
budget of simulated env steps (codesign.budget) and ends with one design and
one controller; that pair is then measured by one deterministic rollout from
the evaluation start (not spent: it is the number the report judges, not a
learning step). torch and SB3 are imported only here, inside a worker; the
worker never touches the database.

- ``alternating`` (the authors' follow-up, docs/study.md): the controller trains on
  the current design; every ``design_every`` training steps a fresh design
  learner spends ``designer_evaluations`` rollouts of the frozen controller,
  the current design enqueued first, and the best design it saw becomes the
  current one.
- ``distribution`` (Schaff et al. 2019): designs drawn per episode from a
  Gaussian over the normalised space; one design-conditioned policy; the
  Gaussian's mean and log-std follow :func:`distribution_step`.
- ``nested``: outer CMA-ES (the ``cmaes`` package) over the normalised design;
  a fresh controller per candidate, trained ``inner_steps`` then judged by one
  rollout (spent); the best candidate and its controller are the result.
- ``as-action``: the design is the policy's first action of each episode
  (:class:`DesignAsActionEnv`).
"""

from __future__ import annotations

import math
import time
from datetime import datetime, timezone

import gymnasium as gym
import numpy as np

from pogo_cli.codesign import CODESIGN_METHODS
from pogo_cli.codesign.budget import BudgetedEnv, StepLedger, rollout, stop_at
from pogo_cli.core.results import Recommendation, SeedResult
from pogo_cli.learners.controllers import SAMPLE_SERIES, build_controller
from pogo_cli.learners.designers import search_designs
from pogo_cli.learners.td3 import denormals_flushed
from pogo_cli.physics.outcomes import NAMES
from pogo_cli.tasks.control.env import ControlEnv

# -- the distribution's update rule (no torch: tested by hand) --------------------

def distribution_step(mean, log_std, samples, returns, learning_rate: float, min_std: float):
    """One step of the design distribution: (new mean, new log-std), normalised units.

    ``samples`` (n, d) were drawn from N(mean, exp(log_std)^2) and earned
    ``returns`` (n,). The score-function gradient of the expected return,
    with the batch mean as baseline and the returns divided by their std
    (a scale-free step), preconditioned by the Gaussian's Fisher information
    (the natural gradient: sigma^2 for the mean, 1/2 for the log-std):

        A_i = (R_i - mean(R)) / std(R),  eps_i = (z_i - mu) / sigma
        mu      <- mu      + lr * sigma * mean_i(A_i eps_i)
        log sig <- log sig + lr * mean_i(A_i (eps_i^2 - 1)) / 2

    then the mean is kept in [-1, 1] (designs outside are clipped, so beyond
    the box the return has no gradient) and sigma >= ``min_std``. Equal
    returns carry no direction: the distribution stays.
    """
    mean = np.asarray(mean, dtype=float)
    log_std = np.asarray(log_std, dtype=float)
    samples = np.asarray(samples, dtype=float).reshape(-1, mean.shape[0])
    returns = np.asarray(returns, dtype=float)
    spread = returns.std()
    if not spread > 0.0:
        return mean.copy(), log_std.copy()
    advantage = (returns - returns.mean()) / spread
    std = np.exp(log_std)
    eps = (samples - mean) / std
    new_mean = mean + learning_rate * std * (advantage[:, None] * eps).mean(axis=0)
    new_log_std = log_std + learning_rate * (advantage[:, None] * (eps ** 2 - 1.0)).mean(axis=0) / 2.0
    return np.clip(new_mean, -1.0, 1.0), np.maximum(new_log_std, math.log(min_std))


# -- envs -----------------------------------------------------------------------

class DesignAsActionEnv(gym.Env):
    """Hardware as action: step 0 of each episode chooses the design, then the control task runs.

    Action: (acceleration command, then the d design variables), all in [-1, 1];
    at the design step only the design part is read, at the others only the
    command. Observation: ControlEnv's, then the chosen design (normalised; 0
    before it is chosen), then 1 at the design step and 0 after. The design step
    simulates nothing, gives reward 0 and counts as one env step of the episode.
    """

    metadata = {"render_modes": []}

    def __init__(self, problem, *, training: bool = False):
        super().__init__()
        self.problem = problem
        self.control = ControlEnv(problem.base, training=training, design_unit=np.zeros(problem.dim))
        d = problem.dim
        base = self.control.observation_space
        self.observation_space = gym.spaces.Box(np.concatenate([base.low, -np.ones(d + 1, np.float32)]),
                                                np.concatenate([base.high, np.ones(d + 1, np.float32)]),
                                                dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(1 + d,), dtype=np.float32)
        self.current_design = problem.design(np.zeros(d))
        self._unit = np.zeros(d, dtype=np.float32)
        self._choosing = True
        self._ended = True
        self._steps = 0

    @property
    def task(self):
        return self.control.task

    @property
    def max_episode_steps(self) -> int:
        return self.control.task.steps + 1

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            self.control.reset(seed=seed)  # seeds the training start's generator
        self._choosing = True
        self._ended = False
        self._steps = 0
        self._unit = np.zeros(self.problem.dim, dtype=np.float32)
        zero = np.zeros(self.control.observation_space.shape, dtype=np.float32)
        return self._observation(zero), {}

    def step(self, action):
        action = np.clip(np.asarray(action, dtype=np.float64).ravel(), -1.0, 1.0)
        self._steps += 1
        if self._choosing:
            unit = action[1:]
            self.current_design = self.problem.design(unit)
            self._unit = unit.astype(np.float32)
            self.control.set_task(self.problem.task(self.current_design), unit)
            observation, _ = self.control.reset()
            self._choosing = False
            return self._observation(observation), 0.0, False, False, {"design": self.current_design.copy()}
        observation, reward, terminated, truncated, info = self.control.step(action[:1])
        if terminated:
            info["episode_steps"] = self._steps
            self._ended = True
        return self._observation(observation), reward, terminated, truncated, info

    def partial_episode(self) -> dict | None:
        if self._choosing or self._ended:
            return None
        partial = self.control.partial_episode()
        if partial is None:  # cut right after the design step: one step spent, nothing simulated
            partial = {"outcomes": {name: 0.0 for name in NAMES}, "episode_return": 0.0}
        partial["episode_steps"] = self._steps
        return partial

    def end_episode(self) -> None:
        self.control.end_episode()
        self._ended = True

    def _observation(self, control_observation) -> np.ndarray:
        return np.concatenate([control_observation, self._unit,
                               np.array([1.0 if self._choosing else 0.0], dtype=np.float32)]).astype(np.float32)


def control_env(problem, design, *, training: bool):
    return ControlEnv(problem.task(design), training=training, design_unit=problem.unit(design))


def _training_env(problem, design, ledger: StepLedger):
    """The budgeted training env on ``design``: one ControlEnv (SB3 wraps it, as every stored
    experiment trained), or control.n_envs of them stepped by one kernel call."""
    n_envs = problem.base.settings.n_envs
    if n_envs == 1:
        return BudgetedEnv(control_env(problem, design, training=True), ledger, design)
    # The vector budget (SB3's VecEnvWrapper) only for several envs, in the worker.
    from pogo_cli.codesign.vec_budget import BudgetedVecEnv
    from pogo_cli.tasks.control.vec_env import ControlVecEnv

    unit = problem.unit(design)
    venv = ControlVecEnv(problem.task(design), n_envs, training=True, design_units=[unit] * n_envs)
    return BudgetedVecEnv(venv, ledger, design)


def _predictor(model):
    return lambda observation: model.predict(observation, deterministic=True)[0]


def _learn(model, ledger: StepLedger, steps: int) -> None:
    """Train ``model`` for exactly ``steps`` more env steps (an on-policy learner collects whole
    rollouts, so it is stopped at the count; an off-policy one stops there by itself)."""
    if steps <= 0:
        return
    if hasattr(model, "replay_buffer"):
        model.learn(total_timesteps=steps, reset_num_timesteps=False)
    else:  # room for one more whole rollout of every env, stopped at the count
        model.learn(total_timesteps=steps + model.n_steps * model.n_envs, reset_num_timesteps=False,
                    callback=stop_at(ledger, ledger.spent + steps))


def _controller(spec, env, seed: int, total_steps: int):
    return build_controller(spec.agent, env, seed, total_steps)


def _switch_design(model, env, problem, design) -> None:
    """The training env's next episodes on ``design`` (the ones in flight are recorded, cut)."""
    env.flush()
    env.design = np.asarray(design, dtype=float)
    if isinstance(env, BudgetedEnv):
        env.env.unwrapped.set_task(problem.task(design), problem.unit(design))
    else:  # N envs: every one on the design
        n = env.num_envs
        env.venv.set_tasks([problem.task(design)] * n, [problem.unit(design)] * n)
    model._last_obs = model.env.reset()
    if hasattr(model, "_last_episode_starts"):
        model._last_episode_starts = np.ones((model.env.num_envs,), dtype=bool)


# -- alternating ----------------------------------------------------------------------

def choose_design(problem, designer, predict, ledger: StepLedger, current, evaluations: int, seed: int):
    """A fresh design learner (``designer``, an agent config) spends ``evaluations`` rollouts of the
    frozen controller (``predict``), the current design first; returns the best design it saw."""
    evaluated = []

    def evaluate(design):
        env = control_env(problem, design, training=False)
        info = rollout(predict, env, ledger, design)
        evaluated.append((float(info["episode_return"]), np.asarray(design, dtype=float)))
        return float(info["episode_return"])

    search_designs(designer, problem.space, evaluate, current, evaluations, seed)
    best = max(range(len(evaluated)), key=lambda i: evaluated[i][0])  # the first of equals
    return evaluated[best][1]


def train_alternating(spec, seed: int, ledger: StepLedger):
    problem = spec.task
    s = problem.settings
    design = problem.design(np.zeros(problem.dim))
    ledger.current = lambda: design
    env = _training_env(problem, design, ledger)
    model = _controller(spec, env, seed, problem.budget)
    update_cost = s.update_cost * problem.episode_steps  # 0 when the designer's rollouts are apart
    rng = np.random.default_rng(seed)
    while ledger.remaining > 0:
        _learn(model, ledger, min(s.design_every, ledger.remaining))
        if ledger.remaining <= update_cost:  # no design update fits with training after it
            _learn(model, ledger, ledger.remaining)
            break
        env.flush()
        chosen = choose_design(problem, s.designer, _predictor(model), ledger, design, s.designer_evaluations,
                               int(rng.integers(2**31 - 1)))
        design = chosen
        _switch_design(model, env, problem, design)
    env.flush()
    return design, _predictor(model), model


# -- distribution -------------------------------------------------------------------

def train_distribution(spec, seed: int, ledger: StepLedger):
    problem = spec.task
    s = problem.settings
    rng = np.random.default_rng(seed)
    state = {"mean": np.zeros(problem.dim), "log_std": np.full(problem.dim, math.log(s.init_std)),
             "z": None, "batch_z": [], "batch_r": []}
    ledger.current = lambda: problem.design(state["mean"])
    centre = problem.design(state["mean"])
    env = _training_env(problem, centre, ledger)

    def sample():
        return state["mean"] + np.exp(state["log_std"]) * rng.standard_normal(problem.dim)

    def learn_from(z, info):
        state["batch_z"].append(z)
        state["batch_r"].append(info["episode_return"])
        if len(state["batch_r"]) >= s.update_episodes:
            state["mean"], state["log_std"] = distribution_step(state["mean"], state["log_std"], state["batch_z"],
                                                                state["batch_r"], s.learning_rate, s.min_std)
            state["batch_z"], state["batch_r"] = [], []

    if isinstance(env, BudgetedEnv):
        def draw():
            z = sample()
            state["z"] = z
            env.design = problem.design(z)  # clipped to the space
            env.env.unwrapped.set_task(problem.task(env.design), np.clip(z, -1.0, 1.0))

        env.on_reset = draw
        env.on_episode = lambda info: learn_from(state["z"], info)
    else:
        # N envs: each draws its next design as its episode starts (inside the vector step, so
        # from the distribution as it was before that step's finished episodes update it).
        zs, ended = [None] * env.num_envs, [None] * env.num_envs

        def draw_for(i):
            ended[i] = zs[i]
            zs[i] = sample()
            design = problem.design(zs[i])  # clipped to the space
            return design, problem.task(design), np.clip(zs[i], -1.0, 1.0)

        env.draw = draw_for
        env.on_episode = lambda i, info: learn_from(ended[i], info)
    model = _controller(spec, env, seed, problem.budget)  # its first reset draws the first design
    _learn(model, ledger, ledger.remaining)
    env.flush()
    return problem.design(state["mean"]), _predictor(model), model


# -- nested -------------------------------------------------------------------------

def train_nested(spec, seed: int, ledger: StepLedger):
    # cmaes (1.4 s: it imports scipy.stats) only for the nested method; the other three never need it.
    from cmaes import CMA

    problem = spec.task
    s = problem.settings
    popsize = s.popsize or 4 + int(3 * math.log(problem.dim))
    rng = np.random.default_rng(seed)
    optimizer = CMA(mean=np.zeros(problem.dim), sigma=float(s.sigma0), bounds=np.tile([-1.0, 1.0], (problem.dim, 1)),
                    population_size=popsize, seed=int(rng.integers(2**31 - 1)))
    per_candidate = s.inner_steps + problem.episode_steps
    best = {"value": -math.inf, "design": problem.design(np.zeros(problem.dim)), "info": None}
    ledger.current = lambda: best["design"]
    while ledger.remaining >= per_candidate:
        told = []
        for _ in range(optimizer.population_size):
            if ledger.remaining < per_candidate:
                break
            unit = optimizer.ask()
            design = problem.design(unit)
            env = _training_env(problem, design, ledger)
            model = _controller(spec, env, int(rng.integers(2**31 - 1)), s.inner_steps)
            _learn(model, ledger, s.inner_steps)
            env.flush()
            info = rollout(_predictor(model), control_env(problem, design, training=False), ledger, design)
            if info["episode_return"] > best["value"]:
                best.update(value=info["episode_return"], design=design, info=info, model=model, env=env)
            told.append((unit, -float(info["episode_return"])))  # cmaes minimises
        if len(told) < optimizer.population_size:
            break  # the budget ends inside a generation: its candidates count, CMA-ES learns no more
        optimizer.tell(told)
    if best["info"] is None:
        raise RuntimeError("nested: the budget holds no candidate")
    # Steps too few for another candidate go to the best candidate's controller (its env, design).
    if ledger.remaining > 0:
        _switch_design(best["model"], best["env"], problem, best["design"])  # a fresh episode on it
        _learn(best["model"], ledger, ledger.remaining)
        best["env"].flush()
    return best["design"], _predictor(best["model"]), best["model"]


# -- design as action ---------------------------------------------------------------

def train_as_action(spec, seed: int, ledger: StepLedger):
    problem = spec.task
    base = DesignAsActionEnv(problem, training=True)
    env = BudgetedEnv(base, ledger, base.current_design)
    model = _controller(spec, env, seed, problem.budget)
    first = base.reset()[0]  # the design step's observation (the same for every episode)
    # Its current design: what the deterministic policy would choose now (not the noisy sample).
    ledger.current = lambda: problem.design(model.predict(first, deterministic=True)[0][1:])
    _learn(model, ledger, ledger.remaining)
    env.flush()
    return None, _predictor(model), model  # its design: the final policy's first action



# -- one seed -------------------------------------------------------------------------

def final_measurement(spec, design, predict):
    """The final controller on the final design, deterministic, from the evaluation start (not spent):
    (the design (d,), the replayed ``control.task.Rollout``). As-action's design is the policy's
    own first action."""
    problem = spec.task
    if CODESIGN_METHODS[problem.method].policy_designs:
        env = DesignAsActionEnv(problem)
        info = rollout(predict, env, None, None)
        task = env.task
        design = env.current_design
    else:
        env = control_env(problem, design, training=False)
        info = rollout(predict, env, None, design)
        task = env.task
    replay = task.rollout(info["commands"])
    if replay.episode_return != info["episode_return"]:
        raise RuntimeError("the final rollout does not replay to its return; please report it")
    return np.asarray(design, dtype=float), replay


def train_seed(spec, seed: int) -> SeedResult:
    """One seed of ``spec``'s co-design method on its budget (SB3's controllers); one torch thread."""
    # torch (2 s) only when a seed trains, in the worker: the envs and distribution_step here are
    # used without it (tests, benchmarks).
    import torch

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    started = datetime.now(timezone.utc)
    problem = spec.task
    # codesign.designer_budget=apart: the design learner's rollouts recorded beside the budget.
    apart = ("evaluation",) if getattr(problem.settings, "designer_budget", "shared") == "apart" else ()
    ledger = StepLedger(problem.budget, problem.dim, apart)
    with denormals_flushed(getattr(spec.agent, "backend", None) == "fused"):  # as every TD3 seed trains
        train = globals()[CODESIGN_METHODS[problem.method].train]
        design, predict, _ = train(spec, seed, ledger)
    design, replay = final_measurement(spec, design, predict)
    return codesign_seed_result(spec, seed, ledger, design, replay, started, time.perf_counter() - t0)


def codesign_seed_result(spec, seed, ledger, design, replay, started, wall_s) -> SeedResult:
    problem = spec.task
    a = ledger.arrays()
    names = problem.names
    outcomes = a["outcomes"]
    sums = outcomes[:, [NAMES.index(s) for s in ("sum_x", "sum_xdot", "sum_xa", "sum_xadot")]].copy()
    final = replay.outcomes
    recommendation = Recommendation(design, final["max_height"], replay.episode_return, final)
    series = tuple(("sample", name, np.asarray(getattr(replay, name), dtype=float)) for name in SAMPLE_SERIES)
    series += (("period", "command", replay.commands.astype(float)), ("period", "reward", replay.rewards))
    extra = (("episode", "steps", a["steps"]), ("episode", "phase", a["phases"]),
             ("episode", "budget_spent", a["ends"]))
    extra += tuple(("current", name, a["currents"][:, j].copy()) for j, name in enumerate(names))
    return SeedResult(seed, names, a["designs"], outcomes[:, NAMES.index("max_height")].copy(),
                      a["returns"], sums, started, datetime.now(timezone.utc), wall_s,
                      recommendation=recommendation, outcomes=outcomes, extra_values=extra, rollout=series)
