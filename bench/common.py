"""What the benchmarks share: a throwaway stack, running a case's script directly, timing."""

from __future__ import annotations

import json
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx

from devkit import synthetic
from devkit.direct import direct_env, run_direct  # noqa: F401 - the benchmarks' direct side, by this name
from devkit.stack import Stack, wait_for  # the same real stack the tests use: worker + API as child processes


def start_stack(workdir: Path, **env: str) -> Stack:
    return Stack(data_dir=workdir / "stack", extra_env=env).start()


def wait_api(stack: Stack, path: str = "/api/kinds", timeout: float = 30) -> None:
    """Until the stack's API answers path (a stack started without a worker is never 'healthy')."""
    def answers() -> bool:
        try:
            return httpx.get(f"{stack.url}{path}", timeout=2).is_success
        except httpx.HTTPError:
            return False
    wait_for(answers, timeout, f"{stack.url}{path} answering", step=0.2)


@contextmanager
def synthetic_api(name: str, grid: dict[str, list], base: dict[str, Any] | None = None,
                  api_workers: int = 1) -> Iterator[tuple[Stack, int, list[int]]]:
    """A throwaway stack serving only its API (SQLite, no worker) with a study of finished cases
    with synthetic curves (devkit/synthetic.py): (the stack, the study's id, its case ids)."""
    with tempfile.TemporaryDirectory() as tmp:
        stack = Stack(data_dir=Path(tmp) / "stack")
        stack.data_dir.mkdir(parents=True)
        study_id, ids = synthetic.seed_into(stack.env, name, grid, base)
        stack.start_api(workers=api_workers)
        try:
            wait_api(stack, f"/api/studies/{study_id}")
            yield stack, study_id, ids
        finally:
            stack.stop_all()


def submit_and_wait(stack: Stack, spec: dict[str, Any], timeout: float = 7200) -> tuple[dict, float]:
    t0 = time.perf_counter()
    with stack.client() as c:
        r = c.post("/api/studies", json=spec)
        r.raise_for_status()
        study = r.json()
    final = stack.wait_study(study["id"], timeout=timeout)
    return final, time.perf_counter() - t0


def record(results: dict[str, Any], path: Path | None) -> None:
    text = json.dumps(results, indent=2, default=str)
    print(text)
    if path:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
