"""The API's public shapes (what clients send and get back), apart from storage models."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, WithJsonSchema

from simulations import KINDS

# A case's parameters, in the document as its kind's parameter model (published by api/openapi.py)
CaseParams = Annotated[dict[str, Any], WithJsonSchema({
    "anyOf": [{"$ref": f"#/components/schemas/{kind.params_model.__name__}"} for kind in KINDS.values()],
    "description": "Every parameter of the case's kind, defaults filled."})]


class FieldError(BaseModel):
    loc: list[str | int] = Field(..., description="Where the problem is, e.g. ['base', 'beta_r'].")
    msg: str
    type: str
    allowed: str | None = Field(None, description="The allowed range or values of the field, when known.")


class ErrorBody(BaseModel):
    detail: list[FieldError] | str


class AttemptPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    number: int
    worker: str | None
    started_at: datetime
    heartbeat_at: datetime
    ended_at: datetime | None
    outcome: str = Field(..., description=(
        "running, done, failed, cancelled, lost (its worker stopped beating: the case was requeued, and "
        "counts toward max_infra_retries), interrupted (its worker was stopped, by `make down` or "
        "SIGTERM: the case was requeued at once, not a failure) or timed_out (stopped at case_time_limit_s: "
        "requeued to go on from its checkpoint)"))
    reason: str | None
    resumed_from: dict[str, Any] | None = Field(None, description=(
        "Where this attempt resumed from a checkpoint of an earlier one: at (the point: shear_start, shear, "
        "...), iteration, simulated time, fraction of the case; null when it started from the beginning."))
    checkpoint: dict[str, Any] | None = Field(None, description=(
        "The newest checkpoint this attempt wrote (iteration, simulated time, fraction of the case): where "
        "a next attempt resumes; null when it wrote none."))


class CasePublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    study_id: int
    kind: str
    hash: str
    params: CaseParams
    point: dict[str, Any] = Field(..., description="The swept parameters' values for this case.")
    state: str = Field(..., description="queued, preparing, running, done, failed or cancelled")
    progress: float = Field(..., ge=0, le=1)
    status: dict[str, Any] = Field(..., description="iteration, simulated time, phase, eta_s while running")
    specimen: str | None = Field(None, validation_alias="specimen_id")
    cache_hit: bool
    source_case_id: int | None
    attempts: list[AttemptPublic]
    summary: dict[str, Any]
    reason: str | None
    created_at: datetime
    updated_at: datetime


class TrialPublic(BaseModel):
    number: int = Field(..., description="0, 1, ... in the order proposed")
    params: dict[str, Any] = Field(..., description="the free parameters' values")
    state: str = Field(..., description="running, done (scored), failed or cancelled")
    misfit: float | None = Field(None, description="the weighted normalised misfit (simulations/CALIBRATION.md)")
    parts: list[dict[str, Any]] = Field(default_factory=list, description=(
        "per target: its confining_pressure_kpa and each matched quantity's misfit"))
    reason: str | None = None
    cases: list[int] = Field(default_factory=list, description="its cases, one per target")


class CalibrationPublic(BaseModel):
    state: str = Field(..., description="running, done, failed or cancelled")
    method: str
    trials: int = Field(..., description="the trial budget")
    parallel: int | None = Field(None, description="trials in flight at once (null: the live workers' slots)")
    proposed: int
    counts: dict[str, int] = Field(..., description="trials by state")
    best: TrialPublic | None = Field(None, description="the trial of least misfit so far")
    history: list[TrialPublic] = Field(default_factory=list, description="every trial, in the order proposed")
    importance: dict[str, float] | None = Field(None, description=(
        "Optuna's parameter importance (PED-ANOVA) over the scored trials, once the calibration is done"))
    reason: str | None = Field(None, description="why the calibration failed")


class StudyPublic(BaseModel):
    id: int
    name: str
    kind: str
    state: str
    progress: float = Field(..., ge=0, le=1)
    counts: dict[str, int]
    total: int
    priority: int
    swept: list[str]
    spec: dict[str, Any]
    created_at: datetime
    calibration: CalibrationPublic | None = Field(None, description=(
        "A calibration's trials, best trial and misfit history (in GET /api/studies/{id} and the submit "
        "response; null for a sweep and in the list of studies)"))


class StudyCreated(StudyPublic):
    cases: list[CasePublic]


class Page(BaseModel):
    total: int
    offset: int
    limit: int


class StudyPage(Page):
    items: list[StudyPublic]


class CasePage(Page):
    items: list[CasePublic]


class WorkerHealth(BaseModel):
    name: str = Field(description="host:pid of a live worker")
    yade_version: str | None = Field(description="the YADE version it runs its cases with; null if unknown")


class Health(BaseModel):
    ok: bool
    database: str
    broker: str
    workers: list[str] = Field(description="the live workers' names")
    worker_details: list[WorkerHealth] = Field(default_factory=list, description="each live worker, by name")
    yade_version: str | None = Field(None, description=(
        "the YADE version new cases are hashed with: the live workers' most common, else the last one "
        "any worker reported; null when none ever did"))


class CancelResult(BaseModel):
    cancelled: list[int]


class Preview(BaseModel):
    n_cases: int
    swept: list[str]
    cases: list[dict[str, Any]]
