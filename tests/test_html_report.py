"""`pogo report --html FILE.html`: one self-contained page of the registry's tables and figures.

The page is parsed with the standard library's html.parser (no browser: tests/test_html_browser.py
drives chromium): its navigation lists exactly the sections it holds, each table's cells are
`pogo report --table NAME --format csv`'s, each figure is a non-empty inline SVG, nothing is
loaded from a URL, and the overview lists the database's experiments. Bad input gives one line
and an exit code, and a failure never leaves a half-written page.
"""

from __future__ import annotations

import csv
import io
import json
import os
import shlex
import sqlite3
from html.parser import HTMLParser
from pathlib import Path

import pytest
from test_codesign_reports import codesign_db  # noqa: F401 (a fixture: every co-design method, a joint optimum)
from test_report_pareto import dbs  # noqa: F401 (a fixture: multi-objective runs with a front, TD3 with an optimum)
from test_reports import db  # noqa: F401 (a fixture: TD3 runs of the paper's cases, a controller, sweeps)

from pogo_cli.config.loader import load
from pogo_cli.errors import RuntimeFault
from pogo_cli.experiments.spec import build_run_spec
from pogo_cli.reports import artifacts, build, html
from pogo_cli.reports.artifacts import ARTIFACTS, FIGURE, TABLE
from pogo_cli.store import Store

import fixture_db
from clihelp import assert_usage_error, run_cli

RUN_FIRST = ("run `pogo run -m space=narrow,broad reward=height,target` (or `pogo run task=control agent=td3`, "
             "`pogo run task=control codesign=alternating`) first")


class Page(HTMLParser):
    """What the tests read of a page: the navigation, the sections, the registry's tables and
    figures, the overview's rows, every src/href, and the scripts."""

    def __init__(self, text: str):
        super().__init__(convert_charrefs=True)
        self.nav: list[tuple[str, str]] = []
        self.sections: list[str] = []
        self.tables: dict[str, dict] = {}
        self.figures: list[dict] = []
        self.overview: list[dict] = []
        self.links: list[str] = []
        self.scripts: list[dict] = []
        self.interactive: list[str] = []
        self.toggles: list[str] = []
        self._stack: list[tuple[str, dict]] = []
        self._text: list[str] | None = None
        self._table: dict | None = None
        self._row: list | None = None
        self._figure: dict | None = None
        self._script: dict | None = None
        self._in_nav = False
        self.feed(text)
        self.close()

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        classes = (attrs.get("class") or "").split()
        for key in ("src", "href", "xlink:href"):
            if key in attrs:
                self.links.append(attrs[key])
        if tag == "nav" and attrs.get("id") == "report-nav":
            self._in_nav = True
        elif tag == "a" and self._in_nav:
            self._text = []
            self._stack.append(("nav-a", attrs))
        elif tag == "section" and "report-section" in classes:
            assert attrs["id"] == f"section-{attrs['data-section']}"
            self.sections.append(attrs["data-section"])
        elif tag == "table" and ("artifact-table" in classes or attrs.get("id") == "experiments"):
            self._table = {"name": attrs.get("data-artifact") or "#experiments", "head": [], "rows": [],
                           "caption": ""}
        elif tag == "caption" and self._table is not None:
            self._text = []
        elif tag == "tr" and self._table is not None:
            self._row = []
            self._table["row_attrs"] = self._table.get("row_attrs", []) + [attrs]
        elif tag in ("td", "th") and self._row is not None:
            self._text = []
            self._row.append({"text": "", "titles": []})
        elif tag == "code" and self._row is not None and "title" in attrs:
            self._row[-1]["titles"].append(attrs["title"])
        elif tag == "input" and "experiment-toggle" in classes:
            assert "checked" in attrs and attrs.get("type") == "checkbox"
            self.toggles.append(attrs["data-experiment"])
        elif tag == "figure" and "artifact-figure" in classes:
            self._figure = {"name": attrs["data-artifact"], "stem": attrs["data-stem"], "svg": 0, "paths": 0,
                            "caption": ""}
        elif tag == "svg" and self._figure is not None:
            self._figure["svg"] += 1
        elif tag in ("path", "use", "image") and self._figure is not None:
            self._figure["paths"] += 1
        elif tag == "figcaption" and self._figure is not None:
            self._text = []
        elif tag == "div" and "interactive-figure" in classes:
            assert attrs["id"] == attrs["data-figure"]
            self.interactive.append(attrs["id"])
        elif tag == "script":
            self._script = {"type": attrs.get("type"), "for": attrs.get("data-for"), "text": []}

    def handle_endtag(self, tag):
        if tag == "nav":
            self._in_nav = False
        elif tag == "a" and self._stack and self._stack[-1][0] == "nav-a":
            _, attrs = self._stack.pop()
            self.nav.append((attrs["href"], "".join(self._text)))
            self._text = None
        elif tag == "caption" and self._table is not None:
            self._table["caption"] = "".join(self._text)
            self._text = None
        elif tag in ("td", "th") and self._row is not None:
            self._row[-1]["text"] = "".join(self._text)
            self._row[-1]["header"] = tag == "th"
            self._text = None
        elif tag == "tr" and self._row is not None:
            if self._row and all(cell["header"] for cell in self._row):
                self._table["head"] = [cell["text"] for cell in self._row]
            else:
                self._table["rows"].append(self._row)
            self._row = None
        elif tag == "table" and self._table is not None:
            if self._table["name"] == "#experiments":
                attrs = [a for a in self._table["row_attrs"] if "experiment-row" in (a.get("class") or "")]
                self.overview = [dict(zip(self._table["head"], row), _attrs=a)
                                 for row, a in zip(self._table["rows"], attrs)]
            else:
                assert self._table["name"] not in self.tables, self._table["name"]
                self.tables[self._table["name"]] = self._table
            self._table = None
        elif tag == "figcaption" and self._figure is not None:
            self._figure["caption"] = "".join(self._text)
            self._text = None
        elif tag == "figure" and self._figure is not None:
            self.figures.append(self._figure)
            self._figure = None
        elif tag == "script" and self._script is not None:
            self._script["text"] = "".join(self._script["text"])
            self.scripts.append(self._script)
            self._script = None

    def handle_data(self, data):
        if self._script is not None:
            self._script["text"].append(data)
        elif self._text is not None:
            self._text.append(data)


@pytest.fixture
def paper_db(request):
    """The paper's cases, a controller and sweeps (test_reports' ``db``)."""
    return request.getfixturevalue("db")


def _report(path, warnings=None, overrides=()):
    store = Store.open_existing(str(path))
    return build.ReportData(load(list(overrides)), store, warn=None if warnings is None else warnings.append,
                            overrides=list(overrides))


@pytest.fixture(scope="module", params=["paper", "pareto", "codesign"])
def page(request, tmp_path_factory):
    """(database, HtmlReport, parsed Page, warnings) of three databases: the paper's cases with a
    controller and sweeps, multi-objective runs beside a TD3 one with its optimum, and every
    co-design method with a joint optimum."""
    path = {"paper": lambda: request.getfixturevalue("db"),
            "pareto": lambda: request.getfixturevalue("dbs")["mixed"],
            "codesign": lambda: request.getfixturevalue("codesign_db")[0]}[request.param]()
    out = tmp_path_factory.mktemp(f"html-{request.param}") / "report.html"
    warnings: list[str] = []
    data = _report(path, warnings)
    try:
        written = html.write_html(data, out, warnings.append)
    finally:
        data.store.close()
    text = out.read_text(encoding="utf-8")
    return str(path), written, Page(text), warnings, text


def _applies(path) -> set[tuple[str, str]]:
    data = _report(path)
    try:
        return {(a.kind, a.name) for a in ARTIFACTS if a.applies_to(data)}
    finally:
        data.store.close()


def test_every_registered_artifact_has_a_section():
    for a in ARTIFACTS:
        assert html.section_of(a.name) in html.SECTIONS and html.section_of(a.name) != "overview", a.name
    assert set(html.ARTIFACT_SECTIONS) == {a.name for a in ARTIFACTS}


#: The sections each fixture database fills (the page fixture's params).
EXPECTED_SECTIONS = {"paper": ["overview", "paper", "controllers", "budget"],
                     "pareto": ["overview", "paper", "learners", "pareto"],
                     "codesign": ["overview", "paper", "codesign", "budget"]}


def test_the_navigation_lists_exactly_the_sections_present(page, request):
    _, written, parsed, _, text = page
    assert parsed.sections == EXPECTED_SECTIONS[request.node.callspec.params["page"]]
    assert parsed.sections[0] == "overview"
    assert parsed.sections == [key for key in html.SECTIONS if key in parsed.sections]  # page order
    assert parsed.nav == [(f"#section-{key}", html.SECTIONS[key]) for key in parsed.sections]
    assert tuple(parsed.sections) == written.sections
    assert written.bytes == len(text.encode("utf-8"))


def test_the_page_holds_every_artifact_that_applies_in_its_section(page):
    path, _, parsed, _, text = page
    shown = {(TABLE, name) for name in parsed.tables} | {(FIGURE, f["name"]) for f in parsed.figures}
    assert shown == _applies(path)
    for name in parsed.tables:
        assert html.section_of(name) in parsed.sections


def test_each_table_is_the_csv_output_cell_for_cell(page, capsys):
    path, _, parsed, _, _ = page
    assert parsed.tables
    for name, table in parsed.tables.items():
        code, out, err = run_cli(capsys, "report", "--table", name, "--format", "csv", "--db", path)
        assert code == 0, err
        header, *rows = list(csv.reader(io.StringIO(out)))
        assert table["head"] == header, name
        assert [[cell["text"] for cell in row] for row in table["rows"]] == rows, name
        assert table["caption"] == f"{name} {artifacts.artifact(TABLE, name).caption}"


def test_each_figure_is_a_non_empty_inline_svg_under_its_caption(page):
    _, _, parsed, _, _ = page
    assert parsed.figures
    stems = [f["stem"] for f in parsed.figures]
    assert len(stems) == len(set(stems))
    for figure in parsed.figures:
        assert figure["svg"] >= 1 and figure["paths"] > 10, figure
        assert artifacts.artifact(FIGURE, figure["name"]).caption in figure["caption"]


def test_nothing_is_loaded_from_a_url(page):
    _, _, parsed, _, text = page
    assert parsed.links  # the navigation's anchors and the SVGs' own references
    for link in parsed.links:
        assert link.startswith(("#", "data:")), link
    assert "<?xml" not in text and "<!DOCTYPE svg" not in text
    plotly = [s for s in parsed.scripts if s["type"] is None and "Plotly.newPlot" not in s["text"]]
    if parsed.interactive:  # plotly.js once, inline
        assert len(plotly) == 1 and len(plotly[0]["text"]) > 1_000_000
    else:
        assert plotly == []


def test_each_interactive_figure_has_its_data(page):
    _, _, parsed, _, _ = page
    data = {s["for"]: json.loads(s["text"]) for s in parsed.scripts if s["type"] == "application/json"}
    assert set(data) == set(parsed.interactive) and len(parsed.interactive) == len(set(parsed.interactive))
    names = {row["_attrs"]["data-experiment"] for row in parsed.overview}
    for figure in data.values():
        assert "data" in figure and "layout" in figure
        for trace in figure["data"]:
            if "meta" in trace and isinstance(trace["meta"], dict) and trace["meta"].get("experiment") is not None:
                assert trace["meta"]["experiment"] in names  # a toggle hides it
    renders = [s for s in parsed.scripts if s["type"] is None and "Plotly.newPlot" in s["text"]]
    assert len(renders) == 1 and 'document.body.dataset.ready = "true"' in renders[0]["text"]


def test_the_overview_lists_the_databases_experiments(page):
    path, _, parsed, _, _ = page
    store = Store.open_existing(path)
    try:
        experiments = store.experiments()
    finally:
        store.close()
    rows = parsed.overview
    assert [row["experiment"]["text"].strip() for row in rows] == list(experiments.name)
    assert [row["_attrs"]["data-experiment"] for row in rows] == list(experiments.name)
    assert parsed.toggles == list(experiments.name)
    assert [row["hash"]["text"] for row in rows] == [h[:12] for h in experiments.config_hash]
    assert [row["hash"]["titles"] for row in rows] == [[h] for h in experiments.config_hash]
    assert [int(row["seeds stored"]["text"]) for row in rows] == list(experiments.seeds)
    for row, exp in zip(rows, experiments.itertuples()):
        assert row["learner"]["text"] == exp.agent
        config = row["config"]["text"]
        assert json.loads(config[config.index("{"):]) == exp.config
        # The default seeds.count is the paper's 100: every seed of the list not finished is missing.
        assert int(row["seeds missing"]["text"]) == 100 - exp.seeds
        command = row["command"]["text"]
        assert command.startswith("pogo run ") and command.endswith(" seeds.count=100"), command
        assert build_run_spec(shlex.split(command)[2:]).config_hash == exp.config_hash, command


# -- through the CLI ---------------------------------------------------------------------------------

@pytest.mark.slow  # a whole page and a whole --all of the paper database: about 20 s
def test_html_from_the_cli_warns_as_all_does(paper_db, capsys, tmp_path):
    page_path = tmp_path / "deeper" / "report.html"
    code, out, err = run_cli(capsys, "report", "--html", str(page_path), "--db", str(paper_db))
    assert (code, out) == (0, f"{page_path}\n"), err
    assert page_path.is_file() and os.stat(page_path).st_mode & 0o777 == 0o644
    assert [p.name for p in page_path.parent.iterdir()] == ["report.html"]  # no temporary file left
    code, _, all_err = run_cli(capsys, "report", "--all", "--out", str(tmp_path / "figs"), "--db", str(paper_db))
    assert code == 0
    assert err == all_err  # the same skips, descriptions and notes
    parsed = Page(page_path.read_text())
    assert "controllers" in parsed.sections and "paper" in parsed.sections


def test_the_seeds_a_study_wants_come_from_the_overrides(paper_db, tmp_path):
    data = _report(paper_db, overrides=["seeds.count=3"])
    try:
        html.write_html(data, tmp_path / "r.html", lambda line: None)
    finally:
        data.store.close()
    rows = Page((tmp_path / "r.html").read_text()).overview
    assert [int(row["seeds missing"]["text"]) for row in rows] == [0, 0, 0, 1]  # the controller has 2
    assert all(row["command"]["text"].endswith(" seeds.count=3") for row in rows)


@pytest.mark.parametrize("args", [("--all",), ("--table", "model-params"), ("--figure", "jump-command")])
def test_html_is_exclusive_with_the_other_outputs(capsys, tmp_path, args):
    assert_usage_error(capsys, "report", "--html", str(tmp_path / "r.html"), *args,
                       contains="give exactly one of --table NAME, --figure NAME, --all or --html FILE.html")
    assert list(tmp_path.iterdir()) == []


def test_an_empty_database_names_what_to_run(capsys, tmp_path):
    missing = tmp_path / "none.db"
    code, out, err = run_cli(capsys, "report", "--html", str(tmp_path / "r.html"), "--db", str(missing))
    assert (code, out, err) == (1, "", f"pogo: error: --html: no pogo database yet; {RUN_FIRST}\n")
    Store.open(str(tmp_path / "empty.db")).close()  # a schema at head, no experiment
    code, out, err = run_cli(capsys, "report", "--html", str(tmp_path / "r.html"), "--db", str(tmp_path / "empty.db"))
    assert (code, out, err) == (1, "", f"pogo: error: --html: no finished runs in the database; {RUN_FIRST}\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty.db"]


def test_a_database_of_only_sweeps_is_refused(capsys, tmp_path):
    from pogo_cli.experiments.sweep import run_sweep, sweep_spec

    path = tmp_path / "sweeps.db"
    store = Store.open(str(path))
    run_sweep(sweep_spec(["space=narrow"], 5), store)
    store.close()
    code, out, err = run_cli(capsys, "report", "--html", str(tmp_path / "r.html"), "--db", str(path))
    assert (code, out) == (1, "")
    assert err == ("pogo: error: --html: no finished runs in the database, only 1 sweep (`pogo report --figure "
                   f"design-space-narrow` draws one); {RUN_FIRST}\n")
    assert not (tmp_path / "r.html").exists()


def test_an_experiment_without_a_finished_seed_is_not_a_report(capsys, tmp_path):
    path = tmp_path / "started.db"
    store = Store.open(str(path))
    store.open_experiment(build_run_spec(["episodes=5"]))
    store.close()
    code, out, err = run_cli(capsys, "report", "--html", str(tmp_path / "r.html"), "--db", str(path))
    assert (code, out, err) == (1, "", "pogo: error: --html: no experiment with a finished seed in the "
                                       f"database; {RUN_FIRST}\n")


def test_a_database_at_an_older_revision_is_refused_as_the_store_refuses_it(capsys, tmp_path):
    from pogo_cli.store import migrate
    from pogo_cli.store.db import make_engine, resolve_url

    path = tmp_path / "old.db"
    engine = make_engine(resolve_url(str(path)))
    migrate.upgrade(engine, "0001_initial")
    engine.dispose()
    with sqlite3.connect(path) as conn:
        conn.execute("INSERT INTO experiments (name, space, reward, agent, config_hash, config, created_at, "
                     "pogo_version, versions) VALUES ('old', 'narrow', 'height', 'td3', 'abc', '{}', "
                     "'2026-01-01', '0.0.1', '{}')")
    conn.close()
    before = path.read_bytes()
    code, out, err = run_cli(capsys, "report", "--html", str(tmp_path / "r.html"), "--db", str(path))
    assert (code, out) == (1, "")
    assert err == (f"pogo: error: {path}: database schema is at revision 0001_initial, this pogo needs "
                   f"{migrate.head_revision()}; run `pogo db upgrade` first\n")
    assert path.read_bytes() == before and not (tmp_path / "r.html").exists()


@pytest.mark.parametrize("make_path,message", [
    (lambda tmp: tmp, "--html {path}: is a directory; give a file name, e.g. {path}/report.html"),
    (lambda tmp: (tmp / "file.txt").write_text("x") and tmp / "file.txt" / "r.html",
     "--html {path}: {tmp}/file.txt is a file, not a directory"),
    (lambda tmp: Path("/sys/pogo-report.html"), "--html {path}: cannot write in /sys (Permission denied)"),
    (lambda tmp: Path("/sys/pogo/report.html"), "--html {path}: cannot create /sys/pogo in /sys (Permission denied)"),
    (lambda tmp: tmp / ("x" * 300) / "r.html", "--html: a path component is longer than the file system allows"),
])
def test_an_unwritable_page_path_exits_2_before_reading_anything(paper_db, capsys, tmp_path, make_path, message):
    path = make_path(tmp_path)
    before = sorted(tmp_path.iterdir())
    code, out, err = run_cli(capsys, "report", "--html", str(path), "--db", str(paper_db))
    assert (code, out) == (2, "")
    assert err == f"pogo: error: {message.format(path=path, tmp=tmp_path)}\n"
    assert sorted(tmp_path.iterdir()) == before


# -- never half-written ---------------------------------------------------------------------------

def _small_db(tmp_path) -> Path:
    path = tmp_path / "small.db"
    fixture_db.build(path).close()
    return path


def test_a_failing_builder_leaves_the_old_page_and_no_temporary_file(tmp_path, monkeypatch):
    path = _small_db(tmp_path)
    out = tmp_path / "pages" / "report.html"
    out.parent.mkdir()
    out.write_text("the old page")

    def broken(data):
        raise RuntimeError("drawing failed midway")

    monkeypatch.setattr(build, "_draw_height_vs_time", broken)  # after the tables and the first figures
    data = _report(path)
    try:
        with pytest.raises(RuntimeError, match="drawing failed midway"):
            html.write_html(data, out, lambda line: None)
    finally:
        data.store.close()
    assert [p.name for p in out.parent.iterdir()] == ["report.html"] and out.read_text() == "the old page"


def test_a_failing_write_removes_its_temporary_file(tmp_path, monkeypatch):
    path = _small_db(tmp_path)
    out = tmp_path / "report.html"
    out.write_text("the old page")
    written = []

    def full_disk(src, dst):
        written.append(Path(src).stat().st_size)
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(html.os, "replace", full_disk)
    data = _report(path)
    full = r"^--html .*report.html: cannot write the page \(No space left on device\)$"
    try:
        with pytest.raises(RuntimeFault, match=full):
            html.write_html(data, out, lambda line: None)
    finally:
        data.store.close()
    assert written and written[0] > 1_000  # the page was written in full to its temporary file, then removed
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.html", "small.db"]
    assert out.read_text() == "the old page"

