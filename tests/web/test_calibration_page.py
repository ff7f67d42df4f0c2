"""A calibration study's page in a real headless Chromium against the real stack (worker, API, YADE).

The page is opened as soon as the study is submitted and followed to the end: its calibration
section (state, best trial, importance), its three plots and its table of trials come from what
the API says. A sweep's page has no calibration section.

Kept small: 300 particles sheared to 3 %, 4 trials two at a time. Screenshots go to var/screenshots/.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from tests.stack import TOKEN

selenium = pytest.importorskip("selenium")
from selenium.webdriver.common.by import By  # noqa: E402

from devkit import synthetic  # noqa: E402
from devkit.browser import available, chromium, js_errors, open_page, plot_traces, wait  # noqa: E402

from .test_dashboard import SHOTS, plots_fit, shot  # noqa: E402

pytestmark = pytest.mark.skipif(not available(), reason="Debian's chromium and chromedriver are needed")

SMALL = {"n_particles": 300, "axial_strain_max": 0.03}
STRAIN = np.linspace(0.0, 0.03, 13)
# a plausible drained test at 99 kPa, SI units: q rising to about 300 kPa by 3 %, contraction then dilation
TARGET = {"axial_strain": STRAIN.tolist(), "deviatoric_stress": (310e3 * (1 - np.exp(-STRAIN / 0.008))).tolist(),
          "volumetric_strain": (0.25 * STRAIN - 6 * STRAIN ** 2).tolist()}


def calibration_spec(name: str, free: dict, trials: int, seed: int) -> dict:
    return {"name": name, "kind": "triaxial", "base": {**SMALL, "seed": seed},
            "calibrate": {"free": free, "target": [{"confining_pressure_kpa": 99, "label": "lab", "curves": TARGET}],
                          "match": {"deviatoric_stress": 1.0, "volumetric_strain": 0.5}, "trials": trials,
                          "parallel": 2}}


@pytest.fixture(scope="module")
def browser():
    SHOTS.mkdir(parents=True, exist_ok=True)
    with chromium() as driver:
        yield driver


def submit(stack, spec: dict) -> int:
    with stack.client(TOKEN) as c:
        r = c.post("/api/studies", json=spec)
        assert r.status_code == 201, r.text
        return r.json()["id"]


def follow_to_the_end(browser, stack, study_id: int) -> dict:
    """Opens the study page at once and waits until the page has followed the study to its end."""
    open_page(browser, f"{stack.url}/studies/{study_id}")
    assert browser.find_element(By.ID, "calibration").is_displayed()
    wait(browser, lambda d: d.execute_script("return document.body.dataset.settled === '1'"), 600,
         lambda: f"the page never settled: {browser.find_element(By.ID, 'cal-counts').text} {js_errors(browser)}")
    with stack.client() as c:
        study = c.get(f"/api/studies/{study_id}").json()
    assert study["state"] == "done", study["calibration"]
    return study


def section_shot(driver, name: str) -> None:
    """A screenshot of the calibration section alone, in a window tall enough to hold it."""
    size = driver.get_window_size()
    driver.set_window_size(1440, 2400)
    time.sleep(0.6)  # the plots follow their boxes a moment after the resize
    driver.find_element(By.ID, "calibration").screenshot(str(SHOTS / f"{name}.png"))
    driver.set_window_size(size["width"], size["height"])


def trial_rows(browser) -> dict[int, object]:
    rows = browser.find_elements(By.CSS_SELECTOR, "#cal-trials tbody tr")
    return {int(r.get_attribute("data-trial")): r for r in rows}


def test_a_calibration_page_follows_it_to_the_end(browser, stack):
    study_id = submit(stack, calibration_spec("web-calibration", {"friction_angle_deg": [20, 50],
                                                                   "beta_r": [0.0, 1.0]}, 4, 8101))
    study = follow_to_the_end(browser, stack, study_id)
    cal, best = study["calibration"], study["calibration"]["best"]
    assert browser.find_element(By.ID, "cal-state").text == "done"
    assert "4 of 4 trials proposed (4 done)" in browser.find_element(By.ID, "cal-counts").text
    text = browser.find_element(By.ID, "cal-best-text").text
    assert f"trial {best['number']}" in text and f"beta_r = {best['params']['beta_r']:.4g}" in text
    assert float(browser.find_element(By.ID, "cal-best-misfit").text) == pytest.approx(best["misfit"], rel=1e-3)
    if cal["importance"]:
        assert all(k in browser.find_element(By.ID, "cal-importance").text for k in cal["importance"])
    # the misfit of each trial, and the running best as a line ending at the best misfit
    misfit = browser.execute_script("return document.getElementById('cal-misfit').data"
                                    ".map(t => ({name: t.name, x: t.x, y: t.y}))")
    assert [t["name"] for t in misfit] == ["trial", "best so far"]
    assert misfit[0]["x"] == [0, 1, 2, 3]
    assert misfit[0]["y"] == pytest.approx([t["misfit"] for t in cal["history"]])
    assert misfit[1]["y"][-1] == pytest.approx(best["misfit"])
    assert misfit[1]["y"] == sorted(misfit[1]["y"], reverse=True)
    # the trials in the (friction angle, beta_r) plane, coloured by misfit, the best starred
    plane = browser.execute_script("return document.getElementById('cal-params').data"
                                   ".map(t => ({name: t.name, x: t.x, y: t.y, c: t.marker.color}))")
    assert plane[0]["x"] == [t["params"]["friction_angle_deg"] for t in cal["history"]]
    assert plane[0]["y"] == [t["params"]["beta_r"] for t in cal["history"]]
    assert plane[0]["c"] == pytest.approx([t["misfit"] for t in cal["history"]])
    assert plane[-1]["name"].startswith("best") and plane[-1]["x"] == [best["params"]["friction_angle_deg"]]
    # the best trial's curves (its case) over the target's, stress in kPa
    curves = browser.execute_script("return document.getElementById('cal-best').data"
                                    ".map(t => ({meta: t.meta, n: t.x.length, ymax: Math.max(...t.y)}))")
    sims = [t for t in curves if "case" in t["meta"]]
    targets = [t for t in curves if "target" in t["meta"]]
    assert sorted(t["meta"]["curve"] for t in sims) == ["deviatoric_stress", "volumetric_strain"]
    assert {t["meta"]["case"] for t in sims} == set(best["cases"]) and all(t["n"] > 20 for t in sims)
    assert [t["n"] for t in targets] == [len(STRAIN), len(STRAIN)]
    q_target = next(t for t in targets if t["meta"]["curve"] == "deviatoric_stress")
    assert q_target["ymax"] == pytest.approx(max(TARGET["deviatoric_stress"]) / 1e3)
    # the table: one row per trial, the best marked, each with a link to its case
    rows = trial_rows(browser)
    assert sorted(rows) == [0, 1, 2, 3]
    assert [n for n, r in rows.items() if "best" in (r.get_attribute("class") or "")] == [best["number"]]
    for t in cal["history"]:
        cells = [c.text for c in rows[t["number"]].find_elements(By.TAG_NAME, "td")]
        assert cells[3] == "done" and float(cells[4]) == pytest.approx(t["misfit"], rel=1e-3)
        links = [a.get_attribute("href") for a in rows[t["number"]].find_elements(By.TAG_NAME, "a")]
        assert links == [f"{stack.url}/cases/{i}" for i in t["cases"]]
    plots_fit(browser, "the calibration page")
    shot(browser, "study-calibration")
    section_shot(browser, "study-calibration-section")
    assert not js_errors(browser)


def test_one_free_parameter_and_two_targets(browser, stack):
    """One free parameter: misfit against it. Two targets: each trial runs a case at each pressure,
    and the best trial's two cases are drawn over their own target."""
    spec = calibration_spec("web-calibration-one", {"beta_r": [0.0, 1.0]}, 2, 8102)
    higher = {"confining_pressure_kpa": 200, "label": "lab 200",
              "curves": {**TARGET, "deviatoric_stress": [2 * q for q in TARGET["deviatoric_stress"]]}}
    spec["calibrate"]["target"].append(higher)
    study = follow_to_the_end(browser, stack, submit(stack, spec))
    cal, best = study["calibration"], study["calibration"]["best"]
    plane = browser.execute_script("return document.getElementById('cal-params').data.map(t => ({x: t.x, y: t.y}))")
    assert plane[0]["x"] == [t["params"]["beta_r"] for t in cal["history"]]
    assert plane[0]["y"] == pytest.approx([t["misfit"] for t in cal["history"]])
    title = browser.execute_script("return document.getElementById('cal-params').layout.title.text")
    assert title == "Misfit against beta_r"
    curves = browser.execute_script("return document.getElementById('cal-best').data"
                                    ".map(t => ({meta: t.meta, ymax: Math.max(...t.y)}))")
    q = {(t["meta"].get("target"), t["meta"].get("case")): t["ymax"] for t in curves
         if t["meta"]["curve"] == "deviatoric_stress"}
    peak_kpa = max(TARGET["deviatoric_stress"]) / 1e3
    assert q[(0, None)] == pytest.approx(peak_kpa) and q[(1, None)] == pytest.approx(2 * peak_kpa)
    assert {case for _, case in q if case} == set(best["cases"]) and len(best["cases"]) == 2
    rows = trial_rows(browser)
    assert sorted(rows) == [0, 1]
    assert "99 kPa" in rows[0].text and "200 kPa" in rows[0].text and len(rows[0].find_elements(By.TAG_NAME, "a")) == 2
    section_shot(browser, "study-calibration-two-targets")
    assert not js_errors(browser)


def test_a_sweep_page_has_no_calibration_section(browser, stack):
    study_id, _ = synthetic.seed_into(stack.env, "web-not-calibration", {"beta_r": [0.0, 0.2]}, {"seed": 4545})
    open_page(browser, f"{stack.url}/studies/{study_id}")
    assert not browser.find_element(By.ID, "calibration").is_displayed()
    assert not browser.find_elements(By.CSS_SELECTOR, "#calibration .plot")
    assert not browser.find_elements(By.CSS_SELECTOR, "#cal-trials tbody tr")
    assert len(plot_traces(browser, "plot-deviatoric_stress")) == 2  # the sweep's own plots as before
    assert not js_errors(browser)
