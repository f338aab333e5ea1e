"""A real headless browser for page tests: the system's Chromium driven by Playwright.

Playwright's own browser download does not work everywhere, so the tests use a browser
installed from the system's package manager (``apt-get install chromium``) or named by
``$TAMERBENCH_BROWSER``. :func:`browser_page` skips, with the reason, when either
Playwright or a browser is missing.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import pytest

CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
#: Flags for a root user on a machine without network or GPU.
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def chromium_path() -> str | None:
    """The browser executable: ``$TAMERBENCH_BROWSER``, else the first Chromium on PATH."""
    named = os.environ.get("TAMERBENCH_BROWSER")
    if named:
        return named if shutil.which(named) or os.path.isfile(named) else None
    return next((p for name in CANDIDATES if (p := shutil.which(name))), None)


@contextmanager
def browser_page() -> Iterator[Any]:
    """A fresh Playwright page in headless Chromium, with console errors collected.

    The page carries ``page.console_errors`` (a list of console messages of type error
    and uncaught page errors). Skips the calling test when no browser can be found.
    """
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("Playwright is not installed (pip install -e '.[test]')")
    exe = chromium_path()
    if exe is None:
        pytest.skip("no Chromium found (apt-get install chromium, or set $TAMERBENCH_BROWSER)")
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=exe, headless=True, args=FLAGS)
        try:
            page = browser.new_page()
            errors: list[str] = []
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.console_errors = errors
            yield page
        finally:
            browser.close()
