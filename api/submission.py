"""Reading a submitted StudySpec (JSON or YAML) and turning it into a stored, queued study."""

from __future__ import annotations

import json
import math
from typing import Any

import yaml
from pydantic import ValidationError
from sqlalchemy.orm import Session

from simulations.study import SAFE_LOADER, StudySpec, expand, load_yaml
from storage.models import Study
from storage.provenance import expected_yade_version
from storage.studies import create_study


class BadSpec(ValueError):
    """The body is not a readable StudySpec; ``errors`` are field-level."""

    def __init__(self, errors: list[dict[str, Any]]):
        super().__init__(errors[0]["msg"] if errors else "bad study spec")
        self.errors = errors


MAX_DEPTH = 32          # a StudySpec is a few levels deep; this is ample
MAX_NODES = 200_000     # values in the loaded tree, YAML aliases counted as often as they are used


def parse_body(raw: bytes, content_type: str) -> dict[str, Any]:
    """JSON, or YAML (loaded safely) when the content type says so."""
    text_type = content_type.split(";")[0].strip().lower()
    language = "YAML" if "yaml" in text_type else "JSON"
    try:
        text = raw.decode("utf-8")
        if language == "YAML":
            data = load_yaml(text)  # SAFE_LOADER: libyaml's safe loader (its parser caps nesting), YAML 1.2 numbers
        else:
            data = json.loads(text, parse_constant=_reject_constant)
    except RecursionError:
        raise BadSpec([{"loc": [], "msg": f"the body is not valid {language}: nested too deeply "
                        f"(at most {MAX_DEPTH} levels)", "type": "too_deep"}]) from None
    except (UnicodeDecodeError, ValueError, yaml.YAMLError) as exc:
        raise BadSpec([{"loc": [], "msg": f"the body is not valid {language}: "
                        f"{' '.join(str(exc).split())[:300]}", "type": "parse_error"}]) from None
    if not isinstance(data, dict):
        raise BadSpec([{"loc": [], "msg": "a study spec is an object with name, kind, base and sweep",
                        "type": "dict_type"}])
    _check_tree(data)
    return data


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number a study may contain")


def _check_tree(data: Any) -> None:
    """Refuse NaN/infinite numbers, and trees too deep or too large to be a study.

    Iterative, with a budget: a YAML "billion laughs" (aliases of aliases) expands to 10^9 values
    that every later step would walk; it is refused after MAX_NODES of them, in milliseconds.
    """
    stack: list[tuple[Any, list]] = [(data, [])]
    seen = 0
    while stack:
        value, loc = stack.pop()
        seen += 1
        if seen > MAX_NODES:
            raise BadSpec([{"loc": [], "msg": f"the body holds more than {MAX_NODES} values (YAML aliases "
                            "count each time they are used)", "type": "too_large"}])
        if len(loc) > MAX_DEPTH:
            raise BadSpec([{"loc": loc[:MAX_DEPTH], "msg": f"nested too deeply (at most {MAX_DEPTH} levels)",
                            "type": "too_deep"}])
        if isinstance(value, float) and not math.isfinite(value):
            raise BadSpec([{"loc": loc, "msg": "NaN and infinite numbers are not allowed", "type": "finite_number"}])
        if isinstance(value, dict):
            for key, item in value.items():
                if not isinstance(key, str):
                    raise BadSpec([{"loc": loc, "msg": f"keys are names (strings), not {type(key).__name__} "
                                    f"{str(key)[:50]!r}", "type": "key_type"}])
                stack.append((item, [*loc, key]))
        elif isinstance(value, list):
            stack.extend((item, [*loc, i]) for i, item in enumerate(value))


def validate_spec(data: dict[str, Any], *, max_cases: int) -> tuple[StudySpec, list]:
    """The validated spec and its cases; raises ValidationError with locations into the spec."""
    spec = StudySpec.model_validate(data)
    return spec, expand(spec, max_cases=max_cases)


def store_study(*, session: Session, spec: StudySpec, cases: list, yade_version: str | None = None) -> Study:
    """Store the study, its cases hashed with ``yade_version`` (left out: the fleet's, see
    simulations/IDENTITY.md)."""
    return create_study(session=session, spec=spec.model_dump(mode="json"), kind_name=spec.kind,
                        swept=spec.swept(), cases=cases, rerun=spec.rerun, priority=spec.priority,
                        yade_version=yade_version or expected_yade_version())


__all__ = ["SAFE_LOADER", "BadSpec", "ValidationError", "parse_body", "store_study", "validate_spec"]
