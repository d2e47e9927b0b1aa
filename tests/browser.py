"""Debian's Chromium, headless, through playwright's Python package: a page opened from a file with
the network cut off, and what it logged.

``make test`` installs the browser first (scripts/ensure-chromium); playwright's own browser download
needs the network and is never used: the browser is ``POGO_CHROMIUM`` or ``chromium`` on PATH. A
test skips, saying why, only where neither exists. Every request a page makes that is not a file
(``file://``) or in-memory (``data:``, ``blob:``) URL is aborted and recorded, so a test can both
block and assert "no network".
"""

from __future__ import annotations

import os
import shutil
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import pytest

#: --no-sandbox: Chromium's sandbox refuses to start as root (CI containers run as root).
#: --enable-unsafe-swiftshader: WebGL (plotly's parallel coordinates) on the CPU where there is no
#: GPU, without Chromium's console warning about falling back to it.
LAUNCH_ARGS = ("--no-sandbox", "--enable-unsafe-swiftshader", "--disable-background-networking")
#: Schemes a page may load: files, and data that never leaves the page.
LOCAL_SCHEMES = ("file:", "data:", "blob:")

#: In the page before any of its own scripts: the time (ms since navigation start, the page's
#: performance.now()) at which <body data-ready="true"> first appears, in window.__pogoReadyMs.
_READY_PROBE = """
(() => {
  const seen = () => document.body && document.body.dataset.ready === "true";
  const observer = new MutationObserver(() => {
    if (window.__pogoReadyMs === undefined && seen()) {
      window.__pogoReadyMs = performance.now();
      observer.disconnect();
    }
  });
  observer.observe(document, {subtree: true, childList: true, attributes: true, attributeFilter: ["data-ready"]});
})();
"""


def chromium_path() -> str | None:
    """The Chromium executable: ``POGO_CHROMIUM`` if set, else ``chromium`` on PATH; None if neither."""
    chosen = os.environ.get("POGO_CHROMIUM")
    if chosen:
        return chosen if os.access(chosen, os.X_OK) else None
    return shutil.which("chromium")


@dataclass
class PageLog:
    """What a page did that a test judges: console errors, uncaught exceptions, every request by
    URL, and the requests that would have left the machine (aborted)."""

    console_errors: list[str] = field(default_factory=list)
    page_errors: list[str] = field(default_factory=list)
    requests: list[str] = field(default_factory=list)
    network_requests: list[str] = field(default_factory=list)


@dataclass
class OpenedPage:
    """A page and its log; ``wall_s`` is the seconds from asking for the file to its load event."""

    page: object  # playwright.sync_api.Page
    log: PageLog
    wall_s: float
    #: What a test recorded of each interactive figure as it was drawn (test_html_browser).
    interactive: list = field(default_factory=list)

    def ready_ms(self) -> float | None:
        """Milliseconds from navigation start to <body data-ready="true">, or None if not (yet)."""
        return self.page.evaluate("() => window.__pogoReadyMs ?? null")


class Chromium:
    """One headless Chromium; :meth:`open` gives a fresh page (its own context) per file."""

    def __init__(self, browser):
        self.browser = browser
        self.version = browser.version

    def open(self, path: Path, width: int = 1280, height: int = 900, timeout_ms: int = 60_000) -> OpenedPage:
        """Open ``path`` (a local file) with the network cut off, after its load event."""
        context = self.browser.new_context(viewport={"width": width, "height": height}, service_workers="block")
        context.add_init_script(_READY_PROBE)
        page = context.new_page()
        page.set_default_timeout(timeout_ms)
        log = PageLog()

        def route(handle) -> None:
            url = handle.request.url
            if url.startswith(LOCAL_SCHEMES):
                handle.continue_()
            else:
                log.network_requests.append(url)
                handle.abort("blockedbyclient")

        page.route("**/*", route)
        page.on("request", lambda request: log.requests.append(request.url))
        page.on("websocket", lambda socket: log.network_requests.append(socket.url))
        page.on("console", lambda message: message.type == "error" and log.console_errors.append(
            f"{message.text} ({message.location.get('url', '')}:{message.location.get('lineNumber', '')})"))
        page.on("pageerror", lambda error: log.page_errors.append(str(error)))
        start = time.perf_counter()
        page.goto(Path(path).resolve().as_uri(), wait_until="load")
        return OpenedPage(page, log, time.perf_counter() - start)


@contextmanager
def system_chromium() -> Iterator[Chromium]:
    """Headless Debian Chromium for a fixture (``with system_chromium() as browser: yield browser``);
    skips the test, saying why, where no Chromium is installed."""
    executable = chromium_path()
    if executable is None:
        pytest.skip("no Chromium: run `sh scripts/ensure-chromium` (make test does), or set POGO_CHROMIUM")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=executable, args=list(LAUNCH_ARGS), headless=True)
        try:
            yield Chromium(browser)
        finally:
            browser.close()
