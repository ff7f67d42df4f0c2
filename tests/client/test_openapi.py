"""The live /openapi.json documents every call the client makes and the shapes it relies on."""

from __future__ import annotations

import httpx
import pytest

from client.api import ENDPOINTS
from simulations import KINDS
from tests.stack import TOKEN

# Fields the client and the CLI read from each response model.
USED_FIELDS = {
    "StudyPublic": {"id", "name", "kind", "state", "progress", "counts", "total", "swept", "created_at"},
    "StudyCreated": {"id", "name", "state", "total", "cases"},
    "CasePublic": {"id", "study_id", "state", "progress", "params", "point", "summary", "reason", "attempts",
                   "cache_hit", "specimen", "hash"},
    "AttemptPublic": {"number", "reason", "outcome"},
    "StudyPage": {"items", "total", "offset", "limit"},
    "CasePage": {"items", "total", "offset", "limit"},
    "CancelResult": {"cancelled"},
    "FieldError": {"loc", "msg", "allowed"},
}
# (method, path) -> (success status, response model or media type, error statuses the client handles)
OPERATIONS = {
    ("post", "/api/studies"): ("201", "StudyCreated", {"401", "413", "422"}),
    ("get", "/api/studies"): ("200", "StudyPage", set()),
    ("get", "/api/studies/{study_id}"): ("200", "StudyPublic", {"404"}),
    ("get", "/api/studies/{study_id}/cases"): ("200", "CasePage", {"404"}),
    ("get", "/api/studies/{study_id}/dataset.nc"): ("200", "application/x-netcdf", {"404", "409"}),
    ("post", "/api/studies/{study_id}/cancel"): ("200", "CancelResult", {"401", "404"}),
    ("get", "/api/cases/{case_id}"): ("200", "CasePublic", {"404"}),
    ("get", "/api/cases/{case_id}/result.nc"): ("200", "application/x-netcdf", {"404", "409"}),
    ("get", "/api/cases/{case_id}/log"): ("200", "text/plain", {"404"}),
    ("post", "/api/cases/{case_id}/retry"): ("200", "CasePublic", {"401", "404", "409"}),
    ("get", "/api/health"): ("200", "Health", {"503"}),
}
WRITES = [(m, p) for m, p in ENDPOINTS if m == "post"]


@pytest.fixture(scope="module")
def openapi(stack) -> dict:
    response = httpx.get(f"{stack.url}/openapi.json", timeout=30)
    assert response.status_code == 200
    return response.json()


def _ref(schema: dict) -> str | None:
    ref = schema.get("$ref")
    return ref.rsplit("/", 1)[-1] if ref else None


def _json_schema(response: dict) -> dict:
    return response.get("content", {}).get("application/json", {}).get("schema", {})


def test_every_client_call_is_documented(openapi):
    paths = openapi["paths"]
    missing = [f"{m.upper()} {p}" for m, p in ENDPOINTS if m not in paths.get(p, {})]
    assert not missing, f"the client calls undocumented operations: {missing}"
    assert set(ENDPOINTS) == set(OPERATIONS), "keep OPERATIONS in step with client.api.ENDPOINTS"


@pytest.mark.parametrize("method,path", sorted(OPERATIONS))
def test_responses_the_client_relies_on(openapi, method, path):
    op = openapi["paths"][path][method]
    success, shape, errors = OPERATIONS[(method, path)]
    assert success in op["responses"], f"{method} {path}: no {success} response"
    ok = op["responses"][success]
    if "/" in shape:
        assert shape in ok.get("content", {}), f"{method} {path}: {success} is not documented as {shape}"
    else:
        assert _ref(_json_schema(ok)) == shape, f"{method} {path}: {success} is not {shape}"
    for status in errors:
        assert status in op["responses"], f"{method} {path}: error {status} not documented"
        if status != "503" and path != "/api/cases/{case_id}/log":
            assert _ref(_json_schema(op["responses"][status])) == "ErrorBody", f"{method} {path}: {status}"


def test_models_carry_the_fields_the_client_reads(openapi):
    schemas = openapi["components"]["schemas"]
    for model, fields in USED_FIELDS.items():
        assert model in schemas, model
        missing = fields - set(schemas[model]["properties"])
        assert not missing, f"{model} lacks {missing}"
    cases = schemas["StudyCreated"]["properties"]["cases"]
    assert _ref(cases["items"]) == "CasePublic"
    detail = schemas["ErrorBody"]["properties"]["detail"]["anyOf"]
    assert {"type": "string"} in detail and any(_ref(d.get("items", {})) == "FieldError" for d in detail)


def test_submission_body_is_the_study_spec(openapi):
    body = openapi["paths"]["/api/studies"]["post"]["requestBody"]
    assert body["required"]
    for media in ("application/json", "application/yaml"):
        assert _ref(body["content"][media]["schema"]) == "StudySpec"
    schemas = openapi["components"]["schemas"]
    assert set(schemas["StudySpec"]["discriminator"]["mapping"]) == set(KINDS)
    for variant in schemas["StudySpec"]["oneOf"]:
        spec = schemas[_ref(variant)]
        assert {"name", "kind", "base", "sweep"} <= set(spec["properties"]) and {"name", "kind"} <= set(spec["required"])


def _numeric(prop: dict) -> bool:
    return prop.get("type") in ("number", "integer") or any(_numeric(p) for p in prop.get("anyOf", []))


def _bounded(prop: dict) -> bool:
    if prop.get("type") in ("number", "integer"):
        return {"minimum", "exclusiveMinimum"} & set(prop) and {"maximum", "exclusiveMaximum"} & set(prop)
    if prop.get("type") == "array":
        return _bounded(prop["items"])
    return all(_bounded(p) for p in prop.get("anyOf", []) if p.get("type") != "null")


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_study_body_is_typed_by_kind_down_to_each_parameter(openapi, kind):
    """What a fuzzer needs to reach the sweep logic: base is the kind's parameter model (not a bare
    object), sweep one of grid / zip / cases with each parameter's own type, every number bounded."""
    schemas = openapi["components"]["schemas"]
    spec = schemas[schemas["StudySpec"]["discriminator"]["mapping"][kind].rsplit("/", 1)[-1]]
    assert spec["properties"]["kind"]["const"] == kind
    base = schemas[_ref(spec["properties"]["base"]) or "(untyped)"]
    model = KINDS[kind].params_model
    assert base["type"] == "object" and base["additionalProperties"] is False
    assert set(base["properties"]) == set(model.model_fields)
    numbers = {name for name, prop in base["properties"].items() if _numeric(prop)}
    assert "beta_r" in numbers and all(_bounded(base["properties"][n]) for n in numbers), numbers
    for name in ("replicates", "priority"):
        assert _bounded(spec["properties"][name]), name
    sweep = schemas[_ref(spec["properties"]["sweep"]["anyOf"][0])]
    modes = {next(iter(m["required"])): m["properties"] for m in sweep["oneOf"]}
    assert set(modes) == {"grid", "zip", "cases"}
    for mode in ("grid", "zip"):
        table = modes[mode][mode]
        assert table["minProperties"] == 1 and table["additionalProperties"] is False
        values = table["properties"]["beta_r"]
        assert values["minItems"] == 1 and values["uniqueItems"] and _bounded(values)
        assert set(table["properties"]) == set(model.model_fields)
    assert _ref(modes["cases"]["cases"]["items"]) == model.__name__ and modes["cases"]["cases"]["minItems"] == 1
    case_params = schemas["CasePublic"]["properties"]["params"]["anyOf"]
    assert model.__name__ in {_ref(p) for p in case_params}, "a case's params are untyped again"


def test_study_cases_paging_parameters(openapi):
    params = {p["name"] for p in openapi["paths"]["/api/studies/{study_id}/cases"]["get"]["parameters"]}
    assert {"study_id", "offset", "limit"} <= params
    params = {p["name"] for p in openapi["paths"]["/api/studies"]["get"]["parameters"]}
    assert {"offset", "limit", "kind", "state", "name"} <= params


def test_writes_declare_bearer_security(openapi):
    schemes = openapi.get("components", {}).get("securitySchemes", {})
    assert any(s.get("type") == "http" and s.get("scheme", "").lower() == "bearer" for s in schemes.values())
    for method, path in WRITES:
        assert openapi["paths"][path][method].get("security"), f"{method.upper()} {path} declares no security"


def test_every_422_is_documented_as_error_body(openapi):
    wrong = [f"{m.upper()} {p}" for p, ops in openapi["paths"].items() for m, op in ops.items()
             if "422" in op["responses"] and _ref(_json_schema(op["responses"]["422"])) != "ErrorBody"]
    assert not wrong, f"422 not documented as ErrorBody: {wrong}"


def test_log_not_found_is_json(openapi, stack):
    r = httpx.get(f"{stack.url}/api/cases/987654/log", headers={"Authorization": f"Bearer {TOKEN}"}, timeout=10)
    assert r.status_code == 404 and r.headers["content-type"].startswith("application/json")
    doc = openapi["paths"]["/api/cases/{case_id}/log"]["get"]["responses"]["404"]
    assert _ref(_json_schema(doc)) == "ErrorBody"


def test_reads_document_401(openapi):
    reads = [(m, p) for m, p in ENDPOINTS if m == "get" and p != "/api/health"]
    missing = [f"GET {p}" for m, p in reads if "401" not in openapi["paths"][p][m]["responses"]]
    assert not missing, missing


def test_live_error_bodies_match_the_document(stack):
    """What the client parses in ApiError is what the API sends."""
    with stack.client() as c:
        r = c.post("/api/studies", json={"name": "x", "kind": "triaxial", "base": {"beta_r": -1}})
        assert r.status_code == 422
        item = r.json()["detail"][0]
        assert item["loc"] == ["base", "beta_r"] and "msg" in item and item["allowed"]
        r = c.get("/api/studies/987654")
        assert r.status_code == 404 and isinstance(r.json()["detail"], str)
        r = c.get("/api/studies", params={"limit": 0})
        assert r.status_code == 422 and {"loc", "msg"} <= set(r.json()["detail"][0])
