"""The dashboard for a study of 100 cases (issue 6: no page slower than one second): how long
each page and each API answer it draws from takes, over HTTP and in a real headless Chromium.

    .venv/bin/python -m bench.bench_pages --side 10 --visits 5

A study of side × side finished cases (synthetic curves, devkit/synthetic.py) on a throwaway
stack (API only, SQLite: bench.common.synthetic_api). HTTP: the first answer of each URL (its
caches cold) and the median of the next ones. Browser: from navigation to the page's data-ready
(every plot, table and summary drawn), wall and as the page measured it, median over the visits
after a first visit that parses Plotly once.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import httpx

from devkit import synthetic
from .common import record, synthetic_api


def _answer_s(client: httpx.Client, url: str) -> float:
    start = time.perf_counter()
    r = client.get(url)
    elapsed = time.perf_counter() - start
    r.raise_for_status()
    return elapsed


def _http(url: str, paths: list[str], repeat: int) -> dict[str, dict[str, float]]:
    with httpx.Client(base_url=url, timeout=60) as c:
        c.get("/api/kinds").raise_for_status()  # the process's imports, paid once by any first visitor
        first = {p: _answer_s(c, p) for p in paths}
        again = {p: [_answer_s(c, p) for _ in range(repeat)] for p in paths}
    return {p: {"first_ms": round(1e3 * first[p], 1), "median_ms": round(1e3 * statistics.median(again[p]), 1)}
            for p in paths}


def _browser(url: str, pages: dict[str, str], visits: int) -> dict[str, dict[str, float]]:
    from devkit.browser import chromium, js_errors, open_page, ready_ms

    out = {}
    with chromium() as driver:
        open_page(driver, url + pages["study"], timeout=60)  # the first visit parses Plotly's 3.5 MB
        for name, path in pages.items():
            wall, page = [], []
            for _ in range(visits):
                start = time.perf_counter()
                open_page(driver, url + path, timeout=60)
                wall.append(time.perf_counter() - start)
                page.append(ready_ms(driver))
            out[name] = {"wall_ms": round(1e3 * statistics.median(wall), 1),
                         "ready_ms": round(statistics.median(page), 1), "max_ready_ms": round(max(page), 1)}
        errors = js_errors(driver)
    if errors:
        raise RuntimeError(f"the pages logged errors: {errors}")
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--side", type=int, default=10, help="the study has side² cases")
    ap.add_argument("--visits", type=int, default=5, help="browser visits of each page (and HTTP repeats)")
    ap.add_argument("--no-browser", action="store_true")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    with synthetic_api("pages", synthetic.grid_of(args.side)) as (stack, study_id, ids):
        result = {"cases": len(ids), "visits": args.visits,
                  "http": _http(stack.url, synthetic.page_urls(study_id, ids[0]), args.visits)}
        if not args.no_browser:
            pages = {"studies": "/", "study": f"/studies/{study_id}", "case": f"/cases/{ids[0]}", "new": "/new"}
            result["browser"] = _browser(stack.url, pages, args.visits)
    record(result, args.out)
    return result


if __name__ == "__main__":
    main()
