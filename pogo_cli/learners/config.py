"""The config models of the learners (the ``agent`` section), beside the registry (pogo_cli.learners).

One model per learner, ``class <Name>Config(Section)`` with ``name: Literal["<name>"]`` and every
setting with its range, in the :data:`AgentConfig` union at its place in ``LEARNERS``
(:data:`AGENT_NAMES` is read off the union; tests/test_learners.py checks the two agree). Not
imported by ``pogo_cli.learners`` itself: reading the registry imports no pydantic (start-up time).
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal, Optional, Union, get_args

from pydantic import BeforeValidator, Field, model_validator

from pogo_cli.settings import Int, Real, Section, as_tuple, keyed, message

#: SB3's ``train_freq``: collect this many episodes or steps between updates.
TrainFreq = Annotated[tuple[Annotated[Int, Field(ge=1, le=1_000_000)], Literal["episode", "step"]],
                      BeforeValidator(as_tuple)]
#: Hidden layer widths of an SB3 policy (and critic), one to eight layers.
NetArch = Annotated[tuple[Annotated[Int, Field(ge=1, le=4096)], ...], BeforeValidator(as_tuple),
                    Field(min_length=1, max_length=8)]


class TD3Config(Section):
    """stable-baselines3 TD3 with every setting explicit (SB3 2.3+ changed several defaults)."""

    name: Literal["td3"]
    # How the gradient step is computed: SB3's own TD3.train ("sb3", the reference) or the
    # same update fused (pogo_cli/learners/fused_td3.py). Part of the experiment's identity.
    backend: Literal["sb3", "fused"]
    learning_rate: Real = Field(gt=0.0, le=1.0)
    learning_starts: Int = Field(ge=0, le=10_000_000)
    batch_size: Int = Field(ge=1, le=65_536)
    tau: Real = Field(gt=0.0, le=1.0)
    gamma: Real = Field(ge=0.0, le=1.0)
    train_freq: TrainFreq
    gradient_steps: Int = Field(ge=-1, le=1000)
    action_noise: Optional[Real] = Field(gt=0.0, le=10.0)  # sigma of Gaussian action noise
    policy_delay: Int = Field(ge=1, le=1000)
    target_policy_noise: Real = Field(ge=0.0, le=10.0)
    target_noise_clip: Real = Field(ge=0.0, le=10.0)
    buffer_size: Optional[Int] = Field(ge=1, le=10_000_000)  # None: one slot per episode
    net_arch: NetArch
    init_obs_dim: Optional[Int] = Field(ge=1, le=1_000_000)

    @model_validator(mode="after")
    def _some_gradient_steps(self) -> "TD3Config":
        if self.gradient_steps == 0:
            raise keyed("gradient_steps", "must be -1 (as many as env steps) or >= 1, got 0")
        return self


def _auto_or_number(value: Any, low: float, high: float, inclusive: bool = False):
    """``"auto"`` or a finite number in (low, high] (or [low, high]): SAC's entropy settings."""
    if value == "auto":
        return value
    ok = (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
          and (low <= value if inclusive else low < value) and value <= high)
    if not ok:
        bounds = f"[{low:g}, {high:g}]" if inclusive else f"({low:g}, {high:g}]"
        raise message(f"must be 'auto' or a number in {bounds}, got {value!r}")
    return float(value) + 0.0


class SACConfig(Section):
    """stable-baselines3 SAC, a step-level controller (task=control); every setting explicit."""

    name: Literal["sac"]
    backend: Literal["sb3"]  # SB3's own SAC.train (the only one; part of the identity, as TD3's)
    learning_rate: Real = Field(gt=0.0, le=1.0)
    buffer_size: Int = Field(ge=1, le=10_000_000)
    learning_starts: Int = Field(ge=0, le=10_000_000)
    batch_size: Int = Field(ge=1, le=65_536)
    tau: Real = Field(gt=0.0, le=1.0)
    gamma: Real = Field(ge=0.0, le=1.0)
    train_freq: TrainFreq
    gradient_steps: Int = Field(ge=1, le=1000)
    ent_coef: Annotated[Union[str, float], BeforeValidator(lambda v: _auto_or_number(v, 0.0, 100.0))]
    target_entropy: Annotated[Union[str, float], BeforeValidator(lambda v: _auto_or_number(v, -1e6, 1e6,
                                                                                          inclusive=True))]
    net_arch: NetArch


class PPOConfig(Section):
    """stable-baselines3 PPO, a step-level controller (task=control); every setting explicit."""

    name: Literal["ppo"]
    # SB3's PPO ("sb3", the reference: what every PPO experiment before the key ran) or the same
    # algorithm compiled with the env in JAX and vmapped over seeds (pogo_cli.learners.jax_ppo).
    backend: Literal["sb3", "jax"]
    # What the env steps (pogo_cli.tasks.control.jax_env.PHYSICS): the numba core (SB3's always; on
    # the JAX backend called through XLA's FFI, CPU only), or its XLA mirror (agent.backend=jax only:
    # what every JAX experiment before the key ran; a GPU needs it).
    physics: Literal["numba", "jax"]
    learning_rate: Real = Field(gt=0.0, le=1.0)
    n_steps: Int = Field(ge=2, le=1_000_000)
    batch_size: Int = Field(ge=2, le=1_000_000)
    n_epochs: Int = Field(ge=1, le=1000)
    gamma: Real = Field(ge=0.0, le=1.0)
    gae_lambda: Real = Field(ge=0.0, le=1.0)
    clip_range: Real = Field(gt=0.0, le=10.0)
    ent_coef: Real = Field(ge=0.0, le=100.0)
    vf_coef: Real = Field(ge=0.0, le=100.0)
    max_grad_norm: Real = Field(gt=0.0, le=1000.0)
    net_arch: NetArch

    @model_validator(mode="after")
    def _physics_of_backend(self) -> "PPOConfig":
        if self.backend == "sb3" and self.physics != "numba":
            raise keyed("physics", f"SB3's PPO steps the numba core; {self.physics} (the XLA mirror) needs "
                                   "agent.backend=jax")
        return self

    @model_validator(mode="after")
    def _whole_minibatches(self) -> "PPOConfig":
        # SB3 only warns, and trains on a truncated last minibatch each epoch.
        if self.batch_size > self.n_steps or self.n_steps % self.batch_size:
            raise keyed("batch_size", f"must divide n_steps ({self.n_steps}) into whole minibatches, "
                                      f"got {self.batch_size}")
        return self


class RandomConfig(Section):
    """Optuna's RandomSampler: independent uniform designs (seeded from the trial seed)."""

    name: Literal["random"]


class SobolConfig(Section):
    """Optuna's QMCSampler on a scrambled Sobol sequence (the scrambling is seeded from the trial seed)."""

    name: Literal["sobol"]
    qmc_type: Literal["sobol"]
    # An unscrambled Sobol sequence ignores the seed: every seed would try the same designs.
    scramble: Literal[True]


class GridConfig(Section):
    """A budget-matched grid (Optuna's GridSampler), visited in a seeded random order."""

    name: Literal["grid"]


class CmaEsConfig(Section):
    """Optuna's CmaEsSampler (the ``cmaes`` package), restarted IPOP-style by pogo."""

    name: Literal["cmaes"]
    n_startup_trials: Int = Field(ge=0, le=1_000_000)
    popsize: Optional[Int] = Field(ge=2, le=100_000)  # None: 4 + floor(3 ln d)
    use_separable_cma: bool
    with_margin: bool
    lr_adapt: bool
    restart_strategy: Literal["none", "ipop"]  # after a run converges or its state overflows
    inc_popsize: Int = Field(ge=1, le=100)  # IPOP: population factor per restart

    @model_validator(mode="after")
    def _optuna_combinations(self) -> "CmaEsConfig":
        # Optuna's CmaEsSampler refuses these in its constructor (at run time, in every seed).
        for key, other in (("lr_adapt", "use_separable_cma"), ("lr_adapt", "with_margin"),
                           ("with_margin", "use_separable_cma")):
            if getattr(self, key) and getattr(self, other):
                raise keyed(key, f"cannot be combined with agent.{other}=true (Optuna's "
                                 f"CmaEsSampler refuses it); set one of them to false")
        return self


class TPEConfig(Section):
    """Optuna's TPESampler."""

    name: Literal["tpe"]
    n_startup_trials: Int = Field(ge=0, le=1_000_000)
    n_ei_candidates: Int = Field(ge=1, le=100_000)
    multivariate: bool
    group: bool
    constant_liar: bool

    @model_validator(mode="after")
    def _group_needs_multivariate(self) -> "TPEConfig":
        if self.group and not self.multivariate:
            raise keyed("group", "needs agent.multivariate=true (Optuna's TPESampler groups "
                                 "the variables of one multivariate density)")
        return self


class GPConfig(Section):
    """Optuna's GPSampler (a Gaussian process with log-EI, on torch)."""

    name: Literal["gp"]
    n_startup_trials: Int = Field(ge=0, le=1_000_000)
    deterministic_objective: bool
    # Its cost per trial grows roughly with the cube of the trials so far, so
    # it may spend fewer evaluations than ``episodes``; null: ``episodes``.
    max_evaluations: Optional[Int] = Field(ge=1, le=100_000)


class NSGA2Config(Section):
    """Optuna's NSGAIISampler: a genetic algorithm with non-dominated sorting (Deb et al. 2002)."""

    name: Literal["nsga2"]
    population_size: Int = Field(ge=2, le=100_000)
    mutation_prob: Optional[Real] = Field(ge=0.0, le=1.0)  # None: 1 / number of variables
    crossover_prob: Real = Field(ge=0.0, le=1.0)
    swapping_prob: Real = Field(ge=0.0, le=1.0)


class MOTPEConfig(Section):
    """Optuna's TPESampler on several objectives (MOTPE, Ozaki et al. 2020)."""

    name: Literal["motpe"]
    n_startup_trials: Int = Field(ge=0, le=1_000_000)
    n_ei_candidates: Int = Field(ge=1, le=100_000)
    multivariate: bool


#: Learners behind one ``agent`` group, told apart by ``name``.
AgentConfig = Annotated[Union[TD3Config, SACConfig, PPOConfig, RandomConfig, SobolConfig, GridConfig,
                              CmaEsConfig, TPEConfig, GPConfig, NSGA2Config, MOTPEConfig],
                        Field(discriminator="name")]
#: The agent names the union accepts (pogo_cli.learners registers what each one is).
AGENT_NAMES = tuple(get_args(model.model_fields["name"].annotation)[0]
                    for model in get_args(get_args(AgentConfig)[0]))
