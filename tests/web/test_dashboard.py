"""The dashboard in a real headless Chromium (Debian's), against the real stack (worker, API, YADE).

Flows: a validation error beside its field; a small study submitted through the form, its
progress bar moving to done, one comparison trace per case, an experimental overlay, the case
page; a study cancelled from its page; every page drawing a study of 100 cases.

Screenshots of each page go to var/screenshots/ (the README's copies are in docs/screenshots/).
"""

from __future__ import annotations

import itertools
import json
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

from tests.stack import ROOT, TOKEN, wait_for

selenium = pytest.importorskip("selenium")
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.support.ui import Select  # noqa: E402

from devkit import synthetic  # noqa: E402
from simulations import TRIAXIAL  # noqa: E402
from devkit.browser import (available, chromium, js_errors, open_page, plot_misfits, plot_traces,  # noqa: E402
                           ready_ms, wait)

SHOTS = ROOT / "var" / "screenshots"

pytestmark = pytest.mark.skipif(not available(), reason="Debian's chromium and chromedriver are needed")

# Small enough for two shared cores: 300 particles sheared to 3 % axial strain.
SMALL = {"n_particles": 300, "axial_strain_max": 0.03}


@pytest.fixture(scope="module")
def browser():
    SHOTS.mkdir(parents=True, exist_ok=True)
    with chromium() as driver:
        yield driver


def shot(driver, name: str, full: bool = True) -> Path:
    """A screenshot of the whole page (the window grows to the page's height)."""
    path = SHOTS / f"{name}.png"
    driver.execute_script("window.scrollTo(0, 0)")
    size = driver.get_window_size()
    if full:
        height = driver.execute_script("return Math.max(document.body.scrollHeight, 900)")
        driver.set_window_size(1440, min(int(height) + 40, 4000))
        time.sleep(0.4)  # the plots follow their boxes a moment after the resize
    driver.save_screenshot(str(path))
    driver.set_window_size(size["width"], size["height"])
    return path


def give_token_if_asked(driver, timeout: float = 3):
    """Writes open a token dialog the first time; type the token into it like a user would."""
    try:
        wait(driver, lambda d: d.find_element(By.ID, "token-dialog").get_attribute("open") is not None, timeout)
    except Exception:
        return False
    box = driver.find_element(By.ID, "token-input")
    assert driver.switch_to.active_element == box, "the dialog gives its input the focus"
    box.send_keys(TOKEN)
    click(driver, driver.find_element(By.ID, "token-ok"))
    return True


def click(driver, element) -> None:
    """Click like a user who first scrolled the element to the middle of the window."""
    driver.execute_script("arguments[0].scrollIntoView({block: 'center'})", element)
    element.click()


def set_field(driver, element_id: str, value) -> None:
    el = driver.find_element(By.ID, element_id)
    driver.execute_script("arguments[0].scrollIntoView({block: 'center'})", el)
    el.clear()
    el.send_keys(str(value))


_SEEDS = itertools.count(7701)  # seeds no other test uses: the form's study must run, not be a cache hit


def submit_via_form(driver, stack, name: str, sweep_values: str) -> int:
    open_page(driver, f"{stack.url}/new")
    set_field(driver, "name", name)
    base = {**SMALL, "seed": next(_SEEDS)}
    for key, value in base.items():
        set_field(driver, f"p-{key}", value)
    click(driver, driver.find_element(By.ID, "add-sweep"))
    row = driver.find_elements(By.CSS_SELECTOR, "#sweep-rows .sw-row")[-1]
    Select(row.find_element(By.CSS_SELECTOR, ".sw-name")).select_by_value("beta_r")
    values = row.find_element(By.CSS_SELECTOR, ".sw-values")
    values.send_keys(sweep_values)
    n = len([v for v in sweep_values.split(",") if v.strip()])
    wait(driver, lambda d: d.find_element(By.ID, "preview").get_attribute("data-n-cases") == str(n), 10,
         "the preview never counted the cases")
    assert "beta_r" in driver.find_element(By.ID, "preview").text
    spec = json.loads(driver.find_element(By.ID, "spec-json").get_attribute("textContent"))
    assert spec["base"] == base and spec["sweep"] == {"grid": {"beta_r": [float(v) for v in sweep_values.split(",")]}}
    shot(driver, "new-study")
    click(driver, driver.find_element(By.ID, "submit"))
    give_token_if_asked(driver)
    wait(driver, lambda d: "/studies/" in d.current_url, 20, "the submit did not lead to the study page")
    return int(driver.current_url.rstrip("/").rsplit("/", 1)[1])


def test_validation_error_shown_beside_its_field(browser, stack):
    open_page(browser, f"{stack.url}/new")
    # the form comes from the parameter model: names, units, paper defaults
    label = browser.find_element(By.CSS_SELECTOR, "label[for='p-confining_pressure_kpa']").text
    assert "confining_pressure_kpa" in label and "kPa" in label
    assert browser.find_element(By.ID, "p-beta_r").get_attribute("value") == "0.2"
    assert browser.find_element(By.ID, "p-n_particles").get_attribute("min") == "100"
    set_field(browser, "p-n_particles", 5)
    err = browser.find_element(By.ID, "err-base-n_particles")
    wait(browser, lambda d: "100" in err.text, 10, "the preview's 422 is not shown beside n_particles")
    assert browser.find_element(By.ID, "p-n_particles").get_attribute("aria-invalid") == "true"
    # the submit's 422 (after the token dialog) lands beside the same field and focuses it
    click(browser, browser.find_element(By.ID, "submit"))
    assert give_token_if_asked(browser), "a write asks for the token once"
    wait(browser, lambda d: "refused" in d.find_element(By.ID, "preview").text, 10,
         lambda: f"{browser.find_element(By.ID, 'preview').text} | {browser.find_element(By.ID, 'form-error').text} | {js_errors(browser)}")
    assert "n_particles" in err.text or "100" in err.text
    assert browser.switch_to.active_element.get_attribute("id") == "p-n_particles"
    # a bad sweep value is shown beside its sweep row, naming which value
    set_field(browser, "p-n_particles", 300)
    click(browser, browser.find_element(By.ID, "add-sweep"))
    row = browser.find_elements(By.CSS_SELECTOR, "#sweep-rows .sw-row")[-1]
    Select(row.find_element(By.CSS_SELECTOR, ".sw-name")).select_by_value("beta_r")
    row.find_element(By.CSS_SELECTOR, ".sw-values").send_keys("0, 20")
    row_err = row.find_element(By.CSS_SELECTOR, ".err")
    wait(browser, lambda d: "value 2" in row_err.text, 10, "the sweep error is not beside its row")
    assert browser.find_element(By.ID, "err-base-n_particles").text == ""
    shot(browser, "new-study-errors")
    assert not js_errors(browser)


def test_ready_studies_load_into_the_form(browser, stack):
    open_page(browser, f"{stack.url}/new")
    options = [o.get_attribute("value") for o in browser.find_elements(By.CSS_SELECTOR, "#ready option")]
    assert "demo-triaxial.yaml" in options
    Select(browser.find_element(By.ID, "ready")).select_by_value("demo-triaxial.yaml")
    click(browser, browser.find_element(By.ID, "load-ready"))
    wait(browser, lambda d: d.find_element(By.ID, "name").get_attribute("value") == "demo-triaxial", 10)
    assert browser.find_element(By.ID, "p-n_particles").get_attribute("value") == "1000"
    wait(browser, lambda d: d.find_element(By.ID, "preview").get_attribute("data-n-cases") == "2", 10)
    # the study's own switches go into the spec the form submits: replicates, priority, rerun
    assert not browser.find_element(By.ID, "rerun").is_selected()
    set_field(browser, "replicates", 2)
    set_field(browser, "priority", 3)
    click(browser, browser.find_element(By.ID, "rerun"))
    wait(browser, lambda d: d.find_element(By.ID, "preview").get_attribute("data-n-cases") == "4", 10,
         "two replicates of two points are not previewed as 4 cases")
    spec = json.loads(browser.find_element(By.ID, "spec-json").get_attribute("textContent"))
    assert (spec["replicates"], spec["priority"], spec["rerun"]) == (2, 3, True)
    click(browser, browser.find_element(By.ID, "rerun"))
    wait(browser, lambda d: "rerun" not in json.loads(d.find_element(By.ID, "spec-json").get_attribute("textContent")),
         10, "unticked, rerun stays in the spec")
    # a name outside the whitelist of files in studies/ is refused, never read
    r = httpx.get(f"{stack.url}/api/study-files/..%2Fpyproject.toml")
    assert r.status_code == 404


def test_submit_watch_compare_and_open_a_case(browser, stack, tmp_path):
    study_id = submit_via_form(browser, stack, "web-small", "0, 0.2")
    wait(browser, lambda d: d.execute_script("return document.body.dataset.ready === '1'"), 20)
    # the progress bar follows the study over server-sent events, without reloading the page
    browser.execute_script("window.__sameDocument = true")
    seen, deadline = [], time.monotonic() + 900
    while time.monotonic() < deadline:
        value = float(browser.find_element(By.ID, "study-progress").get_attribute("value"))
        state = browser.find_element(By.ID, "study-state").text
        if not seen or seen[-1] != value:
            seen.append(value)
        if state in ("done", "failed", "cancelled"):
            break
        time.sleep(0.5)
    assert state == "done", f"study {study_id} ended {state}: {stack.client().get(f'/api/studies/{study_id}/cases').text[:2000]}"
    assert browser.execute_script("return window.__sameDocument === true"), "the page reloaded"
    wait(browser, lambda d: d.execute_script("return document.body.dataset.settled === '1'"), 20,
         "the page never settled after the study ended")
    assert float(browser.find_element(By.ID, "study-progress").get_attribute("value")) == 1.0
    assert seen[0] < 1.0 and len(seen) >= 2, f"the bar never moved: {seen}"
    assert seen == sorted(seen), f"the bar went backwards: {seen}"
    # one trace per case in both comparison plots, the same colour for the same beta_r
    wait(browser, lambda d: (plot_traces(d, "plot-deviatoric_stress") or []).__len__() == 2, 30)
    q = plot_traces(browser, "plot-deviatoric_stress")
    ev = plot_traces(browser, "plot-volumetric_strain")
    assert len(ev) == 2 and all(t["n"] > 5 for t in q + ev)
    assert [t["color"] for t in q] == [t["color"] for t in ev] and q[0]["color"] != q[1]["color"]
    ytitle = browser.execute_script("return document.getElementById('plot-deviatoric_stress').layout.yaxis.title.text")
    assert "kPa" in ytitle
    # the summary table: swept parameter as a column, sortable; the summary plot
    heads = [h.text for h in browser.find_elements(By.CSS_SELECTOR, "#cases thead th")]
    assert any(h.startswith("beta_r") for h in heads) and any(h.startswith("peak deviatoric stress [kPa]") for h in heads)
    rows = browser.find_elements(By.CSS_SELECTOR, "#cases tbody tr")
    assert len(rows) == 2
    click(browser, browser.find_element(By.CSS_SELECTOR, "#cases button.sort[data-key='beta_r']"))
    click(browser, browser.find_element(By.CSS_SELECTOR, "#cases button.sort[data-key='beta_r']"))
    first = browser.find_element(By.CSS_SELECTOR, "#cases tbody tr td:nth-child(2)").text
    assert first == "0.2", "sorting by beta_r descending puts 0.2 first"
    assert browser.find_element(By.CSS_SELECTOR, "#cases thead th[aria-sort='descending']")
    summary = plot_traces(browser, "summary-plot")
    assert summary and summary[0]["n"] == 2
    # shared parameters shown once
    fixed = browser.find_element(By.ID, "fixed").text
    assert "n_particles" in fixed and "beta_r" not in fixed
    links = [a.get_attribute("href") for a in browser.find_elements(By.CSS_SELECTOR, "#cases a[href$='result.nc']")]
    assert len(links) == 2
    assert httpx.get(links[0]).status_code == 200
    assert httpx.get(f"{stack.url}/api/studies/{study_id}/dataset.nc").status_code == 200
    shot(browser, "study")
    # an experimental overlay (kPa, with a header) over both plots
    csv = tmp_path / "ticino.csv"
    csv.write_text("axial_strain,deviatoric_stress_kpa,volumetric_strain\n"
                   + "\n".join(f"{e:.4f},{200 * (1 - np.exp(-e / 0.005)):.2f},{-0.2 * e + 4 * e * e:.5f}"
                               for e in np.linspace(0, 0.03, 16)))
    browser.find_element(By.ID, "overlay-file").send_keys(str(csv))
    wait(browser, lambda d: len(plot_traces(d, "plot-deviatoric_stress")) == 3, 10,
         browser.find_element(By.ID, "overlay-status").text)
    over = [t for t in plot_traces(browser, "plot-deviatoric_stress") if t["overlay"]]
    assert over and over[0]["n"] == 16
    assert len(plot_traces(browser, "plot-volumetric_strain")) == 3
    peak_kpa = browser.execute_script(
        "const t = document.getElementById('plot-deviatoric_stress').data.find(t => t.meta && t.meta.overlay);"
        "return Math.max(...t.y);")
    assert 150 < peak_kpa < 201, "kPa in the file shows as kPa on the axis"
    shot(browser, "study-overlay")
    assert not js_errors(browser)
    # the case page: every variable, parameters, provenance, attempts, log, specimen
    click(browser, browser.find_element(By.CSS_SELECTOR, "#cases tbody tr td a[href^='/cases/']"))
    wait(browser, lambda d: "/cases/" in d.current_url, 10)
    wait(browser, lambda d: d.execute_script("return document.body.dataset.ready === '1'"), 20)
    wait(browser, lambda d: len(d.find_elements(By.CSS_SELECTOR, "#case-plots .plot")) >= 7, 20)
    names = [p.get_attribute("id") for p in browser.find_elements(By.CSS_SELECTOR, "#case-plots .plot")]
    for var in ("deviatoric_stress", "volumetric_strain", "mean_stress", "porosity", "coordination_number"):
        assert f"plot-{var}" in names
    assert browser.find_element(By.ID, "case-state").text == "done"
    assert "confining_pressure_kpa" in browser.find_element(By.ID, "case-params").text
    provenance = browser.find_element(By.ID, "case-provenance").text
    assert "case_hash" in provenance and "physics_version" in provenance and "yade_version" in provenance
    attempts = browser.find_elements(By.CSS_SELECTOR, "#case-attempts tbody tr")
    assert attempts and "done" in attempts[-1].text
    assert browser.find_element(By.ID, "case-specimen").text.strip()
    assert browser.find_element(By.ID, "case-log").get_attribute("textContent").strip()
    shot(browser, "case")
    assert not js_errors(browser)
    # the studies list: filters and the finished study with its bar full
    open_page(browser, f"{stack.url}/?name=web-small&state=done")
    row = browser.find_element(By.CSS_SELECTOR, f"#studies tr[data-study-id='{study_id}']")
    assert "done" in row.text and "2 done" in row.text
    assert row.find_element(By.TAG_NAME, "progress").get_attribute("value") == "1"
    open_page(browser, f"{stack.url}/?name=no-such-study-name")
    assert "No study matches" in browser.find_element(By.ID, "studies").text
    open_page(browser, f"{stack.url}/")
    shot(browser, "studies")


def test_a_finished_case_page_gives_real_units(browser, stack):
    """Summary scalars and recorded curves carry the units the kind declares ([-] only for the
    dimensionless ones), and a finished case has no time left."""
    spec = {"name": "web-units", "kind": "triaxial", "base": {**SMALL, "seed": next(_SEEDS)}}
    with stack.client() as c:
        study_id = c.post("/api/studies", json=spec).json()["id"]
        stack.wait_study(study_id, until=("done", "failed"))
        case = c.get(f"/api/studies/{study_id}/cases").json()["items"][0]
    assert case["state"] == "done", case["reason"]
    assert "eta_s" not in case["status"], case["status"]
    open_page(browser, f"{stack.url}/cases/{case['id']}")
    assert "left" not in browser.find_element(By.ID, "case-status").text
    heads = [h.text for h in browser.find_elements(By.CSS_SELECTOR, "#case-summary th")]
    for label in ("peak_deviatoric_stress [kPa]", "final_deviatoric_stress [kPa]", "mean_radius_m [m]",
                  "peak_friction_angle_deg [degree]", "max_contraction [-]"):
        assert label in heads, heads
    declared = {**TRIAXIAL.summary, **TRIAXIAL.extras}
    dimensionless = [h.split(" [")[0] for h in heads if h.endswith(" [-]")]
    assert all(declared[k].units == "1" for k in dimensionless), dimensionless
    wait(browser, lambda d: d.find_elements(By.ID, "plot-time"), 20, "the recorded time is not plotted")
    title = "return document.getElementById(arguments[0]).layout.yaxis.title.text"
    assert browser.execute_script(title, "plot-time") == "time [s]"
    assert browser.execute_script(title, "plot-lateral_strain_x") == "lateral strain x [-]"
    assert not js_errors(browser)


def test_a_study_cancelled_while_running_shows_how_far_it_got(browser, stack):
    """Its percent is the work done (not 100 %), and its case stopped mid-run has no time left
    although the worker's last report, kept, estimated some."""
    spec = {"name": "web-cancel-running", "kind": "triaxial",
            "base": {**SMALL, "axial_strain_max": 0.1, "seed": next(_SEEDS)},
            "sweep": {"grid": {"beta_r": [0.05, 0.1]}}}
    with stack.client() as c:
        study_id = c.post("/api/studies", json=spec).json()["id"]

        def running():
            cases = c.get(f"/api/studies/{study_id}/cases").json()["items"]
            return next((x for x in cases if x["state"] == "running" and x["status"].get("eta_s")), None)

        case = wait_for(running, 300, "a running case with a time estimate")
        c.post(f"/api/studies/{study_id}/cancel")
        study = stack.wait_study(study_id, timeout=60)
        case = c.get(f"/api/cases/{case['id']}").json()
    assert study["state"] == "cancelled" and study["progress"] < 1
    assert case["state"] == "cancelled" and case["status"].get("eta_s")
    open_page(browser, f"{stack.url}/cases/{case['id']}")
    assert "left" not in browser.find_element(By.ID, "case-status").text
    open_page(browser, f"{stack.url}/studies/{study_id}")
    assert browser.find_element(By.ID, "study-percent").text == f"{round(100 * study['progress'])} %"
    open_page(browser, f"{stack.url}/?name=web-cancel-running")
    row = browser.find_element(By.CSS_SELECTOR, f"#studies tr[data-study-id='{study_id}']")
    assert "100 %" not in row.text and float(row.find_element(By.TAG_NAME, "progress").get_attribute("value")) < 1


def test_cancel_a_queued_study(browser, stack):
    # several cases, so that some are still queued when the cancel arrives
    spec = {"name": "web-cancel", "kind": "triaxial", "base": {**SMALL, "n_particles": 400},
            "sweep": {"grid": {"beta_r": [0.05, 0.1, 0.15, 0.25]}}}
    with stack.client() as c:
        r = c.post("/api/studies", json=spec)
        assert r.status_code == 201, r.text
        study_id = r.json()["id"]
    open_page(browser, f"{stack.url}/studies/{study_id}")
    button = browser.find_element(By.ID, "cancel-study")
    assert button.is_displayed()
    button.click()
    give_token_if_asked(browser)
    wait(browser, lambda d: d.find_element(By.ID, "study-state").text == "cancelled", 30,
         "the study page never showed the study cancelled")
    wait(browser, lambda d: d.execute_script("return document.body.dataset.settled === '1'"), 20)
    assert not browser.find_element(By.ID, "cancel-study").is_displayed()
    assert "cancelled" in browser.find_element(By.ID, "study-counts").text
    states = [r.text for r in browser.find_elements(By.CSS_SELECTOR, "#cases tbody .state")]
    assert states.count("cancelled") >= 3
    assert browser.find_element(By.ID, "retry-all").is_displayed()
    assert browser.find_elements(By.CSS_SELECTOR, "#cases button.retry")
    shot(browser, "study-cancelled")
    with stack.client() as c:
        assert c.get(f"/api/studies/{study_id}").json()["state"] == "cancelled"
    assert not js_errors(browser)


def test_pages_draw_a_study_of_100_cases(browser, stack):
    """Every page and the API answers it draws from, for 100 finished cases (synthetic curves
    stored through storage/, no YADE run): one trace per case in each plot, one row per case.
    How fast they draw is a benchmark (bench/bench_pages.py, figures in bench/README.md)."""
    study_id, ids = synthetic.seed_into(stack.env, "web-hundred", synthetic.grid_of(10))
    assert len(ids) == 100
    with httpx.Client(base_url=stack.url, timeout=30) as c:
        for url in synthetic.page_urls(study_id, ids[0]):
            r = c.get(url)
            assert r.status_code == 200, f"{url}: {r.status_code} {r.text[:300]}"
    for url in ("/", f"/cases/{ids[0]}", "/new"):
        open_page(browser, f"{stack.url}{url}", timeout=30)
        assert ready_ms(browser) > 0
    assert len(plot_traces(browser, "plot-deviatoric_stress") or []) == 0  # on /new now
    open_page(browser, f"{stack.url}/studies/{study_id}", timeout=30)
    traces = plot_traces(browser, "plot-deviatoric_stress")
    assert len(traces) == 100 and all(t["n"] > 10 for t in traces)
    assert len({t["color"] for t in traces}) > 1  # coloured by the swept value
    assert len(browser.find_elements(By.CSS_SELECTOR, "#cases tbody tr")) == 100
    shot(browser, "study-100-cases")
    assert not js_errors(browser)


def test_a_case_row_shows_its_warnings(browser, stack):
    """Issue 33: a case's warnings were only in its summary. Its row on the study page carries a
    marker whose tooltip and accessible name give the text; a case without warnings has none."""
    text = "mean radius after expansion 0.08672 m differs by more than 10% from mean_radius_m 0.1 m"
    study_id, ids = synthetic.seed_into(stack.env, "web-warnings", {"beta_r": [0.0, 0.2]}, {"seed": 4444},
                                        warnings={0: [text, "no peak before axial_strain_max"]})
    open_page(browser, f"{stack.url}/studies/{study_id}")
    marks = {int(row.get_attribute("data-case-id")): row.find_elements(By.CSS_SELECTOR, ".warn")
             for row in browser.find_elements(By.CSS_SELECTOR, "#cases tbody tr")}
    assert sorted(marks) == sorted(ids)
    assert not marks[ids[1]]
    (mark,) = marks[ids[0]]
    assert mark.is_displayed() and "⚠" in mark.text
    assert mark.get_attribute("title") == f"{text}\nno peak before axial_strain_max"
    assert mark.get_attribute("aria-label") == f"2 warnings: {text}; no peak before axial_strain_max"
    assert "1 with warnings" in browser.find_element(By.ID, "cases-count").text
    assert not js_errors(browser)


def plots_fit(driver, what: str) -> list[str]:
    """Waits until every plot of the page fits its box (Plotly redraws a resized plot a moment
    later); the plots' ids, in page order."""
    ids = driver.execute_script("return [...document.querySelectorAll('.plot')].map((p) => p.id)")
    assert ids, f"{what}: no plot"
    wait(driver, lambda d: not plot_misfits(d, ids), 5, lambda: f"{what}: plots cut by their box: {plot_misfits(driver, ids)}")
    return ids


@pytest.fixture(scope="module")
def two_cases(stack) -> tuple[int, list[int]]:
    """A finished study of two cases with synthetic curves (no YADE run): (study id, case ids)."""
    return synthetic.seed_into(stack.env, "web-plot-boxes", {"beta_r": [0.0, 0.2]}, {"seed": 4242})


@pytest.mark.parametrize("width", [1440, 1200])
@pytest.mark.parametrize("page", ["study", "case"])
def test_plots_fill_their_boxes(browser, stack, two_cases, page, width):
    """Every plot of a study page and of a case page is as wide as its box in the grid and shows
    the whole x range of its data, the first one too (it was drawn while alone in the grid), at
    two window widths; and it follows its box when the window shrinks and when the page's layout
    changes without a resize of the window."""
    study_id, ids = two_cases
    url = f"/studies/{study_id}" if page == "study" else f"/cases/{ids[0]}"
    size = browser.get_window_size()
    browser.set_window_size(width, 900)
    try:
        open_page(browser, f"{stack.url}{url}")
        plots = plots_fit(browser, f"{url} at {width} px")
        tops = [browser.execute_script("return document.getElementById(arguments[0]).getBoundingClientRect().top", p)
                for p in plots[:2]]
        assert tops[0] == tops[1], f"{url} at {width} px: the first two plots are not side by side"
        browser.set_window_size(width - 250, 900)
        plots_fit(browser, f"{url} after the window shrank from {width} px")
        browser.execute_script("document.querySelector('main').style.maxWidth = '900px'")
        plots_fit(browser, f"{url} narrowed to 900 px without a window resize")
        assert not js_errors(browser)
    finally:
        browser.set_window_size(size["width"], size["height"])
