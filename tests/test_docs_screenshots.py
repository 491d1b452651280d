"""Headless-Chromium screenshots of the built site: the home page and one gallery page render, not blank or broken.

Runs on a built site (``sphinx-build -W --keep-going -b html docs docs/_build/html``, which ``.ci/run`` runs
before this test); skipped, with the reason, when there is no build or no Chromium (Debian: ``apt-get install
chromium``). Set ``MRCTRL_DOCS_HTML`` to check a build elsewhere.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
HTML = Path(os.environ.get("MRCTRL_DOCS_HTML", ROOT / "docs" / "_build" / "html"))
PAGES = {"home": "index.html", "gallery": "auto_examples/plot_04_qp_vs_pinv.html"}
WINDOW = (1280, 900)


def _chromium() -> str | None:
    return next((shutil.which(name) for name in ("chromium", "chromium-browser", "google-chrome", "chrome")
                 if shutil.which(name)), None)


def _screenshot(browser: str, page: Path, out: Path) -> np.ndarray:
    from matplotlib.image import imread

    cmd = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--no-first-run",
           f"--screenshot={out}", f"--window-size={WINDOW[0]},{WINDOW[1]}", "--virtual-time-budget=5000",
           page.as_uri()]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert out.is_file(), f"no screenshot of {page} (exit {proc.returncode}): {proc.stderr[-1500:]}"
    return imread(out)[..., :3]


@pytest.mark.skipif(_chromium() is None, reason="Chromium is not installed (Debian: apt-get install chromium)")
@pytest.mark.skipif(not (HTML / "index.html").is_file(),
                    reason=f"the site is not built ({HTML}): sphinx-build -W -b html docs docs/_build/html")
@pytest.mark.parametrize("name", PAGES)
def test_page_renders(tmp_path, name):
    page = HTML / PAGES[name]
    assert page.is_file(), f"{page} is missing from the build"
    image = _screenshot(_chromium(), page, tmp_path / f"{name}.png")
    height, width = image.shape[:2]
    assert (width, height) == WINDOW, (width, height)
    gray = image.mean(axis=2)
    # not blank: a page of text, navigation and figures has many shades, dark text on a light background
    assert gray.std() > 0.05, f"{name}: the screenshot is nearly uniform (std {gray.std():.3f})"
    assert 0.5 < gray.mean() < 0.99, f"{name}: mean brightness {gray.mean():.2f} (light theme expected)"
    dark = gray < 0.35
    assert 0.005 < dark.mean() < 0.4, f"{name}: {100 * dark.mean():.1f} % dark pixels (text expected)"
    # the layout has its columns: content in the left, middle and right of the window, not one stripe
    columns = dark.mean(axis=0)
    thirds = [columns[k * width // 3:(k + 1) * width // 3].max() for k in range(3)]
    assert min(thirds) > 0.0, f"{name}: an empty third of the window, {thirds}"
    if name == "gallery":
        # the gallery figure (coloured lines on white) shows: saturated colours cover part of the window
        rgb = image
        saturation = rgb.max(axis=2) - rgb.min(axis=2)
        assert (saturation > 0.3).mean() > 0.002, "no figure colours in the gallery page screenshot"
