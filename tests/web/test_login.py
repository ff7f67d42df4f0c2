"""The dashboard's login with a read token set (GRAINLAB_READ_TOKEN): in a real headless Chromium
against the real API, with a synthetic study (devkit/synthetic.py, no YADE). Before logging in a page
shows the login form; a wrong token is refused; the read token buys an HttpOnly, SameSite=Strict
session cookie that draws the pages, never a token in a URL; logout ends it. Over HTTP: the cookie
reads but never writes, and failed logins count against the failed-authentication limit."""

from __future__ import annotations

import pytest

from tests.stack import TOKEN, Stack

selenium = pytest.importorskip("selenium")
from selenium.webdriver.common.by import By  # noqa: E402

from devkit import synthetic  # noqa: E402
from devkit.browser import available, chromium, js_errors, open_page, plot_traces, wait  # noqa: E402

READER = "reader-login-token"
COOKIE = "grainlab_session"


def _stack(data_dir, **env: str):
    s = Stack(data_dir=data_dir, extra_env={"GRAINLAB_READ_TOKEN": READER, **env}).start_api_alone()
    yield s
    s.stop_all()
    from tests.conftest import _drop_queue

    _drop_queue(s.queue)


@pytest.fixture(scope="module")
def guarded(tmp_path_factory, redis_url):
    """The API alone with a read token, and a synthetic study of four finished cases."""
    for s in _stack(tmp_path_factory.mktemp("login")):
        s.study_id, s.case_ids = synthetic.seed_into(s.env, "login-study", {"beta_r": [0.0, 0.2],
                                                                           "confining_pressure_kpa": [100, 200]})
        yield s


@pytest.fixture(scope="module")
def limited(tmp_path_factory, redis_url):
    """The API alone with a read token and three failed authentications a minute."""
    yield from _stack(tmp_path_factory.mktemp("login-limited"), GRAINLAB_AUTH_FAILURES_PER_MIN="3")


def _log_in_through_the_form(driver, token: str) -> None:
    box = driver.find_element(By.ID, "login-token")
    box.clear()
    box.send_keys(token)
    driver.find_element(By.ID, "login-ok").click()


@pytest.mark.skipif(not available(), reason="Debian's chromium and chromedriver are needed")
def test_the_dashboard_logs_in_reads_and_logs_out(guarded):
    study_id, case_id = guarded.study_id, guarded.case_ids[0]
    with chromium() as driver:
        # before: the studies page sends the reader to the login form, not to a page of 401s
        driver.get(f"{guarded.url}/?name=login")
        wait(driver, lambda d: d.find_elements(By.ID, "login-form") and d.find_element(By.ID, "login-form").is_displayed(),
             20, lambda: f"no login form at {driver.current_url}; console: {js_errors(driver)}")
        assert "/login?next=" in driver.current_url

        _log_in_through_the_form(driver, "wrong-token")
        error = driver.find_element(By.ID, "login-error")
        wait(driver, lambda d: error.is_displayed(), 10, "a wrong token was not refused on the page")
        assert "refused" in error.text and driver.get_cookie(COOKIE) is None

        _log_in_through_the_form(driver, READER)
        wait(driver, lambda d: "/login" not in d.current_url, 10, lambda: f"still at {driver.current_url}")
        assert driver.current_url == f"{guarded.url}/?name=login"  # back where the reader was going
        wait(driver, lambda d: d.find_elements(By.CSS_SELECTOR, f"#studies tr[data-study-id='{study_id}']"), 20,
             "the studies list did not draw the study")

        cookie = driver.get_cookie(COOKIE)
        assert cookie["httpOnly"] is True and cookie["sameSite"] == "Strict", cookie
        assert not cookie["secure"]  # plain http here; over https it is Secure
        assert READER not in cookie["value"] and TOKEN not in cookie["value"]
        assert driver.execute_script("return document.cookie") == ""  # out of the pages' scripts' reach

        open_page(driver, f"{guarded.url}/studies/{study_id}")
        wait(driver, lambda d: len(plot_traces(d, "plot-deviatoric_stress") or []) == 4, 20,
             "the study page did not draw its four curves")
        # the page's event stream (EventSource cannot send a header) opens on the cookie alone
        opened = driver.execute_async_script(
            "const done = arguments[arguments.length - 1], es = new EventSource(arguments[0]);"
            "es.onopen = () => { es.close(); done('open'); }; es.onerror = () => { es.close(); done('error'); };",
            f"/api/studies/{study_id}/events")
        assert opened == "open"
        open_page(driver, f"{guarded.url}/cases/{case_id}")
        assert not driver.find_element(By.ID, "log-needs-token").is_displayed()  # the log reads with the cookie
        assert "unavailable" not in driver.find_element(By.ID, "case-log").text

        driver.find_element(By.ID, "logout").click()
        wait(driver, lambda d: d.current_url.startswith(f"{guarded.url}/login"), 10, "logout did not end at /login")
        assert driver.get_cookie(COOKIE) is None
        driver.get(f"{guarded.url}/studies/{study_id}")
        wait(driver, lambda d: d.find_elements(By.ID, "login-form"), 20, "after logout the study page still read")
        assert not js_errors(driver)

    # the tokens never travelled in a URL: the access log has every request line the browser sent
    log = (guarded.data_dir / "api.log").read_text()
    assert "POST /login" in log and f"GET /api/studies/{study_id}" in log
    assert READER not in log and "wrong-token" not in log


def test_failed_logins_count_against_the_failed_authentication_limit(limited):
    codes = [limited.log_in(f"guess-{i}").status_code for i in range(3)]
    assert codes == [401, 401, 401]
    refused = limited.log_in(READER)  # past the limit even the right token learns nothing
    assert refused.status_code == 429 and "Retry-After" in refused.headers
    assert COOKIE not in refused.cookies
