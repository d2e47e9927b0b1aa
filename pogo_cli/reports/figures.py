"""The paper's figures: aggregated data in, matplotlib Figure out (nothing here reads the DB)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from pogo_cli.physics.command import JumpCommand  # noqa: E402
from pogo_cli.physics.params import ROD_DESIGN, ROD_DESIGN_UNITS  # noqa: E402
from pogo_cli.physics.simulator import Jump  # noqa: E402
from pogo_cli.reports import learners, pareto  # noqa: E402

REWARD_LABELS = {"height": "Learn max height", "target": "Learn specified height"}
_COMMAND_WINDOW_S = 0.16
#: The rod's design keys (the spring constant, the damping ratio): the sweep's and the learned designs' columns.
_STIFFNESS, _DAMPING = ROD_DESIGN
#: Each rod design key as the paper's figures print it: its symbol in a title or legend, its axis label.
#: Derived here from ROD_DESIGN (the physics owns the keys, the figures their display); the damping
#: ratio's symbol is the LaTeX math of its key.
_SYMBOL = {_STIFFNESS: "k", _DAMPING: rf"$\{_DAMPING}$"}
_AXIS_LABEL = {_STIFFNESS: f"Spring constant ({ROD_DESIGN_UNITS[_STIFFNESS]})",
               _DAMPING: f"Damping ratio {_SYMBOL[_DAMPING]}"}


def _figure(width=6.4, height=4.0) -> tuple[Figure, plt.Axes]:
    fig, ax = plt.subplots(figsize=(width, height), layout="constrained")
    return fig, ax


def _command_time(command: JumpCommand) -> np.ndarray:
    end = max(command.end_time * 1.25, 0.05)
    return np.linspace(0.0, min(end, _COMMAND_WINDOW_S * 2), 4001)


def jump_command(command: JumpCommand) -> Figure:
    """Paper Fig. 2, Jumping Command: the actuator's acceleration (m/s^2) against time."""
    t = _command_time(command)
    fig, ax = _figure()
    ax.plot(t, command.acceleration(t), lw=1.5)
    ax.set(title="Jumping Command", xlabel="Time (s)", ylabel="Actuator acceleration (m/s$^2$)")
    ax.grid(alpha=0.3)
    return fig


def actuator_motion(command: JumpCommand) -> Figure:
    """Paper Fig. 3, Resulting Actuator Motion: x_a (mm) and its velocity (m/s)."""
    t = _command_time(command)
    fig, (ax_x, ax_v) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 5.0), layout="constrained")
    ax_x.plot(t, 1e3 * command.position(t), lw=1.5)
    ax_x.set(ylabel="Actuator position $x_a$ (mm)", title="Resulting Actuator Motion")
    ax_v.plot(t, command.velocity(t), lw=1.5, color="C1")
    ax_v.set(xlabel="Time (s)", ylabel="Actuator velocity (m/s)")
    for ax in (ax_x, ax_v):
        ax.grid(alpha=0.3)
    return fig


def impulse_decomposition(command: JumpCommand) -> Figure:
    """Paper Fig. 4: the impulse sequence, each impulse's step, and their sum (the command)."""
    t = _command_time(command)
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(6.4, 6.4), layout="constrained")
    axes[0].stem(command.impulse_times, command.impulse_amplitudes, basefmt="k-")
    axes[0].set(ylabel="Impulse amplitude $A_i$")
    fig.suptitle("Decomposition of the Jump Command into a Step\nConvolved with an Impulse Sequence")
    for i, row in enumerate(command.step_response_components(t)):
        axes[1].plot(t, row, lw=1.0, label=f"$A_{i + 1}$ step")
    axes[1].set(ylabel="Step components (m/s$^2$)")
    axes[1].legend(fontsize="x-small", ncol=3)
    axes[2].plot(t, command.acceleration(t), lw=1.5, color="k")
    axes[2].set(xlabel="Time (s)", ylabel="Command (m/s$^2$)")
    for ax in axes:
        ax.grid(alpha=0.3)
    return fig


def _rod_design(jump: Jump) -> tuple[float, float]:
    """The simulated design's spring constant (N/m) and damping ratio, as stored on the jump."""
    return tuple(getattr(jump.design, key) for key in ROD_DESIGN)  # type: ignore[return-value]


def stutter_jump(jump: Jump) -> Figure:
    """Paper Fig. 5, Example Stutter Jump: rod height (m) and actuator position (m) against time."""
    fig, ax = _figure()
    ax.plot(jump.t, jump.x, lw=1.5, label="Rod height $x$")
    ax.plot(jump.t, jump.x_a, lw=1.0, ls="--", label="Actuator position $x_a$")
    ax.axhline(0.0, color="k", lw=0.5)
    k, z = _rod_design(jump)
    ax.set(title=f"Example Stutter Jump ({_SYMBOL[_STIFFNESS]} = {k:g} N/m, {_SYMBOL[_DAMPING]} = {z:g})",
           xlabel="Time (s)", ylabel="Position (m)")
    ax.legend()
    ax.grid(alpha=0.3)
    return fig


def design_space(sweep: pd.DataFrame, learned: pd.DataFrame | None, space: str) -> Figure:
    """Paper Figs. 6-7: max height (m) over spring constant x damping ratio, learned designs overlaid."""
    ks = np.unique(sweep[_STIFFNESS].to_numpy())
    zs = np.unique(sweep[_DAMPING].to_numpy())
    heights = sweep.sort_values([_DAMPING, _STIFFNESS]).height.to_numpy().reshape(zs.size, ks.size)
    fig, ax = _figure(6.4, 4.8)
    # A uniform grid: an image (one raster) rather than 40,000 vector quads in the PDF.
    dk = (ks[-1] - ks[0]) / max(ks.size - 1, 1) / 2
    dz = (zs[-1] - zs[0]) / max(zs.size - 1, 1) / 2
    mesh = ax.imshow(heights, origin="lower", aspect="auto", cmap="viridis", interpolation="nearest",
                     extent=(ks[0] - dk, ks[-1] + dk, zs[0] - dz, zs[-1] + dz))
    fig.colorbar(mesh, ax=ax, label="Max height (m)")
    if learned is not None and not learned.empty:
        for (reward,), group in learned.groupby(["reward_name"]):
            ax.scatter(group[_STIFFNESS], group[_DAMPING], s=14, edgecolor="w", linewidth=0.5, clip_on=False,
                       label=f"Learned: {REWARD_LABELS.get(reward, reward)} ({len(group)} seeds)")
        ax.legend(fontsize="small", loc="upper right")
    title = "Narrow" if space == "narrow" else "Broad" if space == "broad" else space
    ax.set(title=f"Jumping Performance of {title} Design Space", xlabel=_AXIS_LABEL[_STIFFNESS],
           ylabel=_AXIS_LABEL[_DAMPING])
    return fig


CURVES = {
    "height": ("height", "Height (m)", "Height Reached During Training"),
    "reward": ("reward", "Reward", "Reward Received During Training"),
    "spring": (_STIFFNESS, _AXIS_LABEL[_STIFFNESS], "Spring Constant Selected During Training"),
    _DAMPING: (_DAMPING, _AXIS_LABEL[_DAMPING], "Damping Ratio Selected During Training"),
}


def learning_curve(curves: pd.DataFrame, quantity: str, space: str) -> Figure:
    """Paper Figs. 8-15: mean +- std over seeds per episode, one line per reward.

    ``curves`` has columns reward_name, episode, <column>_mean, <column>_std
    for the experiments of one design space. Rewards have different units, so
    the reward figure gets one panel per reward.
    """
    column, ylabel, title = CURVES[quantity]
    rewards = sorted(curves.reward_name.unique())
    panels = len(rewards) if quantity == "reward" else 1
    fig, axes = plt.subplots(1, panels, figsize=(6.4 if panels == 1 else 9.6, 4.0),
                             layout="constrained", squeeze=False)
    for i, reward in enumerate(rewards):
        ax = axes[0][i if panels > 1 else 0]
        c = curves[curves.reward_name == reward].sort_values("episode")
        mean, std = c[f"{column}_mean"].to_numpy(), c[f"{column}_std"].to_numpy()
        line, = ax.plot(c.episode, mean, lw=1.2, label=f"{REWARD_LABELS.get(reward, reward)} (mean)")
        ax.fill_between(c.episode, mean - std, mean + std, color=line.get_color(), alpha=0.25,
                        label="$\\pm$1 std over seeds")
        ax.set(xlabel="Episode", ylabel=ylabel if panels == 1 else f"{ylabel}: {reward}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small")
    fig.suptitle(f"{title} ({space} design space)")
    return fig


def height_vs_time(jumps: dict[str, Jump]) -> Figure:
    """Paper Fig. 16, Height vs Time of Average Optimal Designs: one line per experiment."""
    fig, ax = _figure(6.4, 4.0 + 0.25 * len(jumps))
    for label, jump in jumps.items():
        k, z = _rod_design(jump)
        ax.plot(jump.t, jump.x, lw=1.3,
                label=f"{label}: {_SYMBOL[_STIFFNESS]} = {k:.4g} N/m, {_SYMBOL[_DAMPING]} = {z:.3g}")
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set(title="Height vs Time of Average Optimal Designs", xlabel="Time (s)", ylabel="Height (m)")
    # Below the axes: the curves fill the whole plot area.
    ax.legend(fontsize="small", loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=1)
    ax.grid(alpha=0.3)
    return fig


def variable_curves(curves: pd.DataFrame, units: dict[str, str], title: str) -> Figure:
    """Each design variable's mean +- std over seeds against the episode (one panel per variable)."""
    names = list(units)
    fig, axes = plt.subplots(len(names), 1, sharex=True, figsize=(6.4, 1.9 * len(names) + 0.8),
                             layout="constrained", squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        g = curves[curves.variable == name].sort_values("episode")
        ax.plot(g.episode, g["mean"], lw=1.2)
        ax.fill_between(g.episode, g["mean"] - g["std"], g["mean"] + g["std"], alpha=0.25)
        unit = units[name]
        ax.set(ylabel=f"{name}" + (f" ({unit})" if unit not in ("", "-") else ""))
        ax.grid(alpha=0.3)
    axes[-1, 0].set(xlabel="Episode")
    fig.suptitle(title)
    return fig


def codesign_jump(codesigned: Jump, fixed: Jump, codesigned_label: str, fixed_label: str) -> Figure:
    """Rod height and actuator position of the best co-designed command against the paper's fixed one."""
    fig, (ax_x, ax_a) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 5.6), layout="constrained")
    for jump, label, style in ((codesigned, codesigned_label, "-"), (fixed, fixed_label, "--")):
        ax_x.plot(jump.t, jump.x, lw=1.5, ls=style, label=label)
        ax_a.plot(jump.t, 1e3 * jump.x_a, lw=1.2, ls=style, label=label)
    ax_x.axhline(0.0, color="k", lw=0.5)
    ax_x.set(ylabel="Rod height $x$ (m)", title="Co-designed Stutter Jump against the Paper's Command")
    ax_a.set(xlabel="Time (s)", ylabel="Actuator position $x_a$ (mm)")
    ax_x.legend(fontsize="small", loc="upper right")
    for ax in (ax_x, ax_a):
        ax.grid(alpha=0.3)
    return fig


def learner_regret(bands: dict[str, pd.DataFrame], title: str) -> Figure:
    """Median relative simple regret (optimum - best so far) / optimum against evaluations,
    with the 25-75 % band over seeds, one line per learner; log-log axes."""
    floor = learners.REGRET_FLOOR
    fig, ax = _figure(8.4, 4.4)
    for i, (label, frame) in enumerate(bands.items()):
        color = f"C{i % 10}"
        ax.plot(frame.evaluations, frame["median"], color=color, lw=1.5, label=label)
        ax.fill_between(frame.evaluations, frame.q25, frame.q75, color=color, alpha=0.2, lw=0)
    ax.set(xscale="log", yscale="log", xlabel="Evaluations (designs simulated)",
           ylabel="Relative simple regret (median, 25-75 %)", title=title)
    ax.set_ylim(bottom=floor * 0.5)
    ax.axhline(floor, color="0.5", lw=0.8, ls=":")
    ax.annotate(f"optimum reached (drawn at {floor:g})", (1, floor), xytext=(2, 3),
                textcoords="offset points", fontsize=7, color="0.4")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def learner_ecdf(grid: np.ndarray, curves: dict[str, np.ndarray], targets: tuple[float, ...],
                 title: str) -> Figure:
    """COCO-style runtime ECDF: fraction of (seed, target) pairs solved against evaluations."""
    fig, ax = _figure(8.4, 4.4)
    for i, (label, fractions) in enumerate(curves.items()):
        ax.step(grid, fractions, where="post", color=f"C{i % 10}", lw=1.5, label=label)
    shown = ", ".join(f"{t * 100:g} %" for t in targets)
    ax.set(xscale="log", ylim=(-0.02, 1.02), xlabel="Evaluations (designs simulated)",
           ylabel=f"Fraction of (seed, target) pairs solved\n(targets: within {shown} of the optimum)",
           title=title)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def pareto_front(front: np.ndarray, seeds: list[np.ndarray], combined: np.ndarray,
                 axes: tuple[str, str], learner: str, reference: str, title: str) -> Figure:
    """A learner's fronts against the reference front, in the plane of the first two objectives.

    Every array is (n, m) objective values, first objective first; x is the second objective
    and y the first (energy against height). ``front``: the reference front (a black line for
    two objectives, black dots for the projection of more); ``seeds``: each seed's
    non-dominated set (faint markers); ``combined``: the non-dominated set of all seeds'
    evaluations (a coloured line, markers alone when projected; labelled with ``learner``).
    ``axes`` is (x label, y label); the legend's title gives the hypervolume's reference
    point (``reference``, as text).
    """
    fig, ax = _figure(6.4, 4.6)
    projected = front.shape[1] > 2
    ax.plot(front[:, 1], front[:, 0], color="k", lw=1.2, ls="none" if projected else "-",
            marker="." if projected else None, ms=2,
            label=f"reference front ({len(front)} points{', projected' if projected else ''})")
    for i, points in enumerate(seeds):
        ax.plot(points[:, 1], points[:, 0], ls="none", marker="o", ms=3.5, color="C0", alpha=0.25,
                label=f"each seed's front ({len(seeds)} seeds)" if i == 0 else "_nolegend_")
    ax.plot(combined[:, 1], combined[:, 0], color="C1", lw=1.5, ls="none" if projected else "-", marker="o", ms=3.5,
            label=f"{learner}: front of all seeds ({len(combined)} points)")
    ax.set(xlabel=axes[0], ylabel=axes[1], title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small", loc="best", title=f"reference point: {reference}", title_fontsize="small")
    return fig


def pareto_regret(bands: dict[str, pd.DataFrame], title: str) -> Figure:
    """Median relative hypervolume regret (HV(reference front) - HV) / HV(reference front) against
    evaluations, with the 25-75 % band over seeds, one line per learner; log-log axes."""
    floor = pareto.REGRET_FLOOR
    fig, ax = _figure(8.4, 4.4)
    for i, (label, frame) in enumerate(bands.items()):
        color = f"C{i % 10}"
        ax.plot(frame.evaluations, frame["median"], color=color, lw=1.5, label=label)
        ax.fill_between(frame.evaluations, frame.q25, frame.q75, color=color, alpha=0.2, lw=0)
    ax.set(xscale="log", yscale="log", xlabel="Evaluations (designs simulated)",
           ylabel="Relative hypervolume regret\n(median, 25-75 %)", title=title)
    lowest = min((float(np.nanmin(f.q25)) for f in bands.values() if len(f)), default=floor)
    if lowest <= floor:  # some seeds reach the front: show where that is drawn
        ax.set_ylim(bottom=floor * 0.5)
        ax.axhline(floor, color="0.5", lw=0.8, ls=":")
        ax.annotate(f"reference front reached (drawn at {floor:g})", (1, floor), xytext=(2, 3),
                    textcoords="offset points", fontsize=7, color="0.4")
    else:  # the regret's own range: a floor decades below would flatten every curve
        ax.set_ylim(bottom=lowest * 0.5)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def control_learning_curves(grid: np.ndarray, bands: dict[str, tuple], optimum_height: float,
                            stutter_height: float, title: str) -> Figure:
    """Controllers' max height per episode (m) against env steps: median and the 25-75 % band
    over seeds per learner, with the trajectory optimum and the stutter command as lines."""
    fig, ax = _figure(8.4, 4.4)
    for i, (label, (median, low, high)) in enumerate(bands.items()):
        color = f"C{i % 10}"
        ax.plot(grid, median, color=color, lw=1.5, label=label)
        ax.fill_between(grid, low, high, color=color, alpha=0.2, lw=0)
    ax.axhline(optimum_height, color="k", lw=1.0, ls="--", label=f"trajectory optimum ({optimum_height:.4f} m)")
    ax.axhline(stutter_height, color="0.5", lw=1.0, ls=":", label=f"stutter command ({stutter_height:.4f} m)")
    ax.set(xlabel="Env steps (control periods)",
           ylabel="Max height per training episode (m)\nmean of 10 episodes; median, 25-75 % of seeds",
           title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def control_trajectories(rollouts: dict[str, object], title: str) -> Figure:
    """Rod height (m), actuator position (m) and applied acceleration (m/s^2) against time for
    each labelled rollout (control.task.Rollout): learned policies, the optimum, the stutter."""
    fig, axes = plt.subplots(3, 1, figsize=(8.4, 7.2), sharex=True, layout="constrained")
    for i, (label, rollout) in enumerate(rollouts.items()):
        color = f"C{i % 10}"
        axes[0].plot(rollout.t, rollout.x, color=color, lw=1.3, label=label)
        axes[1].plot(rollout.t, rollout.x_a * 1e3, color=color, lw=1.3)
        starts = np.append(rollout.segment_starts, rollout.t[-1])
        accels = np.append(rollout.segment_accels, rollout.segment_accels[-1])
        axes[2].step(starts, accels, where="post", color=color, lw=1.1)
    axes[0].set(ylabel="Rod height x (m)", title=title)
    axes[1].set(ylabel="Actuator x$_a$ (mm)")
    axes[2].set(ylabel="Applied accel. (m/s$^2$)", xlabel="Time (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def codesign_designs(curves: dict[str, object], space, optimum_design, title: str) -> Figure:
    """Each method's current design (one panel row per variable, one column per method) against env
    steps, one line per seed, with the joint optimum's design as a dashed line. ``curves``: label ->
    frame with run_id, spent and current_<variable> columns."""
    names = space.names
    units = {v.name: v.unit for v in space.variables}
    fig, axes = plt.subplots(len(names), len(curves), figsize=(3.0 * len(curves) + 1.0, 2.6 * len(names)),
                             squeeze=False, sharex=True, sharey="row", layout="constrained")
    for col, (label, frame) in enumerate(curves.items()):
        for row, name in enumerate(names):
            ax = axes[row][col]
            for i, (_, run) in enumerate(frame.groupby("run_id")):
                ax.plot(run.spent, run[f"current_{name}"], color=f"C{i % 10}", lw=0.9, alpha=0.8)
            ax.axhline(optimum_design[row], color="k", lw=1.0, ls="--")
            ax.grid(alpha=0.3)
            if row == 0:
                ax.set_title(label, fontsize=9)
            if col == 0:
                unit = "" if units[name] in ("-", "") else f" ({units[name]})"
                ax.set_ylabel(f"{name}{unit}")
            if row == len(names) - 1:
                ax.set_xlabel("Env steps")
    fig.suptitle(f"{title}: each seed's current design; dashed: the joint optimum", fontsize=10)
    return fig


def codesign_heights(grid: np.ndarray, bands: dict[str, tuple], optimum_height: float, stutter_height: float,
                     title: str) -> Figure:
    """Max height per episode (m) against env steps, median and the 25-75 % band over seeds per
    method, with the joint optimum and the stutter at its design optimum as lines."""
    fig, ax = _figure(8.4, 4.4)
    for i, (label, (median, low, high)) in enumerate(bands.items()):
        color = f"C{i % 10}"
        ax.plot(grid, median, color=color, lw=1.5, label=label)
        ax.fill_between(grid, low, high, color=color, alpha=0.2, lw=0)
    ax.axhline(optimum_height, color="k", lw=1.0, ls="--", label=f"joint optimum ({optimum_height:.4f} m)")
    if np.isfinite(stutter_height):
        ax.axhline(stutter_height, color="0.5", lw=1.0, ls=":",
                   label=f"stutter at its design optimum ({stutter_height:.4f} m)")
    ax.set(xlabel="Env steps (design evaluations included)",
           ylabel="Max height per episode (m)\nmean of 10 episodes; median, 25-75 % of seeds", title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


#: Where a relative regret of 0 (the ground truth reached) is drawn on the regret-vs-budget log axis.
BUDGET_REGRET_FLOOR = 1e-4


def regret_vs_budget(series: dict[str, tuple], references: list[tuple[str, float]], targets: tuple[float, ...],
                     title: str) -> Figure:
    """Median relative regret of the final rollouts against the budget (env steps per seed), with the
    25-75 % band over seeds, one line per series (label -> (budgets, median, q25, q75)); log-log.
    ``references``: (label, relative regret) drawn as horizontal lines (the stutter command, the
    co-designed command); ``targets``: relative regrets marked as dotted lines (5 %, 1 %)."""
    floor = BUDGET_REGRET_FLOOR
    fig, ax = _figure(8.4, 4.4)
    for i, (label, (budgets, median, low, high)) in enumerate(series.items()):
        color = f"C{i % 10}"
        ax.plot(budgets, np.maximum(median, floor), color=color, lw=1.5, marker="o", ms=4, label=label)
        ax.fill_between(budgets, np.maximum(low, floor), np.maximum(high, floor), color=color, alpha=0.2, lw=0)
    for j, (label, relative) in enumerate(references):
        ax.axhline(max(relative, floor), color=("k", "0.45")[j % 2], lw=1.0, ls=("--", "-.")[j % 2],
                   label=f"{label} ({relative * 100:.1f} %)")
    for target in targets:
        ax.axhline(target, color="0.6", lw=0.8, ls=":")
        ax.annotate(f"{target * 100:g} %", (1.0, target), xycoords=("axes fraction", "data"), xytext=(-22, 2),
                    textcoords="offset points", fontsize=7, color="0.4")
    ax.set(xscale="log", yscale="log", xlabel="Budget (env steps per seed)",
           ylabel="Relative regret of the final rollout\n(median, 25-75 % of seeds)", title=title)
    # Down to the lowest band (at least to the 1 % line), not to the floor unless a seed reached it.
    lowest = min([min(targets, default=floor), *(float(np.min(np.maximum(low, floor)))
                                                 for _, _, low, _ in series.values())])
    ax.set_ylim(bottom=max(floor * 0.5, lowest * 0.5))
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig
