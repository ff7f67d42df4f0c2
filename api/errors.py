"""Turning validation errors into 422 bodies that name the field and its allowed range."""

from __future__ import annotations

from typing import Any

from fastapi import Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import ValidationError

from simulations import KINDS
from simulations.base import allowed
from simulations.study import StudySpec


def field_errors(exc: ValidationError | RequestValidationError, kind: str | None = None) -> list[dict[str, Any]]:
    model = KINDS[kind].params_model if kind in KINDS else None
    out = []
    for err in exc.errors():
        loc = [p for p in err.get("loc", ()) if p != "body"]
        entry: dict[str, Any] = {"loc": loc, "msg": err.get("msg", ""), "type": err.get("type", "")}
        name = _param_name(loc)
        if model is not None and name is not None:
            entry["allowed"] = allowed(model, name)
        elif loc and loc[0] in StudySpec.model_fields:
            entry["allowed"] = allowed(StudySpec, str(loc[0]))
        if entry.get("allowed"):
            entry["msg"] = f"{entry['msg']} (allowed: {entry['allowed']})"
        out.append(entry)
    return out


def _param_name(loc: list) -> str | None:
    """The parameter named by an error location into a StudySpec."""
    if len(loc) >= 2 and loc[0] == "base":
        return str(loc[1])
    if len(loc) >= 3 and loc[0] == "sweep" and loc[1] in ("grid", "zip"):
        return str(loc[2])
    if len(loc) >= 4 and loc[0] == "sweep" and loc[1] == "cases":
        return str(loc[3])
    return None


def unprocessable(errors: list[dict[str, Any]]) -> JSONResponse:
    return JSONResponse({"detail": errors}, status_code=422)


async def request_validation_handler(_request: Request, exc: RequestValidationError) -> JSONResponse:
    return unprocessable(field_errors(exc))
