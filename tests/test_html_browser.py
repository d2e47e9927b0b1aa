"""`pogo report --html` in a real browser (Debian's Chromium, headless, through playwright): one
database holding every kind of experiment, its page written by the CLI, opened from the file with
the network cut off.

The page must log no error and load nothing but itself; be interactive (``<body data-ready="true">``)
within 3 s of navigation start; draw every figure (an SVG or canvas of non-zero size with content);
show in each table the same cells as ``pogo report --table NAME --format csv``; hide an experiment's
traces in every interactive figure when its checkbox is cleared, and show them again; and paint each
section (a screenshot with pixel variance). The screenshots, and the times measured, are kept under
results/browser/ (git-ignored; CI keeps them as an artefact).
"""

from __future__ import annotations

import csv
import io
import json
import os
import sqlite3
import time
from contextlib import closing, redirect_stderr, redirect_stdout
from functools import partial
from pathlib import Path

import numpy as np
import pytest

import browser
import fixture_db
from clihelp import run_cli

REPO = Path(__file__).resolve().parent.parent
#: The screenshots and timings of the last run (results/ is git-ignored).
SHOTS = REPO / "results" / "browser"
#: The issue's goal: interactive within 3 s in headless Chromium (from navigation start).
#: How long to wait for the ready flag at all: past the goal, so a slow page is measured, not hung on.
READY_WAIT_MS = 60_000
#: How long one experiment toggle may take to hide (or show) its traces in every figure, and (hiding)
#: to have them repainted: a click that answers later than this is not interactive.
TOGGLE_WAIT_MS = 5000
#: Grey-level variance (0-255 scale) above which a screenshot is not blank: a white page is 0, one
#: line of heading text on white about 100; a drawn figure far more.
BLANK_VARIANCE = 20.0
#: The MO experiments' budget and seeds, and every design learner's: seconds of simulation, not minutes.
SEEDS = "seeds.count=2"
TD3 = ["agent=td3", SEEDS, "episodes=4", "n_jobs=1", "--quiet"]


def _pogo(*args: str) -> None:
    from pogo_cli.cli.main import main

    with pytest.raises(SystemExit) as info:
        main(list(args))
    assert info.value.code in (0, None), args


def build_every_kind(db: str) -> None:
    """Design runs of the paper's four cases (TD3, 2 seeds x 4 episodes), the first's twin on
    agent.backend=sb3, and a second learner (random, 2 x 10); the narrow space's optimum (hand-found,
    as tests/test_report_pareto.py stores it) and both sweeps (11 x 11); a multi-objective pair (random
    and nsga2, 2 x 30) with a coarse reference front; a controller experiment (tests/fixture_db.py's
    hand-made PPO one) with its trajectory optimum; a co-design experiment (distribution, 2 seeds) with
    a joint optimum just above its best episode (as tests/test_codesign_reports.py makes it)."""
    from test_codesign import method_overrides
    from test_report_pareto import NARROW_BEST

    from pogo_cli.config.loader import load
    from pogo_cli.experiments.sweep import run_sweep, sweep_spec
    from pogo_cli.store import Store
    from pogo_cli.tasks.codesign.problem import CodesignProblem
    from pogo_cli.tasks.codesign.truth import joint
    from pogo_cli.tasks.design import front

    for space in ("narrow", "broad"):
        for reward in ("height", "target"):
            _pogo("run", f"space={space}", f"reward={reward}", *TD3, "--db", db)
    _pogo("run", "space=narrow", "reward=height", *TD3, "agent.backend=sb3", "name=narrow-height-td3-sb3", "--db", db)
    _pogo("run", "space=narrow", "reward=height", "agent=random", SEEDS, "episodes=10", "n_jobs=1", "--quiet",
          "--db", db)
    for agent in ("random", "nsga2"):
        _pogo("run", "space=narrow", "reward=height-energy", f"agent={agent}", SEEDS, "episodes=30", "n_jobs=1",
              "--quiet", "--db", db)
    with pytest.MonkeyPatch.context() as patch:  # a coarse front: seconds, not minutes
        patch.setattr(front, "find_reference_front",
                      partial(front.find_reference_front, points=3, grid=41, popsize=5, maxiter=10))
        _pogo("optimum", "space=narrow", "reward=height-energy", "--db", db)
    _pogo("run", *method_overrides("distribution"), SEEDS, "n_jobs=1", "--quiet", "--db", db)
    with closing(sqlite3.connect(db)) as conn, conn:  # wall times that print the same on every machine
        conn.execute("UPDATE runs SET wall_s = 0.25 * id")
    store = Store.open(db)
    try:
        store.write_truth(NARROW_BEST)
        for space in ("narrow", "broad"):
            run_sweep(sweep_spec([f"space={space}"], 11), store)
        fixture_db.add_controller(store)
        problem = CodesignProblem.from_config(load(["task=control", "codesign=distribution"]))
        best = float(store.episode_values(kinds=["outcome"], names=["max_height"]).value.max())
        above = best * 1.005
        store.write_truth(joint(problem, np.array([5760.0, 0.01]), np.zeros(100), above, above,
                                "de design x de bang-bang + polish, restarts (test)", 1, 0.0,
                                (above, above * 0.999), (above, above * 0.998)))
    finally:
        store.close()


# -- fixtures: the database, its page, one browser, the page opened once -------------------------

@pytest.fixture(scope="module")
def every_kind(tmp_path_factory) -> dict:
    """{"db": the database, "html": its page written by `pogo report --html`, "stderr": what the
    command said besides}."""
    root = tmp_path_factory.mktemp("html-browser")
    db = str(root / "every-kind.db")
    build_every_kind(db)
    html = root / "report.html"
    from pogo_cli.cli.main import main

    # A module-scoped fixture has no capsys: what the command prints is taken here instead.
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err), pytest.raises(SystemExit) as info:
        main(["report", "--html", str(html), "--db", db])
    assert info.value.code in (0, None), (out.getvalue(), err.getvalue())
    assert html.is_file() and str(html) in out.getvalue(), out.getvalue()
    return {"db": db, "html": html, "stderr": err.getvalue()}


@pytest.fixture(scope="session")
def chromium():
    with browser.system_chromium() as launched:
        yield launched


@pytest.fixture(scope="module")
def opened(every_kind, chromium):
    """The page, opened once, after its ready flag (or READY_WAIT_MS); its context closed after."""
    from playwright.sync_api import TimeoutError as PageTimeout

    page = chromium.open(every_kind["html"], timeout_ms=READY_WAIT_MS)
    try:
        page.page.wait_for_function("() => document.body && document.body.dataset.ready === 'true'",
                                    timeout=READY_WAIT_MS)
    except PageTimeout:  # measured (None) and reported by the test of the 3 s goal
        pass
    timing = page.page.evaluate("""() => {
        const nav = performance.getEntriesByType("navigation")[0];
        return {ready_ms: window.__pogoReadyMs ?? null, dom_content_loaded_ms: nav.domContentLoadedEventEnd,
                load_ms: nav.loadEventEnd, bytes: nav.decodedBodySize};
    }""")
    page.interactive = _draw_every_figure(page.page)
    timing.update(all_drawn_ms=page.page.evaluate("() => performance.now()"), goto_to_load_s=page.wall_s,
                  chromium=chromium.version, load_average_1min=os.getloadavg()[0], cpus=os.cpu_count())
    SHOTS.mkdir(parents=True, exist_ok=True)
    (SHOTS / "timings.json").write_text(json.dumps(timing, indent=2) + "\n")
    yield page
    page.page.context.close()


# -- what the page can be asked, in the page ------------------------------------------------------

#: Per `figure.artifact-figure`: its name, stem, caption, and its first <svg>'s size and element count.
_STATIC_FIGURES = """() => [...document.querySelectorAll("figure.artifact-figure")].map(f => {
    const svg = f.querySelector("svg");
    const box = svg ? svg.getBoundingClientRect() : {width: 0, height: 0};
    return {artifact: f.dataset.artifact, stem: f.dataset.stem, svgs: f.querySelectorAll("svg").length,
            width: box.width, height: box.height, elements: svg ? svg.querySelectorAll("*").length : 0,
            drawn: svg ? svg.querySelectorAll("path, use, text, image, rect, line, polyline").length : 0,
            caption: (f.querySelector("figcaption") || {textContent: ""}).textContent.trim()};
})"""

#: Per `.interactive-figure`: its id, traces, and what Plotly drew (its SVG layers and WebGL canvases).
_INTERACTIVE_FIGURES = """() => [...document.querySelectorAll(".interactive-figure")].map(gd => {
    const box = el => { const r = el.getBoundingClientRect(); return r.width * r.height; };
    const svgs = [...gd.querySelectorAll("svg.main-svg")];
    const canvases = [...gd.querySelectorAll("canvas")].filter(c => c.width > 0 && c.height > 0 && box(c) > 0);
    return {id: gd.id, traces: Array.isArray(gd.data) ? gd.data.length : -1,
            types: Array.isArray(gd.data) ? [...new Set(gd.data.map(t => t.type || "scatter"))] : [],
            laidOut: !!gd._fullLayout, area: box(gd), svgArea: svgs.length ? Math.max(...svgs.map(box)) : 0,
            drawnTraces: gd.querySelectorAll("g.trace, g.parcoords, g.table").length,
            svgElements: svgs.reduce((n, s) => n + s.querySelectorAll("*").length, 0), canvases: canvases.length};
})"""

#: Every interactive figure: [figure id, shown (not display: none), drawn (Plotly's data is there),
#: [[experiment or null, visible], ...]]. A figure of one experiment alone is hidden whole with it;
#: a parallel-coordinates figure is drawn only near the view, so one far away has no data.
_TRACE_VISIBILITY = """() => [...document.querySelectorAll(".interactive-figure")].map(gd => [gd.id,
    gd.style.display !== "none", Array.isArray(gd.data),
    (gd.data || []).map(t => [t.meta && typeof t.meta === "object" ? (t.meta.experiment ?? null) : null,
                              t.visible === undefined ? true : t.visible])])"""

#: Resolves at the next animation frame: what was drawn before it has been painted.
_NEXT_FRAME = "() => new Promise(done => requestAnimationFrame(() => done()))"

#: Every registry table: its name, caption, header cells and body cells (text exactly as written).
_TABLES = """() => [...document.querySelectorAll("table.artifact-table")].map(t => ({
    artifact: t.dataset.artifact,
    caption: (t.querySelector("caption") || {textContent: ""}).textContent.trim(),
    header: [...t.querySelectorAll("thead tr:last-child th")].map(c => c.textContent),
    rows: [...t.querySelectorAll("tbody tr")].map(r => [...r.children].map(c => c.textContent)),
}))"""


def _ALL_OF(name: str, condition: str, hidden_ok: bool) -> str:
    """A page predicate: in every interactive figure, every trace of experiment ``name`` meets
    ``condition`` (JavaScript over the trace ``t``), or (``hidden_ok``) its figure is hidden."""
    return f"""() => [...document.querySelectorAll(".interactive-figure")].every(gd =>
        ({json.dumps(hidden_ok)} && gd.style.display === "none") || (gd.data || []).every(
        t => !(t.meta && t.meta.experiment === {json.dumps(name)}) || ({condition})))"""


def _comparable(before, after):
    """(figure id, shown before, shown after, traces before, traces after) of the figures drawn in both."""
    return [(fid, shown_a, shown_b, traces_a, traces_b)
            for (fid, shown_a, drawn_a, traces_a), (_, shown_b, drawn_b, traces_b) in zip(before, after)
            if drawn_a and drawn_b]


def _is_number(text: str) -> bool:
    try:
        return np.isfinite(float(text))
    except ValueError:
        return False


def _numeric_cell(rows: list[list[str]]) -> tuple[int, int] | None:
    """(row, column) of the first measured number (a decimal point or exponent), else of any number."""
    numbers = [(i, j) for i, row in enumerate(rows) for j, cell in enumerate(row) if _is_number(cell)]
    measured = [(i, j) for i, j in numbers if any(c in rows[i][j] for c in ".eE")]
    return (measured or numbers or [None])[0]


#: Resolves once Plotly has laid out the figure ``gd`` (its SVG layer exists); fails after 30 s.
_DRAWN = """gd => new Promise((done, fail) => {
    const start = performance.now();
    (function poll() {
        if (gd._fullLayout && gd.querySelector("svg.main-svg")) { done(); }
        else if (performance.now() - start > 30000) { fail(new Error(gd.id + ": not drawn within 30 s")); }
        else { requestAnimationFrame(poll); }
    })();
})"""


def _draw_every_figure(page) -> list[dict]:
    """Scroll each interactive figure into view, wait until Plotly has laid it out and take its
    state there (_INTERACTIVE_FIGURES' entry): the page draws a figure only as it comes near the
    view, and purges a WebGL one again as it leaves, and the tests judge every figure."""
    figures = page.locator(".interactive-figure")
    seen = []
    for index in range(figures.count()):
        figure = figures.nth(index)
        figure.scroll_into_view_if_needed()
        figure.evaluate(_DRAWN)
        fid = figure.get_attribute("id")
        seen += [entry for entry in page.evaluate(_INTERACTIVE_FIGURES) if entry["id"] == fid]
    page.evaluate("() => window.scrollTo(0, 0)")
    return seen


# -- the harness itself ---------------------------------------------------------------------------

def test_the_harness_blocks_and_records_every_network_request(chromium, tmp_path):
    page_file = tmp_path / "leaky.html"
    page_file.write_text('<!doctype html><html><body><img src="https://example.invalid/x.png">'
                         '<script>fetch("http://example.invalid/data.json").catch(() => {});'
                         'document.body.dataset.ready = "true";</script></body></html>')
    opened = chromium.open(page_file)
    try:
        opened.page.wait_for_function("() => document.body.dataset.ready === 'true'")
        opened.page.wait_for_timeout(200)
        assert sorted(opened.log.network_requests) == ["http://example.invalid/data.json",
                                                       "https://example.invalid/x.png"]
        assert opened.page.evaluate("() => document.querySelector('img').naturalWidth") == 0  # blocked
        assert opened.ready_ms() is not None
    finally:
        opened.page.context.close()


# -- the page -------------------------------------------------------------------------------------

def test_the_page_logs_no_error_and_loads_nothing_but_itself(every_kind, opened):
    html = every_kind["html"].read_text()
    assert "src=\"http" not in html and "href=\"http" not in html.split("<body", 1)[0]  # no external script/style
    assert html.count("<script") >= 2  # plotly.js and the page's own, inlined
    assert opened.log.console_errors == []
    assert opened.log.page_errors == []
    assert opened.log.network_requests == []
    assert all(url.startswith(browser.LOCAL_SCHEMES) for url in opened.log.requests), opened.log.requests
    assert opened.log.requests[0] == every_kind["html"].resolve().as_uri()


def test_the_page_becomes_interactive(opened):
    # The 3 s goal is a benchmark's (benchmarks/bench_html.py times it on the 400,000-episode
    # page), not a timed assertion: this test asks that the page gets there at all, and records
    # how long it took in results/browser/timings.json.
    ready_ms = opened.ready_ms()
    assert ready_ms is not None, f"<body data-ready> never became true within {READY_WAIT_MS} ms"
    print(f"time to ready: {ready_ms:.0f} ms from navigation start (goto to load: {opened.wall_s:.2f} s)")


def test_the_navigation_names_every_section_and_the_overview_every_experiment(every_kind, opened):
    from pogo_cli.store import Store

    page = opened.page
    sections = page.evaluate("() => [...document.querySelectorAll('section.report-section')]"
                             ".map(s => [s.id, s.dataset.section, s.querySelector('h2') !== null])")
    keys = [key for _, key, _ in sections]
    assert keys[0] == "overview" and {"paper", "learners", "pareto", "controllers", "codesign"} <= set(keys), keys
    assert all(sid == f"section-{key}" and heading for sid, key, heading in sections), sections
    links = page.evaluate("() => [...document.querySelectorAll('#report-nav a')].map(a => a.getAttribute('href'))")
    assert links == [f"#{sid}" for sid, _, _ in sections]
    store = Store.open_existing(every_kind["db"])
    try:
        names = list(store.experiments()["name"])
    finally:
        store.close()
    rows = page.evaluate("() => [...document.querySelectorAll('#experiments tr.experiment-row')]"
                         ".map(r => [r.dataset.experiment, !!r.querySelector('input.experiment-toggle:checked'),"
                         " !!r.querySelector('details.experiment-config pre'), !!r.querySelector('code')])")
    assert sorted(name for name, *_ in rows) == sorted(names)
    assert all(toggle and config and command for _, toggle, config, command in rows), rows


def test_every_figure_is_drawn(opened):
    static = opened.page.evaluate(_STATIC_FIGURES)
    interactive = opened.interactive  # each taken as it was drawn, in view
    assert static and interactive, (len(static), len(interactive))
    empty = [f for f in static if not (f["svgs"] >= 1 and f["width"] > 0 and f["height"] > 0 and f["drawn"] > 10
                                       and f["caption"])]
    assert empty == [], empty
    undrawn = [f for f in interactive
               if not (f["traces"] > 0 and f["laidOut"] and f["area"] > 0 and f["svgArea"] > 0
                       and (f["drawnTraces"] > 0 or f["canvases"] > 0) and f["svgElements"] > 10)]
    assert undrawn == [], undrawn
    types = {t for f in interactive for t in f["types"]}
    assert "parcoords" in types, types  # the designs and outcomes of each experiment


def test_every_table_the_cli_writes_is_on_the_page_with_the_same_cells(every_kind, opened, capsys):
    from pogo_cli.reports.artifacts import TABLES

    shown = {t["artifact"]: t for t in opened.page.evaluate(_TABLES)}
    written = {}
    for name in TABLES:
        code, out, err = run_cli(capsys, "report", "--table", name, "--format", "csv", "--db", every_kind["db"])
        if code == 0:
            written[name] = list(csv.reader(io.StringIO(out)))
    assert sorted(shown) == sorted(written), "the page's tables are not those `pogo report --table` writes"
    for name, (header, *body) in written.items():
        table = shown[name]
        assert table["header"] == header, name
        cell = _numeric_cell(body)
        assert cell is not None, f"{name}: no number in its CSV"
        row, column = cell
        assert table["rows"][row][column] == body[row][column], (name, header[column], row)
        assert table["rows"] == body, f"{name}: a cell differs from its CSV"
        assert table["caption"], name


def test_clearing_an_experiment_hides_its_traces_in_every_figure(opened):
    page = opened.page
    toggles = page.locator("input.experiment-toggle")
    initial = page.evaluate(_TRACE_VISIBILITY)
    owners = {experiment for _, _, _, traces in initial for experiment, _ in traces if experiment is not None}
    assert owners, "no trace names its experiment in meta.experiment"
    unaffected, seconds = [], {}
    for index in range(toggles.count()):
        toggle = toggles.nth(index)
        name = toggle.get_attribute("data-experiment")
        start = time.perf_counter()
        toggle.uncheck()
        page.wait_for_function(_ALL_OF(name, "t.visible === false", hidden_ok=True), timeout=TOGGLE_WAIT_MS)
        page.evaluate(_NEXT_FRAME)  # the restyle painted
        seconds[name] = time.perf_counter() - start
        hidden = page.evaluate(_TRACE_VISIBILITY)
        mine = 0
        for figure, shown_before, shown_now, before, after in _comparable(initial, hidden):
            ours = [experiment == name for experiment, _ in before]
            if shown_before and not shown_now:  # hidden whole: a figure of this experiment alone
                assert all(ours), (name, figure)
                mine += len(ours)
                continue
            assert shown_now == shown_before, (name, figure)
            for (experiment, was), (_, now) in zip(before, after):
                if experiment == name:
                    mine += 1
                    assert now is False, (name, figure)
                else:
                    assert now == was, (name, figure, experiment)  # the others stay as they were
        if mine == 0:
            unaffected.append(name)
        toggle.check()
        page.wait_for_function(_ALL_OF(name, "t.visible !== false", hidden_ok=False), timeout=TOGGLE_WAIT_MS)
        restored = page.evaluate(_TRACE_VISIBILITY)
        for figure, shown_before, shown_now, before, after in _comparable(initial, restored):
            assert (shown_now, after) == (shown_before, before), (name, figure)
    SHOTS.mkdir(parents=True, exist_ok=True)
    (SHOTS / "toggle_seconds.json").write_text(json.dumps(seconds, indent=2) + "\n")
    assert unaffected == [], "experiments whose toggle hides no trace"
    slow = {name: round(s, 1) for name, s in seconds.items() if s > TOGGLE_WAIT_MS / 1000}
    assert slow == {}, f"seconds from clearing a toggle to its figures repainted, over {TOGGLE_WAIT_MS} ms"


def test_every_section_paints_something(opened):
    from PIL import Image

    SHOTS.mkdir(parents=True, exist_ok=True)
    sections = opened.page.locator("section.report-section")
    variances = {}
    for index in range(sections.count()):
        section = sections.nth(index)
        key = section.get_attribute("data-section")
        path = SHOTS / f"{key}.png"
        # The sticky navigation bar would be painted over the section as it scrolls into view.
        section.screenshot(path=str(path), animations="disabled", style="#report-nav { position: static !important; }")
        grey = np.asarray(Image.open(path).convert("L"), dtype=float)
        variances[key] = float(grey.var())
    (SHOTS / "variances.json").write_text(json.dumps(variances, indent=2) + "\n")
    blank = {key: v for key, v in variances.items() if not v > BLANK_VARIANCE}
    assert blank == {}, blank
