"""A design's rollout parameters inside jitted code (the JAX path of the co-design methods that
draw or choose a design per episode: distribution, as-action).

:meth:`CodesignProblem.task` builds a design's ControlTask on the host, and its
``rollout_params`` are the rollout core's parameter array. A method that picks a design inside
a jitted loop needs that array as a traced function of the normalised design: :class:`DesignParams`
computes the entries a rod design changes (the spring constant, the damping coefficient, the
contact sub-steps and the rod's start on its static compression) with the host's operations in
the host's order, on the centre design's array, so the array is the host's bit for bit
(tests/test_jax_codesign.py, on random designs of every space preset). Spaces over other model
keys (masses, the actuator) are refused: their parameters are not built here.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jax import lax

# The JAX physics first: it sets XLA's CPU flags (no fused multiply-add, so products and sums
# round as numpy's do) and float64, both before the process's first JAX computation.
from pogo_cli.physics import jax_rollout  # noqa: F401
from pogo_cli.physics import rollout as core
from pogo_cli.physics.params import ROD_DESIGN
from pogo_cli.physics.stepping import STEP_RATE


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
        model = centre.model
        self._slots = tuple(keys.index(key) if key in keys else None for key in ROD_DESIGN)
        self._fixed = tuple(float(value) for value in model.rod_design())
        self._lows = jnp.asarray(problem.space.lows, jnp.float64)
        self._highs = jnp.asarray(problem.space.highs, jnp.float64)
        self._base = jnp.asarray(centre.rollout_params)
        self._total_mass = float(model.total_mass)
        self._gravity = float(model.gravity)
        self._beta = float(model.spring_cubic)
        self._limit = float(model.compression_limit)
        self._dt = float(model.sample_interval)
        self._min_substeps = int(centre.min_substeps)
        self._static_start = centre.settings.rod_start != "rest"

    def __call__(self, unit):
        a = jnp.clip(jnp.asarray(unit, jnp.float64), -1.0, 1.0)
        design = self._lows + 0.5 * (a + 1.0) * (self._highs - self._lows)  # DesignSpace.to_design
        # XLA's simplifier would fold the products below into the design's (where a low of 0 drops
        # the sum), reassociating the constants: other roundings than numpy's. The barrier keeps
        # the design a value of its own.
        design = lax.optimization_barrier(design)
        k, zeta = (self._fixed[i] if slot is None else design[slot] for i, slot in enumerate(self._slots))
        m = self._total_mass
        c = 2.0 * zeta * jnp.sqrt(k * m)  # Design.damping_coefficient
        # physics.stepping.substeps
        stiffness = k + 3.0 * self._beta * self._limit * self._limit
        rate = jnp.sqrt(stiffness / m) + c / m
        n_sub = jnp.maximum(self._min_substeps, jnp.ceil(self._dt * rate / STEP_RATE))
        params = self._base.at[core.P_ALPHA].set(k).at[core.P_C].set(c).at[core.P_N_SUB].set(n_sub)
        if self._static_start:  # ControlTask.rod_start: on the static compression, the stop capping it
            static = jnp.where(k == 0.0, 0.0, -m * self._gravity / jnp.where(k == 0.0, 1.0, k))
            params = params.at[core.P_X0].set(jnp.maximum(static, -self._limit))
        return design, params
