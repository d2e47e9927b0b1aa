"""Named outcomes of a simulated jump, with units: one row per design.

The simulator's numba kernel writes one row of ``len(NAMES)`` floats per design,
in the order of :data:`OUTCOMES`; :class:`Outcomes` gives those rows names. A
design whose simulation did not finish gets a row of NaN. numpy only, so any
layer (rewards, reports, the store) can use it without the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

#: (name, unit, meaning), in the order of the kernel's output columns.
OUTCOMES: tuple[tuple[str, str, str], ...] = (
    ("max_height", "m", "max of the rod height x over the samples"),
    ("apex_time", "s", "time of that sample (the first, if several tie)"),
    ("energy", "J", "actuator energy: integral of |F_a xdot_a| dt over the simulated time, "
                    "F_a = m_a (xddot + xddot_a + g_eff)"),
    ("peak_power", "W", "max of |F_a xdot_a| over the simulated time"),
    ("max_compression", "m", "max of -x (spring compression, 0 if the rod never compresses)"),
    ("command_energy", "J", "the authors' later measure: integral of |m_a xddot_a xdot_a| dt "
                            "(independent of the design for a fixed command)"),
    ("sum_x", "m", "eq. 4: sum of the rod height x over the samples"),
    ("sum_xdot", "m/s", "eq. 4: sum of the rod velocity xdot over the samples"),
    ("sum_xa", "m", "eq. 4: sum of the actuator position x_a over the samples"),
    ("sum_xadot", "m/s", "eq. 4: sum of the actuator velocity xdot_a over the samples"),
)

#: The outcome names, in column order.
NAMES: tuple[str, ...] = tuple(name for name, _, _ in OUTCOMES)

#: Unit of each outcome.
UNITS: dict[str, str] = {name: unit for name, unit, _ in OUTCOMES}

#: What each outcome means.
MEANINGS: dict[str, str] = {name: meaning for name, _, meaning in OUTCOMES}

#: Column of each outcome in ``Outcomes.values``.
COLUMN: dict[str, int] = {name: i for i, name in enumerate(NAMES)}

#: eq. 4's sums, in the observation's order (x, xdot, x_a, xdot_a).
SUM_NAMES: tuple[str, ...] = ("sum_x", "sum_xdot", "sum_xa", "sum_xadot")

#: Outcomes that are never negative (a time, a compression, a max or an integral of an absolute
#: value): a multi-objective reward that minimises one needs a hypervolume reference above 0
#: (core.reward_config). A new outcome that is never negative is named here too.
NONNEGATIVE_NAMES: tuple[str, ...] = ("apex_time", "energy", "peak_power", "max_compression", "command_energy")

_SUM_COLUMNS = [COLUMN[name] for name in SUM_NAMES]


@dataclass(frozen=True)
class Outcomes:
    """Outcomes of n designs: ``values`` is (n, len(NAMES)) float64, columns in NAMES' order.

    A row of NaN marks a design whose simulation did not finish.
    """

    values: np.ndarray

    def __post_init__(self):
        values = np.asarray(self.values, dtype=np.float64)
        if values.ndim != 2 or values.shape[1] != len(NAMES):
            raise ValueError(f"outcome values must be (n, {len(NAMES)}), got shape {values.shape}")
        object.__setattr__(self, "values", values)

    @classmethod
    def empty(cls, n: int) -> "Outcomes":
        """n rows of NaN, to be filled."""
        return cls(np.full((n, len(NAMES)), np.nan))

    def __len__(self) -> int:
        return self.values.shape[0]

    def __getitem__(self, name: str) -> np.ndarray:
        """One outcome for every design, shape (n,), in the outcome's unit (UNITS)."""
        try:
            column = COLUMN[name]
        except (KeyError, TypeError):
            raise KeyError(f"unknown outcome {name!r}; valid: {', '.join(NAMES)}") from None
        return self.values[:, column]

    def __contains__(self, name) -> bool:
        return name in COLUMN

    def keys(self) -> tuple[str, ...]:
        """The outcome names (so an Outcomes reads like a mapping name -> column)."""
        return NAMES

    @property
    def heights(self) -> np.ndarray:
        """Max heights (m), shape (n,)."""
        return self["max_height"]

    @property
    def sums(self) -> np.ndarray:
        """eq. 4's sums, shape (n, 4): sum_x (m), sum_xdot (m/s), sum_xa (m), sum_xadot (m/s)."""
        return self.values[:, _SUM_COLUMNS]

    def row(self, i: int) -> dict[str, float]:
        """Every outcome of design ``i`` as name -> float (units: UNITS)."""
        return {name: float(value) for name, value in zip(NAMES, self.values[i])}

    def take(self, index) -> "Outcomes":
        """The rows ``index`` selects (an integer array, a slice or a boolean mask)."""
        rows = self.values[index]
        return Outcomes(rows.reshape(-1, len(NAMES)))

    @classmethod
    def stack(cls, parts: Sequence["Outcomes"]) -> "Outcomes":
        """The rows of ``parts``, one after the other."""
        if not parts:
            return cls.empty(0)
        return cls(np.concatenate([part.values for part in parts], axis=0))
