"""The control task: one design, a command sequence (or a policy) driving the actuator every dt.

:class:`ControlTask` is to the control task what ``problem.DesignProblem`` is
to the design task: built once from the validated config, one identity, and
:meth:`ControlTask.rollout` is the one way a command sequence is simulated
(``ControlEnv``, ``pogo simulate --actions``, the trajectory optimum).

Every path runs the one rollout core, physics.rollout: each control period's
command goes through the actuator's limit rule (physics.actuator), which gives
exact piecewise-constant segments, and the rod is advanced by the design
simulator's own resumable step and outcome code (physics.simulator.advance_rod),
on the same 1 ms samples, events located, no Euler steps. No torch, SQL or
Hydra here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from pogo_cli.core.identity import identity_hash
from pogo_cli.core.rewards import Reward, identity_spelling
from pogo_cli.core.space import DesignSpace, DesignVariable
from pogo_cli.core.task import TaskKind
from pogo_cli.errors import UsageError
from pogo_cli.physics import actuator, jit, simulator
from pogo_cli.physics import rollout as core
from pogo_cli.physics.command import CommandParams
from pogo_cli.physics.outcomes import NAMES, Outcomes
from pogo_cli.physics.params import ROD_DESIGN, ROD_DESIGN_UNITS, ROD_TARGETS, Design, ModelParams
from pogo_cli.physics.rollout import REWARDS, ballistic_apex  # noqa: F401  (one table, one apex)
from pogo_cli.physics.stepping import DEFAULT_SUBSTEPS, MAX_CONTACT_STEPS, contact_steps
from pogo_cli.tasks import TASKS


@dataclass(frozen=True)
class ControlSettings:
    """The control section (tasks.control.config.ControlConfig), in SI units: periods and horizon in s, travel
    and start positions in m."""

    name: str
    dt: float
    horizon: float
    travel: float
    actuator_start: float
    actuator_start_training: str
    rod_start: str
    landings: int | None
    reward: str
    height_scale: float
    observe_design: bool
    n_envs: int = 1  # episodes stepped at once in training (ControlVecEnv); not in the task's identity

    @classmethod
    def from_config(cls, control) -> "ControlSettings":
        return cls(**control.model_dump())


@dataclass(frozen=True)
class Rollout:
    """One simulated episode of a command sequence.

    ``t`` (s), ``x`` (m), ``xdot`` (m/s), ``x_a`` (m), ``xdot_a`` (m/s): the 1 ms
    samples up to the episode's end. ``commands`` (m/s^2): what was commanded
    each step (clipped to [-A, A]); ``segments``: (start s, applied
    acceleration m/s^2) of the actuator's trajectory. ``rewards``: each
    step's reward; ``outcomes``: the episode's outcomes (physics.outcomes),
    computed by the design simulator's code.
    """

    t: np.ndarray
    x: np.ndarray
    xdot: np.ndarray
    x_a: np.ndarray
    xdot_a: np.ndarray
    commands: np.ndarray
    segment_starts: np.ndarray
    segment_accels: np.ndarray
    rewards: np.ndarray
    outcome_values: np.ndarray = field(repr=False)

    @property
    def steps(self) -> int:
        return int(self.commands.shape[0])

    @property
    def episode_return(self) -> float:
        """The sum of the step rewards, left to right."""
        total = 0.0
        for value in self.rewards.tolist():
            total += value
        return total

    @property
    def outcomes(self) -> dict[str, float]:
        return {name: float(v) for name, v in zip(NAMES, self.outcome_values)}

    @property
    def end_velocity(self) -> float:
        """The rod's velocity (m/s) at the episode's end."""
        return float(self.xdot[-1])

    @property
    def rising_at_end(self) -> bool:
        """Whether the rod is still rising at the episode's end: its max height may not be its apex."""
        return self.end_velocity > 0.0 and float(self.x[-1]) >= float(np.max(self.x))

    def apex(self, gravity: float) -> float:
        """The max height (m), or the ballistic apex (:func:`ballistic_apex`) of the flight the
        episode ends in, whichever is higher: what ``control.reward=apex`` counts."""
        return max(float(self.outcome_values[0]), ballistic_apex(float(self.x[-1]), self.end_velocity, gravity))


@dataclass(frozen=True)
class ControlTask:
    """A design (the model's spring constant and damping ratio) and the control settings."""

    model: ModelParams
    settings: ControlSettings
    identity: dict = field(repr=False, compare=False)  # {model, control}, normalised
    min_substeps: int = DEFAULT_SUBSTEPS

    @classmethod
    def from_config(cls, cfg, design: Design | None = None) -> "ControlTask":
        """From a validated ``schema.PogoConfig``; ``design`` replaces the model's nominal one.

        The model is ``cfg.control_model``: ``control.model``'s keys over ``model`` (already
        merged with task=control; ``pogo simulate --actions`` replays with the design task's
        config, and gets the preset's physics here).
        """
        effective = cfg.control_model
        model = ModelParams(**effective.model_dump())
        if design is not None:
            model = model.with_design(design)
        settings = ControlSettings.from_config(cfg.control)
        check_settings(model, settings)
        dump = cfg.model_dump(mode="json")  # control.model is never dumped: the identity is 0.8.0's
        # The reward's identity spelling (core.rewards.IDENTITY_SPELLING): stored optima keep their hashes.
        # n_envs is how a training runs, not the task: no identity of the task holds it.
        control = {**{k: v for k, v in dump["control"].items() if k != "n_envs"},
                   "reward": identity_spelling(dump["control"]["reward"])}
        identity = {"model": {**effective.model_dump(mode="json"), **dict(zip(ROD_DESIGN, model.rod_design()))},
                    "control": control}
        return cls(model, settings, identity)

    def with_model(self, **values: float) -> "ControlTask":
        """This task on another design: model keys (e.g. physics.params.ROD_DESIGN's) replaced,
        the settings checked again (a co-design space's candidate)."""
        model = replace(self.model, **{key: float(v) for key, v in values.items()})
        check_settings(model, self.settings)
        identity = {**self.identity, "model": {**self.identity["model"], **{k: float(v) for k, v in values.items()}}}
        return replace(self, model=model, identity=identity)

    # -- the grid -------------------------------------------------------------

    @property
    def design(self) -> Design:
        return self.model.design

    @property
    def steps(self) -> int:
        """Control periods in the horizon."""
        return int(round(self.settings.horizon / self.settings.dt))

    @property
    def samples_per_step(self) -> int:
        """1 ms samples (model.sample_interval) per control period."""
        return int(round(self.settings.dt / self.model.sample_interval))

    def step_start(self, k: int) -> float:
        """Start of control period k (s): the sample grid's own time of that sample, exactly."""
        return (k * self.samples_per_step) * self.model.sample_interval

    def period_starts(self, steps: int) -> np.ndarray:
        """Starts of periods 0..steps (s; the last is the end of period steps - 1)."""
        return np.arange(steps + 1) * self.samples_per_step * self.model.sample_interval

    @property
    def accel_max(self) -> float:
        return float(self.model.actuator_max_accel)

    @property
    def velocity_max(self) -> float:
        return float(self.model.actuator_max_velocity)

    @property
    def travel_low(self) -> float:
        return -float(self.settings.travel)

    @property
    def rod_start(self) -> tuple[float, float]:
        """(x m, xdot m/s) at t = 0: at rest at x = 0, or on the static compression -m_t g / k
        (the spring stop caps it)."""
        if self.settings.rod_start == "rest":
            return 0.0, 0.0
        return max(self.model.static_compression, -self.model.compression_limit), 0.0

    @property
    def kind(self) -> TaskKind:
        """The control task's registry entry."""
        return TASKS["control"]

    @property
    def reward(self) -> Reward:
        """The reward that judges an episode (``control.reward``: its rewards are per period)."""
        return Reward(self.settings.reward)

    @property
    def space(self) -> DesignSpace:
        """A controller's "space": the one design it controls (each variable's bounds equal to its
        value), stored as its experiment's variables and named after the control preset."""
        return DesignSpace(f"control-{self.settings.name}", tuple(
            DesignVariable(key, target, value, value, ROD_DESIGN_UNITS[key])
            for key, target, value in zip(ROD_DESIGN, ROD_TARGETS, self.model.rod_design())))

    # -- simulation ---------------------------------------------------------

    @property
    def n_sub(self) -> int:
        """RK4 contact steps per 1 ms sample for this design (physics.stepping)."""
        return self.model.substeps(self.min_substeps)

    @cached_property
    def rollout_params(self) -> np.ndarray:
        """The rollout core's parameter array (physics.rollout.make_params) of this task: the
        design, the actuator's limits, the grid, the evaluation's rod start, reward and landings.
        Read-only: every rollout of the task shares it."""
        x0, v0 = self.rod_start
        params = core.model_params(
            self.model, n_sub=self.n_sub, samples_per_step=self.samples_per_step, travel_low=self.travel_low,
            travel_high=0.0, x0=float(x0), v0=float(v0), reward=self.settings.reward,
            landings=self.settings.landings)
        params.flags.writeable = False
        return params

    def use_compiled_for(self, steps: int, designs: int = 1) -> None:
        """Tell the kernels' tiers (physics.jit) about an episode of ``steps`` periods, counted as
        ``designs`` simulations (an env counts each of its steps as one, as it always has)."""
        jit.use_for(designs, self.n_sub * steps * self.samples_per_step)

    def landed(self, x: np.ndarray, k: int) -> int:
        """Landings (a 1 ms sample above the ground followed by one on it) inside period k of the
        samples ``x`` (m): the rule the rollout core counts by."""
        spp = self.samples_per_step
        piece = x[k * spp:(k + 1) * spp + 1]
        return int(np.count_nonzero((piece[:-1] > 0.0) & (piece[1:] <= 0.0)))

    def step_reward(self, x_end: float, last: bool, row: np.ndarray, v_end: float = 0.0) -> float:
        """The reward of one period, as the rollout core gives it (physics.rollout.period_reward):
        the rod height (m) at its end (``height``), or the episode's judged outcome at its last
        period (``max_height`` in m, ``efficiency`` in m/J, ``apex``: the max height or the
        ballistic apex of the flight it ends in, in m; ``v_end`` m/s is the rod's velocity at
        the period's end)."""
        state = np.zeros(core.STATE_SIZE)
        state[core.X_END], state[core.V_END], state[core.DONE] = x_end, v_end, 1.0 if last else 0.0
        return float(core.period_reward(state, self.rollout_params, np.asarray(row, dtype=np.float64)))

    def failure(self, state: np.ndarray) -> "Exception":
        """The SimulationError of an episode whose simulation failed (one line naming the design)."""
        p = self.model
        written = int(state[simulator.ROD_WRITTEN])
        n_samples = int(state[core.PERIOD]) * self.samples_per_step + 1
        where = f"stopped at sample {written} of {n_samples}" if written != n_samples else "gave NaN"
        return simulator.SimulationError(f"{p.describe_design()}: the controlled simulation {where}")

    def rollout(self, commands, actuator_start: float | None = None) -> Rollout:
        """Simulate a command sequence (m/s^2, one per period; at most ``steps``).

        The episode ends after the last command, or earlier after ``landings``
        landings, exactly as ControlEnv's episode with the same actions.
        A simulation that cannot finish raises physics.simulator.SimulationError.
        """
        commands = np.asarray(commands, dtype=np.float64).ravel()
        if commands.shape[0] > self.steps:
            raise ValueError(f"{commands.shape[0]} commands for a horizon of {self.steps} periods")
        if not np.all(np.isfinite(commands)):
            raise ValueError("every command must be a finite acceleration")
        commands = np.clip(commands, -self.accel_max, self.accel_max)
        start = self.settings.actuator_start if actuator_start is None else float(actuator_start)
        segs = core.segment_buffers(commands.shape[0])
        return self._episode(segs, 0, commands, float(start))

    def stutter_rollout(self, command: CommandParams) -> Rollout:
        """The paper's fixed command (physics.command; its switches need not fall on the control
        grid) as an episode of this task: the same start, horizon, landings and reward. With
        ``control=pogo`` its outcomes are the design simulator's, bit for bit."""
        segs = np.empty((4, max(self.steps * actuator.MAX_PHASES + 1, simulator.COMMAND_MAX_SEGMENTS)))
        n_seg = simulator.command_segments(float(command.stroke_down), float(command.stroke_up),
                                           float(command.pause), self.accel_max, self.velocity_max, *segs)
        return self._episode(segs, int(n_seg), np.full(self.steps, np.nan), 0.0)

    def _episode(self, segs: np.ndarray, fixed_segments: int, commands: np.ndarray, start: float) -> Rollout:
        """The episode of ``commands`` (or of the ``fixed_segments`` in ``segs``) through the
        rollout core, ended early by the landings."""
        steps = commands.shape[0]
        spp = self.samples_per_step
        self.use_compiled_for(steps)
        state = np.empty(core.STATE_SIZE)
        samples = np.full((2, steps * spp + 1), np.nan)
        rewards = np.empty(steps)
        row = np.full(len(NAMES), np.nan)
        core.start_episode(state, self.rollout_params, start, steps, fixed_segments)
        steps = int(core.run_episode(state, self.rollout_params, segs, commands, samples[0], samples[1],
                                     rewards, row))
        n_samples = steps * spp + 1
        xs, vs = samples[0, :n_samples], samples[1, :n_samples]
        # Every sample is written (the kernel's contact step never passes over a sample, even
        # after a switch one rounding below it; tests/test_trust4_control_range.py): a failed
        # or NaN result is a fault, named in one line.
        if state[simulator.ROD_FAILED] != 0.0 or np.isnan(xs).any():
            raise self.failure(state)
        n_seg = int(state[core.N_SEG])
        if fixed_segments:  # the fixed command's segments that began before the episode's end
            n_seg = int(np.searchsorted(segs[0, :n_seg], self.step_start(steps), "left"))
        starts, accels, vels, poss = (b[:n_seg] for b in segs)
        t = np.arange(n_samples) * self.model.sample_interval
        x_a, xdot_a = np.empty((2, n_samples))
        simulator.sample_actuator(starts, accels, vels, poss, n_seg, self.model.sample_interval, x_a, xdot_a)
        return Rollout(t, xs.copy(), vs.copy(), x_a, xdot_a, commands[:steps].copy(), starts.copy(),
                       accels.copy(), rewards[:steps].copy(), row)

    @property
    def truth_identity(self) -> dict:
        """What the best open-loop sequence depends on: the model (with the design) and the
        control settings an evaluation rollout reads (not the training start, the observation)."""
        control = {k: v for k, v in self.identity["control"].items()
                   if k not in ("name", "actuator_start_training", "height_scale", "observe_design")}
        return {"task": "control", "model": self.identity["model"], "control": control}

    @property
    def config_hash(self) -> str:
        """The hash the task's trajectory optimum is stored under."""
        return identity_hash(self.truth_identity)

    def evaluate(self, commands) -> Outcomes:
        """Outcomes of one command sequence (one row), as for a design."""
        return Outcomes(self.rollout(commands).outcome_values[None, :])


def check_settings(model: ModelParams, settings: ControlSettings, keys: tuple[str, str] | None = None) -> None:
    """Refuse control settings the grid cannot honour (UsageError naming the key).

    ``keys``: what sets the design's two rod keys where that is not the model's own
    (physics.params.ROD_TARGETS; a co-design space's bounds); the step budget's message then
    names them first.
    """
    ratio = settings.dt / model.sample_interval
    if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
        raise UsageError(f"control.dt: {settings.dt!r} s is not a whole number of model.sample_interval "
                         f"({model.sample_interval!r} s)")
    steps = settings.horizon / settings.dt
    if abs(steps - round(steps)) > 1e-9 * steps or round(steps) < 1:
        raise UsageError(f"control.horizon: {settings.horizon!r} s is not a whole number of control.dt "
                         f"({settings.dt!r} s)")
    if round(steps) > 100_000:
        raise UsageError(f"control.horizon: {round(steps)} control periods; at most 100000")
    stiffness, damping = model.rod_design()
    if not math.isfinite(stiffness):
        raise UsageError(f"{ROD_TARGETS[0]} must be finite")
    # The design simulator's step budget, over the control horizon (not model.duration).
    work = contact_steps(stiffness, damping, model.total_mass, model.spring_cubic,
                         model.compression_limit, settings.horizon, model.sample_interval)
    # "5760 N/m with <damping key> 0.01": the design as the step budget's messages name it.
    design = f"{stiffness:g} N/m with {ROD_DESIGN[1]} {damping:g}"
    if work > MAX_CONTACT_STEPS and keys is not None:
        raise UsageError(f"{keys[0]}: {design} over control.horizon "
                         f"{settings.horizon:g} s needs {work:,} integration steps per episode, over the "
                         f"simulator's budget of {MAX_CONTACT_STEPS:,}; lower {keys[0]}, {keys[1]} or "
                         "control.horizon")
    if work > MAX_CONTACT_STEPS:
        raise UsageError(f"control.horizon: {design} over "
                         f"{settings.horizon:g} s needs {work:,} integration steps per episode, over the "
                         f"simulator's budget of {MAX_CONTACT_STEPS:,}; lower control.horizon, "
                         f"{ROD_TARGETS[0]} or {ROD_TARGETS[1]}")
