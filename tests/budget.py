"""The suite's budget: wall and CPU time of every test, and the table per test file.

With ``GRAINLAB_TEST_BUDGET=DIR`` set, the pytest plugin below (loaded by tests/conftest.py)
writes one JSON line per test into ``DIR/<xdist worker>.jsonl``: its wall time (setup, call and
teardown) and the CPU time, user + system, that the test's pytest process and every process
under it spent meanwhile. That counts the YADE children a test runs itself, and the Celery
workers and APIs of the stacks it uses, with their YADE children, while the test runs.

    make test-budget          # the whole suite, then the table (tests/README.md shows one)
    python -m tests.budget DIR   # the table again from DIR
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections import defaultdict
from pathlib import Path

import psutil
import pytest


def tree_cpu_s() -> float:
    """CPU seconds of this process and all its descendants, the reaped ones included."""
    total = 0.0
    me = psutil.Process()
    for proc in [me, *me.children(recursive=True)]:
        try:
            t = proc.cpu_times()
        except psutil.Error:   # ended between the listing and the read: counted in its parent's children
            continue
        total += t.user + t.system + t.children_user + t.children_system
    return total


class BudgetPlugin:
    """Times each test's whole protocol (its fixtures' set-up and tear-down with it)."""

    def __init__(self, out_dir: Path, worker: str):
        out_dir.mkdir(parents=True, exist_ok=True)
        self.out = open(out_dir / f"{worker}.jsonl", "a", buffering=1)

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(self, item, nextitem):
        wall0, cpu0 = time.monotonic(), tree_cpu_s()
        yield
        self.out.write(json.dumps({"nodeid": item.nodeid, "file": item.nodeid.split("::")[0],
                                   "wall_s": round(time.monotonic() - wall0, 3),
                                   "cpu_s": round(tree_cpu_s() - cpu0, 3)}) + "\n")


def register(config) -> None:
    """Add the plugin when GRAINLAB_TEST_BUDGET names a directory."""
    out = os.environ.get("GRAINLAB_TEST_BUDGET")
    if out:
        worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
        config.pluginmanager.register(BudgetPlugin(Path(out), worker), "grainlab-budget")


def table(out_dir: Path) -> str:
    """The Markdown table per test file, the costliest in CPU first, and the slowest tests."""
    rows = [json.loads(line) for f in sorted(out_dir.glob("*.jsonl")) for line in f.read_text().splitlines()]
    per_file: dict[str, dict] = defaultdict(lambda: {"n": 0, "wall_s": 0.0, "cpu_s": 0.0, "max_cpu_s": 0.0,
                                                      "max_wall_s": 0.0})
    for r in rows:
        f = per_file[r["file"]]
        f["n"] += 1
        f["wall_s"] += r["wall_s"]
        f["cpu_s"] += r["cpu_s"]
        f["max_cpu_s"] = max(f["max_cpu_s"], r["cpu_s"])
        f["max_wall_s"] = max(f["max_wall_s"], r["wall_s"])
    lines = ["| test file | tests | wall s | CPU s | slowest test: CPU s | slowest test: wall s |",
             "| --- | ---: | ---: | ---: | ---: | ---: |"]
    for name, f in sorted(per_file.items(), key=lambda kv: -kv[1]["cpu_s"]):
        lines.append(f"| `{name}` | {f['n']} | {f['wall_s']:.0f} | {f['cpu_s']:.0f} | {f['max_cpu_s']:.0f} "
                     f"| {f['max_wall_s']:.0f} |")
    wall = sum(f["wall_s"] for f in per_file.values())
    cpu = sum(f["cpu_s"] for f in per_file.values())
    lines.append(f"| **all** | {len(rows)} | {wall:.0f} | {cpu:.0f} | | |")
    lines += ["", "Costliest tests in CPU:", ""]
    for r in sorted(rows, key=lambda r: -r["cpu_s"])[:8]:
        lines.append(f"- `{r['nodeid']}`: {r['cpu_s']:.0f} s CPU, {r['wall_s']:.0f} s wall")
    return "\n".join(lines)


if __name__ == "__main__":
    print(table(Path(sys.argv[1] if len(sys.argv) > 1 else "var/test-budget")))
