"""The design problem: one object for what a design is and how it is judged.

A :class:`DesignProblem` holds the variables (a design space over model and
command keys), the model and command they apply to, and the reward (a
function of the outcomes). It is built once from the validated config, and
``problem.evaluate(designs) -> Outcomes`` is the one evaluation path: the
design environment, every sampler, the sweep, the ground truth, ``pogo
simulate`` and the reports all simulate through it, so all of them see the
same simulator, bounds and outcomes (Ax's ``BenchmarkProblem`` is the model).

No torch, SQL or Hydra here.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from pogo_cli.core.identity import identity_hash
from pogo_cli.core.rewards import Reward
from pogo_cli.core.space import DesignSpace
from pogo_cli.core.task import TaskKind
from pogo_cli.physics.command import CommandParams
from pogo_cli.physics.outcomes import Outcomes
from pogo_cli.physics.params import ROD_DESIGN, Design, ModelParams
from pogo_cli.physics.simulator import Simulator, evaluate_varied, simulate_outcomes_grouped
from pogo_cli.physics.stepping import DEFAULT_SUBSTEPS
from pogo_cli.tasks import TASKS


@dataclass(frozen=True)
class DesignProblem:
    """Variables, model, command and reward; ``identity`` is their normalised config sections."""

    space: DesignSpace
    model: ModelParams
    command: CommandParams
    reward: Reward
    identity: dict = field(repr=False, compare=False)  # {space, model, command, reward}, normalised
    min_substeps: int = DEFAULT_SUBSTEPS

    @classmethod
    def from_config(cls, cfg) -> "DesignProblem":
        """From a validated ``schema.PogoConfig``."""
        dump = cfg.model_dump(mode="json")
        return cls(DesignSpace.from_config(cfg.space), ModelParams(**cfg.model.model_dump()),
                   CommandParams(**cfg.command.model_dump()), Reward.from_config(cfg.reward),
                   {key: dump[key] for key in ("space", "model", "command", "reward")})

    @property
    def kind(self) -> TaskKind:
        """The design task's registry entry."""
        return TASKS["design"]

    @property
    def config_hash(self) -> str:
        """The problem's identity hash: its optimum is stored under it."""
        return identity_hash(self.identity)

    @property
    def names(self) -> tuple[str, ...]:
        """The variables' names, in the order of a design's components."""
        return self.space.names

    # -- evaluation ---------------------------------------------------------

    def parameters(self, design) -> tuple[ModelParams, CommandParams]:
        """The model and command one design (d values in the variables' units) simulates."""
        return self.space.apply(self.model, self.command, design)

    def evaluate(self, designs) -> Outcomes:
        """Outcomes of ``designs`` ((n, d) or (d,), the variables' units), in parallel.

        Designs that differ only in the spring constant and damping ratio share
        one command; designs that set command (or other model) keys each get
        their own command, and either way the batch is one kernel call. NaN
        rows mark a design whose simulation did not finish (inside the
        validated range that is a simulator bug).
        """
        designs = np.asarray(designs, dtype=np.float64).reshape(-1, self.space.dim)
        if not self.space.rod_only:
            varied = {v.target: designs[:, j] for j, v in enumerate(self.space.variables)}
            return evaluate_varied(self.model, self.command, varied, self.min_substeps)
        if designs.shape[0] == 1:  # one design: the serial kernel, no thread start-up
            return Outcomes(self.simulate(designs[0]).outcome_values[None, :])
        rod = self.space.rod_designs(self.model, designs)  # the kernel's two rod columns
        return self._simulator(self.model, self.command).evaluate_outcomes(rod[:, 0].copy(), rod[:, 1].copy())

    def evaluate_per_design(self, designs) -> Outcomes:
        """:meth:`evaluate` as pogo 0.5 did it for a space that sets command keys: one Simulator
        (and command) per distinct command. The same rows, bit for bit; the reference of tests
        and benchmarks."""
        designs = np.asarray(designs, dtype=np.float64).reshape(-1, self.space.dim)
        if designs.shape[0] == 1:
            return Outcomes(self.simulate(designs[0]).outcome_values[None, :])
        pairs = [self.parameters(d) for d in designs]
        return simulate_outcomes_grouped([m for m, _ in pairs], [c for _, c in pairs],
                                         self.min_substeps)

    def rod_design(self, design) -> Design:
        """The spring constant (N/m) and damping ratio one design simulates (a variable's value,
        else the model's nominal one)."""
        stiffness, damping_ratio = self.space.rod_designs(self.model, design)[0]
        return Design(float(stiffness), float(damping_ratio))

    def simulate_rod(self, stiffness: float, damping_ratio: float):
        """The jump of the problem's model and command at a spring constant (N/m) and damping ratio."""
        return self._simulator(self.model, self.command).simulate(Design(float(stiffness), float(damping_ratio)))

    def simulate(self, design):
        """The whole simulated jump of one design (a ``Jump``: time series and outcomes)."""
        if self.space.rod_only:  # one command for every design: only the rod's two keys change
            return self._simulator(self.model, self.command).simulate(self.rod_design(design))
        model, command = self.parameters(design)
        return self._simulator(model, command).simulate(model.design)

    def _simulator(self, model: ModelParams, command: CommandParams):
        # The command (and the actuator's sampled motion) depends only on the
        # model's actuator limits and the command: rebuilt only when a design changes them.
        cache = self.__dict__.setdefault("_simulators", {})
        if model is self.model and command is self.command and "base" in cache:
            return cache["base"]
        key = (replace(model, **dict.fromkeys(ROD_DESIGN, 0.0)), command)
        sim = cache.get(key)
        if sim is None:
            if len(cache) > 64:  # a co-design search: each design its own command
                cache.clear()
            sim = cache[key] = Simulator(model, command, self.min_substeps)
        if model is self.model and command is self.command:
            cache["base"] = sim
        return sim  # it simulates any spring constant and damping ratio it is given

    def rewards(self, outcomes: Outcomes) -> np.ndarray:
        """The reward of each evaluated design (the reward's unit)."""
        return self.reward.of(outcomes)

    def __getstate__(self):
        # Simulators hold compiled-kernel state: a worker builds its own.
        state = dict(self.__dict__)
        state.pop("_simulators", None)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)

