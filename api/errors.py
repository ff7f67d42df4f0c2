"""Turning validation errors into 422 bodies that name the field and its allowed range."""

from __future__ import annotations

from typing import Any

from fastapi import Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from simulations.study import field_errors


def unprocessable(errors: list[dict[str, Any]]) -> JSONResponse:
    return JSONResponse({"detail": errors}, status_code=422)


async def request_validation_handler(_request: Request, exc: RequestValidationError) -> JSONResponse:
    return unprocessable(field_errors(exc))
