"""`pogo report --html` at full size: one page of four full experiments (400,000 episodes).

The database is bench_reports' (the paper's four experiments, 100 seeds x 1000 episodes each,
synthetic learning curves, plus 201 x 201 sweeps of both spaces). Timed as a user runs it (a
fresh process): `pogo report --html`, against its goals (20 s, a page of 20 MB), and the page in
headless Chromium (Debian's, through playwright): milliseconds from navigation start to
body[data-ready] (the figures near the first view drawn, the toggles wired; goal 3 s). Baselines, same
run: reading v_episodes into pandas (the floor of any DataFrame-based report) and `pogo report
--all` (the same tables and figures as CSV, Markdown, LaTeX, PNG and PDF files).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

from benchmarks.bench_reports import _build

#: The issue's goals: written within 20 s, at most 20 MB, interactive within 3 s.
GOAL_S = 20.0
GOAL_MB = 20.0
GOAL_READY_MS = 3000.0


def _ready_ms(page: str) -> float | None:
    """Milliseconds from navigation start to body[data-ready] of ``page`` in headless Chromium, or
    None where no Chromium is installed (scripts/ensure-chromium installs it)."""
    import shutil

    from playwright.sync_api import sync_playwright

    executable = os.environ.get("POGO_CHROMIUM") or shutil.which("chromium")
    if executable is None:
        return None
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=executable, args=["--no-sandbox"])
        try:
            tab = browser.new_page()
            tab.route("**/*", lambda route: route.continue_() if route.request.url.startswith("file:")
                      else route.abort())
            tab.goto(f"file://{page}")
            tab.wait_for_function("() => document.body.dataset.ready === 'true'", timeout=120_000)
            return tab.evaluate("() => performance.now()")
        finally:
            browser.close()


def _pogo(*args: str) -> float:
    """Seconds of one `pogo ARGS` in a fresh process."""
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "pogo_cli.cli.main", *args], check=True, capture_output=True)
    return time.perf_counter() - start


def run() -> dict:
    import pandas as pd
    from sqlalchemy import create_engine

    with tempfile.TemporaryDirectory() as tmp:
        db = os.path.join(tmp, "four.db")
        start = time.perf_counter()
        _build(db)
        build_s = time.perf_counter() - start
        engine = create_engine(f"sqlite:///{db}")
        start = time.perf_counter()
        with engine.connect() as conn:
            rows = len(pd.read_sql_query("SELECT * FROM v_episodes", conn))
        read_s = time.perf_counter() - start
        engine.dispose()
        page = os.path.join(tmp, "report.html")
        html_s = _pogo("report", "--html", page, "--db", db)
        page_mb = os.path.getsize(page) / 1e6
        ready_ms = _ready_ms(page)
        all_s = _pogo("report", "--all", "--db", db, "--out", os.path.join(tmp, "figs"))
    print(f"database: {rows:,} episode rows + two 201 x 201 sweeps (built in {build_s:.1f} s)")
    print(f"baseline: read v_episodes into pandas:          {read_s:6.2f} s")
    print(f"baseline: pogo report --all, fresh process:      {all_s:6.2f} s")
    print(f"pogo report --html, fresh process:               {html_s:6.2f} s  (goal {GOAL_S:.0f} s)")
    print(f"page size:                                       {page_mb:6.2f} MB (goal {GOAL_MB:.0f} MB)")
    if ready_ms is not None:
        print(f"interactive in headless Chromium:                {ready_ms / 1000:6.2f} s  "
              f"(goal {GOAL_READY_MS / 1000:.0f} s)")
    print(f"ratio --html / --all:                            {html_s / all_s:6.2f}")
    print(f"ratio --html / baseline read:                    {html_s / read_s:6.2f}")
    return {"rows": rows, "read_s": read_s, "all_s": all_s, "html_s": html_s, "page_mb": page_mb,
            "ready_ms": ready_ms}


if __name__ == "__main__":
    run()
