"""The demo's report in a real browser: headless Chromium loads the page from disk with
no network, and every plot decodes and displays.

Chromium is a declared system dependency of this test (``.ci/run`` installs Debian's
``chromium``); the test skips only when no Chromium binary is found.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from sim_autopilot.testing.processes import short_demo

BROWSERS = ("chromium", "chromium-browser", "google-chrome")
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--hide-scrollbars", "--virtual-time-budget=10000")


def chromium() -> str:
    for name in BROWSERS:
        found = shutil.which(name)
        if found:
            return found
    pytest.skip("chromium is not installed (apt-get install chromium; .ci/run installs it)")


@pytest.fixture(scope="module")
def page(tmp_path_factory: pytest.TempPathFactory) -> Path:
    result = short_demo(tmp_path_factory.mktemp("demo"), seed=1)
    assert result.exit_code == 0 and result.report_path is not None
    return result.report_path


def browse(page: Path, profile: Path, *args: str) -> subprocess.CompletedProcess[str]:
    cmd = [chromium(), *FLAGS, f"--user-data-dir={profile}", *args, page.resolve().as_uri()]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=90)


@pytest.mark.timeout(120)
def test_every_plot_loads_in_a_headless_browser(page: Path, tmp_path: Path) -> None:
    res = browse(page, tmp_path / "profile", "--dump-dom")
    assert res.returncode == 0, res.stderr[-2000:]
    dom = res.stdout
    imgs = re.findall(r"<img\b[^>]*>", dom)
    assert len(imgs) >= 6, dom[:2000]
    assert all('data-loaded="yes"' in tag for tag in imgs), [t[:80] for t in imgs]
    body = re.search(r'<body[^>]*data-images="(\d+)"[^>]*data-images-loaded="(\d+)"', dom)
    assert body is not None and body[1] == body[2] == str(len(imgs))


@pytest.mark.timeout(120)
def test_the_page_renders_as_a_picture(page: Path, tmp_path: Path) -> None:
    import numpy as np
    from PIL import Image

    shot = tmp_path / "report.png"
    res = browse(page, tmp_path / "profile", f"--screenshot={shot}", "--window-size=1100,5000")
    assert res.returncode == 0 and shot.exists(), res.stderr[-2000:]
    with Image.open(shot) as im:
        assert im.size == (1100, 5000)
        rgb = np.asarray(im.convert("RGB")).astype(int)
    inked = (rgb.min(axis=2) < 250).mean()
    coloured = (rgb.max(axis=2) - rgb.min(axis=2) > 60).mean()
    assert inked > 0.03 and coloured > 0.003, (inked, coloured)  # plots, not a blank page
