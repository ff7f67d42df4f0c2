"""The dashboard in a real headless Chromium (Debian's), against the real stack (worker, API, YADE).

Flows: a validation error beside its field; a small study submitted through the form, its
progress bar moving to done, one comparison trace per case, an experimental overlay, the case
page; a study cancelled from its page; every page answering under a second for 100 cases.

Screenshots of each page go to var/screenshots/ (the README's copies are in docs/screenshots/).
"""

from __future__ import annotations

import itertools

import json
import shutil
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

from tests.stack import ROOT, TOKEN

selenium = pytest.importorskip("selenium")
from selenium import webdriver  # noqa: E402
from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.support.ui import Select, WebDriverWait  # noqa: E402

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
SHOTS = ROOT / "var" / "screenshots"

pytestmark = pytest.mark.skipif(not (CHROMIUM.exists() and CHROMEDRIVER.exists()),
                                reason="Debian's chromium and chromedriver are needed")

# Small enough for two shared cores: 300 particles sheared to 3 % axial strain.
SMALL = {"n_particles": 300, "axial_strain_max": 0.03}


@pytest.fixture(scope="module")
def browser():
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
    SHOTS.mkdir(parents=True, exist_ok=True)
    yield driver
    driver.quit()
    shutil.rmtree(profile, ignore_errors=True)


def wait(driver, condition, timeout=20, message=""):
    try:
        return WebDriverWait(driver, timeout, poll_frequency=0.2).until(lambda d: condition(d))
    except Exception as exc:
        raise AssertionError(message() if callable(message) else message) from exc


def shot(driver, name: str, full: bool = True) -> Path:
    """A screenshot of the whole page (the window grows to the page's height)."""
    path = SHOTS / f"{name}.png"
    driver.execute_script("window.scrollTo(0, 0)")
    size = driver.get_window_size()
    if full:
        height = driver.execute_script("return Math.max(document.body.scrollHeight, 900)")
        driver.set_window_size(1440, min(int(height) + 40, 4000))
        time.sleep(0.4)  # Plotly's responsive plots redraw on resize
    driver.save_screenshot(str(path))
    driver.set_window_size(size["width"], size["height"])
    return path


def js_errors(driver) -> list[str]:
    return [e["message"] for e in driver.get_log("browser")
            if e["level"] == "SEVERE" and "favicon" not in e["message"]
            and "Failed to load resource" not in e["message"]]  # expected 4xx answers (a 422 preview)


def open_page(driver, url: str, timeout: float = 20):
    driver.get(url)
    wait(driver, lambda d: d.execute_script("return document.body.dataset.ready === '1'"), timeout,
         f"{url} never finished drawing; console: {js_errors(driver)}")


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


def plot_traces(driver, div_id: str) -> list[dict]:
    return driver.execute_script(
        "const d = document.getElementById(arguments[0]);"
        "return d && d.data ? d.data.map(t => ({name: t.name, n: (t.x || []).length, color: t.line && t.line.color,"
        " overlay: !!(t.meta && t.meta.overlay)})) : null;", div_id)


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
    assert "case_hash" in provenance and "script_hash" in provenance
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


def _make_big_study(stack, monkeypatch, n_side: int = 10) -> tuple[int, list[int]]:
    """A study of n_side² finished cases with synthetic curves, stored in the stack's database and data
    directory through storage/ (no YADE run): what the pages have to draw for 100 cases."""
    from core.config import get_settings
    from simulations import get_kind
    from storage import results
    from storage.db import reset_engine, session_scope
    from storage import files
    from storage.models import Case
    from api.submission import store_study, validate_spec

    monkeypatch.setenv("GRAINLAB_DATA_DIR", str(stack.data_dir))
    monkeypatch.setenv("GRAINLAB_DATABASE_URL", stack.database_url)
    get_settings.cache_clear()
    reset_engine()
    kind = get_kind("triaxial")
    spec_json = {"name": "web-hundred", "kind": "triaxial", "base": {"n_particles": 100, "axial_strain_max": 0.2},
                 "sweep": {"grid": {"beta_r": [round(0.1 * i, 2) for i in range(n_side)],
                                    "confining_pressure_kpa": [100.0 + 50 * i for i in range(n_side)]}}}
    spec, cases = validate_spec(spec_json, max_cases=1000)
    try:
        with session_scope() as session:
            study = store_study(session=session, spec=spec, cases=cases)
            session.flush()
            e = np.linspace(0, 0.2, 400)
            ids = []
            for case in study.cases:
                b, p = case.params["beta_r"], case.params["confining_pressure_kpa"] * 1e3
                q = p * (1 + b) * 1.5 * (1 - np.exp(-e / 0.01)) * (1 + 0.3 * np.exp(-((e - 0.04) / 0.03) ** 2))
                arrays = {"axial_strain": e, "deviatoric_stress": q, "volumetric_strain": -0.05 * e + (0.2 + b) * e ** 1.5,
                          "mean_stress": p + q / 3, "porosity": 0.373 + 0.1 * e, "coordination_number": 4.5 - 3 * e,
                          "inertial_number": np.full_like(e, 1e-3), "unbalanced_force": np.full_like(e, 0.01)}
                summary = {"peak_deviatoric_stress": float(q.max()), "axial_strain_at_peak": float(e[q.argmax()])}
                ds = results.build_case_dataset(kind_name="triaxial", arrays=arrays, attrs=summary,
                                                params=case.params, case_hash=case.hash, provenance={"synthetic": 1})
                relative = files.case_result_path(case.id, 1)
                checksum = results.write_dataset(relative, ds)
                session.query(Case).filter(Case.id == case.id).update(
                    {"state": "done", "progress": 1.0, "result_path": relative, "checksum": checksum, "summary": summary})
                ids.append(case.id)
            study_id = study.id
        assert len(ids) == n_side * n_side and kind
    finally:
        get_settings.cache_clear()
        reset_engine()
    return study_id, ids


def test_pages_answer_under_a_second_for_100_cases(browser, stack, monkeypatch):
    study_id, ids = _make_big_study(stack, monkeypatch)
    timings: dict[str, float] = {}
    with httpx.Client(base_url=stack.url, timeout=10) as c:
        urls = ["/", "/new", f"/studies/{study_id}", f"/cases/{ids[0]}",
                "/api/studies?limit=25", "/api/kinds", "/api/study-files", f"/api/studies/{study_id}",
                f"/api/studies/{study_id}/cases",
                f"/api/studies/{study_id}/curves?names=axial_strain,deviatoric_stress,volumetric_strain"
                "&max_points=150",
                f"/api/cases/{ids[0]}", f"/api/cases/{ids[0]}/curves?max_points=1000"]
        # warm the API process up once (its first result read pays xarray's import, about a second)
        c.get("/api/kinds")
        c.get(f"/api/cases/{ids[-1]}/curves?max_points=10")
        for url in urls:  # the first answer counts (the curves cache is cold)
            timings[url] = _timed(c, url)
        # the core API's own curves endpoint (xarray per file, uncached): reported, not asserted
        core = _timed(c, f"/api/studies/{study_id}/curves?names=axial_strain,deviatoric_stress,volumetric_strain"
                         "&max_points=150")
        print(f"\ncore /api/studies/{study_id}/curves for 100 cases: {core:.3f} s")
    slow = {u: t for u, t in timings.items() if t >= 1.0}
    assert not slow, f"answers slower than 1 s: {slow}"
    # in the browser: from navigation to everything drawn (100 traces in each plot, the table, the summary plot)
    # a browser that has opened the dashboard before (its first visit parses Plotly's 3.5 MB once)
    start = time.monotonic()
    open_page(browser, f"{stack.url}/studies/{study_id}", timeout=30)
    cold = time.monotonic() - start
    drawn = {}
    for name, url in {"studies": "/", "study": f"/studies/{study_id}", "case": f"/cases/{ids[0]}", "new": "/new"}.items():
        start = time.monotonic()
        open_page(browser, f"{stack.url}{url}", timeout=30)
        drawn[name] = (time.monotonic() - start, browser.execute_script("return +document.body.dataset.readyMs") / 1000)
    assert len(plot_traces(browser, "plot-deviatoric_stress") or []) == 0  # on /new now
    open_page(browser, f"{stack.url}/studies/{study_id}")
    traces = plot_traces(browser, "plot-deviatoric_stress")
    assert len(traces) == 100
    assert len(browser.find_elements(By.CSS_SELECTOR, "#cases tbody tr")) == 100
    shot(browser, "study-100-cases")
    print("\nHTTP answers (s):", json.dumps({u: round(t, 3) for u, t in timings.items()}, indent=1))
    print(f"study page, first visit of the browser: {cold:.3f} s")
    print("pages drawn (wall s, in-page s):", {k: (round(a, 3), round(b, 3)) for k, (a, b) in drawn.items()})
    slow_pages = {k: v for k, v in drawn.items() if v[1] >= 1.0}
    assert not slow_pages, f"pages that took a second or more to draw: {slow_pages}"
    assert not js_errors(browser)


def _timed(client: httpx.Client, url: str) -> float:
    start = time.perf_counter()
    r = client.get(url)
    elapsed = time.perf_counter() - start
    assert r.status_code == 200, f"{url}: {r.status_code} {r.text[:300]}"
    return elapsed
