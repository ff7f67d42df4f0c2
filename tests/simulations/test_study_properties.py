"""Properties of sweep expansion (simulations/study.py) over generated study specs (Hypothesis).

For any spec the validator accepts, expansion yields exactly count_cases cases, each a valid
parameter set, none twice; for any it refuses, every error names a field of the spec. The
generated specs mix valid values (drawn within each parameter's bounds) with the input users
and fuzzers send: out of range, booleans, strings, null, unknown names, empty sweeps, repeats.
"""

from __future__ import annotations

import annotated_types as at
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from simulations import KINDS
from simulations.base import _is_numeric
from simulations.study import StudySpec, count_cases, expand, field_errors

MAX_CASES = 64  # small enough that a property run stays fast


def _bounds(field) -> tuple[float | None, float | None]:
    low = high = None
    for meta in field.metadata:
        low = getattr(meta, "ge", getattr(meta, "gt", low)) if isinstance(meta, (at.Ge, at.Gt)) else low
        high = getattr(meta, "le", getattr(meta, "lt", high)) if isinstance(meta, (at.Le, at.Lt)) else high
    return low, high


def _valid(field) -> st.SearchStrategy:
    """Values of a parameter inside its bounds (a cross-field rule may still refuse them)."""
    low, high = _bounds(field)
    if field.annotation is int:
        return st.integers(int(low), int(min(high, low + 50)))
    if field.annotation is float:
        return st.floats(low, high, exclude_min=True, exclude_max=True)
    if _is_numeric(field.annotation):  # a box [x, y, z]
        return st.lists(st.sampled_from([1.0, 2.5, 4.0, 20.0]), min_size=3, max_size=3)
    return st.sampled_from(field.annotation.__args__)


NOISE = st.one_of(st.booleans(), st.none(), st.text(max_size=4), st.sampled_from(["0.15", "1e-3", -1, 1e12, 0]),
                  st.lists(st.integers(0, 3), max_size=2))


@st.composite
def specs(draw) -> dict:
    """A study spec: clean (known names, values within bounds, non-empty sweeps) or noisy."""
    kind = draw(st.sampled_from(sorted(KINDS)))
    fields = KINDS[kind].params_model.model_fields
    noisy = draw(st.booleans())
    names = st.sampled_from([*fields, "bogus"] if noisy else list(fields))
    least = 0 if noisy else 1

    def value(name: str) -> st.SearchStrategy:
        if name not in fields:
            return NOISE
        return st.one_of(_valid(fields[name]), NOISE) if noisy else _valid(fields[name])

    base = {name: draw(value(name)) for name in draw(st.lists(names, max_size=3, unique=True))}
    spec = {"name": "prop", "kind": kind, "base": base, "replicates": draw(st.sampled_from([1, 1, 2, 3]))}
    mode = draw(st.sampled_from(["none", "grid", "zip", "cases"]))
    swept = draw(st.lists(names, min_size=least, max_size=3, unique=True))
    if mode in ("grid", "zip"):
        size = draw(st.integers(least, 4))  # zip lengths equal unless noisy
        spec["sweep"] = {mode: {name: draw(st.lists(value(name), min_size=least if noisy else size,
                                                    max_size=4 if noisy else size)) for name in swept}}
    elif mode == "cases":
        spec["sweep"] = {"cases": [{name: draw(value(name)) for name in draw(st.lists(names, max_size=2, unique=True))}
                                   for _ in range(draw(st.integers(least, 4)))]}
    return spec


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow], database=None)
@given(specs())
def test_expansion_matches_the_count_and_errors_name_a_field(body):
    model = KINDS[body["kind"]].params_model
    mode = next(iter(body.get("sweep") or {"none": 0}))
    try:
        spec = StudySpec.model_validate(body)
        cases = expand(spec, max_cases=MAX_CASES)
    except ValidationError as exc:
        errors = field_errors(exc, body["kind"])
        event(f"refused, {mode}: {errors[0]['type']}")
        assert errors, exc
        for err in errors:
            assert err["loc"] and err["loc"][0] in StudySpec.model_fields, err  # names a field of the spec
            assert err["msg"], err
        return
    event(f"accepted, {mode}" + (" (several cases)" if len(cases) > 1 else ""))
    assert len(cases) == count_cases(spec) <= MAX_CASES
    assert all(model.model_validate(c.model_dump()) == c for c in cases)  # each a valid parameter set
    assert len({c.model_dump_json() for c in cases}) == len(cases)  # none twice
    for name in spec.swept():  # what the dataset stacks along: every case carries its value
        assert all(getattr(c, name) is not None for c in cases)
