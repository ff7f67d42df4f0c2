"""The study page's live updates in a real headless Chromium: its EventSource follows the event stream
of a real API process, resumes after the API restarts with only what changed meanwhile, and settles
when the study ends. Cases move through storage, as a worker moves them (no YADE)."""

from __future__ import annotations

import time

import httpx
import pytest

from api.events import SLACK
from storage import cases as case_store
from storage.db import session_scope
from tests.stack import Stack, wait_for

selenium = pytest.importorskip("selenium")
from selenium.common.exceptions import StaleElementReferenceException  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402

from devkit.browser import available, chromium, js_errors, open_page, wait  # noqa: E402

pytestmark = pytest.mark.skipif(not available(), reason="Debian's chromium and chromedriver are needed")


def _progress(case_id: int, progress: float) -> None:
    with session_scope() as s:
        attempt = case_store.claim_case(session=s, case_id=case_id, worker="test")
        case_store.record_progress(session=s, case_id=case_id, attempt_id=attempt.id, progress=progress,
                                   status={"iteration": 1, "time": 0.1})


def _bar(driver, case_id: int) -> float | None:
    """The row's progress bar; None while the page is replacing the row (an event redraws it)."""
    try:
        return float(driver.find_element(By.CSS_SELECTOR, f'#cases tr[data-case-id="{case_id}"] progress')
                     .get_attribute("value"))
    except StaleElementReferenceException:
        return None


def _answers(stack: Stack) -> bool:
    try:
        return httpx.get(f"{stack.url}/openapi.json", timeout=2).status_code == 200
    except httpx.HTTPError:
        return False


@pytest.mark.parametrize("database_url", ["sqlite"], indirect=True)
def test_the_study_page_follows_resumes_and_settles(settings_env):
    stack = Stack(data_dir=settings_env.data_dir, database_url=settings_env.database_url,
                  queue=settings_env.queue).start_api_alone()
    try:
        with stack.client() as c:
            study = c.post("/api/studies", json={"name": "live", "kind": "triaxial", "base": {"n_particles": 300},
                                                 "sweep": {"grid": {"beta_r": [0, 0.2]}}}).json()
        first, second = (case["id"] for case in study["cases"])
        with chromium() as driver:
            open_page(driver, f"{stack.url}/studies/{study['id']}")
            wait(driver, lambda d: d.find_element(By.ID, "live").text == "· live", 10, "the stream never opened")
            driver.execute_script(  # every case event the page's EventSource receives, in order
                "window.__cases = []; events.addEventListener('case', (e) => "
                "window.__cases.push(JSON.parse(e.data).id))")

            _progress(first, 0.5)
            wait(driver, lambda d: _bar(d, first) == 0.5, 10, "the row's bar did not follow the stream")
            time.sleep(SLACK.total_seconds() + 1.5)  # the page's last event id reaches that change

            stack.stop("api")
            wait(driver, lambda d: "reconnecting" in d.find_element(By.ID, "live").text, 10)
            _progress(second, 0.25)  # while the page has no stream
            driver.execute_script("window.__cases = []")
            stack.start_api()
            wait_for(lambda: _answers(stack), 60, "the API answering again")
            wait(driver, lambda d: _bar(d, second) == 0.25, 20, "the resumed stream did not bring the change")
            assert driver.find_element(By.ID, "live").text == "· live"
            # only what changed while it was away: the stream resumed from the page's Last-Event-ID
            assert driver.execute_script("return window.__cases") == [second]

            with stack.client() as c:
                assert c.post(f"/api/studies/{study['id']}/cancel").status_code == 200
            wait(driver, lambda d: d.execute_script("return document.body.dataset.settled === '1'"), 20,
                 "the page never settled after the study ended")
            assert driver.find_element(By.ID, "study-state").text == "cancelled"
            assert driver.find_element(By.ID, "live").text == ""
            assert not js_errors(driver), js_errors(driver)
    finally:
        stack.stop_all()
