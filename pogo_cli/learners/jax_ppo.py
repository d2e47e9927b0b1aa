"""PPO compiled with its env (agent.backend=jax): PureJaxRL's design on SB3's PPO semantics.

One update is one jitted function: a ``lax.scan`` of ``n_steps`` env steps over ``n_envs``
envs (the policy samples, the env steps and auto-resets inside), GAE, then ``n_epochs``
epochs of shuffled minibatches. ``jax.vmap`` runs it for many seeds at once in one process:
each seed its own networks, optimiser state, envs and key.

What is SB3's (stable_baselines3.PPO with MlpPolicy, so that the two learn alike):
- separate policy and value MLPs of ``net_arch`` with tanh, orthogonal initialisation (gain
  sqrt(2) for the hidden layers, 0.01 for the action mean, 1 for the value), zero biases, and a
  state-independent log standard deviation starting at 0;
- the sampled action clipped to [-1, 1] for the env, its unclipped value in the log
  probability;
- GAE(lambda) with no bootstrap past a terminal step (the control task's horizon is a true end);
- per-minibatch advantage normalisation (std + 1e-8), the clipped surrogate, the value's mean
  squared error against the returns, the entropy bonus, one Adam (eps 1e-5) over both networks
  with the gradient's global norm clipped to ``max_grad_norm``.

What differs: the random streams (JAX's threefry keys, not torch's generator), so the same seed
gives another run than SB3's, and the same run on every call on the same machine.

Everything here is pure JAX over a small env protocol (:class:`JaxEnv`): the control task's
JAX env (pogo_cli.tasks.control.jax_env) implements it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax

_LOG_2PI = float(np.log(2.0 * np.pi))


class JaxEnv(Protocol):
    """A batch-free env as gymnax's: pure functions of an explicit state. PPO steps ``n_envs`` of
    them vmapped, or takes a vector env instead: one with a ``num_envs`` attribute, whose
    ``reset(key)`` and ``step(key, state, actions (num_envs, 1))`` handle all its envs at once (the
    co-design methods' envs that share a design distribution, pogo_cli.codesign.jax_methods)."""

    observation_size: int

    def reset(self, key: jax.Array) -> tuple[Any, jax.Array]:
        """(state, observation) of a new episode."""

    def step(self, key: jax.Array, state: Any, action: jax.Array) -> tuple[Any, jax.Array, jax.Array, jax.Array, Any]:
        """(state, observation, reward, done, episode): one step of ``action`` (``action_size``, 1
        unless the env has that attribute) in [-1, 1]; at a
        done step the returned state and observation are the next episode's first (auto-reset),
        and ``episode`` is what the finished episode recorded (its outcomes, return, length)."""


@dataclass(frozen=True)
class PPOHyper:
    """SB3's PPO settings (agent=ppo), as its config holds them."""

    learning_rate: float
    n_steps: int
    batch_size: int
    n_epochs: int
    gamma: float
    gae_lambda: float
    clip_range: float
    ent_coef: float
    vf_coef: float
    max_grad_norm: float
    net_arch: tuple[int, ...]
    n_envs: int = 1

    @classmethod
    def from_config(cls, agent, n_envs: int) -> "PPOHyper":
        return cls(float(agent.learning_rate), int(agent.n_steps), int(agent.batch_size), int(agent.n_epochs),
                   float(agent.gamma), float(agent.gae_lambda), float(agent.clip_range), float(agent.ent_coef),
                   float(agent.vf_coef), float(agent.max_grad_norm), tuple(int(n) for n in agent.net_arch),
                   int(n_envs))

    @property
    def rollout_size(self) -> int:
        """Transitions per update: n_steps per env, as SB3 counts them."""
        return self.n_steps * self.n_envs


class _MLP(nn.Module):
    hidden: tuple[int, ...]
    out: int
    out_gain: float

    @nn.compact
    def __call__(self, x):
        for width in self.hidden:
            x = nn.tanh(nn.Dense(width, kernel_init=nn.initializers.orthogonal(np.sqrt(2.0)),
                                 bias_init=nn.initializers.zeros)(x))
        return nn.Dense(self.out, kernel_init=nn.initializers.orthogonal(self.out_gain),
                        bias_init=nn.initializers.zeros)(x)


class ActorCritic(nn.Module):
    """SB3's MlpPolicy for a Box action of ``action_size``: the action's mean, its log std and the value."""

    net_arch: tuple[int, ...]
    action_size: int = 1

    @nn.compact
    def __call__(self, obs):
        mean = _MLP(self.net_arch, self.action_size, 0.01, name="policy")(obs)
        value = _MLP(self.net_arch, 1, 1.0, name="value")(obs)[..., 0]
        log_std = self.param("log_std", nn.initializers.zeros, (self.action_size,))
        return mean, jnp.broadcast_to(log_std, mean.shape), value


def _log_prob(action, mean, log_std):
    return jnp.sum(-0.5 * ((action - mean) / jnp.exp(log_std)) ** 2 - log_std - 0.5 * _LOG_2PI, axis=-1)


def _entropy(log_std):
    return jnp.sum(0.5 + 0.5 * _LOG_2PI + log_std, axis=-1)


class Runner(NamedTuple):
    """One seed's whole training state, carried from update to update."""

    params: Any
    opt_state: Any
    env_state: Any
    obs: jax.Array
    key: jax.Array


class Rollout(NamedTuple):
    obs: jax.Array
    action: jax.Array
    log_prob: jax.Array
    value: jax.Array
    reward: jax.Array
    done: jax.Array
    episode: Any


def make(env: JaxEnv, hyper: PPOHyper):
    """(init(key) -> Runner, update(runner) -> (runner, (done, episode))) for one seed; vmap
    both over keys for many seeds. ``done`` (n_steps, n_envs) marks the steps that ended an
    episode, ``episode`` what each recorded there (at the other steps: the episode in flight so
    far). ``update.until(runner, k)`` is the same update that also returns the envs' (state,
    observation) after the rollout's k-th step, for a budget that ends inside a rollout."""
    # An env's action is one command unless it says otherwise (as-action's design step).
    network = ActorCritic(hyper.net_arch, int(getattr(env, "action_size", 1)))
    optimiser = optax.chain(optax.clip_by_global_norm(hyper.max_grad_norm),
                            optax.adam(hyper.learning_rate, eps=1e-5))
    n_envs, n_steps = hyper.n_envs, hyper.n_steps
    n_minibatches = hyper.rollout_size // hyper.batch_size

    if getattr(env, "num_envs", None) is not None:  # a vector env steps its n_envs itself
        if env.num_envs != n_envs:
            raise ValueError(f"a vector env of {env.num_envs} envs for n_envs={n_envs}")
        reset_envs, step_envs = env.reset, env.step
    else:
        def reset_envs(key):
            return jax.vmap(env.reset)(jax.random.split(key, n_envs))

        def step_envs(key, env_state, actions):
            return jax.vmap(env.step)(jax.random.split(key, n_envs), env_state, actions)

    def init(key):
        key, k_net, k_env = jax.random.split(key, 3)
        params = network.init(k_net, jnp.zeros((env.observation_size,), jnp.float32))
        env_state, obs = reset_envs(k_env)
        return Runner(params, optimiser.init(params), env_state, obs, key)

    def _env_step(runner: Runner, _):
        key, k_action, k_env = jax.random.split(runner.key, 3)
        mean, log_std, value = network.apply(runner.params, runner.obs)
        action = mean + jnp.exp(log_std) * jax.random.normal(k_action, mean.shape)
        log_prob = _log_prob(action, mean, log_std)
        env_state, obs, reward, done, episode = step_envs(k_env, runner.env_state, jnp.clip(action, -1.0, 1.0))
        # SB3 keeps the reward as float32 (its buffers), and so does the advantage here.
        step = Rollout(runner.obs, action, log_prob, value, reward.astype(jnp.float32), done, episode)
        return runner._replace(env_state=env_state, obs=obs, key=key), step

    def _loss(params, batch):
        obs, action, old_log_prob, advantage, target = batch
        mean, log_std, value = network.apply(params, obs)
        log_prob = _log_prob(action, mean, log_std)
        advantage = (advantage - advantage.mean()) / (advantage.std(ddof=1) + 1e-8)
        ratio = jnp.exp(log_prob - old_log_prob)
        clipped = jnp.clip(ratio, 1.0 - hyper.clip_range, 1.0 + hyper.clip_range)
        policy_loss = -jnp.minimum(advantage * ratio, advantage * clipped).mean()
        value_loss = jnp.mean((target - value) ** 2)
        entropy_loss = -jnp.mean(_entropy(log_std))
        return policy_loss + hyper.ent_coef * entropy_loss + hyper.vf_coef * value_loss

    def _epoch(carry, key):
        params, opt_state, data = carry
        order = jax.random.permutation(key, hyper.rollout_size)
        shuffled = jax.tree_util.tree_map(lambda x: x[order].reshape(n_minibatches, hyper.batch_size, *x.shape[1:]),
                                          data)

        def minibatch(state, batch):
            params, opt_state = state
            grads = jax.grad(_loss)(params, batch)
            updates, opt_state = optimiser.update(grads, opt_state, params)
            return (optax.apply_updates(params, updates), opt_state), None

        (params, opt_state), _ = jax.lax.scan(minibatch, (params, opt_state), shuffled)
        return (params, opt_state, data), None

    def update(runner: Runner):
        runner, rollout = jax.lax.scan(_env_step, runner, None, length=n_steps)
        return _learn(runner, rollout)

    def update_until(runner: Runner, snapshot_at):
        # The envs' state after ``snapshot_at`` of the rollout's steps (1 to n_steps; any other
        # value keeps the state the rollout started from): where a budget ends inside a rollout.
        def step(carry, t):
            runner, snapshot = carry
            runner, transition = _env_step(runner, None)
            taken = jax.tree_util.tree_map(lambda new, old: jnp.where(t + 1 == snapshot_at, new, old),
                                           (runner.env_state, runner.obs), snapshot)
            return (runner, taken), transition

        (runner, snapshot), rollout = jax.lax.scan(step, (runner, (runner.env_state, runner.obs)),
                                                   jnp.arange(n_steps))
        runner, stream = _learn(runner, rollout)
        return runner, stream, snapshot

    def _learn(runner: Runner, rollout: Rollout):
        _, _, last_value = network.apply(runner.params, runner.obs)
        advantages, targets = gae(hyper, rollout.value, rollout.reward, rollout.done, last_value)
        flat = lambda x: x.reshape(n_steps * n_envs, *x.shape[2:])  # noqa: E731 (SB3's (step, env) order)
        data = (flat(rollout.obs), flat(rollout.action), flat(rollout.log_prob), flat(advantages), flat(targets))
        key, *epoch_keys = jax.random.split(runner.key, hyper.n_epochs + 1)
        (params, opt_state, _), _ = jax.lax.scan(_epoch, (runner.params, runner.opt_state, data),
                                                 jnp.stack(epoch_keys))
        return runner._replace(params=params, opt_state=opt_state, key=key), (rollout.done, rollout.episode)

    update.until = update_until
    return init, update, network


def gae(hyper: PPOHyper, values, rewards, dones, last_value):
    """(advantages, returns) of a rollout, (n_steps, n_envs) each, by GAE(lambda) as SB3's
    RolloutBuffer computes them: no bootstrap past a step that ended its episode (its
    successor is the next episode's start), the last step bootstrapped from ``last_value``."""
    def back(carry, step):
        advantage, next_value = carry
        value, reward, done = step
        not_done = 1.0 - done
        delta = reward + hyper.gamma * next_value * not_done - value
        advantage = delta + hyper.gamma * hyper.gae_lambda * not_done * advantage
        return (advantage, value), advantage

    _, advantages = jax.lax.scan(back, (jnp.zeros_like(last_value), last_value),
                                 (values, rewards, dones.astype(values.dtype)), reverse=True)
    return advantages, advantages + values


def deterministic_actions(network, params, observation):
    """The policy's mean action (SB3's ``predict(deterministic=True)``), clipped to [-1, 1]."""
    mean, _, _ = network.apply(params, observation)
    return jnp.clip(mean, -1.0, 1.0)
