"""Debian's headless Chromium driven by Selenium: what the dashboard tests and the pages bench share."""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.support.ui import WebDriverWait

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")


def available() -> bool:
    return CHROMIUM.exists() and CHROMEDRIVER.exists()


@contextmanager
def chromium() -> Iterator[webdriver.Chrome]:
    """A headless Chromium with a throwaway profile and the browser console kept for js_errors."""
    profile = tempfile.mkdtemp(prefix="grainlab-chromium-")
    opts = webdriver.ChromeOptions()
    opts.binary_location = str(CHROMIUM)
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-dev-shm-usage",
                f"--user-data-dir={profile}", "--window-size=1440,900"):
        opts.add_argument(arg)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=opts)
    driver.set_page_load_timeout(30)
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


def wait(driver, condition, timeout=20, message=""):
    try:
        return WebDriverWait(driver, timeout, poll_frequency=0.2).until(lambda d: condition(d))
    except Exception as exc:
        raise AssertionError(message() if callable(message) else message) from exc


def js_errors(driver) -> list[str]:
    return [e["message"] for e in driver.get_log("browser")
            if e["level"] == "SEVERE" and "favicon" not in e["message"]
            and "Failed to load resource" not in e["message"]]  # expected 4xx answers (a 422 preview)


def open_page(driver, url: str, timeout: float = 20):
    """Navigate and wait until the page says it has drawn everything (body data-ready="1")."""
    driver.get(url)
    wait(driver, lambda d: d.execute_script("return document.body.dataset.ready === '1'"), timeout,
         f"{url} never finished drawing; console: {js_errors(driver)}")


def ready_ms(driver) -> float:
    """Milliseconds from the navigation's start to the page's data-ready, as the page measured them."""
    return float(driver.execute_script("return +document.body.dataset.readyMs"))


def plot_traces(driver, div_id: str) -> list[dict] | None:
    return driver.execute_script(
        "const d = document.getElementById(arguments[0]);"
        "return d && d.data ? d.data.map(t => ({name: t.name, n: (t.x || []).length, color: t.line && t.line.color,"
        " overlay: !!(t.meta && t.meta.overlay)})) : null;", div_id)


def plot_fit(driver, div_id: str) -> dict | None:
    """How a drawn plot sits in its box: Plotly's layout width against the box's inner width, the x
    range visible inside the box against the traces' data range, and the x-axis title's extent."""
    return driver.execute_script("""
        const gd = document.getElementById(arguments[0]);
        const area = gd && gd.querySelector('.nsewdrag'), title = gd && gd.querySelector('.g-xtitle');
        if (!gd || !gd._fullLayout || !area || !title) return null;
        const box = gd.getBoundingClientRect(), plot = area.getBoundingClientRect(), t = title.getBoundingClientRect();
        const inner = [box.left + gd.clientLeft, box.left + gd.clientLeft + gd.clientWidth];
        const [r0, r1] = gd._fullLayout.xaxis.range, at = (px) => r0 + (px - plot.left) / plot.width * (r1 - r0);
        const xs = gd.data.flatMap((tr) => tr.x || []).filter((v) => v !== null && Number.isFinite(v));
        return {layout_width: gd._fullLayout.width, box_width: gd.clientWidth, top: box.top,
                visible: [at(Math.max(plot.left, inner[0])), at(Math.min(plot.right, inner[1]))],
                data: [Math.min(...xs), Math.max(...xs)], title: [t.left, t.right], inner};
    """, div_id)


def plot_misfits(driver, div_ids: list[str]) -> dict[str, dict]:
    """The plots among div_ids that do not fit their box (wider or narrower than it, an x range
    cut short of the data, an x-axis title cut off), with their plot_fit."""
    bad = {}
    for div_id in div_ids:
        f = plot_fit(driver, div_id)
        span = f and (f["data"][1] - f["data"][0]) or 1.0
        if (f is None or abs(f["layout_width"] - f["box_width"]) > 1
                or f["visible"][0] > f["data"][0] + 1e-3 * span or f["visible"][1] < f["data"][1] - 1e-3 * span
                or f["title"][0] < f["inner"][0] - 1 or f["title"][1] > f["inner"][1] + 1):
            bad[div_id] = f
    return bad
