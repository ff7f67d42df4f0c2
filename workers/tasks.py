"""Celery tasks: each takes an id, re-reads state, and calls one plain function."""

from __future__ import annotations

from . import execute
from .app import app


@app.task(name="grainlab.run_case")
def run_case(case_id: int) -> None:
    execute.run_case(case_id)


@app.task(name="grainlab.prepare_specimen")
def prepare_specimen(specimen_id: str) -> None:
    execute.prepare_specimen(specimen_id)


@app.task(name="grainlab.sweep")
def sweep() -> None:
    execute.sweep()
