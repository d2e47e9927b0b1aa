"""Design-space sweeps: every design of a grid, evaluated in parallel, then the best refined locally."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from pogo_cli.config.errors import validate_section
from pogo_cli.config.loader import resolved
from pogo_cli.config.stored_configs import upgrade_stored_config
from pogo_cli.core.identity import identity_hash
from pogo_cli.core.space import DesignSpace
from pogo_cli.core.space_config import SpaceConfig
from pogo_cli.errors import RuntimeFault, UsageError
from pogo_cli.physics.command import CommandParams
from pogo_cli.physics.config import CommandConfig, ModelConfig
from pogo_cli.physics.params import ROD_DESIGN, ModelParams
from pogo_cli.tasks.design.problem import DesignProblem
from pogo_cli.tasks.design.truth import offer_optimum, optimum

DEFAULT_RESOLUTION = 201
#: The rod's two design keys (physics.params.ROD_DESIGN), the grid's axes in this order.
STIFFNESS_KEY, DAMPING_KEY = ROD_DESIGN


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: the space, the model and command it simulates, and the grid size."""

    space: DesignSpace
    model: ModelParams
    command: CommandParams
    resolution: int
    identity: dict  # normalised space, model, command and resolution
    problem: DesignProblem  # the problem over the rod's design (ROD_DESIGN), in the grid's order

    @property
    def config_hash(self) -> str:
        return identity_hash(self.identity)


def sweep_identity(space: dict, model: dict, command: dict, resolution: int) -> dict:
    """The identity of a sweep from validated (normalised) sections."""
    return {"space": space, "model": model, "command": command, "resolution": resolution}


@dataclass(frozen=True)
class SweepResult:
    """Grid heights (m) with the spring constants ``stiffness`` (N/m) and the damping ratios
    ``damping`` as flat arrays, the spring constant varying fastest."""

    sweep_id: int
    reused: bool
    space: DesignSpace
    resolution: int
    stiffness: np.ndarray
    damping: np.ndarray
    height: np.ndarray
    wall_s: float

    def best(self) -> tuple[float, float, float]:
        i = int(np.argmax(self.height))
        return float(self.stiffness[i]), float(self.damping[i]), float(self.height[i])


def sweep_spec(overrides, resolution: int) -> SweepSpec:
    """A validated sweep of a config (or of override strings) at ``resolution`` points per axis."""
    if isinstance(resolution, bool) or not isinstance(resolution, int) or resolution < 2:
        raise UsageError(f"--resolution: must be an integer >= 2, got {resolution!r}")
    if resolution > 2001:
        raise UsageError(f"--resolution: at most 2001 per axis, got {resolution}")
    cfg = resolved(overrides)  # the whole config, as for every command
    problem = DesignProblem.from_config(cfg)
    full = problem.space
    k, z = full.rod_variables()
    if full.dim != 2 or k is None or z is None:
        raise UsageError(
            f"space={full.name}: pogo sweep draws a 2-D grid over the spring constant and the damping "
            f"ratio; this space has {full.dim} variable(s) ({', '.join(full.names)}): use "
            f"`pogo optimum space={full.name}` for its ground truth")
    space = DesignSpace(full.name, (k, z))  # grid order: ROD_DESIGN's (the spring constant, then the damping ratio)
    dump = cfg.model_dump(mode="json")
    identity = sweep_identity(dump["space"], dump["model"], dump["command"], resolution)
    return SweepSpec(space, problem.model, problem.command, resolution, identity,
                     replace(problem, space=space))


def grid(space: DesignSpace, resolution: int) -> tuple[np.ndarray, np.ndarray]:
    """Flat (spring constant, damping ratio) arrays of the resolution x resolution grid, the
    spring constant varying fastest."""
    ks, zs = space.grid(resolution)
    kk, zz = np.meshgrid(ks, zs)
    return kk.ravel(), zz.ravel()


def evaluate_grid(spec: SweepSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """The grid's spring constants (N/m), damping ratios, heights (m) and the time it took (s)."""
    ks, zs = grid(spec.space, spec.resolution)
    start = time.perf_counter()
    heights = spec.problem.evaluate(np.column_stack([ks, zs])).heights
    if not np.isfinite(heights).all():
        # Inside the validated range this is a simulator bug: say so, store nothing.
        i = int(np.argmax(~np.isfinite(heights)))
        raise RuntimeFault(f"sweep: the design {STIFFNESS_KEY} {ks[i]!r} N/m, {DAMPING_KEY} {zs[i]!r} gave a "
                           "non-finite height; nothing was stored (please report it)")
    return ks, zs, heights, time.perf_counter() - start


def refine(spec: SweepSpec, stiffness: float, damping: float) -> tuple[float, float, float]:
    """Nelder-Mead on the max height from a grid design (the spring constant ``stiffness`` in N/m,
    the damping ratio ``damping``), inside the space's bounds."""
    # scipy.optimize (0.8 s) only once the grid is done: a bad --db or override is reported without it.
    from scipy.optimize import minimize

    space = spec.space

    def negative_height(a):
        return -float(spec.problem.evaluate(space.to_design(a)).heights[0])

    start = space.to_action(np.array([stiffness, damping]))
    # A simplex about one grid cell wide around the grid optimum.
    cell = 2.0 / (spec.resolution - 1)
    simplex = np.array([start, start + [cell, 0.0], start + [0.0, cell]])
    simplex = np.clip(simplex, -1.0, 1.0)
    simplex[1:][np.all(simplex[1:] == start, axis=1)] -= cell
    result = minimize(negative_height, start, method="Nelder-Mead", bounds=[(-1, 1), (-1, 1)],
                      options={"initial_simplex": simplex, "xatol": 1e-7, "fatol": 1e-12,
                               "maxiter": 2000})
    best = result.x if -result.fun >= -negative_height(start) else start
    k, z = space.to_design(best)
    return k, z, -negative_height(best)


def run_sweep(spec: SweepSpec, store) -> SweepResult:
    """Evaluate and store the grid, or reuse an identical stored sweep."""
    stored = store.find_sweep(spec.config_hash)
    if stored is not None:
        sweep_id, ks, zs, hs, wall = stored
        return SweepResult(sweep_id, True, spec.space, spec.resolution, ks, zs, hs, wall)
    ks, zs, hs, wall = evaluate_grid(spec)
    sweep_id = store.write_sweep(spec, ks, zs, hs, wall)
    return SweepResult(sweep_id, False, spec.space, spec.resolution, ks, zs, hs, wall)


@dataclass(frozen=True)
class SweepOutcome:
    """A sweep, its best grid design and that design refined, each (the spring constant in N/m,
    the damping ratio, height m);
    ``truth``: what became of the refined design as a candidate ground truth ("stored",
    "replaced", "kept": the stored optimum is as good or better; None: the problem's reward
    is not the max height, which the grid ranks by)."""

    result: SweepResult
    grid_best: tuple[float, float, float]
    refined: tuple[float, float, float]
    truth: str | None


def sweep_and_refine(spec: SweepSpec, store) -> SweepOutcome:
    """``pogo sweep``: the stored (or evaluated) grid, its best design refined by Nelder-Mead,
    and that design offered as the ground truth of the max-height problem: the optima
    table keeps one optimum per problem, the best candidate found by any method."""
    result = run_sweep(spec, store)
    grid_best = result.best()
    refined = refine(spec, grid_best[0], grid_best[1])
    truth = None
    if spec.problem.reward.name == "height":
        k_name, z_name = spec.space.names
        candidate = optimum(spec.problem, {k_name: float(refined[0]), z_name: float(refined[1])},
                            float(refined[2]), float(refined[2]),
                            f"grid {spec.resolution}x{spec.resolution}+nelder-mead", spec.resolution ** 2,
                            float(result.wall_s))
        truth = offer_optimum(spec.problem, store, candidate)
    return SweepOutcome(result, grid_best, refined, truth)


def stored_sweep_hash(stored: dict) -> str | None:
    """The identity hash this pogo gives a stored sweep config, or None if it no longer validates."""
    stored = upgrade_stored_config(stored)
    try:
        dump = {section: validate_section(model, stored[section], section).model_dump(mode="json")
                for section, model in (("space", SpaceConfig), ("model", ModelConfig), ("command", CommandConfig))}
    except (UsageError, KeyError, TypeError):
        return None
    resolution = stored.get("resolution")
    if isinstance(resolution, bool) or not isinstance(resolution, int):
        return None
    return identity_hash(sweep_identity(dump["space"], dump["model"], dump["command"], resolution))
