"""Schemathesis hooks for grainlab (loaded through SCHEMATHESIS_HOOKS by tests/reliability/fuzz.py).

A study body can satisfy the published JSON schema and still break a rule JSON Schema cannot state:
zip lists of equal lengths, the case limit, cases identical once defaults are filled, replicate
seeds past the largest seed, a kind's cross-field rules (an impact layer's particle count, a
triaxial box that cannot hold its grains at their radius), and a calibrate block's rules between its
parts and the kind.
For the two study operations the stock ``positive_data_acceptance`` is replaced by this check: a
schema-valid body is accepted, or refused only for one of those rules, by name. Any other 422 means the schema and the validator disagree.
"""

from __future__ import annotations

import schemathesis

STUDY_BODIES = {"POST /api/studies", "POST /api/studies/preview"}
RULES_BEYOND_THE_SCHEMA = {"too_many_cases", "zip_lengths", "sweep_duplicate", "value_error", "replicate_seed",
                           "box_does_not_fit",
                           # a calibrate block's cross-field rules (simulations/calibration.py): free names and
                           # bounds against the kind's parameters, matched names against the targets, a target's
                           # curves (equal lengths, increasing strain, a CSV that parses and is not a file name)
                           "calibrate_kind", "calibrate_sweep", "calibrate_replicates", "free_unknown",
                           "free_pressure", "free_bounds", "free_in_base", "pressure_in_base", "match_unknown",
                           "match_missing", "target_unmatched", "scalar_unknown", "target_duplicate",
                           "strain_short", "target_curves",
                           "too_many_errors"}  # the count of errors past the first 50


@schemathesis.check
def study_accepted_unless_a_rule_beyond_the_schema(ctx, response, case):
    meta = case.meta
    if case.operation.label not in STUDY_BODIES or meta is None or not meta.generation.mode.is_positive:
        return None
    if response.status_code != 422:
        return None
    detail = response.json().get("detail")
    if not isinstance(detail, list):
        raise AssertionError(f"a schema-valid study got a 422 without field errors: {detail!r}"[:500])
    other = [d for d in detail if d.get("type") not in RULES_BEYOND_THE_SCHEMA]
    if other:
        raise AssertionError(f"a schema-valid study was refused for a rule the schema states: {other[:3]}"[:1000])
    return None
