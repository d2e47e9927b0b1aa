"""The one config schema (pydantic v2): types, ranges and cross-field rules.

Defaults live in ``conf/`` YAML only: every field here is required, so a key
missing from a preset is reported, never silently filled in. Types are
strict (a string is not a number, a bool is not an integer), NaN and infinity
are refused, unknown keys are refused, and every number has a range: the
range in which the simulator is accurate to 1e-8 m at a bounded cost, or in
which the learner is meaningful. The numeric ranges are written once, in
:data:`RANGES`-style constants below, and docs/configuration.md's table is checked
against them by a test.

:func:`validate` turns a composed config (a plain mapping) into a frozen
:class:`PogoConfig`; a failure is a :class:`~pogo_cli.errors.UsageError`
with one line naming the dotted key. ``PogoConfig.model_dump()`` is the
normalised config: ``episodes=3.0`` and ``episodes=3``, or ``11520`` and
``11520.0`` for a float key, dump identically, so they hash identically.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal, Mapping, Optional, Union, get_args

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    TypeAdapter,
    ValidationError,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from pogo_cli.core.rewards import CONTROL_ALIASES, identity_spelling
from pogo_cli.errors import UsageError
from pogo_cli.physics.outcomes import NAMES as OUTCOME_NAMES
from pogo_cli.physics.outcomes import NONNEGATIVE_NAMES as OUTCOME_NONNEGATIVE
from pogo_cli.physics.stepping import MAX_CONTACT_STEPS, contact_steps
from pogo_cli.tasks import TASKS, is_codesign, task_kind


def _integral(value: Any) -> Any:
    # Hydra reads `episodes=1e3` or `3.0` as a float; an integral float means
    # that integer. Anything else is left for the strict int check to refuse.
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        return int(value)
    return value


#: A strict integer that also accepts integral floats (3.0 -> 3).
Int = Annotated[int, BeforeValidator(_integral)]
def _positive_zero(value: float) -> float:
    # -0.0 == 0.0, but it dumps as "-0.0" and would hash as another experiment.
    return value + 0.0


#: A strict, finite float (ints are accepted and become floats; -0.0 becomes 0.0).
Real = Annotated[float, AfterValidator(_positive_zero)]


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


def _keyed(key: str, message: str) -> PydanticCustomError:
    """A cross-field error reported at ``<section>.<key>``."""
    return PydanticCustomError("pogo_keyed", "{message}", {"key": key, "message": message})


# -- the simulator's valid range ------------------------------------------------
# Each bound is where the model is still a pogo stick the simulator resolves to
# 1e-8 m against scipy; the contact step is chosen from the stiffness and
# damping (physics.stepping), and the total work per design is capped by
# MAX_CONTACT_STEPS (a cross-field rule below).

SPRING_K_MAX = 1.0e6  # N/m: 87x the paper's stiffest design
ZETA_MAX = 10.0  # damping ratio: 70x the paper's broad space, far past critical


class ModelConfig(_Section):
    """Physical constants of the monopode, its nominal design and the simulation grid.

    Units: kg, m/s^2, N/m^3, m, s; ``spring_k`` (alpha) in N/m, ``zeta`` dimensionless.
    The design space's variables override ``spring_k``, ``zeta`` or any other
    numeric key per design; a key that is not a variable keeps this value.
    """

    spring_k: Real = Field(ge=0.0, le=SPRING_K_MAX)
    zeta: Real = Field(ge=0.0, le=ZETA_MAX)
    rod_mass: Real = Field(ge=0.001, le=1000.0)
    actuator_mass: Real = Field(ge=0.001, le=1000.0)
    gravity: Real = Field(gt=0.0, le=100.0)
    spring_cubic: Real = Field(ge=0.0, le=1.0e10)
    compression_limit: Real = Field(ge=1.0e-4, le=0.1)
    actuator_max_accel: Real = Field(ge=0.001, le=1.0e4)
    actuator_max_velocity: Real = Field(ge=0.001, le=100.0)
    duration: Real = Field(ge=0.001, le=10.0)
    sample_interval: Real = Field(ge=1.0e-5, le=0.1)

    @model_validator(mode="after")
    def _whole_samples(self) -> "ModelConfig":
        steps = self.duration / self.sample_interval
        if abs(steps - round(steps)) > 1e-9 * steps or round(steps) < 1:
            raise _keyed("sample_interval",
                         f"must divide model.duration into whole samples, got "
                         f"{self.duration!r} / {self.sample_interval!r}")
        return self


class CommandConfig(_Section):
    """The stutter-jump command: strokes in m, pause between the moves in s."""

    stroke_down: Real = Field(ge=0.0, le=1.0)
    stroke_up: Real = Field(ge=0.0, le=1.0)
    pause: Real = Field(ge=0.0, le=10.0)


#: Keys of ``model`` that are not design parameters: they define the
#: simulation grid (and so the observation's size), not the robot.
NOT_DESIGNABLE = ("model.duration", "model.sample_interval")


class VariableConfig(_Section):
    """One design variable: a numeric key of ``model`` or ``command`` and its bounds (in its unit)."""

    target: str = Field(pattern=r"^(model|command)\.[a-z_]+$")
    low: Real
    high: Real
    unit: str = Field(max_length=20)

    @model_validator(mode="after")
    def _bounds(self) -> "VariableConfig":
        if self.target in NOT_DESIGNABLE:
            raise _keyed("target", f"{self.target} sets the simulation grid, not the design; choose a "
                                   f"key of model or command ({', '.join(designable_targets())})")
        section, _, key = self.target.partition(".")
        model = {"model": ModelConfig, "command": CommandConfig}[section]
        if key not in model.model_fields:
            raise _keyed("target", f"unknown target {self.target!r} (valid: "
                                   f"{', '.join(designable_targets())})")
        if self.low > self.high:
            raise PydanticCustomError(
                "pogo_message", "{message}",
                {"message": f"low ({self.low!r}) is greater than high ({self.high!r})"})
        if self.low == self.high:
            raise PydanticCustomError(
                "pogo_message", "{message}",
                {"message": f"low and high are both {self.low!r}: an empty range; drop the variable "
                            f"and set {self.target} instead"})
        # The bounds must lie in the target's own accepted range.
        adapter = _field_adapter(model, key)
        for end in ("low", "high"):
            try:
                adapter.validate_python(getattr(self, end))
            except ValidationError as exc:
                raise _keyed(end, _describe(exc.errors(include_url=False)[0])
                             + f" (the range of {self.target})") from None
        return self


def _field_adapter(model: type[BaseModel], key: str) -> TypeAdapter:
    """A validator for one field of a section, with its type and range."""
    field = model.model_fields[key]
    return TypeAdapter(Annotated[field.annotation, field],
                       config=ConfigDict(strict=True, allow_inf_nan=False))


def designable_targets() -> list[str]:
    """Every key a design variable may set."""
    return [f"{section}.{key}" for section, model in (("model", ModelConfig), ("command", CommandConfig))
            for key in model.model_fields if f"{section}.{key}" not in NOT_DESIGNABLE]


class SpaceConfig(_Section):
    """A named set of design variables, each keyed by its name: ``space.<name>.low/high``.

    The variables' order (as in the YAML, then as added) is the order of the
    action's components.
    """

    model_config = ConfigDict(extra="allow", frozen=True, strict=True, allow_inf_nan=False)
    __pydantic_extra__: dict[str, VariableConfig]

    name: str = Field(min_length=1, max_length=100)

    @model_validator(mode="after")
    def _variables(self) -> "SpaceConfig":
        variables = self.variables
        if not variables:
            raise PydanticCustomError("pogo_message", "{message}",
                                      {"message": "no design variables (give at least one, e.g. "
                                                  "space.spring_k={target:model.spring_k,low:0,"
                                                  "high:11520,unit:N/m})"})
        seen: dict[str, str] = {}
        for name, variable in variables.items():
            if not name.isidentifier():
                raise _keyed(name, "a variable name must be an identifier (letters, digits, _)")
            if variable.target in seen:
                raise _keyed(name, f"sets {variable.target} like space.{seen[variable.target]}; "
                                   "each key can be one variable only")
            seen[variable.target] = name
        return self

    @property
    def variables(self) -> dict[str, VariableConfig]:
        return dict(self.__pydantic_extra__ or {})


class HeightReward(_Section):
    """R1: the max height in m."""

    name: Literal["height"]


class TargetReward(_Section):
    """R2 = 1 / (|R1 - x_s| / x_s + 1), x_s in m."""

    name: Literal["target"]
    target_height: Real = Field(gt=0.0, le=100.0)


class EfficiencyReward(_Section):
    """Max height per joule of actuator energy (m/J), from the simulation's outcomes."""

    name: Literal["efficiency"]


class ObjectiveConfig(_Section):
    """One objective of a multi-objective reward: an outcome, its direction, and the hypervolume
    reference point's coordinate on it, in the outcome's unit (a worst acceptable value:
    below every point of interest for a maximised outcome, above it for a minimised one)."""

    name: Annotated[str, Field(min_length=1, max_length=50, pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")]
    outcome: Literal[OUTCOME_NAMES]
    direction: Literal["maximize", "minimize"]
    reference: Real


def _refuse_named_reward(name: str) -> None:
    # height, target and efficiency are the rewards of those names: another reward taking
    # one would look like it in every table and experiment name.
    if name in ("height", "target", "efficiency"):
        raise _keyed("name", f"{name!r} is the name of pogo's own {name} reward; give this reward a name of its own")


#: A preset's own reward name: it names experiments and figure files.
RewardName = Annotated[str, Field(min_length=1, max_length=50, pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")]


class OutcomeReward(_Section):
    """One outcome as the reward, maximised or minimised (a minimised outcome's reward is its
    negative, since every learner maximises). A new reward on an outcome is only a preset."""

    name: RewardName
    outcome: Literal[OUTCOME_NAMES]
    direction: Literal["maximize", "minimize"]

    @model_validator(mode="after")
    def _own_name(self) -> "OutcomeReward":
        _refuse_named_reward(self.name)
        return self


#: Outcomes that are never negative (a time, a compression, a max or an integral of an absolute value):
#: the registry's (physics.outcomes).
NONNEGATIVE_OUTCOMES = OUTCOME_NONNEGATIVE


class ParetoReward(_Section):
    """Several objectives at once (e.g. height maximised, energy minimised): learners look
    for the Pareto front, and the report measures it by hypervolume and IGD+."""

    name: RewardName
    objectives: Annotated[tuple[ObjectiveConfig, ...],
                          BeforeValidator(lambda v: tuple(v) if isinstance(v, list) else v),
                          Field(min_length=2, max_length=8)]

    @model_validator(mode="after")
    def _distinct(self) -> "ParetoReward":
        _refuse_named_reward(self.name)
        for key in ("name", "outcome"):
            values = [getattr(o, key) for o in self.objectives]
            repeated = sorted({v for v in values if values.count(v) > 1})
            if repeated:
                raise _keyed("objectives", f"each objective needs its own {key}; {repeated[0]!r} is repeated")
        from pogo_cli.physics.outcomes import UNITS

        for i, o in enumerate(self.objectives):
            # The hypervolume counts only points strictly better than the reference on every
            # objective: below the least value an outcome can take, no design ever is.
            if o.direction == "minimize" and o.outcome in NONNEGATIVE_OUTCOMES and o.reference <= 0.0:
                unit = UNITS[o.outcome]
                raise _keyed(f"objectives.{i}.reference",
                             f"{o.reference!r} {unit}: {o.outcome} is never below 0 {unit}, so no design is better "
                             f"than this reference and every hypervolume would be 0; give the worst {o.outcome} "
                             f"worth counting (above 0 {unit})")
        return self


#: The paper's rewards and efficiency, by name; any other reward is told by its keys.
_NAMED_REWARDS = ("height", "target", "efficiency")


def reward_kind(section: Any) -> str | None:
    """Which reward model a ``reward`` section is: a named one (its name), ``objectives``
    (several) or ``outcome`` (one outcome, maximised or minimised)."""
    if isinstance(section, BaseModel):
        section = section.model_dump()
    if not isinstance(section, Mapping):
        return None
    if "objectives" in section:
        return "objectives"
    if "outcome" in section:
        return "outcome"
    name = section.get("name")
    return name if isinstance(name, str) else None


RewardConfig = Annotated[Union[Annotated[HeightReward, Tag("height")], Annotated[TargetReward, Tag("target")],
                               Annotated[EfficiencyReward, Tag("efficiency")], Annotated[OutcomeReward, Tag("outcome")],
                               Annotated[ParetoReward, Tag("objectives")]],
                         Discriminator(reward_kind)]


def _as_tuple(value: Any) -> Any:
    # YAML and Hydra give lists; a frozen config holds tuples.
    if isinstance(value, list):
        return tuple(value)
    return value


class TD3Config(_Section):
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
    train_freq: Annotated[tuple[Annotated[Int, Field(ge=1, le=1_000_000)], Literal["episode", "step"]],
                          BeforeValidator(_as_tuple)]
    gradient_steps: Int = Field(ge=-1, le=1000)
    action_noise: Optional[Real] = Field(gt=0.0, le=10.0)  # sigma of Gaussian action noise
    policy_delay: Int = Field(ge=1, le=1000)
    target_policy_noise: Real = Field(ge=0.0, le=10.0)
    target_noise_clip: Real = Field(ge=0.0, le=10.0)
    buffer_size: Optional[Int] = Field(ge=1, le=10_000_000)  # None: one slot per episode
    net_arch: Annotated[tuple[Annotated[Int, Field(ge=1, le=4096)], ...], BeforeValidator(_as_tuple),
                        Field(min_length=1, max_length=8)]
    init_obs_dim: Optional[Int] = Field(ge=1, le=1_000_000)

    @model_validator(mode="after")
    def _some_gradient_steps(self) -> "TD3Config":
        if self.gradient_steps == 0:
            raise _keyed("gradient_steps", "must be -1 (as many as env steps) or >= 1, got 0")
        return self


def _auto_or_number(value: Any, low: float, high: float, inclusive: bool = False):
    """``"auto"`` or a finite number in (low, high] (or [low, high]): SAC's entropy settings."""
    if value == "auto":
        return value
    ok = (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
          and (low <= value if inclusive else low < value) and value <= high)
    if not ok:
        bounds = f"[{low:g}, {high:g}]" if inclusive else f"({low:g}, {high:g}]"
        raise PydanticCustomError("pogo_message", "{message}",
                                  {"message": f"must be 'auto' or a number in {bounds}, got {value!r}"})
    return float(value) + 0.0


class SACConfig(_Section):
    """stable-baselines3 SAC, a step-level controller (task=control); every setting explicit."""

    name: Literal["sac"]
    backend: Literal["sb3"]  # SB3's own SAC.train (the only one; part of the identity, as TD3's)
    learning_rate: Real = Field(gt=0.0, le=1.0)
    buffer_size: Int = Field(ge=1, le=10_000_000)
    learning_starts: Int = Field(ge=0, le=10_000_000)
    batch_size: Int = Field(ge=1, le=65_536)
    tau: Real = Field(gt=0.0, le=1.0)
    gamma: Real = Field(ge=0.0, le=1.0)
    train_freq: Annotated[tuple[Annotated[Int, Field(ge=1, le=1_000_000)], Literal["episode", "step"]],
                          BeforeValidator(_as_tuple)]
    gradient_steps: Int = Field(ge=1, le=1000)
    ent_coef: Annotated[Union[str, float], BeforeValidator(lambda v: _auto_or_number(v, 0.0, 100.0))]
    target_entropy: Annotated[Union[str, float], BeforeValidator(lambda v: _auto_or_number(v, -1e6, 1e6,
                                                                                          inclusive=True))]
    net_arch: Annotated[tuple[Annotated[Int, Field(ge=1, le=4096)], ...], BeforeValidator(_as_tuple),
                        Field(min_length=1, max_length=8)]


class PPOConfig(_Section):
    """stable-baselines3 PPO, a step-level controller (task=control); every setting explicit."""

    name: Literal["ppo"]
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
    net_arch: Annotated[tuple[Annotated[Int, Field(ge=1, le=4096)], ...], BeforeValidator(_as_tuple),
                        Field(min_length=1, max_length=8)]

    @model_validator(mode="after")
    def _whole_minibatches(self) -> "PPOConfig":
        # SB3 only warns, and trains on a truncated last minibatch each epoch.
        if self.batch_size > self.n_steps or self.n_steps % self.batch_size:
            raise _keyed("batch_size", f"must divide n_steps ({self.n_steps}) into whole minibatches, "
                                       f"got {self.batch_size}")
        return self


class RandomConfig(_Section):
    """Optuna's RandomSampler: independent uniform designs (seeded from the trial seed)."""

    name: Literal["random"]


class SobolConfig(_Section):
    """Optuna's QMCSampler on a scrambled Sobol sequence (the scrambling is seeded from the trial seed)."""

    name: Literal["sobol"]
    qmc_type: Literal["sobol"]
    # An unscrambled Sobol sequence ignores the seed: every seed would try the same designs.
    scramble: Literal[True]


class GridConfig(_Section):
    """A budget-matched grid (Optuna's GridSampler), visited in a seeded random order."""

    name: Literal["grid"]


class CmaEsConfig(_Section):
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
                raise _keyed(key, f"cannot be combined with agent.{other}=true (Optuna's "
                                  f"CmaEsSampler refuses it); set one of them to false")
        return self


class TPEConfig(_Section):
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
            raise _keyed("group", "needs agent.multivariate=true (Optuna's TPESampler groups "
                                  "the variables of one multivariate density)")
        return self


class GPConfig(_Section):
    """Optuna's GPSampler (a Gaussian process with log-EI, on torch)."""

    name: Literal["gp"]
    n_startup_trials: Int = Field(ge=0, le=1_000_000)
    deterministic_objective: bool
    # Its cost per trial grows roughly with the cube of the trials so far, so
    # it may spend fewer evaluations than ``episodes``; null: ``episodes``.
    max_evaluations: Optional[Int] = Field(ge=1, le=100_000)


class NSGA2Config(_Section):
    """Optuna's NSGAIISampler: a genetic algorithm with non-dominated sorting (Deb et al. 2002)."""

    name: Literal["nsga2"]
    population_size: Int = Field(ge=2, le=100_000)
    mutation_prob: Optional[Real] = Field(ge=0.0, le=1.0)  # None: 1 / number of variables
    crossover_prob: Real = Field(ge=0.0, le=1.0)
    swapping_prob: Real = Field(ge=0.0, le=1.0)


class MOTPEConfig(_Section):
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


class LocalLauncher(_Section):
    """Seeds on ``n_jobs`` loky worker processes of this machine."""

    name: Literal["local"]


#: A Dask scheduler address pogo can reach: tcp://HOST:PORT, HOST a name, an IPv4
#: address or a bracketed IPv6 address ([::1]); ucx:// too where distributed-ucxx is installed.
DASK_ADDRESS = r"^(?P<scheme>[A-Za-z][A-Za-z0-9+.-]*)://(?P<rest>\S+)$"
_HOSTNAME = (r"(?=.{1,253}$)[A-Za-z0-9_](?:[A-Za-z0-9_-]{0,61}[A-Za-z0-9_])?"
             r"(?:\.[A-Za-z0-9_](?:[A-Za-z0-9_-]{0,61}[A-Za-z0-9_])?)*\.?")


def dask_address_problem(address: str) -> str | None:
    """Why a Dask scheduler address cannot work from pogo (None: it can)."""
    import importlib.util
    import ipaddress
    import re

    match = re.fullmatch(DASK_ADDRESS, address)
    if match is None:
        return f"expected tcp://HOST:PORT, got {address!r}"
    scheme, rest = match.group("scheme").lower(), match.group("rest")
    use = "use tcp://HOST:PORT"
    if scheme == "tls":
        return f"tls:// needs TLS certificates, which pogo does not configure; {use}"
    if scheme == "inproc":
        return f"inproc:// reaches only a scheduler inside this process; {use}"
    if scheme == "ucx" and importlib.util.find_spec("distributed_ucxx") is None:
        return f"ucx:// needs UCX (the distributed-ucxx package), which is not installed; {use}"
    if scheme not in ("tcp", "ucx"):
        return f"unknown protocol {scheme}://; {use}"
    if rest.startswith("["):
        host, bracket, port_part = rest[1:].partition("]")
        try:
            ipaddress.IPv6Address(host)
        except ValueError:
            return f"not an IPv6 address in brackets: [{host}{bracket}"
        if port_part and not port_part.startswith(":"):
            return f"expected {scheme}://[IPV6]:PORT, got {address!r}"
        has_port, port = bool(port_part), port_part[1:]
    else:
        if rest.count(":") > 1:
            return f"an IPv6 address goes in brackets, e.g. {scheme}://[::1]:8786"
        host, colon, port = rest.partition(":")
        has_port = bool(colon)
        if re.fullmatch(r"[0-9.]+", host):
            try:
                ipaddress.IPv4Address(host)
            except ValueError:
                return f"{host!r} is not an IPv4 address"
        elif not re.fullmatch(_HOSTNAME, host):
            return f"{host!r} is not a host name or IP address"
    if not has_port:
        return f"no port in {address!r}; give {scheme}://HOST:PORT (a Dask scheduler listens on 8786 by default)"
    if not re.fullmatch(r"[0-9]{1,5}", port) or not 1 <= int(port) <= 65535:
        return f"the port must be 1-65535, got {port!r}"
    return None


class DaskLauncher(_Section):
    """Seeds as futures on an existing Dask distributed cluster (``n_jobs`` is not used)."""

    name: Literal["dask"]
    address: Optional[Annotated[str, Field(max_length=500)]]
    connect_timeout_s: Real = Field(gt=0.0, le=3600.0)

    @model_validator(mode="after")
    def _address_given(self) -> "DaskLauncher":
        if self.address is None:
            raise _keyed("address", "required with launcher=dask, e.g. launcher.address=tcp://HOST:8786")
        problem = dask_address_problem(self.address)
        if problem is not None:
            raise _keyed("address", problem)
        return self


LauncherConfig = Annotated[Union[LocalLauncher, DaskLauncher], Field(discriminator="name")]


class SeedsConfig(_Section):
    count: Int = Field(ge=1, le=10_000)
    base: Int = Field(ge=0, le=2**63 - 1)


class EnvConfig(_Section):
    observation: Literal["sums", "series"]


class ControlConfig(_Section):
    """The step-level control task (pogo_cli.tasks.control): a policy drives the actuator every ``dt`` s.

    The actuator's limits A and V are the model's (actuator_max_accel,
    actuator_max_velocity); its travel is x_a in [-travel, 0] m.
    """

    name: str = Field(min_length=1, max_length=100)
    dt: Real = Field(ge=1.0e-4, le=1.0)                 # s, control period
    horizon: Real = Field(gt=0.0, le=100.0)             # s, episode length
    travel: Real = Field(gt=0.0, le=1.0)                # m, the actuator's travel below x_a = 0
    actuator_start: Real = Field(ge=-1.0, le=0.0)       # m, x_a at the (evaluation) start
    actuator_start_training: Literal["fixed", "uniform"]  # uniform: anywhere in the travel
    rod_start: Literal["rest", "static"]                # x = 0, or the static compression -m_t g / k
    landings: Optional[Int] = Field(ge=1, le=1000)      # end after this many landings (None: never)
    reward: Literal["max_height", "step_height", "efficiency", "apex"]  # core.rewards.CONTROL_REWARDS
    height_scale: Real = Field(gt=0.0, le=100.0)        # m, the observation's unit of rod height
    observe_design: bool                                 # append the design's normalised variables
    # Model keys (ModelConfig's names and units) that only the control task applies over
    # ``model`` (co-design too, which builds on it): a preset's physics (control=crawlab's
    # g, A, V, linear spring) never reaches the design task. Left out of every dump, hence
    # of every identity and stored config: PogoConfig.model, already merged for task=control,
    # holds the effective values, as 0.8.0 stored them (hashes unchanged). A stored config
    # never holds it (its model is already the effective one), so one without it reads as {}
    # (_stored_without_model); a composed config always has it (conf/control/*.yaml).
    model: dict[str, Any] = Field(exclude=True)

    @model_validator(mode="before")
    @classmethod
    def _stored_without_model(cls, values: Any) -> Any:
        if isinstance(values, Mapping) and "model" not in values:
            return {**values, "model": {}}
        return values

    @field_validator("reward", mode="before")
    @classmethod
    def _old_reward_spelling(cls, value: Any) -> Any:
        # control.reward=height (0.7 to 0.9) is today's step_height: one name, one meaning.
        return CONTROL_ALIASES.get(value, value) if isinstance(value, str) else value

    @field_validator("model", mode="before")
    @classmethod
    def _model_keys(cls, value: Any) -> Any:
        if not isinstance(value, Mapping):
            return value  # the dict type's own error
        checked = {}
        for key, item in value.items():
            if key not in ModelConfig.model_fields:
                raise _keyed(str(key), f"not a model key (valid: {', '.join(ModelConfig.model_fields)})")
            try:
                checked[key] = _field_adapter(ModelConfig, key).validate_python(item)
            except ValidationError as exc:
                raise _keyed(key, _describe(exc.errors(include_url=False)[0])) from None
        return checked

    @model_validator(mode="after")
    def _within_travel(self) -> "ControlConfig":
        if self.actuator_start < -self.travel:
            raise _keyed("actuator_start", f"{self.actuator_start!r} m is outside the travel "
                                           f"[{-self.travel!r}, 0] m (control.travel)")
        return self


class NoCodesign(_Section):
    """No concurrent design: a controller on the model's one design (task=control), or the design task."""

    name: Literal["none"]

    def controller_budget(self, cfg: "PogoConfig", steps: int) -> tuple[int, int, str, str]:
        """(a controller's training steps, its longest uninterrupted chunk, where they come from,
        how to raise them) for the controller-update check: here ``episodes`` whole episodes."""
        budget = cfg.budget * steps
        return budget, budget, f"the budget of {budget} env steps (episodes={cfg.budget} x {steps} steps)", \
            "raise episodes"

    def longest_rollout(self, chunk: int) -> int:
        """The longest PPO rollout that fits a training chunk: SB3 collects a whole rollout past the
        control task's budget."""
        return chunk


class _CodesignMethod(_Section):
    """What every concurrent-design method shares: its budget of simulated env steps per seed
    (every env step of training and every step of a design-evaluation rollout counts)."""

    steps: Int = Field(ge=1, le=100_000_000)

    def check(self, cfg: "PogoConfig", steps: int) -> None:
        """The method's own rules on a config whose episodes take ``steps`` env steps."""

    def controller_budget(self, cfg: "PogoConfig", steps: int) -> tuple[int, int, str, str]:
        """As :meth:`NoCodesign.controller_budget`: here the whole ``codesign.steps``."""
        return self.steps, self.steps, f"the budget of codesign.steps={self.steps} env steps", "raise codesign.steps"

    def longest_rollout(self, chunk: int) -> int:
        """A co-design ledger stops a rollout at its chunk's last step, before the rollout is
        stored: one step short of the chunk."""
        return chunk - 1


class AlternatingCodesign(_CodesignMethod):
    """The authors' follow-up loop (docs/study.md): a controller trains on the current design; every
    ``design_every`` of its env steps a fresh design learner (``designer``, any of pogo's design
    learners) spends ``designer_evaluations`` deterministic rollouts of the frozen controller
    choosing the next design."""

    name: Literal["alternating"]
    design_every: Int = Field(ge=1, le=100_000_000)
    # The current design is evaluated first: one evaluation could only keep it.
    designer_evaluations: Int = Field(ge=2, le=1_000_000)
    designer: AgentConfig

    @model_validator(mode="before")
    @classmethod
    def _design_learner(cls, data: Any) -> Any:
        # Before the designer's own keys are checked: `codesign.designer.name=ppo` on a design
        # learner's keys would otherwise report PPO's first missing key.
        from pogo_cli.learners import LEARNERS

        designer = data.get("designer") if isinstance(data, Mapping) else None
        name = designer.get("name") if isinstance(designer, Mapping) else None
        designs = TASKS["design"].learner_task  # what a learner of designs says it learns
        if isinstance(name, str) and name in LEARNERS and designs not in LEARNERS[name].tasks:
            able = ", ".join(n for n in AGENT_NAMES if designs in LEARNERS[n].tasks)
            raise _keyed("designer.name", f"{name} trains controllers, not designs; use one of {able}")
        return data

    def check(self, cfg: "PogoConfig", steps: int) -> None:
        c = self
        if c.designer_evaluations * steps >= c.steps:
            raise UsageError(f"codesign.designer_evaluations: {c.designer_evaluations} rollouts of "
                             f"{steps} steps leave no training in codesign.steps ({c.steps})")
        if c.steps - min(c.design_every, c.steps) <= c.designer_evaluations * steps:
            raise UsageError(f"codesign.design_every: {c.design_every} training steps, then "
                             f"{c.designer_evaluations} rollouts of {steps} steps, leave no room in codesign.steps "
                             f"({c.steps}) for a design update with training after it")
        starts = getattr(c.designer, "learning_starts", None)  # TD3's random designs per update
        if starts is not None and starts >= c.designer_evaluations - 1:
            raise UsageError(f"codesign.designer.learning_starts: {starts} random designs "
                             f"of the {c.designer_evaluations - 1} TD3 chooses per update leave it nothing to "
                             f"learn; set it below {c.designer_evaluations - 1}")

    def controller_budget(self, cfg: "PogoConfig", steps: int) -> tuple[int, int, str, str]:
        chunks = alternating_training_chunks(self.steps, self.design_every, self.designer_evaluations * steps)
        budget, chunk = sum(chunks), max(chunks)
        where = (f"the controller's {budget} training steps of codesign.steps={self.steps} "
                 f"(in chunks of at most {chunk}: codesign.design_every)")
        return budget, chunk, where, "raise codesign.steps or codesign.design_every"


class DistributionCodesign(_CodesignMethod):
    """Schaff et al. 2019: a Gaussian over the normalised design, one design sampled per episode,
    one design-conditioned policy; every ``update_episodes`` episodes the mean and log-std take a
    score-function gradient step of the episode returns (normalised over the batch)."""

    name: Literal["distribution"]
    update_episodes: Int = Field(ge=2, le=1_000_000)
    learning_rate: Real = Field(gt=0.0, le=10.0)     # per normalised unit and return std
    init_std: Real = Field(gt=0.0, le=10.0)          # normalised design units ([-1, 1] is 2 wide)
    min_std: Real = Field(gt=0.0, le=10.0)

    @model_validator(mode="after")
    def _std_order(self) -> "DistributionCodesign":
        if self.min_std > self.init_std:
            raise _keyed("min_std", f"must be <= init_std ({self.init_std!r}), got {self.min_std!r}")
        return self

    def check(self, cfg: "PogoConfig", steps: int) -> None:
        if not cfg.control.observe_design:
            raise UsageError("control.observe_design: codesign=distribution trains one design-conditioned policy; "
                             "it must observe the design (true)")


class NestedCodesign(_CodesignMethod):
    """The classical baseline: an outer CMA-ES over the normalised design; each candidate gets a
    fresh controller trained for ``inner_steps`` env steps, judged by one deterministic rollout."""

    name: Literal["nested"]
    inner_steps: Int = Field(ge=1, le=100_000_000)
    popsize: Optional[Int] = Field(ge=2, le=10_000)  # None: 4 + floor(3 ln d)
    sigma0: Real = Field(gt=0.0, le=10.0)             # normalised design units

    def check(self, cfg: "PogoConfig", steps: int) -> None:
        if self.inner_steps + steps > self.steps:
            raise UsageError(f"codesign.inner_steps: {self.inner_steps} training steps and one "
                             f"{steps}-step evaluation exceed codesign.steps ({self.steps})")

    def controller_budget(self, cfg: "PogoConfig", steps: int) -> tuple[int, int, str, str]:
        where = f"each candidate's codesign.inner_steps={self.inner_steps} training steps"
        return self.inner_steps, self.inner_steps, where, "raise codesign.inner_steps"


class AsActionCodesign(_CodesignMethod):
    """Hardware as action: each episode's first env step chooses the design (the policy's action,
    normalised), then the same policy controls it; the design step counts as an env step."""

    name: Literal["as-action"]


#: Concurrent-design methods behind the ``codesign`` group (pogo_cli.codesign), told apart by ``name``.
CodesignConfig = Annotated[Union[NoCodesign, AlternatingCodesign, DistributionCodesign, NestedCodesign,
                                 AsActionCodesign], Field(discriminator="name")]


#: Replay memory pogo lets one seed use (bytes): the `series` observation
#: stores 2 x 4 x n_samples float32 per episode.
MAX_REPLAY_BYTES = 4 * 2**30


def _unsafe_file_name(name: str) -> bool:
    """Whether ``name`` has a path separator, or a control, invisible-format or undecodable character."""
    import unicodedata

    return any(c in "/\\" or unicodedata.category(c) in ("Cc", "Cf", "Cs") for c in name)


class PogoConfig(_Section):
    """The whole resolved config of one experiment."""

    name: Optional[str] = Field(min_length=1, max_length=200)
    seeds: SeedsConfig
    episodes: Int = Field(ge=1, le=1_000_000)
    n_jobs: Int = Field(ge=1, le=1024)
    env: EnvConfig
    task: Literal["design", "control"]
    control: ControlConfig
    codesign: CodesignConfig
    model: ModelConfig
    command: CommandConfig
    space: SpaceConfig
    reward: RewardConfig
    agent: AgentConfig
    launcher: LauncherConfig

    @model_validator(mode="before")
    @classmethod
    def _control_physics(cls, data: Any) -> Any:
        # task=control: control.model's keys win over model's (docs/results/control.md, "Presets");
        # the design task never reads them. Merged before validation, so every check and
        # every dump of a control experiment sees the model its episodes simulate.
        if isinstance(data, Mapping) and task_kind(data).controls:
            control, model = data.get("control"), data.get("model")
            if isinstance(control, Mapping) and isinstance(model, Mapping) \
                    and isinstance(control.get("model"), Mapping):
                preset = {k: v for k, v in control["model"].items() if k in ModelConfig.model_fields}
                data = {**data, "model": {**model, **preset}}
        return data

    @property
    def control_model(self) -> ModelConfig:
        """The model the control task simulates: ``model`` with ``control.model`` over it
        (``model`` itself for task=control, where they are already merged)."""
        if not self.control.model or task_kind(self).controls:
            return self.model
        return ModelConfig.model_validate({**self.model.model_dump(), **self.control.model})

    @model_validator(mode="after")
    def _cross_field(self) -> "PogoConfig":
        check_space_cost(self.model, self.space)
        if self.name is not None and not self.name.strip():
            raise UsageError(f"name: expected a non-empty string, got {self.name!r}")
        if self.name is not None and _unsafe_file_name(self.name):  # reports name files after it
            raise UsageError(f"name: must be usable in a file name (no /, \\ or control "
                             f"characters), got {self.name!r}")
        from pogo_cli.learners import learner

        kind = task_kind(self)
        if is_codesign(self):
            self._check_codesign()
        tasks = learner(self.agent.name).tasks
        if kind.learner_task not in tasks:
            able = ", ".join(n for n in AGENT_NAMES if kind.learner_task in learner(n).tasks)
            what = "trains a controller" if tasks == ("control",) else "searches designs"
            raise UsageError(f"agent: {self.agent.name} {what} (task={'|'.join(tasks)}); task={self.task} "
                             f"takes agent={able}")
        if kind.controls:
            from pogo_cli.physics.params import ModelParams
            from pogo_cli.tasks.control.task import ControlSettings, check_settings

            check_settings(ModelParams(**self.model.model_dump()), ControlSettings.from_config(self.control))
            self._check_controller_updates()
        elif isinstance(self.agent, TD3Config):
            self._check_replay()
        return self

    def _check_codesign(self) -> None:
        """A co-design method needs the control task, a space of model keys, and a budget of at
        least one episode; the space's worst corner must fit the control horizon's step budget."""
        method = self.codesign.name
        if not task_kind({"task": self.task}).controls:
            raise UsageError(f"codesign: {method} learns a controller with the design; add task=control")
        for name, variable in self.space.variables.items():
            if not variable.target.startswith("model."):
                raise UsageError(f"space.{name}: sets {variable.target}, a command key; codesign={method} "
                                 "designs the model (its controller replaces the command): use a space of "
                                 "model keys, e.g. space=narrow")
        from pogo_cli.physics.params import ModelParams
        from pogo_cli.tasks.control.task import ControlSettings, check_settings

        settings = ControlSettings.from_config(self.control)
        steps = int(round(settings.horizon / settings.dt))
        if self.codesign.steps < steps:
            raise UsageError(f"codesign.steps: {self.codesign.steps} env steps is less than one episode "
                             f"({steps} steps of control.horizon)")
        worst = self.model.model_dump()
        keys = {"spring_k": "model.spring_k", "zeta": "model.zeta"}
        for name, variable in self.space.variables.items():
            key = variable.target.partition(".")[2]
            worst[key] = variable.low if key in ("rod_mass", "actuator_mass") else variable.high
            if key in keys:
                keys[key] = f"space.{name}.high"
        # The stiffest, most damped corner bounds every candidate's work over control.horizon.
        check_settings(ModelParams(**worst), settings, keys=(keys["spring_k"], keys["zeta"]))
        self.codesign.check(self, steps)
        train_freq = getattr(self.agent, "train_freq", None)
        if train_freq is not None and tuple(train_freq) != (1, "step"):
            raise UsageError(f"agent.train_freq: codesign counts its budget per env step, and {self.agent.name} "
                             f"collecting {list(train_freq)} would overrun it; use [1, step]")

    def _check_controller_updates(self) -> None:
        """A controller must make at least one update in its budget, or SB3 trains nothing and says
        nothing: an off-policy learner (SAC, TD3) updates only after ``learning_starts`` env steps,
        PPO only once a whole rollout of ``n_steps`` is collected (and a co-design method stops a
        rollout its training chunk cuts short, so there it needs a chunk longer than ``n_steps``)."""
        starts, rollout = getattr(self.agent, "learning_starts", None), getattr(self.agent, "n_steps", None)
        if starts is None and rollout is None:
            return
        steps = int(round(self.control.horizon / self.control.dt))
        name = self.agent.name
        budget, chunk, where, fix = self.codesign.controller_budget(self, steps)
        if starts is not None and starts >= budget:
            raise UsageError(f"agent.learning_starts: {starts} random steps fill {where}, so {name} never "
                             f"updates; set it below {budget} or {fix}")
        # In the control task SB3 collects a whole rollout past the budget; a co-design ledger
        # stops it at the chunk's last step, before the rollout is stored: one step short.
        longest = self.codesign.longest_rollout(chunk)
        if rollout is not None and rollout > longest:
            raise UsageError(f"agent.n_steps: a rollout of {rollout} steps does not fit in {where}, so "
                             f"{name} never updates; set it to at most {longest} or {fix}")

    def check_learner_objectives(self) -> None:
        """A reward of several objectives needs a learner that takes them (checked where a run
        or a config is shown, not by the commands that only evaluate designs)."""
        from pogo_cli.learners import learner

        several = isinstance(self.reward, ParetoReward)
        if several and not learner(self.agent.name).multi_objective:
            names = ", ".join(o.name for o in self.reward.objectives)
            able = ", ".join(n for n in AGENT_NAMES if learner(n).multi_objective)
            raise UsageError(f"agent: {self.agent.name} learns one reward, and reward={self.reward.name} has "
                             f"{len(self.reward.objectives)} objectives ({names}); use agent={able}")

    @property
    def budget(self) -> int:
        """Evaluations (episodes) each seed spends: ``episodes``, or a learner's smaller cap."""
        cap = getattr(self.agent, "max_evaluations", None)
        return self.episodes if cap is None else min(self.episodes, cap)

    def _check_replay(self) -> None:
        if self.agent.buffer_size is not None and self.agent.buffer_size < self.episodes:
            raise UsageError(f"agent.buffer_size: must hold every episode (>= {self.episodes}), "
                             f"got {self.agent.buffer_size}")
        obs = 4 if self.env.observation == "sums" else 4 * n_samples(self.model)
        replay = (self.agent.buffer_size or self.episodes) * (2 * obs + 2 + 2) * 4
        if replay > MAX_REPLAY_BYTES:
            raise UsageError(
                f"episodes: a replay buffer of {replay / 2**30:.1f} GiB for the {self.env.observation} "
                f"observation exceeds {MAX_REPLAY_BYTES // 2**30} GiB; use fewer episodes or "
                "env.observation=sums")

    @property
    def experiment_name(self) -> str:
        """``name``, or ``<space>-<reward>-<agent>`` when it is null (``control-<control>-<its
        reward>-<agent>`` for the control task)."""
        if self.name:
            return self.name
        if is_codesign(self):
            return f"codesign-{self.codesign.name}-{self.space.name}-{self.control.name}-{self.agent.name}"
        if task_kind(self).controls:
            reward = identity_spelling(self.control.reward)  # the name stored experiments were given
            return f"control-{self.control.name}-{reward}-{self.agent.name}"
        return f"{self.space.name}-{self.reward.name}-{self.agent.name}"


def alternating_training_chunks(steps: int, design_every: int, update_cost: int) -> list[int]:
    """The controller's training chunks (env steps) of codesign=alternating, in order, as
    pogo_cli.codesign.methods.train_alternating spends ``steps``: ``design_every`` steps of
    training, then a design update of ``update_cost`` steps, until no update fits with training
    after it; the rest is training."""
    chunks, remaining = [], steps
    while remaining > 0:
        chunks.append(min(design_every, remaining))
        remaining -= chunks[-1]
        if remaining <= update_cost:
            if remaining > 0:
                chunks.append(remaining)
            break
        remaining -= update_cost
    return chunks


def n_samples(model: ModelConfig) -> int:
    """Stored samples per simulation, both ends included (1001 for 1 s at 1 ms)."""
    return int(round(model.duration / model.sample_interval)) + 1


def check_space_cost(model: ModelConfig, space: SpaceConfig) -> None:
    """The stiffest, most damped design of a space (its worst corner) must fit the step budget."""
    worst = {"spring_k": model.spring_k, "zeta": model.zeta}
    keys = {"spring_k": "model.spring_k", "zeta": "model.zeta"}
    values = model.model_dump()
    for name, variable in space.variables.items():
        section, _, key = variable.target.partition(".")
        if section == "model":
            values[key] = variable.high if key != "rod_mass" and key != "actuator_mass" else variable.low
            if key in worst:
                worst[key] = variable.high
                keys[key] = f"space.{name}.high"
    worst_model = ModelConfig.model_construct(**values)
    check_cost(worst_model, worst["spring_k"], worst["zeta"], keys=(keys["spring_k"], keys["zeta"]))


def check_cost(model: ModelConfig, spring_k: float, zeta: float, keys: tuple[str, str]) -> None:
    """Refuse a design (N/m, -) whose simulation would exceed the simulator's step budget.

    The contact step shrinks with stiffness and damping, so the stiffest,
    most damped design of a space bounds the work of all its designs.
    """
    steps = contact_steps(spring_k, zeta, model.rod_mass + model.actuator_mass, model.spring_cubic,
                          model.compression_limit, model.duration, model.sample_interval)
    if steps > MAX_CONTACT_STEPS:
        raise UsageError(
            f"{keys[0]}: {spring_k:g} N/m with zeta {zeta:g} (and this model) needs {steps:,} "
            f"integration steps per design, over the simulator's budget of {MAX_CONTACT_STEPS:,}; "
            f"lower {keys[0]}, {keys[1]}, model.duration or model.spring_cubic")


class DesignInput(_Section):
    """One design given on the command line or in a CSV file (N/m, -)."""

    spring_k: Real = Field(ge=0.0, le=SPRING_K_MAX)
    zeta: Real = Field(ge=0.0, le=ZETA_MAX)


# -- errors ---------------------------------------------------------------------

_TAGGED = {"reward", "agent", "launcher", "codesign"}  # discriminated unions: pydantic puts the tag in the path


def _dotted(loc: tuple, config: Mapping[str, Any] | None) -> str:
    parts = [str(p) for p in loc]
    if len(parts) > 1 and parts[0] in _TAGGED and isinstance(config, Mapping):
        section = config.get(parts[0])
        tag = reward_kind(section) if parts[0] == "reward" else (
            section.get("name") if isinstance(section, Mapping) else None)
        if isinstance(section, Mapping) and parts[1] == str(tag):
            del parts[1]
        # A union inside a section (codesign.designer): its tag too.
        if parts[0] == "codesign" and len(parts) > 2 and parts[1] == "designer" and isinstance(section, Mapping):
            designer = section.get("designer")
            if isinstance(designer, Mapping) and parts[2] == str(designer.get("name")):
                del parts[2]
    if parts and parts[-1] in ("function-after", "function-before"):
        parts.pop()
    parts = [p for p in parts if not p.startswith("function-")]
    return ".".join(parts)


#: pydantic error types -> pogo's wording; ``{got}`` is the offending value's repr.
_MESSAGES = {
    "extra_forbidden": "unknown config key",
    "missing": "missing (the presets in conf/ set every key)",
    "int_type": "expected an integer, got {got}",
    "int_from_float": "expected an integer, got {got}",
    "int_parsing": "expected an integer, got {got}",
    "float_type": "expected a number, got {got}",
    "float_parsing": "expected a number, got {got}",
    "finite_number": "must be finite, got {got}",
    "string_type": "expected a string, got {got}",
    "list_type": "expected a list, got {got}",
    "tuple_type": "expected a list, got {got}",
    "model_type": "expected a mapping of keys, got {got}",
    "model_attributes_type": "expected a mapping of keys, got {got}",
    "dict_type": "expected a mapping of keys, got {got}",
    "greater_than_equal": "must be >= {ge}, got {got}",
    "greater_than": "must be > {gt}, got {got}",
    "less_than_equal": "must be <= {le}, got {got}",
    "less_than": "must be < {lt}, got {got}",
    "too_short": "must have at least {min_length} item(s), got {got}",
    "too_long": "must have at most {max_length} item(s), got {got}",
    "string_too_short": "expected a non-empty string, got {got}",
    "string_too_long": "at most {max_length} characters, got {length}",
    "string_pattern_mismatch": "must match {pattern}, got {got}",
    "bool_type": "expected true or false, got {got}",
    "bool_parsing": "expected true or false, got {got}",
    "literal_error": "must be one of {expected}, got {got}",
    "union_tag_invalid": "unknown option {tag!r} (valid: {expected_tags})",
    "union_tag_not_found": "missing (the group's option name; see conf/)",
}


def _describe(error: dict) -> str:
    got = error.get("input")
    if isinstance(got, int) and not isinstance(got, bool) and abs(got) >= 10**15:
        got = float(got)  # 1e30, not thirty digits
    template = _MESSAGES.get(error["type"])
    if template is None:
        return str(error.get("msg", error["type"]))
    length = len(got) if isinstance(got, str) else None
    return template.format(got=repr(got), length=length, **(error.get("ctx") or {}))


def _key_named_first(key: str, message: str, config: Mapping[str, Any] | None) -> tuple[str, str]:
    """A section's message that starts with one of the section's keys ("actuator_start -0.01 m is
    outside ...") is that key's: (``section.key``, the rest). Other messages are left as they are."""
    section: Any = config
    for part in key.split(".") if key else []:
        section = section.get(part) if isinstance(section, Mapping) else None
    first, _, rest = message.partition(" ")
    if isinstance(section, Mapping) and first in section and rest:
        return (f"{key}.{first}" if key else first), rest
    return key, message


def format_error(exc: ValidationError, config: Mapping[str, Any] | None = None,
                 prefix: str = "") -> str:
    """One line for the first error: ``<dotted key>: <what is wrong>``."""
    error = exc.errors(include_url=False)[0]
    loc = tuple(error["loc"])
    if error["type"] == "pogo_keyed":
        loc = loc + (error["ctx"]["key"],)
        message = error["ctx"]["message"]
    elif error["type"] == "pogo_message":
        message = error["ctx"]["message"]
    elif error["type"] in ("value_error", "assertion_error"):
        # A validator's own ValueError or assert: its words, without pydantic's
        # "Value error, " / "Assertion failed, " (a library's text, not pogo's).
        message = str((error.get("ctx") or {}).get("error") or error.get("msg", error["type"]))
        # An assert's message goes on with pytest-style lines ("assert 0.5 <= 0"): its first line only.
        message = message.removeprefix("Value error, ").removeprefix("Assertion failed, ").split("\n")[0]
    else:
        message = _describe(error)
    key = _dotted(loc, config)
    if error["type"] in ("value_error", "assertion_error"):
        key, message = _key_named_first(key, message, config)
    if error["type"] in ("union_tag_invalid", "union_tag_not_found"):
        key = f"{key}.name" if key else "name"
    key = f"{prefix}{key}" if key else prefix.rstrip(".")
    return f"{key}: {message}" if key else message


def validate(config: Mapping[str, Any]) -> PogoConfig:
    """The validated, frozen config; a UsageError names the first bad key."""
    if not isinstance(config, Mapping):
        raise UsageError(f"expected a mapping of config keys, got {config!r}")
    try:
        return PogoConfig.model_validate(dict(config))
    except ValidationError as exc:
        raise UsageError(format_error(exc, config)) from None


def validate_reward(values: Any):
    """Validate a (stored) ``reward`` section; errors name ``reward.key``."""
    try:
        return TypeAdapter(RewardConfig).validate_python(values, strict=True)
    except ValidationError as exc:
        raise UsageError(format_error(exc, {"reward": values}, prefix="reward.")) from None


def validate_section(model: type[BaseModel], values: Any, prefix: str):
    """Validate one section (e.g. a stored ``model`` mapping); errors name ``prefix.key``."""
    try:
        return model.model_validate(values)
    except ValidationError as exc:
        raise UsageError(format_error(exc, None, prefix=f"{prefix}.")) from None


def validate_design(spring_k: Any, zeta: Any, model: ModelConfig, where: str = "",
                    names: tuple[str, str] = ("spring_k", "zeta")) -> DesignInput:
    """A design inside the simulator's range and step budget.

    ``where`` prefixes the message (e.g. a file and line); ``names`` are what
    the user calls the two values (CSV columns, or the CLI's --spring-k/--zeta).
    """
    try:
        design = DesignInput.model_validate({"spring_k": spring_k, "zeta": zeta})
    except ValidationError as exc:
        message = format_error(exc)
        for field, name in zip(("spring_k", "zeta"), names):
            if message.startswith(f"{field}:"):
                message = name + message[len(field):]
        raise UsageError(f"{where}{message}") from None
    try:
        check_cost(model, design.spring_k, design.zeta, keys=names)
    except UsageError as exc:
        raise UsageError(f"{where}{exc}") from None
    return design
