"""The interactive (plotly) figures of `pogo report --html`, as JSON-able figure dicts.

Each figure is built from the same loaders as the PNG figures and tables (``ReportData``: the
store's episodes, the controllers' and co-design experiments with their optima, the Pareto
cases with their reference fronts), so a number cannot differ; a figure whose data the
database lacks (the registry's MissingData) is left out. Nothing here draws: the page
(``reports.html``) hands each figure to Plotly.newPlot.

What is subsampled or aggregated, and where (the page must stay small for 400,000 episodes):

* height against episode (:data:`SEED_POINTS`): at most 400 points per seed, evenly strided over
  its episodes, the first and the last episode always kept; the median over seeds is taken over
  every episode first, then strided the same way;
* parallel coordinates (:data:`PARCOORDS_EPISODES`): at most 2,000 episodes per experiment, an
  equal share per seed, evenly strided over each seed's episodes (its last kept);
* controller trajectories (:data:`TRAJECTORY_POINTS`): at most 1,000 samples per rollout,
  evenly strided, the first, the last and the highest sample kept;
* Pareto fronts and co-design designs are drawn whole (non-dominated points; one point per seed).

Displayed numbers are rounded to :data:`DISPLAY_DIGITS` significant digits (the JSON is the
page's bulk); the tables keep the exact numbers. Non-finite values become ``null`` (JSON has no
NaN). Every trace that belongs to an experiment carries ``meta = {"experiment": name, "seed":
seed or None}`` (the page's experiment toggles find them by it) and ``legendgroup = name``, but
for a ``parcoords`` trace, which has no legend and no such property.
Text that plotly renders (titles, trace names, hover text) is HTML-escaped, since plotly reads
it as a subset of HTML; ``meta`` and ``legendgroup`` keep the stored name as it is.
"""

from __future__ import annotations

import html
import json
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from pogo_cli.config import stored_configs
from pogo_cli.core import pareto as pareto_core
from pogo_cli.core.rewards import VOCABULARY
from pogo_cli.physics.outcomes import NAMES as OUTCOME_NAMES
from pogo_cli.physics.outcomes import UNITS
from pogo_cli.physics.params import ROD_DESIGN
from pogo_cli.reports.artifacts import MissingData

if TYPE_CHECKING:
    from pogo_cli.reports.build import ReportData

#: Points per seed of a height-against-episode curve (evenly strided, last episode kept).
SEED_POINTS = 400
#: Episodes per experiment of its parallel-coordinates figure (an equal share per seed).
PARCOORDS_EPISODES = 2_000
#: Samples per rollout of a controller-trajectory curve (1 ms samples, evenly strided).
TRAJECTORY_POINTS = 1_000
#: Significant digits of a displayed number.
DISPLAY_DIGITS = 6
#: The kinds of episode values that are parallel-coordinates axes, in axis order.
PARCOORDS_KINDS = ("variable", "current", "outcome", "objective")

SECTION_PAPER, SECTION_LEARNERS, SECTION_PARETO = "paper", "learners", "pareto"
SECTION_CONTROLLERS, SECTION_CODESIGN = "controllers", "codesign"


@dataclass(frozen=True)
class InteractiveFigure:
    """One interactive figure of the page: its section (a SECTION key of the page), a unique id
    (an HTML id), its title and caption, and the plotly figure as a JSON-able dict
    (``{"data": [...], "layout": {...}}``, plain lists and floats)."""

    section: str
    id: str
    title: str
    caption: str
    figure: dict


def interactive_figures(data: ReportData) -> list[InteractiveFigure]:
    """Every interactive figure the database has the data for, in page order: per design
    experiment its height against episode and its parallel coordinates (sections ``paper`` for
    the paper's learners, else ``learners``), the Pareto front of each multi-objective
    experiment with a reference front (``pareto``), the trajectories of each controller
    experiment with a trajectory optimum (``controllers``) and the final designs of each
    co-design problem with a joint optimum (``codesign``)."""
    if data.store is None:
        return []
    made: list[InteractiveFigure] = []
    for make in (_design_figures, _pareto_figures, _controller_figures, _codesign_figures):
        try:
            made += make(data)
        except MissingData:  # the database lacks that kind; the others still apply
            continue
    return made


# -- numbers for display -------------------------------------------------------------------------

def display_values(values, digits: int = DISPLAY_DIGITS) -> list:
    """``values`` as a list of floats rounded to ``digits`` significant digits (None where not
    finite): what a figure shows, not what the tables compute with."""
    v = np.asarray(values, dtype=float).ravel()
    out = v.copy()
    finite = np.isfinite(v) & (v != 0.0)
    decimals = np.zeros(v.shape, dtype=int)
    decimals[finite] = digits - 1 - np.floor(np.log10(np.abs(v[finite]))).astype(int)
    # np.round scales by a power of ten, exact for these; one call per distinct decimal count.
    for d in np.unique(decimals[finite]):
        chosen = finite & (decimals == d)
        out[chosen] = np.round(v[chosen], int(d))
    listed = out.tolist()
    if not np.isfinite(v).all():
        listed = [x if np.isfinite(x) else None for x in listed]
    return listed


def _integers(values) -> list[int]:
    return [int(x) for x in np.asarray(values).ravel()]


def strided(n: int, limit: int, keep=()) -> np.ndarray:
    """Sorted indices of at most ``limit`` of ``n`` items (``limit`` >= 2 + len(keep)), evenly
    spaced, the first and the last always among them, and ``keep``'s (indices that must stay: a peak)."""
    if n <= limit:
        return np.arange(n)
    keep = np.unique(np.asarray(keep, dtype=np.int64))
    chosen = np.linspace(0, n - 1, max(limit - len(keep), 2)).round().astype(np.int64)
    return np.unique(np.concatenate([chosen, keep]))


def _text(value) -> str:
    """Stored text as plotly renders it literally (plotly reads its text as a subset of HTML)."""
    return html.escape(str(value), quote=False)


def _label(name: str, unit: str | None) -> str:
    """An axis title: the quantity and its unit (none for a dimensionless one, ``-``)."""
    return _text(name) if unit in ("", "-", None) else f"{_text(name)} ({_text(unit)})"


def _meta(experiment: str, seed=None) -> dict:
    return {"experiment": str(experiment), "seed": None if seed is None else int(seed)}


def _layout(title: str, x_title: str, y_title: str, hovermode: str = "closest", **more) -> dict:
    return {"title": {"text": title}, "hovermode": hovermode,
            "xaxis": {"title": {"text": x_title}}, "yaxis": {"title": {"text": y_title}},
            # One click hides one seed; the page's experiment toggles hide a whole experiment.
            "legend": {"groupclick": "toggleitem"}, "margin": {"t": 60}, **more}


def _config(experiment) -> dict:
    config = experiment.config
    return config if isinstance(config, dict) else json.loads(config)


def _objective_units(config: dict) -> dict[str, str]:
    """The unit of each stored objective of a design experiment's reward (its outcome's, or the
    reward vocabulary's for the single ``reward``)."""
    reward = config.get("reward")
    if not isinstance(reward, dict):
        return {}
    if reward.get("objectives"):
        return {o.get("name"): UNITS.get(o.get("outcome"), "") for o in reward["objectives"]}
    if reward.get("outcome"):
        return {"reward": UNITS.get(reward["outcome"], "")}
    known = VOCABULARY.get(reward.get("name"))
    return {"reward": known.unit if known is not None else ""}


# -- design experiments: height against episode, parallel coordinates ---------------------------

def _design_figures(data: ReportData) -> list[InteractiveFigure]:
    """Per design experiment (finished seeds), its height-against-episode figure and its
    parallel coordinates, in experiment order; section ``paper`` for the paper's learners."""
    exps = data.experiments
    if exps.empty:
        return []
    store = data.store
    paper = set(int(i) for i in data.paper_learner_experiments.id)
    long = store.episode_values(exps.id.tolist(), kinds=list(PARCOORDS_KINDS), finished_only=True)
    variables = store.experiment_variables()
    made = []
    for _, exp in exps.iterrows():
        exp_id = int(exp.id)
        mine = long[long.experiment_id == exp_id]
        section = SECTION_PAPER if exp_id in paper else SECTION_LEARNERS
        heights = mine[(mine.kind == "outcome") & (mine.name == "max_height")]
        if not heights.empty:
            made.append(_height_figure(exp, heights, section))
        own = variables[variables.experiment_id == exp_id].sort_values("position")
        figure = _parcoords_figure(exp, mine, section, dict(zip(own.name, own.unit)), list(own.name))
        if figure is not None:
            made.append(figure)
    return made


def _height_figure(exp, heights: pd.DataFrame, section: str) -> InteractiveFigure:
    """Height (m) against episode, one trace per seed (:data:`SEED_POINTS` per seed at most) and
    the median over seeds."""
    name = str(exp["name"])
    traces = []
    ordered = heights.sort_values(["seed", "episode"], kind="stable")
    for seed, run in ordered.groupby("seed", sort=True):
        episodes, values = run.episode.to_numpy(), run.value.to_numpy()
        keep = strided(len(run), SEED_POINTS)
        traces.append({
            "type": "scatter", "mode": "lines", "name": f"seed {int(seed)}",
            "x": _integers(episodes[keep]), "y": display_values(values[keep]),
            "line": {"width": 1}, "opacity": 0.5, "legendgroup": name, "meta": _meta(name, seed),
            "hovertemplate": (f"{_text(name)}<br>seed {int(seed)}<br>episode %{{x}}<br>"
                              "height %{y:.6g} m<extra></extra>")})
    seeds = len(traces)
    median = heights.groupby("episode", sort=True).value.median()
    keep = strided(len(median), SEED_POINTS)
    traces.append({
        "type": "scatter", "mode": "lines", "name": f"median over {seeds} seeds",
        "x": _integers(median.index.to_numpy()[keep]), "y": display_values(median.to_numpy()[keep]),
        "line": {"width": 3, "color": "black"}, "legendgroup": name, "meta": _meta(name),
        "hovertemplate": (f"{_text(name)}<br>median over {seeds} seeds<br>episode %{{x}}<br>"
                          "height %{y:.6g} m<extra></extra>")})
    title = f"{name}: height against episode ({seeds} seeds)"
    return InteractiveFigure(
        section, f"interactive-height-e{int(exp.id)}", title,
        f"Experiment {int(exp.id)} {name} (agent {exp.agent}): the max height of each episode, one curve per seed "
        f"(at most {SEED_POINTS} points each, evenly strided, the last episode kept) and the median over seeds. "
        "Click a legend entry to hide a seed.",
        {"data": traces, "layout": _layout(_text(title), "episode", _label("max height", UNITS["max_height"]))})


def _parcoords_axes(mine: pd.DataFrame, order: list[str]) -> list[tuple[str, str]]:
    """The (kind, name) of each quantity that varies over the experiment's episodes (min < max,
    NaN ignored), in axis order: variables by position, then current designs, outcomes in the
    registry's order, objectives."""
    ranges = mine.groupby(["kind", "name"], sort=False).value.agg(["min", "max"])
    varying = {key for key, row in ranges.iterrows() if row["min"] < row["max"]}

    def rank(key):
        kind, name = key
        within = {"variable": order, "current": order, "outcome": list(OUTCOME_NAMES)}.get(kind, [])
        return (PARCOORDS_KINDS.index(kind), within.index(name) if name in within else len(within), name)

    return sorted(varying, key=rank)


def _parcoords_figure(exp, mine: pd.DataFrame, section: str, units: dict, order: list[str]) -> InteractiveFigure | None:
    """Parallel coordinates of an experiment's varying variables, outcomes and objectives over
    at most :data:`PARCOORDS_EPISODES` of its episodes; None where fewer than two vary."""
    axes = _parcoords_axes(mine, order)
    if len(axes) < 2:
        return None
    name = str(exp["name"])
    mine = mine[pd.MultiIndex.from_frame(mine[["kind", "name"]]).isin(axes)]
    # An equal share of the episodes per seed, evenly strided over each seed's episodes.
    episodes = mine[["run_id", "episode"]].drop_duplicates().sort_values(["run_id", "episode"])
    runs = episodes.groupby("run_id", sort=True)
    share = max(1, PARCOORDS_EPISODES // max(1, runs.ngroups))
    chosen = pd.concat([run.iloc[strided(len(run), share)] for _, run in runs])
    if len(chosen) > PARCOORDS_EPISODES:  # more seeds than episodes to show: strided again
        chosen = chosen.iloc[strided(len(chosen), PARCOORDS_EPISODES)]
    key = mine.run_id.to_numpy(np.int64) * 2**32 + mine.episode.to_numpy(np.int64)
    wanted = chosen.run_id.to_numpy(np.int64) * 2**32 + chosen.episode.to_numpy(np.int64)
    wide = (mine[np.isin(key, wanted)].set_index(["run_id", "episode", "kind", "name"]).value
            .unstack(["kind", "name"]).sort_index())
    units = {**{("variable", n): u for n, u in units.items()}, **{("current", n): u for n, u in units.items()},
             **{("outcome", n): u for n, u in UNITS.items()},
             **{("objective", n): u for n, u in _objective_units(_config(exp)).items()}}
    dimensions = []
    for kind, quantity in axes:
        values = wide[(kind, quantity)].to_numpy(float)
        label = quantity if kind in ("variable", "outcome") else f"{kind} {quantity}"
        dimensions.append({"label": _label(label, units.get((kind, quantity))), "values": display_values(values)})
    line: dict = {"color": "#1f77b4"}
    if ("outcome", "max_height") in wide and np.isfinite(wide[("outcome", "max_height")].to_numpy(float)).all():
        line = {"color": display_values(wide[("outcome", "max_height")]), "colorscale": "Viridis",
                "showscale": True, "colorbar": {"title": {"text": _label("max height", UNITS["max_height"])}}}
    title = f"{name}: parallel coordinates ({len(wide)} episodes)"
    # A parcoords trace has no legend (no legendgroup either): the page hides it by its meta.
    trace = {"type": "parcoords", "name": _text(name), "dimensions": dimensions, "line": line, "meta": _meta(name)}
    return InteractiveFigure(
        section, f"interactive-parcoords-e{int(exp.id)}", title,
        f"Experiment {int(exp.id)} {name}: each episode's design variables and outcomes that vary, one line per "
        f"episode coloured by its max height ({len(wide)} episodes: at most {PARCOORDS_EPISODES} per experiment, "
        "evenly strided per seed). Drag along an axis to select a range.",
        {"data": [trace], "layout": {"title": {"text": _text(title)}, "hovermode": "closest",
                                      "margin": {"t": 110, "l": 70, "r": 70}}})


# -- Pareto fronts ---------------------------------------------------------------------------------

def _pareto_figures(data: ReportData) -> list[InteractiveFigure]:
    """Per multi-objective experiment with a reference front: each seed's non-dominated points,
    the front of all seeds, and the reference front, every point's design in its hover text."""
    cases = data.pareto_cases
    store = data.store
    exps = sorted((e for case in cases.values() for e in case), key=lambda e: e.experiment_id)
    long = store.episode_values([e.experiment_id for e in exps], kinds=["variable", "objective"], finished_only=True)
    variables = store.experiment_variables()
    rows = data.experiments.set_index("id")
    made = []
    for exp in exps:
        mine = variables[variables.experiment_id == exp.experiment_id].sort_values("position")
        names, units = list(mine.name), dict(zip(mine.name, mine.unit))
        values = long[long.experiment_id == exp.experiment_id]
        wide = values.pivot_table(index=["seed", "episode"], columns="name", values="value", aggfunc="first")
        wide = wide.reindex(columns=[*names, *exp.objective_names]).sort_index()
        made.append(_pareto_figure(exp, wide, names, units, _reference_front(data, rows.loc[exp.experiment_id])))
    return made


def _reference_front(data: ReportData, row):
    """The stored reference front (core.truth.Front, designs included) of an experiment's problem."""

    problem = stored_configs.design_problem(_config(row))
    found = data.store.find_truth("front", problem.config_hash, names=problem.names, reward=problem.reward)
    return None if found is None else found.front


def _with_unit(name: str, value: float, unit: str | None) -> str:
    return f"{_text(name)} = {value:.6g}" + ("" if unit in ("", "-", None) else f" {_text(unit)}")


def _point_text(heads: list[str], names, units: dict, designs, objective_names, objective_units,
                objectives) -> list[str]:
    """Hover text of each point: its head line(s), then its design variables and objectives."""
    return ["<br>".join([head, *(_with_unit(n, v, units.get(n)) for n, v in zip(names, d)),
                         *(_with_unit(n, v, u) for n, v, u in zip(objective_names, o, objective_units))])
            for head, d, o in zip(heads, np.atleast_2d(designs), np.atleast_2d(objectives))]


def _pareto_figure(exp, wide: pd.DataFrame, names: list[str], units: dict, reference) -> InteractiveFigure:
    """One experiment's Pareto figure; ``wide``: its evaluations (index seed, episode; columns its
    variables, then its objectives), ``reference``: its problem's stored front (or None)."""
    objectives = list(exp.objective_names)
    x, y = (1, 0) if len(objectives) > 1 else (0, 0)  # as the PNG: the second objective across
    every = wide.to_numpy(float)
    designs, points = every[:, :len(names)], every[:, len(names):]
    seeds = wide.index.get_level_values("seed").to_numpy()
    episodes = wide.index.get_level_values("episode").to_numpy()
    name, count = _text(exp.name), len(np.unique(seeds))

    def scatter(at: np.ndarray, label: str) -> dict:
        at = at[np.argsort(points[at, x], kind="stable")]
        heads = [f"{name}<br>{label}seed {int(seeds[a])}, episode {int(episodes[a])}" for a in at]
        return {"type": "scatter", "x": display_values(points[at, x]), "y": display_values(points[at, y]),
                "text": _point_text(heads, names, units, designs[at], objectives, exp.units, points[at]),
                "hovertemplate": "%{text}<extra></extra>", "legendgroup": exp.name}

    traces = []
    for seed in np.unique(seeds):
        front = np.zeros(len(points), dtype=bool)
        front[seeds == seed] = pareto_core.non_dominated(points[seeds == seed], exp.directions)
        traces.append({**scatter(np.flatnonzero(front), ""), "mode": "markers",
                       "name": f"seed {int(seed)}", "marker": {"size": 6, "opacity": 0.6},
                       "meta": _meta(exp.name, seed)})
    combined = np.flatnonzero(pareto_core.non_dominated(points, exp.directions))
    traces.append({**scatter(combined, "front of all seeds: "), "mode": "lines+markers",
                   "name": f"front of all {count} seeds", "line": {"shape": "hv", "color": "black"},
                   "marker": {"size": 8, "color": "black"}, "meta": _meta(exp.name)})
    if reference is not None:
        order = np.argsort(reference.objectives[:, x], kind="stable")
        heads = [f"reference front, point {int(i)}" for i in order]
        traces.append({"type": "scatter", "mode": "lines+markers", "name": "reference front",
                       "x": display_values(reference.objectives[order, x]),
                       "y": display_values(reference.objectives[order, y]),
                       "line": {"dash": "dash", "color": "#d62728"}, "marker": {"symbol": "x", "color": "#d62728"},
                       "text": _point_text(heads, list(reference.names), units, reference.designs[order], objectives,
                                           exp.units, reference.objectives[order]),
                       "hovertemplate": "%{text}<extra></extra>"})
    title = f"{exp.name}: Pareto front ({count} seeds x {exp.budget} evaluations)"
    if len(objectives) > 2:
        title += f", projection on {objectives[0]} and {objectives[1]}"
    return InteractiveFigure(
        SECTION_PARETO, f"interactive-pareto-e{exp.experiment_id}", title,
        f"Experiment {exp.experiment_id} {exp.name} (agent {exp.agent}): each seed's non-dominated evaluations, the "
        "front of all seeds and the stored reference front; hover a point for its design and objectives.",
        {"data": traces, "layout": _layout(_text(title), _label(objectives[x], exp.units[x]),
                                           _label(objectives[y], exp.units[y]))})


# -- controllers -----------------------------------------------------------------------------------

def _controller_figures(data: ReportData) -> list[InteractiveFigure]:
    """Per controller experiment with a trajectory optimum: its seeds' stored evaluation rollouts
    (rod height against time), the stutter command and the trajectory optimum of its task."""
    cases = data.controller_cases("control-trajectories")
    long = data.store.rollout_values([e.experiment_id for e in cases])
    samples = long[long.kind == "sample"]
    made = []
    for exp in cases:
        task = exp.task
        stiffness, damping = (getattr(task.model, key) for key in ROD_DESIGN)
        mine = samples[samples.experiment_id == exp.experiment_id]
        traces = []
        for seed, rows in mine.groupby("seed", sort=True):
            t = rows[rows.name == "t"].sort_values("index").value.to_numpy()
            x = rows[rows.name == "x"].sort_values("index").value.to_numpy()
            if not len(t) or len(t) != len(x):
                continue
            traces.append(_trajectory(t, x, f"seed {int(seed)} ({np.max(x):.4f} m)", exp.name, seed,
                                      {"width": 1.5}))
        optimum = task.rollout(exp.optimum.commands)
        stutter = task.stutter_rollout(exp.command)
        traces.append(_trajectory(optimum.t, optimum.x, f"trajectory optimum ({optimum.outcomes['max_height']:.4f} m)",
                                  None, None, {"width": 2.5, "color": "black"}))
        traces.append(_trajectory(stutter.t, stutter.x, f"stutter command ({stutter.outcomes['max_height']:.4f} m)",
                                  None, None, {"width": 2.5, "color": "#d62728", "dash": "dash"}))
        title = (f"{exp.name}: rod height, control {task.settings.name}, k {stiffness:g} N/m, {ROD_DESIGN[1]} "
                 f"{damping:g}, reward {task.settings.reward}")
        made.append(InteractiveFigure(
            SECTION_CONTROLLERS, f"interactive-control-e{exp.experiment_id}", title,
            f"Experiment {exp.experiment_id} {exp.name} (agent {exp.agent}): the rod height of each seed's stored "
            "evaluation rollout beside the trajectory optimum and the paper's stutter command on the same design "
            f"(at most {TRAJECTORY_POINTS} samples per curve, evenly strided, each peak kept).",
            {"data": traces, "layout": _layout(_text(title), "time (s)", _label("rod height x", "m"))}))
    return made


def _trajectory(t, x, label: str, experiment, seed, line: dict) -> dict:
    """One rod-height curve, at most :data:`TRAJECTORY_POINTS` samples (its peak kept)."""
    t, x = np.asarray(t, float), np.asarray(x, float)
    keep = strided(len(x), TRAJECTORY_POINTS, keep=[int(np.argmax(x))] if len(x) else [])
    trace = {"type": "scatter", "mode": "lines", "name": _text(label), "x": display_values(t[keep]),
             "y": display_values(x[keep]), "line": line,
             "hovertemplate": f"{_text(label)}<br>t %{{x:.4f}} s<br>x %{{y:.6g}} m<extra></extra>"}
    if experiment is not None:
        trace.update(legendgroup=str(experiment), meta=_meta(experiment, seed))
        trace["hovertemplate"] = f"{_text(experiment)}<br>" + trace["hovertemplate"]
    return trace


# -- co-design -------------------------------------------------------------------------------------

def _codesign_figures(data: ReportData) -> list[InteractiveFigure]:
    """Per co-design problem with a joint optimum: each method's final designs, one point per
    seed, over the space's first two variables (the first against the final height where the
    space has one), beside the joint optimum."""
    made = []
    for key, case in data.codesign_cases("codesign-designs").items():
        first = case[0]
        space = first.problem.space
        variables = list(space.variables)
        two = len(variables) > 1
        units = {v.name: v.unit for v in variables}
        traces = []
        for exp in case:
            heights = np.asarray(exp.heights, float)
            text = ["<br>".join([f"{_text(exp.name)}", f"{_text(exp.label)}, {_text(exp.agent)}", f"seed {int(seed)}",
                                 *(_with_unit(v.name, value, v.unit) for v, value in zip(variables, design)),
                                 _with_unit("final max height", height, "m")])
                    for seed, design, height in zip(exp.seeds, exp.designs, heights)]
            traces.append({"type": "scatter", "mode": "markers", "name": _text(f"{exp.label}, {exp.agent}"),
                           "x": display_values(exp.designs[:, 0]),
                           "y": display_values(exp.designs[:, 1] if two else heights),
                           "marker": {"size": 9, "opacity": 0.8}, "legendgroup": exp.name, "meta": _meta(exp.name),
                           "text": text, "hovertemplate": "%{text}<extra></extra>"})
        vector = np.asarray(first.optimum.vector, float)
        traces.append({"type": "scatter", "mode": "markers", "name": f"joint optimum ({first.optimum.height:.4f} m)",
                       "x": display_values(vector[:1]),
                       "y": display_values(vector[1:2] if two else [first.optimum.height]),
                       "marker": {"size": 16, "symbol": "star", "color": "black"},
                       "hovertemplate": (f"joint optimum<br>max height {first.optimum.height:.6g} m"
                                         "<extra></extra>")})
        title = (f"final designs, space {space.name}, control {first.problem.base.settings.name}, reward "
                 f"{first.problem.base.settings.reward}")
        y_title = _label(variables[1].name, units[variables[1].name]) if two else _label("final max height", "m")
        made.append(InteractiveFigure(
            SECTION_CODESIGN, f"interactive-codesign-{key[:12]}", title,
            "Each co-design method's final design, one point per seed, "
            + ("over the space's first two variables" if two else "against its final max height")
            + ", beside the stored joint optimum; hover a point for its design and final height.",
            {"data": traces, "layout": _layout(_text(title), _label(variables[0].name, units[variables[0].name]),
                                               y_title)}))
    return made
