"""Celery tasks: each takes an id, re-reads state, and calls one plain function."""

from __future__ import annotations

from . import execute, stopping, sweeper
from .app import app
from .dispatch import PREPARE_SPECIMEN, RUN_CASE, SWEEP


@app.task(name=RUN_CASE)
def run_case(case_id: int) -> None:
    with stopping.guard(f"case {case_id}"):  # a worker's stop requeues the message
        execute.run_case(case_id)


@app.task(name=PREPARE_SPECIMEN)
def prepare_specimen(specimen_id: str) -> None:
    with stopping.guard(f"specimen {specimen_id}"):
        execute.prepare_specimen(specimen_id)


@app.task(name=SWEEP)
def sweep() -> None:
    sweeper.sweep()
