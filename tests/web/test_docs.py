"""The API docs (/docs, the navigation bar's "API" link) in a real headless Chromium, under the app's
own Content-Security-Policy: Swagger UI, served by the app, draws every operation of /openapi.json."""

from __future__ import annotations

import re

import httpx
import pytest

from tests.stack import ROOT

selenium = pytest.importorskip("selenium")
from selenium.webdriver.common.by import By  # noqa: E402

from devkit.browser import available, chromium, js_errors, wait  # noqa: E402

pytestmark = pytest.mark.skipif(not available(), reason="Debian's chromium and chromedriver are needed")

DRAWN = ("return [...document.querySelectorAll('#swagger-ui .opblock')].map((o) => ["
         "o.querySelector('.opblock-summary-method').textContent, o.querySelector('.opblock-summary-path').dataset.path])")


def test_docs_draw_every_operation_under_the_strict_csp(stack):
    schema = httpx.get(f"{stack.url}/openapi.json").json()
    operations = sorted((method.upper(), path) for path, ops in schema["paths"].items() for method in ops)
    assert len(operations) > 10
    with chromium() as driver:
        driver.get(f"{stack.url}/")
        driver.find_element(By.CSS_SELECTOR, "header nav a[href='/docs']").click()
        wait(driver, lambda d: len(d.execute_script(DRAWN)) == len(operations), 20,
             lambda: f"/docs drew {len(driver.execute_script(DRAWN))} of {len(operations)} operations; "
                     f"console: {driver.get_log('browser')}")
        assert sorted(tuple(op) for op in driver.execute_script(DRAWN)) == operations
        # "Try it out" calls the API from the page
        kinds = schema["paths"]["/api/kinds"]["get"]
        op = driver.find_element(By.ID, f"operations-{kinds['tags'][0]}-{kinds['operationId']}")
        op.find_element(By.CSS_SELECTOR, ".opblock-summary-control").click()
        wait(driver, lambda d: op.find_elements(By.CSS_SELECTOR, ".try-out__btn"), 10, "no Try it out button")
        op.find_element(By.CSS_SELECTOR, ".try-out__btn").click()
        op.find_element(By.CSS_SELECTOR, ".execute").click()
        status = ".live-responses-table tbody .response-col_status"
        wait(driver, lambda d: op.find_elements(By.CSS_SELECTOR, status), 10, "Execute showed no answer")
        assert op.find_element(By.CSS_SELECTOR, status).text == "200"
        (ROOT / "var" / "screenshots").mkdir(parents=True, exist_ok=True)
        driver.save_screenshot(str(ROOT / "var" / "screenshots" / "docs.png"))
        assert not js_errors(driver)
    # drawn under the policy every page has, with nothing inline or from another site
    page = httpx.get(f"{stack.url}/docs")
    policy = dict(d.strip().split(" ", 1) for d in page.headers["content-security-policy"].split(";"))
    assert policy["script-src"] == "'self'" and policy["default-src"] == "'self'", policy
    scripts = re.findall(r"<script([^>]*)>", page.text)
    assert scripts and all(re.search(r'src="/', s) for s in scripts), f"an inline or remote script: {scripts}"
    assert not re.search(r'(src|href)="(https?:)?//', page.text), "the page loads something from another site"
    # ReDoc is not offered (its search worker and logo break the same policy): no page half drawn
    assert httpx.get(f"{stack.url}/redoc").status_code == 404
