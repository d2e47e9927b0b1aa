"""`pogo report --html FILE.html`: one self-contained page of every table and figure that applies.

The page is built from the same registry (``reports.artifacts``) and the same loaders
(``ReportData``) as `pogo report --all`, so its numbers are the CSV files' and its figures the PNG
files': each table's cells are the cell strings of ``render_table(frame, "csv")``, each figure
is the matplotlib figure saved as inline SVG, under the registry's caption. What applies and what
is skipped follows :func:`~pogo_cli.reports.build.report_all` (the same warnings). Above them,
an overview of every stored experiment (its identity, seeds, budget, wall time, the `pogo run`
command that reproduces it and its resolved config) and the interactive figures of
``reports.interactive`` (plotly; that module says where it subsamples), drawn by one inline copy
of plotly.js.

Nothing is loaded from elsewhere: no server, no network; scripts and styles are inline, and the
page's Content-Security-Policy refuses any other source. The page is written to a temporary file
in the same folder and renamed over the target, so a failure leaves no half-written page.
"""

from __future__ import annotations

import csv
import html
import io
import json
import os
import shlex
import tempfile
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable

import pandas as pd
from sqlalchemy import func, select

from pogo_cli import __version__
from pogo_cli.config.loader import GROUPS, default_choice, group_options, load
from pogo_cli.errors import PogoError, RuntimeFault, UsageError
from pogo_cli.experiments.spec import build_run_spec, identity_of, trial_seeds
from pogo_cli.physics.params import ROD_DESIGN
from pogo_cli.reports import build, interactive
from pogo_cli.reports.artifacts import FIGURE, TABLE, Artifact, MissingData, of_kind
from pogo_cli.reports.control import BeatenOptimum
from pogo_cli.store.db import display_url, sqlite_path
from pogo_cli.store.models import Sweep
from pogo_cli.tasks import task_kind

#: The page's sections, in page order: key (``id="section-KEY"``) -> title. The overview is
#: always written; every other section only where something in it applies.
SECTIONS: dict[str, str] = {
    "overview": "Experiments",
    "paper": "Paper tables and figures",
    "learners": "Learners and regret",
    "pareto": "Pareto fronts",
    "controllers": "Controllers",
    "codesign": "Co-design",
    "budget": "Budget",
}

_, _DAMPING = ROD_DESIGN
#: The section of each registered artefact (tests/test_html_report.py checks that every entry
#: of reports.artifacts.ARTIFACTS is listed; one named ``budget-*`` goes to the budget section).
ARTIFACT_SECTIONS: dict[str, str] = {
    **dict.fromkeys(("learned-params", "hyperparameters", "model-params", "learned-designs", "jump-command",
                     "actuator-motion", "impulse-decomposition", "stutter-jump", "design-space-narrow",
                     "design-space-broad", "height-vs-episode", "reward-vs-episode", "spring-vs-episode",
                     f"{_DAMPING}-vs-episode", "height-vs-time", "variables-vs-episode"), "paper"),
    **dict.fromkeys(("learners", "backends", "learner-regret", "learner-ecdf"), "learners"),
    **dict.fromkeys(("pareto", "pareto-regret"), "pareto"),
    **dict.fromkeys(("controllers", "control-learning-curves", "control-trajectories"), "controllers"),
    **dict.fromkeys(("codesign", "codesign-jump", "codesign-designs", "codesign-heights", "codesign-trajectory"),
                    "codesign"),
    **dict.fromkeys(("budget", "regret-vs-budget"), "budget"),
}

#: The groups of a stored config, in the order the reproducing command names them: the task
#: and co-design method first (they decide which presets of the others validate).
_COMMAND_GROUPS = ("task", "codesign", "control", "model", "command", "space", "reward", "agent")
#: The groups whose choice decides whether another group's preset validates (e.g. agent=ppo
#: needs task=control, agent=nsga2 a multi-objective reward).
_CONTEXT_GROUPS = {"agent": ("task", "codesign", "reward")}
_DEFAULT_CONTEXT = ("task", "codesign")


@dataclass(frozen=True)
class HtmlReport:
    """What :func:`write_html` wrote: the page's path, its size in bytes, the section keys it
    holds (page order) and the seconds it took (wall clock, building included)."""

    path: Path
    bytes: int
    sections: tuple[str, ...]
    seconds: float


def section_of(name: str) -> str:
    """The page section of a registered artefact (a SECTIONS key)."""
    if name.startswith("budget"):
        return "budget"
    return ARTIFACT_SECTIONS[name]


# -- the output path -------------------------------------------------------------------------------

def check_html_path(path: Path) -> None:
    """Refuse (UsageError, one line) a page path that is a directory, whose folder is a file or
    cannot be written, or that is too long, before anything is loaded or drawn.

    Writability is probed with a temporary file in the page's folder (or its nearest existing
    parent, where the folder would be created), as ``build.check_out_dir`` probes ``--out``;
    the probe leaves nothing behind.
    """
    target = path.expanduser().absolute()
    if any(len(os.fsencode(part)) > 255 for part in target.parts):  # before is_dir, which raises on one
        raise UsageError("--html: a path component is longer than the file system allows")
    if target.is_dir():
        raise UsageError(f"--html {path}: is a directory; give a file name, e.g. {path / 'report.html'}")
    folder = target.parent
    build.check_writable_folder(folder, "--html", path, f"cannot write in {folder}",
                                lambda existing: f"cannot create {folder} in {existing}")


def _write_atomically(path: Path, parts: list[str]) -> int:
    """Write ``parts`` (UTF-8) to a temporary file beside ``path``, then rename it over ``path``;
    the temporary file is removed on any failure (a Ctrl-C included), and an OS error (a full
    disk) becomes one line. Returns the bytes written."""
    folder = path.expanduser().absolute().parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
        handle = tempfile.NamedTemporaryFile("w", encoding="utf-8", dir=folder, prefix=f".{path.name}.",
                                             suffix=".tmp", delete=False)
    except OSError as exc:
        raise RuntimeFault(f"--html {path}: cannot write the page ({exc.strerror})") from None
    try:
        with handle:
            for part in parts:
                handle.write(part)
        size = os.path.getsize(handle.name)
        os.chmod(handle.name, 0o644)  # mkstemp's 0600 would hide the page from a web server or a colleague
        os.replace(handle.name, path)
    except BaseException as exc:
        try:
            os.unlink(handle.name)
        except FileNotFoundError:
            pass
        if isinstance(exc, OSError):
            raise RuntimeFault(f"--html {path}: cannot write the page ({exc.strerror})") from None
        raise
    return size


# -- what the page needs from the database -----------------------------------------------------------

#: What to run when the database holds no finished experiment.
_RUN_FIRST = f"run `{build.RUN_ALL}` (or `{build.RUN_CONTROL}`, `{build.RUN_CODESIGN}`) first"


def _require_experiments(data: build.ReportData) -> pd.DataFrame:
    """Every stored experiment (``store.experiments()``); RuntimeFault naming what to run where
    there is no database, or no experiment with a finished seed (sweeps and optima alone are
    not a report: their figures are `pogo report --figure design-space-SPACE`)."""
    store = data.store
    if store is None:
        raise RuntimeFault(f"--html: no pogo database yet; {_RUN_FIRST}")
    experiments = store.experiments()
    if not (experiments.seeds > 0).any():
        held = _sweep_count(store)
        only = (f", only {held} sweep{'s' if held > 1 else ''} (`pogo report --figure design-space-narrow` "
                "draws one)" if held else "")
        what = "no finished runs" if experiments.empty else "no experiment with a finished seed"
        raise RuntimeFault(f"--html: {what} in the database{only}; {_RUN_FIRST}")
    return experiments


def _sweep_count(store) -> int:

    with store.engine.connect() as conn:
        return int(conn.execute(select(func.count()).select_from(Sweep)).scalar_one())


# -- the experiments overview --------------------------------------------------------------------------

class _RunCommands:
    """The `pogo run ...` command that reproduces a stored experiment: each config group as its
    preset plus the keys that differ (as ``ReportData._preset_overrides`` writes the `pogo
    optimum` hints), the other keys where they differ from what those groups compose, checked to
    compose exactly the stored identity hash (None where no such command is found: a config of
    an older pogo that this release composes differently)."""

    def __init__(self) -> None:
        self._presets: dict[tuple[str, tuple[str, ...]], dict] = {}

    def _presets_of(self, group: str, context: list[str]) -> dict:
        """Option -> the group's section as an experiment's identity stores it, for the options that
        validate beside ``context`` (the overrides of the groups that decide it)."""
        decisive = _CONTEXT_GROUPS.get(group, _DEFAULT_CONTEXT)
        context = tuple(o for o in context if o.split("=", 1)[0] in decisive)
        key = (group, context)
        if key not in self._presets:
            found = {}
            for option in group_options(group):
                try:
                    identity = identity_of(load([*context, f"{group}={option}"]).model_dump(mode="json"))
                except UsageError:  # not an option of this task (agent=ppo on task=design)
                    continue
                if group in identity:
                    found[option] = identity[group]
            self._presets[key] = found
        return self._presets[key]

    def _group_overrides(self, group: str, section, context: list[str]) -> list[str]:
        presets = self._presets_of(group, context)
        default = default_choice(group)
        always = group in ("space", "reward")  # the problem's name; the others only where not the default
        for option, preset in presets.items():
            if preset == section:
                return [f"{group}={option}"] if always or option != default else []
        named = [o for o, p in presets.items() if isinstance(section, dict) and isinstance(p, dict)
                 and "name" in p and p["name"] == section.get("name")]
        option = named[0] if named else default
        if option not in presets or not isinstance(section, dict):
            return []  # a group the task refuses to override (space on task=control): the hash check decides
        base = presets[option]
        overrides = [f"{group}={option}"] if always or option != default else []
        overrides += [f"~{group}.{key}" for key in base if key not in section]
        for key, value in build._leaves(section):
            old = build._leaf(base, key)
            if old is build._ABSENT:  # a key (a design variable) the preset lacks
                overrides.append(f"+{group}.{key}={build._hydra_value(value)}")
            elif old != value:
                overrides.append(f"{group}.{key}={build._hydra_value(value)}")
        return overrides

    def command(self, config: dict, config_hash: str, seeds: int) -> str | None:
        """`pogo run OVERRIDES seeds.count=SEEDS` for a stored config and its hash, or None."""
        try:
            overrides: list[str] = []
            for group in _COMMAND_GROUPS:
                if group in config:
                    overrides += self._group_overrides(group, config[group], overrides)
            composed = build_run_spec(overrides).identity
            rest = {k: v for k, v in config.items() if k not in GROUPS}
            overrides += [f"{key}={build._hydra_value(value)}" for key, value in build._leaves(rest)
                          if build._leaf(composed, key) != value]
            overrides.append(f"seeds.count={seeds}")
            if build_run_spec(overrides).config_hash == config_hash:
                return shlex.join(["pogo", "run", *overrides])
        except (PogoError, KeyError, TypeError, ValueError):
            pass
        return None


@dataclass(frozen=True)
class _ExperimentRow:
    name: str
    task: str
    learner: str
    config_hash: str
    stored: int
    missing: tuple[int, ...]
    budget: str
    wall_s: float
    pogo_version: str
    command: str | None
    config: dict


def _overview_rows(data: build.ReportData, experiments: pd.DataFrame) -> list[_ExperimentRow]:
    """One row per stored experiment (id order). Seeds missing: the seeds of its seed list
    (``seeds.base``) up to the report's ``seeds.count`` (default 100, the paper's; `pogo report
    --html seeds.count=10` for a smaller study) that have no finished run. Wall time: the sum of
    its finished runs' ``wall_s``."""
    store = data.store
    runs = store.finished_runs()
    wanted = int(data.normalised("seeds")["count"])
    commands = _RunCommands()
    rows = []
    for exp in experiments.itertuples(index=False):
        config = build._as_dict(exp.config)
        mine = runs[runs.experiment_id == exp.id]
        finished = set(int(s) for s in mine.seed)
        base = build._leaf(config, "seeds.base")
        expected = trial_seeds(int(base), wanted) if isinstance(base, int) else ()
        missing = tuple(s for s in expected if s not in finished)
        kind = task_kind(config)
        budget = build._leaf(config, kind.budget)
        unit = "episodes" if kind.budget == "episodes" else "env steps"
        target = max(wanted, len(finished))
        rows.append(_ExperimentRow(
            exp.name, kind.name, exp.agent, exp.config_hash, len(finished), missing,
            "" if budget is build._ABSENT else f"{budget} {unit}", float(mine.wall_s.fillna(0.0).sum()),
            str(exp.pogo_version), commands.command(config, exp.config_hash, target), config))
    return rows


_OVERVIEW_HEADERS = ("experiment", "task", "learner", "hash", "seeds stored", "seeds missing", "budget",
                     "wall time (s)", "pogo version", "command", "config")


def _overview_html(rows: list[_ExperimentRow], notes: list[str]) -> str:
    out = ['<div class="table-scroll"><table id="experiments" class="report-table">',
           "<caption>Every stored experiment: uncheck one to hide its traces in the interactive figures; "
           "the command reproduces it (and runs its missing seeds), the config is its resolved identity.</caption>",
           "<thead><tr>", *(f"<th>{_e(h)}</th>" for h in _OVERVIEW_HEADERS), "</tr></thead><tbody>"]
    for row in rows:
        name = _e(row.name)
        missing = (f'<td class="number" title="{_e(", ".join(map(str, row.missing[:50])))}'
                   f'{" ..." if len(row.missing) > 50 else ""}">{len(row.missing)}</td>')
        command = (f"<code>{_e(row.command)}</code>" if row.command else
                   '<span class="muted">no `pogo run` command of this release composes this stored config</span>')
        config = json.dumps(row.config, indent=2)
        out += [f'<tr class="experiment-row" data-experiment="{name}">',
                f'<td><label><input type="checkbox" class="experiment-toggle" data-experiment="{name}" checked> '
                f"{name}</label></td>",
                f"<td>{_e(row.task)}</td><td>{_e(row.learner)}</td>",
                f'<td><code title="{_e(row.config_hash)}">{_e(row.config_hash[:12])}</code></td>',
                f'<td class="number">{row.stored}</td>', missing, f"<td>{_e(row.budget)}</td>",
                f'<td class="number">{row.wall_s:.1f}</td><td>{_e(row.pogo_version)}</td>',
                f'<td class="command">{command}</td>',
                f'<td><details class="experiment-config"><summary>config</summary><pre>{_e(config)}</pre>'
                "</details></td></tr>"]
    out.append("</tbody></table></div>")
    if notes:
        out += [f'<details class="notes"><summary>{len(notes)} note{"s" if len(notes) > 1 else ""}: what was '
                "skipped or left out, and the command that adds it</summary><ul>",
                *(f"<li>{_e(n)}</li>" for n in notes), "</ul></details>"]
    return "".join(out)


# -- the registry's tables and figures -------------------------------------------------------------------

def _table_html(item: Artifact, frame: pd.DataFrame) -> str:
    """A registry table as its CSV cells (``render_table(frame, "csv")``), exactly."""
    header, *rows = csv.reader(io.StringIO(build.render_table(frame, "csv")))
    out = [f'<div class="table-scroll"><table class="report-table artifact-table" data-artifact="{_e(item.name)}">',
           f'<caption><span class="artifact-name">{_e(item.name)}</span> {_e(item.caption)}</caption>',
           "<thead><tr>", *(f"<th>{_e(h)}</th>" for h in header), "</tr></thead><tbody>"]
    for row in rows:
        out += ["<tr>", *(f"<td>{_e(cell)}</td>" for cell in row), "</tr>"]
    out.append("</tbody></table></div>")
    return "".join(out)


def _svg(fig, salt: str) -> str:
    """A matplotlib figure as inline SVG: no XML prolog, doctype or metadata; element ids salted
    with the figure's stem, so that the page's figures never share an id."""
    # matplotlib only when a figure is drawn (as reports.build draws them).
    import matplotlib

    buffer = io.StringIO()
    with matplotlib.rc_context({"svg.hashsalt": salt}):
        fig.savefig(buffer, format="svg", metadata={"Date": None})
    text = buffer.getvalue()
    text = text[text.index("<svg"):]
    start, end = text.find("<metadata>"), text.find("</metadata>")
    if start >= 0 and end > start:
        text = text[:start] + text[end + len("</metadata>"):]
    return text


def _figures_html(item: Artifact, pairs, data: build.ReportData) -> str:
    """A registry figure's files, one ``<figure>`` each, drawn as inline SVG, closed once drawn."""
    # matplotlib only when a figure is drawn (as reports.build draws them).
    import matplotlib.pyplot as plt

    out = []
    for stem, fig in pairs:
        try:
            svg = _svg(fig, stem)
        finally:
            plt.close(fig)
        caption = _e(item.caption)
        if stem != item.name or len(pairs) > 1:
            described = data.described.get(stem)
            caption = (f'<span class="stem">{_e(stem)}</span> {caption}'
                       + (f' <span class="described">({_e(described)})</span>' if described else ""))
        out.append(f'<figure class="artifact-figure" data-artifact="{_e(item.name)}" data-stem="{_e(stem)}">'
                   f'{svg}<figcaption>{caption}</figcaption></figure>')
    return "".join(out)


def _artifact_parts(data: build.ReportData, warn: Callable[[str], None],
                    skipped: list[str]) -> dict[str, dict[str, list[str]]]:
    """Section key -> kind (TABLE, FIGURE) -> the HTML of each that applies, in registry order:
    what `pogo report --all` writes, skipped and warned as it skips (MissingData; a stored
    result above its stored optimum goes to ``data.beaten``), each per-experiment or per-case
    figure described on ``warn`` as --all describes it. ``skipped`` gets each skip's line."""
    parts: dict[str, dict[str, list[str]]] = {}
    data.beaten.clear()
    for item in (*of_kind(TABLE), *of_kind(FIGURE)):
        try:
            made = item.make(data)
        except MissingData as exc:
            skipped.append(f"skipped {item.kind} {exc}")
            warn(skipped[-1])
            continue
        except BeatenOptimum as exc:
            skipped.append(f"skipped {item.kind} {item.name}: {exc}")
            warn(skipped[-1])
            data.beaten.append(f"{item.kind} {item.name}")
            continue
        if item.kind == TABLE:
            block = _table_html(item, made)
        else:
            block = _figures_html(item, made, data)
            for line in build.describe(made, data):
                warn(line)
        parts.setdefault(section_of(item.name), {}).setdefault(item.kind, []).append(block)
    return parts


# -- the interactive figures ---------------------------------------------------------------------------

def _interactive_parts(data: build.ReportData) -> dict[str, list[str]]:
    """Section key -> each interactive figure's container and its JSON (reports.interactive)."""

    parts: dict[str, list[str]] = {}
    for figure in interactive.interactive_figures(data):
        parts.setdefault(figure.section, []).append(
            f'<figure class="interactive"><div class="interactive-figure" id="{_e(figure.id)}" '
            f'data-figure="{_e(figure.id)}"></div><figcaption><strong>{_e(figure.title)}</strong> '
            f"{_e(figure.caption)}</figcaption></figure>"
            f'<script type="application/json" class="figure-data" data-for="{_e(figure.id)}">'
            f"{_script_json(figure.figure)}</script>")
    return parts


def _script_json(value) -> str:
    """JSON that is safe inside a <script> element: ``<`` as ``\\u003c`` (no ``</script>`` or
    ``<!--`` can end it early), and ``&`` and U+2028/9 escaped for good measure."""
    text = json.dumps(value, separators=(",", ":"), allow_nan=False)
    return (text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")
            .replace("\u2028", "\\u2028").replace("\u2029", "\\u2029"))


# -- the page ---------------------------------------------------------------------------------------------

#: Nothing but this page's own inline scripts, styles and data: a figure's rasters are data: URLs.
_CSP = ("default-src 'none'; script-src 'unsafe-inline' 'unsafe-eval'; style-src 'unsafe-inline'; "
        "img-src data: blob:; font-src data:")

_CSS = """
:root { --fg: #1f2328; --muted: #59636e; --line: #d1d9e0; --band: #f6f8fa; --accent: #0969da; }
* { box-sizing: border-box; }
body { margin: 0; font: 15px/1.5 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: var(--fg); }
header.page { padding: 1.2rem 2rem 0.6rem; }
header.page h1 { margin: 0 0 0.2rem; font-size: 1.6rem; }
header.page p { margin: 0; color: var(--muted); }
#report-nav { position: sticky; top: 0; z-index: 10; display: flex; flex-wrap: wrap; gap: 0.3rem 1.2rem;
  padding: 0.6rem 2rem; background: #fff; border-bottom: 1px solid var(--line); }
#report-nav a { color: var(--accent); text-decoration: none; font-weight: 600; }
#report-nav a:hover { text-decoration: underline; }
main { padding: 0 2rem 3rem; max-width: 1400px; }
.report-section { scroll-margin-top: 3.5rem; padding-top: 0.5rem; }
.report-section h2 { border-bottom: 1px solid var(--line); padding-bottom: 0.3rem; }
.table-scroll { overflow-x: auto; margin: 1rem 0 1.5rem; }
table.report-table { border-collapse: collapse; font-size: 13px; font-variant-numeric: tabular-nums; }
table.report-table caption { caption-side: top; text-align: left; padding: 0 0 0.4rem; color: var(--muted);
  max-width: 80ch; }
table.report-table th, table.report-table td { border: 1px solid var(--line); padding: 0.25rem 0.5rem;
  text-align: left; vertical-align: top; white-space: nowrap; }
table.report-table thead th { background: var(--band); position: sticky; top: 0; }
table.report-table tbody tr:nth-child(even) { background: #fbfcfd; }
table.report-table td.number { text-align: right; }
table.report-table td.command { white-space: normal; }
td.command code { display: inline-block; min-width: 40ch; max-width: 70ch; overflow-wrap: anywhere; }
details.experiment-config pre { max-height: 24rem; overflow: auto; background: var(--band); padding: 0.5rem;
  font-size: 12px; }
.artifact-name, .stem { font-family: ui-monospace, SFMono-Regular, Menlo, monospace; color: var(--fg); }
.muted, .described { color: var(--muted); }
figure { margin: 1rem 0 2rem; }
figure.artifact-figure svg { max-width: 100%; height: auto; }
figcaption { color: var(--muted); max-width: 90ch; }
.interactive-figure { width: 100%; min-height: 420px; }
details.notes { margin: 0.5rem 0 1rem; color: var(--muted); }
"""

#: Draws the interactive figures and wires the experiment toggles.
#:
#: - A figure is drawn when it comes near the viewport (800 px ahead), one at a time, yielding to
#:   the browser between them, so the page (its tables and SVG figures) can be read and scrolled
#:   at once and a page of many experiments costs no more to open than one. body[data-ready] is
#:   set once the figures near the first view are drawn (the browser tests time it: 3 s at most).
#: - Parallel coordinates are WebGL, seconds each in a browser without a GPU, and a page may hold
#:   only about 16 WebGL contexts: each is purged again when it leaves the viewport's margin.
#: - Unchecking an experiment hides it: a figure of that experiment alone is hidden whole (no
#:   redraw), and in a figure of several experiments its traces get visible=false (a restyle of
#:   just the traces that change; a figure not drawn yet is drawn so); checking it again restores
#:   each trace's own visibility.
_SCRIPT = """
(function () {
  "use strict";
  var hidden = new Set();
  var figures = [];
  function experimentOf(trace) {
    var name = trace.meta && trace.meta.experiment;
    return name === undefined || name === null ? null : String(name);
  }
  function wanted(f) {
    return f.traces.map(function (trace, i) {
      var name = experimentOf(trace);
      return name !== null && hidden.has(name) ? false : f.own[i];
    });
  }
  function onlyExperiment(traces) {
    var names = new Set(traces.map(experimentOf));
    return names.size === 1 && !names.has(null) ? Array.from(names)[0] : null;
  }
  function draw(f) {
    if (f.drawn || !f.near) { return Promise.resolve(); }
    var want = wanted(f);
    f.traces.forEach(function (trace, i) { trace.visible = want[i]; });
    f.current = want;
    return Plotly.newPlot(f.div, f.traces, f.layout, f.config).then(function () { f.drawn = true; });
  }
  var queue = Promise.resolve();
  function schedule(f) {
    queue = queue.then(function () { return new Promise(function (done) { setTimeout(done, 0); }); })
                 .then(function () { return draw(f); });
    return queue;
  }
  function apply() {
    figures.forEach(function (f) {
      if (f.only !== null) {
        f.div.style.display = hidden.has(f.only) ? "none" : "";
        return;
      }
      var want = wanted(f), changed = [], values = [];
      want.forEach(function (v, i) { if (v !== f.current[i]) { changed.push(i); values.push(v); } });
      f.current = want;
      changed.forEach(function (index, k) { f.traces[index].visible = values[k]; });
      if (f.drawn && changed.length) { Plotly.restyle(f.div, {visible: values}, changed); }
    });
  }
  document.querySelectorAll("script.figure-data").forEach(function (node) {
    var figure = JSON.parse(node.textContent);
    var traces = figure.data || [];
    figures.push({div: document.getElementById(node.dataset.for), traces: traces, layout: figure.layout || {},
                  config: Object.assign({responsive: true, displaylogo: false}, figure.config || {}),
                  own: traces.map(function (t) { return t.visible === undefined ? true : t.visible; }),
                  current: [], drawn: false, near: false, only: onlyExperiment(traces),
                  webgl: traces.some(function (t) { return t.type === "parcoords"; })});
  });
  document.querySelectorAll("input.experiment-toggle").forEach(function (box) {
    box.addEventListener("change", function () {
      if (box.checked) { hidden.delete(box.dataset.experiment); } else { hidden.add(box.dataset.experiment); }
      apply();
    });
  });
  function ready() { document.body.dataset.ready = "true"; }
  if (!("IntersectionObserver" in window)) {
    figures.forEach(function (f) { f.near = true; schedule(f); });
    queue.then(ready);
    return;
  }
  var byDiv = new Map(figures.map(function (f) { return [f.div, f]; }));
  var first = true;
  var observer = new IntersectionObserver(function (entries) {
    entries.forEach(function (entry) {
      var f = byDiv.get(entry.target);
      f.near = entry.isIntersecting;
      if (f.near) { schedule(f); }
      else if (f.webgl && f.drawn) { Plotly.purge(f.div); f.drawn = false; }
    });
    if (first) { first = false; queue.then(ready); }
  }, {rootMargin: "800px 0px"});
  figures.forEach(function (f) { observer.observe(f.div); });
  if (!figures.length) { ready(); }
})();
"""


def _e(text) -> str:
    return html.escape(str(text), quote=True)


def _plotly_js() -> str:
    # plotly (its 4.8 MB of JavaScript) only for a page that has an interactive figure.
    import plotly.offline

    # Inline in a <script>: a literal "</script" in it would end the element early.
    return plotly.offline.get_plotlyjs().replace("</script", "<\\/script")


def write_html(data: build.ReportData, path: Path, warn: Callable[[str], None]) -> HtmlReport:
    """Build the page of everything that applies to ``data``'s database and write it to ``path``
    (atomically; its folder is created as `--out` is); returns what was written.

    Warns, on ``warn``, what `pogo report --all` warns (skipped tables and figures, what each
    per-experiment or per-case figure draws, the notes of left-out experiments). RuntimeFault
    (one line naming what to run) where there is no database or no experiment with a finished
    seed; ``data.beaten`` names what was skipped for a stale ground truth (the page is still
    written; the CLI then exits 1, as --all does).
    """
    start = time.perf_counter()
    experiments = _require_experiments(data)
    overview = _overview_rows(data, experiments)
    skipped: list[str] = []
    artifacts = _artifact_parts(data, warn, skipped)
    interactive = _interactive_parts(data)
    sections = ["overview", *(key for key in SECTIONS if key in artifacts or key in interactive)]
    store = data.store
    where = sqlite_path(store.url) or display_url(store.url)
    finished = int((experiments.seeds > 0).sum())
    written_at = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    parts = ["<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">",
             f'<meta http-equiv="Content-Security-Policy" content="{_CSP}">',
             '<meta name="viewport" content="width=device-width, initial-scale=1">',
             f"<title>pogo report: {_e(where)}</title><style>{_CSS}</style></head><body>",
             f'<header class="page"><h1>pogo report</h1><p>{_e(where)}: {len(experiments)} experiment'
             f'{"s" if len(experiments) != 1 else ""} ({finished} with finished seeds); written by pogo '
             f"{_e(__version__)} at {written_at}</p></header>",
             '<nav id="report-nav">',
             *(f'<a href="#section-{key}">{_e(SECTIONS[key])}</a>' for key in sections), "</nav><main>"]
    for key in sections:
        parts.append(f'<section class="report-section" id="section-{key}" data-section="{key}">'
                     f"<h2>{_e(SECTIONS[key])}</h2>")
        if key == "overview":
            parts.append(_overview_html(overview, [*skipped, *data.notes]))
        else:
            made = artifacts.get(key, {})
            parts += [*made.get(TABLE, []), *interactive.get(key, []), *made.get(FIGURE, [])]
        parts.append("</section>")
    parts.append("</main>")
    if interactive:  # plotly.js (4.8 MB) only where a figure needs it
        parts += ["<script>", _plotly_js(), "</script>"]
    parts.append(f"<script>{_SCRIPT}</script>")
    parts.append("</body></html>\n")
    size = _write_atomically(path, parts)
    return HtmlReport(path, size, tuple(sections), time.perf_counter() - start)
