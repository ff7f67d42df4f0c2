"""Reading a submitted StudySpec (JSON or YAML) and turning it into a stored, queued study."""

from __future__ import annotations

import json
import math
from typing import Any

import yaml
from pydantic import ValidationError
from sqlalchemy.orm import Session

from simulations.study import StudySpec, expand
from storage.models import Study
from storage.studies import create_study


class BadSpec(ValueError):
    """The body is not a readable StudySpec; ``errors`` are field-level."""

    def __init__(self, errors: list[dict[str, Any]]):
        super().__init__(errors[0]["msg"] if errors else "bad study spec")
        self.errors = errors


def parse_body(raw: bytes, content_type: str) -> dict[str, Any]:
    """JSON, or YAML (loaded safely) when the content type says so."""
    text_type = content_type.split(";")[0].strip().lower()
    try:
        text = raw.decode("utf-8")
        if "yaml" in text_type:
            data = yaml.safe_load(text)
        else:
            data = json.loads(text, parse_constant=_reject_constant)
    except (UnicodeDecodeError, ValueError, yaml.YAMLError) as exc:
        raise BadSpec([{"loc": [], "msg": f"the body is not valid {'YAML' if 'yaml' in text_type else 'JSON'}: "
                        f"{str(exc).splitlines()[0][:300]}", "type": "parse_error"}]) from None
    if not isinstance(data, dict):
        raise BadSpec([{"loc": [], "msg": "a study spec is an object with name, kind, base and sweep",
                        "type": "dict_type"}])
    _reject_nonfinite(data, [])
    return data


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number a study may contain")


def _reject_nonfinite(value: Any, loc: list) -> None:
    if isinstance(value, float) and not math.isfinite(value):
        raise BadSpec([{"loc": loc, "msg": "NaN and infinite numbers are not allowed", "type": "finite_number"}])
    if isinstance(value, dict):
        for key, item in value.items():
            _reject_nonfinite(item, [*loc, str(key)])
    elif isinstance(value, list):
        for i, item in enumerate(value):
            _reject_nonfinite(item, [*loc, i])


def validate_spec(data: dict[str, Any], *, max_cases: int) -> tuple[StudySpec, list]:
    """The validated spec and its cases; raises ValidationError with locations into the spec."""
    spec = StudySpec.model_validate(data)
    return spec, expand(spec, max_cases=max_cases)


def store_study(*, session: Session, spec: StudySpec, cases: list) -> Study:
    return create_study(session=session, spec=spec.model_dump(mode="json"), kind_name=spec.kind,
                        swept=spec.swept(), cases=cases, rerun=spec.rerun, priority=spec.priority)


__all__ = ["BadSpec", "ValidationError", "parse_body", "store_study", "validate_spec"]
