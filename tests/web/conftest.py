"""A headless system Chromium driven by Playwright (../shared/testing/BROWSER.md)."""

from __future__ import annotations

import shutil
import time

import pytest

CHROMIUM = shutil.which("chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-dev-shm-usage",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
WAIT_S = 60.0


@pytest.fixture(scope="session")
def browser():
    """One headless Chromium for the whole session; skipped only where it is absent."""
    if CHROMIUM is None:
        pytest.skip("chromium is not installed (.ci/run installs it): no browser to test in")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        b = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield b
        b.close()


def wait_until(predicate, timeout_s: float = WAIT_S, what: str = "condition"):
    """Poll predicate() until it is truthy; fail with what after timeout_s."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def non_blank_fraction(png: bytes) -> float:
    """Fraction of pixels that differ clearly from the most common (background) colour."""
    import io

    import numpy as np
    from PIL import Image

    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).reshape(-1, 3).astype(int)
    values, counts = np.unique(rgb, axis=0, return_counts=True)
    background = values[np.argmax(counts)]
    return float((np.abs(rgb - background).sum(axis=1) > 30).mean())


def changed_fraction(a: bytes, b: bytes) -> float:
    import io

    import numpy as np
    from PIL import Image

    x = np.asarray(Image.open(io.BytesIO(a)).convert("RGB")).astype(int)
    y = np.asarray(Image.open(io.BytesIO(b)).convert("RGB")).astype(int)
    return float((np.abs(x - y).sum(axis=2) > 30).mean())
