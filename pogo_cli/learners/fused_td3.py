"""TD3 with a fused update (``agent.backend=fused``): SB3's algorithm, less work per step.

SB3's ``TD3.train`` is the reference (``agent.backend=sb3``). This subclass
keeps everything else of SB3 (the learn loop, rollout collection, replay
buffer, networks and their initialisation, ``predict``) and computes the same
gradient step with less overhead. On this machine one SB3 update of Table I's
nets costs 8-10 ms, while its large matrix products need about 1.5 ms
(docs/study.md, "Hardware facts"); the rest was:

- autograd's graph and Adam's per-parameter Python loop. Here each network's
  parameters, gradients and targets live in one flat buffer (the modules'
  parameters are views into it), the backward pass is written out (the
  products autograd would compute, into preallocated buffers), and Adam is
  PyTorch's fused kernel on the one flat tensor, so a step is one kernel per
  network. Polyak averaging is two in-place operations per network, with
  SB3's arithmetic (multiply by 1 - tau, add tau x source);
- critic weight gradients that SB3 computes in the actor's backward pass and
  then discards: the actor's step computes the actor's gradients only;
- the replay buffer's five ``torch.tensor`` copies and a named tuple per
  sample: the batch is gathered into preallocated tensors with the same two
  numpy draws SB3 makes, so the replay indices are the same stream;
- the target networks' forward passes for a batch whose transitions all end
  their episode (every transition of the one-step design env): the bootstrap
  term ``(1 - done) * gamma * Q'`` is then exactly zero, so the target is the
  reward. The target-policy noise is still drawn, so torch's random stream is
  the one SB3 would use;
- ``nn.Module.train()`` walking every submodule twice per env step: these
  MLPs have no layer whose behaviour depends on the mode (checked).

The mathematics is SB3's: ``tests/test_td3_backends.py`` checks gradients
against autograd, parameters against SB3's over hundreds of updates, and the
learned designs over 100 seeds per paper case (docs/results/td3.md, "TD3 backends").
"""

from __future__ import annotations

import numpy as np
import torch as th
from stable_baselines3 import TD3
from stable_baselines3.td3.policies import TD3Policy

#: Module types whose forward pass depends on train/eval mode.
_MODE_DEPENDENT = (th.nn.Dropout, th.nn.modules.batchnorm._BatchNorm, th.nn.LayerNorm)


class FusedTD3Policy(TD3Policy):
    """SB3's TD3 policy; switching train/eval mode only records the flag (no layer depends on it)."""

    def set_training_mode(self, mode: bool) -> None:
        self.training = mode


class _FlatMLP:
    """An SB3 MLP (Linear, ReLU, ..., Linear[, Tanh]) whose parameters are views of one flat buffer.

    ``params`` is the flat parameter tensor, ``grad`` its gradient (the
    modules' ``.grad`` are views into it), and ``weights``/``biases`` the
    per-layer views, in order.
    """

    def __init__(self, sequential: th.nn.Module, squash: bool):
        self.linears = [m for m in sequential.modules() if isinstance(m, th.nn.Linear)]
        activations = [m for m in sequential.modules() if not isinstance(m, (th.nn.Linear, th.nn.Sequential))]
        expected = [th.nn.ReLU] * (len(self.linears) - 1) + ([th.nn.Tanh] if squash else [])
        if [type(m) for m in activations] != expected:
            raise ValueError("the fused TD3 update needs ReLU MLPs (SB3's default); use agent.backend=sb3")
        sizes = [p.numel() for layer in self.linears for p in (layer.weight, layer.bias)]
        self.params = th.empty(sum(sizes))
        self.grad = th.zeros(sum(sizes))
        self.weights, self.biases, self.weight_grads, self.bias_grads = [], [], [], []
        offset = 0
        for layer in self.linears:
            for param, views, grads in ((layer.weight, self.weights, self.weight_grads),
                                        (layer.bias, self.biases, self.bias_grads)):
                n = param.numel()
                view = self.params[offset:offset + n].view_as(param)
                view.copy_(param.data)
                param.data = view
                param.grad = self.grad[offset:offset + n].view_as(param)
                views.append(param.data)
                grads.append(param.grad)
                offset += n

    def forward(self, x: th.Tensor, activations: list | None = None) -> th.Tensor:
        """The network's output for ``x``; ``activations`` collects each hidden layer's output."""
        for weight, bias in zip(self.weights[:-1], self.biases[:-1]):
            x = th.relu_(th.addmm(bias, x, weight.t()))
            if activations is not None:
                activations.append(x)
        return th.addmm(self.biases[-1], x, self.weights[-1].t())

    def backward(self, inputs: th.Tensor, activations: list, grad_output: th.Tensor,
                 weight_grads: bool = True, input_columns: slice | None = None) -> th.Tensor | None:
        """Back-propagate ``grad_output`` (the gradient of the last pre-activation) through the layers.

        With ``weight_grads`` the parameter gradients are written into ``grad``
        (overwritten, as after zero_grad); the gradient of the inputs
        (``input_columns`` of them) is returned when asked for.
        """
        grad = grad_output
        layers = len(self.weights)
        for i in range(layers - 1, -1, -1):
            below = activations[i - 1] if i > 0 else inputs
            if weight_grads:
                th.mm(grad.t(), below, out=self.weight_grads[i])
                th.sum(grad, 0, out=self.bias_grads[i])
            if i > 0:
                grad = th.ops.aten.threshold_backward(grad @ self.weights[i], below, 0)
            elif input_columns is not None:
                return grad @ self.weights[0][:, input_columns]
        return None


class _FusedAdam:
    """``optimizer.step()`` of a fused ``torch.optim.Adam`` as its two kernels, without the
    Optimizer wrapper's per-call Python (hooks, grouping, state lookups: about 0.3 ms a step here).

    The first step is the optimizer's own (it creates the state); later steps call
    the kernels on that same state, exactly as ``torch.optim.adam._fused_adam``
    does for one CPU float32 group, so the optimizer's ``state_dict`` stays true.
    """

    def __init__(self, optimizer: th.optim.Adam):
        (group,) = optimizer.param_groups
        if not group["fused"] or group["amsgrad"] or group["maximize"] or group.get("decoupled_weight_decay"):
            raise ValueError("_FusedAdam takes a fused Adam without amsgrad, maximize or decoupled decay")
        self.optimizer = optimizer
        self.lists = None

    def step(self) -> None:
        if self.lists is None:
            self.optimizer.step()
            (group,) = self.optimizer.param_groups
            state = [self.optimizer.state[p] for p in group["params"]]
            self.lists = (group["params"], [s["exp_avg"] for s in state], [s["exp_avg_sq"] for s in state],
                          [s["step"] for s in state])
            return
        (group,) = self.optimizer.param_groups
        params, exp_avgs, exp_avg_sqs, steps = self.lists
        grads = [p.grad for p in params]
        beta1, beta2 = group["betas"]
        th._foreach_add_(steps, 1)
        th._fused_adam_(params, grads, exp_avgs, exp_avg_sqs, [], steps, amsgrad=False, lr=group["lr"],
                        beta1=beta1, beta2=beta2, weight_decay=group["weight_decay"], eps=group["eps"],
                        maximize=False, grad_scale=None, found_inf=None)


class FusedTD3(TD3):
    """SB3's TD3 whose ``train`` is the fused update (module docstring)."""

    def __init__(self, policy, env, **kwargs):
        if policy == "MlpPolicy":
            policy = FusedTD3Policy
        super().__init__(policy, env, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        if any(isinstance(m, _MODE_DEPENDENT) for m in self.policy.modules()):
            raise ValueError("the fused TD3 update has no dropout or normalisation layers; "
                             "use agent.backend=sb3")
        self._actor = _FlatMLP(self.actor.mu, squash=True)
        self._actor_target = _FlatMLP(self.actor_target.mu, squash=True)
        self._critics = [_FlatMLP(q, squash=False) for q in self.critic.q_networks]
        self._critic_targets = [_FlatMLP(q, squash=False) for q in self.critic_target.q_networks]
        # One Adam per network group on the flat tensors, with SB3's optimizer's settings.
        for module, flats in ((self.actor, [self._actor]), (self.critic, self._critics)):
            group = module.optimizer.param_groups[0]
            settings = {k: group[k] for k in ("lr", "betas", "eps", "weight_decay", "amsgrad")}
            leaves = []
            for flat in flats:
                leaf = th.nn.Parameter(flat.params, requires_grad=True)
                leaf.grad = flat.grad
                leaves.append(leaf)
            module.optimizer = th.optim.Adam(leaves, fused=True, **settings)
        self._actor_adam = _FusedAdam(self.actor.optimizer)
        self._critic_adam = _FusedAdam(self.critic.optimizer)
        self._batch = None

    # -- replay -------------------------------------------------------------------------

    def _buffers(self, batch_size: int):
        """Torch views of the replay buffer's arrays, and preallocated batch tensors."""
        if self._batch is None or self._batch["size"] != batch_size:
            b = self.replay_buffer
            flat = lambda a: th.from_numpy(a.reshape(b.buffer_size * b.n_envs, -1))  # noqa: E731 (shares memory)
            self._batch = {
                "size": batch_size,
                "source": [flat(b.observations), flat(b.actions), flat(b.next_observations),
                           flat(b.dones), flat(b.timeouts), flat(b.rewards)],
                "index": th.empty(batch_size, dtype=th.int64),
            }
        return self._batch

    def _sample_batch(self, batch_size: int):
        """(observations, actions, next observations, dones, rewards) as SB3's ``ReplayBuffer.sample``
        draws them: the same two numpy draws, hence the same transitions."""
        buffer = self.replay_buffer
        if buffer.optimize_memory_usage or self._vec_normalize_env is not None:
            data = buffer.sample(batch_size, env=self._vec_normalize_env)
            return (data.observations.flatten(1), data.actions, data.next_observations.flatten(1),
                    data.dones, data.rewards)
        upper_bound = buffer.buffer_size if buffer.full else buffer.pos
        batch_inds = np.random.randint(0, upper_bound, size=batch_size)
        env_indices = np.random.randint(0, high=buffer.n_envs, size=(batch_size,))
        cache = self._buffers(batch_size)
        index = cache["index"]
        index.copy_(th.from_numpy(batch_inds * buffer.n_envs + env_indices))
        obs, actions, next_obs, dones, timeouts, rewards = (th.index_select(a, 0, index) for a in cache["source"])
        return obs, actions, next_obs, dones * (1 - timeouts), rewards

    # -- the update -----------------------------------------------------------------------

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        self.policy.set_training_mode(True)
        self._update_learning_rate([self.actor.optimizer, self.critic.optimizer])
        with th.no_grad():
            for _ in range(gradient_steps):
                self._n_updates += 1
                observations, actions, next_observations, dones, rewards = self._sample_batch(batch_size)
                target_q = self._target(actions, next_observations, dones, rewards)
                self._critic_step(observations, actions, target_q)
                if self._n_updates % self.policy_delay == 0:
                    self._actor_step(observations)
                    for sources, targets in (([c.params for c in self._critics],
                                              [c.params for c in self._critic_targets]),
                                             ([self._actor.params], [self._actor_target.params])):
                        th._foreach_mul_(targets, 1 - self.tau)
                        th._foreach_add_(targets, sources, alpha=self.tau)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")

    def _target(self, actions, next_observations, dones, rewards) -> th.Tensor:
        noise = actions.clone().normal_(0, self.target_policy_noise)
        if bool((dones == 1).all()):
            # Every transition ends its episode: (1 - done) * gamma * Q' is exactly 0.
            return rewards
        noise = noise.clamp(-self.target_noise_clip, self.target_noise_clip)
        next_actions = (th.tanh(self._actor_target.forward(next_observations)) + noise).clamp(-1, 1)
        inputs = th.cat([next_observations, next_actions], dim=1)
        next_q = th.cat([q.forward(inputs) for q in self._critic_targets], dim=1)
        next_q, _ = th.min(next_q, dim=1, keepdim=True)
        return rewards + (1 - dones) * self.gamma * next_q

    def _critic_step(self, observations, actions, target_q) -> None:
        """One Adam step on sum over critics of mse(Q_k(s, a), target), as SB3's critic loss."""
        inputs = th.cat([observations, actions], dim=1)
        for critic in self._critics:
            hidden: list = []
            q = critic.forward(inputs, hidden)
            # d/dq of mean((q - y)^2) over the batch (mse_loss's backward).
            critic.backward(inputs, hidden, (q - target_q) * (2.0 / q.numel()))
        self._critic_adam.step()

    def _actor_step(self, observations) -> None:
        """One Adam step on -mean(Q_1(s, mu(s))), gradients for the actor only (SB3's actor loss)."""
        actor_hidden: list = []
        actions = th.tanh(self._actor.forward(observations, actor_hidden))
        inputs = th.cat([observations, actions], dim=1)
        critic = self._critics[0]
        critic_hidden: list = []
        q = critic.forward(inputs, critic_hidden)
        grad_q = th.full_like(q, -1.0 / q.numel())
        grad_actions = critic.backward(inputs, critic_hidden, grad_q, weight_grads=False,
                                       input_columns=slice(observations.shape[1], None))
        # Through the tanh squash: d tanh(z) / dz = 1 - tanh(z)^2.
        self._actor.backward(observations, actor_hidden, grad_actions * (1 - actions * actions))
        self._actor_adam.step()
