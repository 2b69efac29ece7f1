"""Headless Chromium for the tests of HTML pages (the run report, the batch report)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

CHROMIUM = Path("/usr/bin/chromium")


def chromium() -> str:
    """The browser; its absence fails the test (the report's target is tested in CI)."""
    found = shutil.which("chromium") or (str(CHROMIUM) if CHROMIUM.is_file() else None)
    if found is None:
        pytest.fail("Chromium is not installed (/usr/bin/chromium): run scripts/setup.sh, "
                    "which installs the Debian package chromium for the report's tests")
    return found


def browse(url: str, profile: Path, *args: str, window: tuple[int, int] = (1280, 900)
           ) -> subprocess.CompletedProcess[str]:
    """Headless Chromium on ``url`` (no network: every host name fails to resolve)."""
    command = [
        chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
        "--no-first-run", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", f"--user-data-dir={profile}", "--enable-logging=stderr", "--v=0",
        "--virtual-time-budget=5000", "--hide-scrollbars", "--force-device-scale-factor=1",
        "--host-resolver-rules=MAP * ~NOTFOUND", f"--window-size={window[0]},{window[1]}",
        *args, url]
    done = subprocess.run(command, capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr[-2000:]
    return done


def console_lines(stderr: str) -> list[str]:
    """The page's console messages Chromium logged (errors and everything else)."""
    return [line for line in stderr.splitlines() if ":CONSOLE" in line]
