"""Design spaces as data: named variables, each a numeric key of the model or the command.

A normalised action in [-1, 1]^d maps onto an (d,) design (each variable in
its own unit), and a design sets the model and command parameters it
targets. Built from the validated ``space`` config (pogo_cli.core.space_config); no
validation here.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from pogo_cli.physics.command import CommandParams
from pogo_cli.physics.params import ROD_TARGETS, ModelParams


@dataclass(frozen=True)
class DesignVariable:
    """One variable: ``target`` is ``model.<key>`` or ``command.<key>``; bounds in ``unit``."""

    name: str
    target: str
    low: float
    high: float
    unit: str

    @property
    def section(self) -> str:
        return self.target.partition(".")[0]

    @property
    def key(self) -> str:
        return self.target.partition(".")[2]


@dataclass(frozen=True)
class DesignSpace:
    """A box of designs over ``variables`` (in order: the action's components)."""

    name: str
    variables: tuple[DesignVariable, ...]

    @classmethod
    def from_config(cls, space) -> "DesignSpace":
        """From a validated ``SpaceConfig`` (pogo_cli.core.space_config)."""
        return cls(space.name, tuple(DesignVariable(name, v.target, v.low, v.high, v.unit)
                                     for name, v in space.variables.items()))

    @property
    def dim(self) -> int:
        return len(self.variables)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.variables)

    @property
    def lows(self) -> np.ndarray:
        return np.array([v.low for v in self.variables])

    @property
    def highs(self) -> np.ndarray:
        return np.array([v.high for v in self.variables])

    def variable(self, target: str) -> DesignVariable | None:
        """The variable that sets ``target`` (``model.<key>`` or ``command.<key>``), if any."""
        return next((v for v in self.variables if v.target == target), None)

    @property
    def rod_only(self) -> bool:
        """Whether every variable is one of the rod's design keys (physics.params.ROD_DESIGN):
        the fast batch path."""
        return all(v.target in ROD_TARGETS for v in self.variables)

    def rod_variables(self) -> tuple[DesignVariable | None, ...]:
        """The variable that sets each rod design key (physics.params.ROD_DESIGN), or None
        where the key keeps the model's value."""
        return tuple(self.variable(target) for target in ROD_TARGETS)

    def rod_designs(self, model: ModelParams, designs) -> np.ndarray:
        """(n, len(ROD_DESIGN)) rod design values that ``designs`` (n, d) simulate: a
        variable's value, or the model's own where no variable sets the key."""
        designs = np.asarray(designs, dtype=np.float64).reshape(-1, self.dim)
        nominal = model.rod_design()
        columns = [designs[:, self.variables.index(v)] if v is not None else np.full(len(designs), value)
                   for v, value in zip(self.rod_variables(), nominal)]
        return np.column_stack(columns)

    def to_design(self, action) -> np.ndarray:
        """Map a normalised action in [-1, 1]^d to a design (d,) in the variables' units; clipped."""
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(self.dim), -1.0, 1.0)
        lows, highs = self.lows, self.highs
        return lows + 0.5 * (a + 1.0) * (highs - lows)

    def to_designs(self, actions) -> np.ndarray:
        """Many actions (n, d) to designs (n, d)."""
        a = np.clip(np.asarray(actions, dtype=np.float64).reshape(-1, self.dim), -1.0, 1.0)
        return self.lows + 0.5 * (a + 1.0) * (self.highs - self.lows)

    def to_action(self, design) -> np.ndarray:
        """Inverse of :meth:`to_design`."""
        values = np.asarray(design, dtype=np.float64).reshape(-1, self.dim)
        out = 2.0 * (values - self.lows) / (self.highs - self.lows) - 1.0
        return out.reshape(np.shape(design))

    def apply(self, model: ModelParams, command: CommandParams, design) -> tuple[ModelParams, CommandParams]:
        """The model and command parameters of one design (values in the variables' units)."""
        model_changes, command_changes = {}, {}
        for variable, value in zip(self.variables, np.asarray(design, dtype=np.float64).ravel()):
            (model_changes if variable.section == "model" else command_changes)[variable.key] = float(value)
        return replace(model, **model_changes), replace(command, **command_changes)

    def grid(self, resolution: int) -> tuple[np.ndarray, ...]:
        """``resolution`` points per variable over the box, as 1-d axes (one per variable)."""
        return tuple(np.linspace(v.low, v.high, resolution) for v in self.variables)
