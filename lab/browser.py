"""A real headless Chromium for the view's tests and benchmark: Debian's ``chromium``
driven by Playwright for Python (Playwright's own browser download does not work on the
machines this project runs on, so it is pointed at the system's)."""

from __future__ import annotations

import shutil

__all__ = ["CHROMIUM_ARGS", "chromium_path", "launch_chromium"]

#: Headless, as root in a sandboxed CI, and with nothing of Chromium's own that calls out
#: (background networking, component updates, sync): every request a page makes is one
#: the page asked for.
CHROMIUM_ARGS = ("--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--disable-default-apps", "--disable-extensions", "--metrics-recording-only",
                 "--disable-features=Translate,OptimizationHints,MediaRouter")


def chromium_path() -> str | None:
    """Where the system's Chromium is (None when it is not installed)."""
    return shutil.which("chromium") or shutil.which("chromium-browser")


def launch_chromium(playwright, *, headless: bool = True):
    """``playwright.chromium.launch`` on the system's Chromium.

    Raises
    ------
    FileNotFoundError
        No ``chromium`` on the PATH (Debian: ``apt-get install chromium``).
    """
    path = chromium_path()
    if path is None:
        raise FileNotFoundError("no chromium on the PATH: install Debian's chromium (apt-get install chromium)")
    return playwright.chromium.launch(executable_path=path, headless=headless, args=list(CHROMIUM_ARGS))
