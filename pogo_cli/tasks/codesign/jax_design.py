"""A design's rollout parameters inside jitted code (the JAX path of the co-design methods that
draw or choose a design per episode: distribution, as-action).

:meth:`CodesignProblem.task` builds a design's ControlTask on the host, and its
``rollout_params`` are the rollout core's parameter array. A method that picks a design inside
a jitted loop needs that array as a traced function of the normalised design: :class:`DesignParams`
maps the normalised point to the design as the space does, and the physics
(:func:`pogo_cli.physics.jax_rollout.with_rod_design`) sets the entries a rod design changes on
the centre design's array with the host's operations in the host's order, so the array is the
host's bit for bit
(tests/test_jax_codesign.py, on random designs of every space preset). Spaces over other model
keys (masses, the actuator) are refused: their parameters are not built here.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jax import lax

# The JAX physics first: it sets XLA's CPU flags (no fused multiply-add, so products and sums
# round as numpy's do) and float64, both before the process's first JAX computation.
from pogo_cli.physics import jax_rollout
from pogo_cli.physics.params import ROD_DESIGN


class DesignParams:
    """``problem``'s (a CodesignProblem) unit -> (design in the variables' units (d,), rollout
    parameters (core.PARAMS_SIZE,)), jittable and vmappable; the unit is clipped to [-1, 1] as
    :meth:`CodesignProblem.design` clips it."""

    def __init__(self, problem):
        keys = [variable.target.partition(".")[2] for variable in problem.space.variables]
        others = [key for key in keys if key not in ROD_DESIGN]
        if others:
            raise ValueError(f"the JAX path designs the rod ({', '.join(ROD_DESIGN)}), and space "
                             f"{problem.space.name} sets {', '.join(others)}")
        centre = problem.task(problem.design(np.zeros(problem.dim)))
        self._slots = tuple(keys.index(key) if key in keys else None for key in ROD_DESIGN)
        self._fixed = tuple(float(value) for value in centre.model.rod_design())
        self._lows = jnp.asarray(problem.space.lows, jnp.float64)
        self._highs = jnp.asarray(problem.space.highs, jnp.float64)
        self._base = jnp.asarray(centre.rollout_params)
        self._model = centre.model
        self._min_substeps = int(centre.min_substeps)
        self._static_start = centre.settings.rod_start != "rest"

    def __call__(self, unit):
        a = jnp.clip(jnp.asarray(unit, jnp.float64), -1.0, 1.0)
        design = self._lows + 0.5 * (a + 1.0) * (self._highs - self._lows)  # DesignSpace.to_design
        # XLA's simplifier would fold the products that use the design into its sum (where a low of
        # 0 drops the sum), reassociating the constants: other roundings than numpy's. The barrier
        # keeps the design a value of its own.
        design = lax.optimization_barrier(design)
        rod = tuple(self._fixed[i] if slot is None else design[slot] for i, slot in enumerate(self._slots))
        params = jax_rollout.with_rod_design(self._base, rod, self._model, min_substeps=self._min_substeps,
                                             static_start=self._static_start)
        return design, params
