"""The StudySpec's published JSON schema, typed by kind: what the OpenAPI document shows clients and fuzzers.

``StudySpec`` itself validates ``base`` and the sweep's values against the kind's parameter model
(so that errors point into the spec); its own JSON schema leaves them untyped. This builds the
schema a body really has to satisfy from the same models: ``kind`` selects the variant,
``base`` is the kind's parameter model, and each sweep mode lists values of each parameter's type
and bounds. Rules JSON Schema cannot state stay with the validator: zip lists of equal lengths,
the case count, cross-field rules of a kind, and cases identical once defaults are filled.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel

from . import KINDS
from .study import DEFAULT_MAX_CASES, StudySpec

REF = "#/components/schemas/{model}"


def study_spec_schemas(max_cases: int = DEFAULT_MAX_CASES) -> dict[str, dict[str, Any]]:
    """Named schemas (OpenAPI components): ``StudySpec``, a union on ``kind``, and what it refers to."""
    plain = StudySpec.model_json_schema(ref_template=REF)
    # the nested models the plain spec refers to (the calibrate block's); its own Sweep is replaced by kind
    out: dict[str, dict[str, Any]] = {name: d for name, d in plain.pop("$defs", {}).items() if name != "Sweep"}
    mapping = {}
    for name, kind in KINDS.items():
        title = name.capitalize()
        out.update(_model_schemas(kind.params_model))
        params = kind.params_model.__name__
        out[f"{title}Sweep"] = _sweep_schema(kind.params_model, params, max_cases)
        spec = {**plain, "title": f"{title}StudySpec", "description": f"A study of {kind.title.lower()} cases.",
                "properties": {**plain["properties"],
                               "kind": {"type": "string", "const": name, "description": kind.title},
                               "base": {"$ref": REF.format(model=params),
                                        "description": plain["properties"]["base"]["description"]},
                               "sweep": {"anyOf": [{"$ref": REF.format(model=f"{title}Sweep")}, {"type": "null"}],
                                         "description": "Absent or null: the base case alone."}}}
        out[f"{title}StudySpec"] = spec
        mapping[name] = REF.format(model=f"{title}StudySpec")
    out["StudySpec"] = {"title": "StudySpec", "description": plain["description"],
                        "oneOf": [{"$ref": ref} for ref in mapping.values()],
                        "discriminator": {"propertyName": "kind", "mapping": mapping}}
    return out


def _model_schemas(model: type[BaseModel]) -> dict[str, dict[str, Any]]:
    schema = model.model_json_schema(ref_template=REF)
    defs = schema.pop("$defs", {})
    return {**defs, model.__name__: schema}


def _sweep_schema(model: type[BaseModel], params: str, max_cases: int) -> dict[str, Any]:
    """One of grid / zip (parameter → distinct values of its type) or cases (a list of parameter sets)."""
    properties = model.model_json_schema(ref_template=REF)["properties"]
    table = {"type": "object", "additionalProperties": False, "minProperties": 1,
             "properties": {name: {"type": "array", "items": _value_schema(prop), "minItems": 1,
                                   "maxItems": max_cases, "uniqueItems": True,
                                   "description": f"Values of {name}."}
                            for name, prop in properties.items()}}
    cases = {"type": "array", "items": {"$ref": REF.format(model=params)}, "minItems": 1, "maxItems": max_cases,
             "uniqueItems": True}
    modes = {"grid": (table, "Cartesian product of the values."),
             "zip": (table, "Values taken together (equal lengths)."),
             "cases": (cases, "Each case's parameters over the base.")}
    return {"title": f"{model.__name__.removesuffix('Params')}Sweep",
            "description": "Exactly one of grid, zip or cases.",
            "oneOf": [{"type": "object", "additionalProperties": False, "required": [mode],
                       "properties": {mode: {**schema, "description": text}}}
                      for mode, (schema, text) in modes.items()]}


def _value_schema(prop: dict[str, Any]) -> dict[str, Any]:
    """A parameter's schema as one sweep value: its type and bounds, without its default."""
    return {k: v for k, v in prop.items() if k not in ("default", "title", "description")}
