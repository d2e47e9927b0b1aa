"""The report artefacts are registered once (issue 26): names, kinds, captions and build functions
in reports.artifacts.ARTIFACTS, from which `pogo report` takes its names, its errors, its help, its
completions and what `--all` writes; each artefact's ``applies_to`` says when `--all` writes it."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from test_completion import _complete
from test_report_names import samplers_db  # noqa: F401 (a fixture: random search only)
from test_reports import db  # noqa: F401 (a fixture: TD3 runs of the paper's cases, a controller, sweeps)

from pogo_cli.config.loader import load
from pogo_cli.reports import artifacts, build
from pogo_cli.reports.artifacts import ARTIFACTS, FIGURE, TABLE
from pogo_cli.tasks import TASKS

from clihelp import assert_usage_error, run_cli

REPO = Path(__file__).resolve().parent.parent


def test_every_artifact_is_registered_once_with_a_kind_a_caption_and_a_build():
    names = [(a.kind, a.name) for a in ARTIFACTS]
    assert len(names) == len(set(names)) == 33
    assert len({a.name for a in ARTIFACTS if a.kind == FIGURE}) == 23
    for a in ARTIFACTS:
        assert a.kind in (TABLE, FIGURE)
        assert re.fullmatch(r"[a-z0-9]+(-[a-z0-9]+)*", a.name), a.name
        assert a.caption and a.caption[0].isupper() and a.caption.endswith("."), a.name
        assert callable(a.builder), a.build
        assert set(a.applies_to.tasks) <= set(TASKS), a.name
    # Tables first, as --all writes them; the names build's callers read are the registry's.
    assert [a.kind for a in ARTIFACTS] == sorted((a.kind for a in ARTIFACTS), key=(TABLE, FIGURE).index)
    assert build.TABLES == tuple(a.name for a in ARTIFACTS if a.kind == TABLE)
    assert build.FIGURES == tuple(a.name for a in ARTIFACTS if a.kind == FIGURE)
    assert set(build.CURVE_FIGURES) <= set(build.FIGURES)


def test_the_docs_caption_every_artifact_as_the_registry_does():
    text = (REPO / "docs" / "usage" / "report.md").read_text()
    for a in ARTIFACTS:
        assert f"| `{a.name}` | {a.kind} | {a.caption} |" in text, a.name


@pytest.mark.parametrize("kind", [TABLE, FIGURE])
def test_an_unknown_name_lists_the_registered_ones(capsys, kind):
    valid = ", ".join(a.name for a in ARTIFACTS if a.kind == kind)
    err = assert_usage_error(capsys, "report", f"--{kind}", "nope")
    assert err == f"pogo: error: --{kind} nope: unknown {kind} (valid: {valid})\n"


def test_help_and_completion_list_the_registered_names(capsys):
    code, out, _ = run_cli(capsys, "report", "--help")
    assert code == 0
    for a in ARTIFACTS:
        assert re.search(rf"^\s+{re.escape(a.name)}\s+{re.escape(a.caption.split()[0])}", out, re.M), a.name
    assert _complete("pogo report --table le", 3) == ["learned-params", "learned-designs", "learners"]
    assert _complete("pogo report --figure codesign-", 3) == ["codesign-jump", "codesign-designs",
                                                            "codesign-heights", "codesign-trajectory"]


def _written(out: str) -> set[tuple[str, str]]:
    """(kind, name) of each artefact with a file among the paths `--all` printed."""
    made = set()
    for line in out.splitlines():
        path = Path(line)
        if path.suffix in (".csv", ".md", ".tex"):
            assert path.stem in build.TABLES, path
            made.add((TABLE, path.stem))
        else:
            assert path.suffix in (".png", ".pdf"), path
            made.add((FIGURE, build.figure_families(path.stem)[0]))
    return made


def _applies(db_path) -> set[tuple[str, str]]:
    from pogo_cli.store import Store

    store = Store.open_existing(str(db_path)) if db_path else None
    try:
        data = build.ReportData(load([]), store)
        return {(a.kind, a.name) for a in ARTIFACTS if a.applies_to(data)}
    finally:
        if store is not None:
            store.close()


@pytest.mark.parametrize("fixture", ["db", "samplers_db"])
def test_all_writes_exactly_the_artifacts_that_apply(request, capsys, tmp_path, fixture):
    path = request.getfixturevalue(fixture)
    code, out, err = run_cli(capsys, "report", "--all", "--out", str(tmp_path), "--db", str(path))
    assert code == 0, err
    written = _written(out)
    assert written == _applies(path)
    skipped = {tuple(line.split(" ", 3)[1:3]) for line in err.splitlines() if line.startswith("skipped ")}
    assert {(kind, name.rstrip(":")) for kind, name in skipped} == set(artifacts.BY_NAME) - written
    if fixture == "db":  # the paper's cases, a controller with its optimum and both sweeps; no stored optimum
        assert {(TABLE, "learned-params"), (TABLE, "controllers"), (FIGURE, "height-vs-episode"),
                (FIGURE, "design-space-broad"), (FIGURE, "control-trajectories")} <= written
        assert not written & {(TABLE, "learners"), (TABLE, "codesign"), (FIGURE, "pareto")}
    else:  # samplers: no TD3 design to report, no sweep
        assert (FIGURE, "variables-vs-episode") in written and (TABLE, "learned-params") not in written


def test_without_a_database_only_what_needs_none_applies():
    assert _applies(None) == {(a.kind, a.name) for a in ARTIFACTS if not a.applies_to.tasks
                              and a.applies_to.needs is artifacts._always}
