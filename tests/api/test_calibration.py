"""Calibration studies through the API in-process (real database on both backends, real Redis, no worker
listening): a submission proposes its first trials as cases, and bad blocks get a 422 naming the field."""

from __future__ import annotations

import copy
import json

import pytest
from sqlalchemy import select, update

from storage.db import session_scope
from storage.models import Case, Study

STRAIN = [0.0, 0.005, 0.01, 0.02, 0.03]
TARGET = {"confining_pressure_kpa": 99,
          "curves": {"axial_strain": STRAIN, "deviatoric_stress": [0, 8e4, 1.4e5, 2.1e5, 2.4e5],
                     "volumetric_strain": [0, 1e-3, 1.5e-3, 1e-3, 0]}}
SPEC = {"name": "cal-api", "kind": "triaxial", "base": {"n_particles": 300},
        "calibrate": {"free": {"friction_angle_deg": [20, 50], "beta_r": [0, 1]},
                      "target": [TARGET, {**TARGET, "confining_pressure_kpa": 300}],
                      "match": {"deviatoric_stress": 1, "volumetric_strain": 0.5}, "trials": 6, "parallel": 2}}


def test_a_calibration_starts_with_parallel_trials_one_case_per_target(client, auth):
    r = client.post("/api/studies", json=SPEC, headers=auth)
    assert r.status_code == 201, r.text
    body = r.json()
    assert body["state"] == "queued" and body["total"] == 12  # 6 trials × 2 targets
    cal = body["calibration"]
    assert cal["state"] == "running" and cal["proposed"] == 2 and cal["counts"] == {"running": 2}
    assert [t["number"] for t in cal["history"]] == [0, 1]
    assert len(body["cases"]) == 4
    for trial in cal["history"]:
        assert 20 <= trial["params"]["friction_angle_deg"] <= 50 and 0 <= trial["params"]["beta_r"] <= 1
        cases = [c for c in body["cases"] if c["id"] in trial["cases"]]
        assert sorted(c["params"]["confining_pressure_kpa"] for c in cases) == [99, 300]
        for case in cases:
            assert case["point"]["trial"] == trial["number"]
            assert case["params"]["friction_angle_deg"] == trial["params"]["friction_angle_deg"]
            assert case["params"]["axial_strain_max"] == 0.03  # sheared as far as the targets go
    # the free parameters are not the specimen's: one specimen per pressure, whatever the trial
    assert len({c["specimen"] for c in body["cases"]}) == 2
    again = client.get(f"/api/studies/{body['id']}").json()
    assert again["calibration"]["history"] == cal["history"]
    listed = client.get("/api/studies").json()["items"][0]
    assert listed["id"] == body["id"] and listed["calibration"] is None and listed["state"] == "queued"


def test_a_preview_counts_the_trial_budget(client, auth):
    r = client.post("/api/studies/preview", json=SPEC, headers=auth)
    assert r.status_code == 200, r.text
    assert r.json()["n_cases"] == 12 and r.json()["swept"] == ["trial", "confining_pressure_kpa"]


def test_a_csv_target_is_read_with_its_units(client, auth):
    spec = copy.deepcopy(SPEC)
    text = "# lab test\naxial strain (%),q (kPa),volumetric strain (%)\n0,0,0\n0.5,80,0.1\n1,140,0.15\n3,240,0\n"
    spec["calibrate"]["target"] = [{"confining_pressure_kpa": 99,
                                    "csv": {"text": text, "stress_unit": "kPa", "strain_unit": "%"}}]
    r = client.post("/api/studies", json=spec, headers=auth)
    assert r.status_code == 201, r.text
    curves = r.json()["spec"]["calibrate"]["target"][0]["curves"]
    assert curves["axial_strain"] == pytest.approx([0, 0.005, 0.01, 0.03])
    assert curves["deviatoric_stress"] == pytest.approx([0, 8e4, 1.4e5, 2.4e5])
    assert curves["volumetric_strain"] == pytest.approx([0, 1e-3, 1.5e-3, 0])


def _with(change):
    spec = copy.deepcopy(SPEC)
    change(spec)
    return spec


CAL = "calibrate"


@pytest.mark.parametrize("spec, where, words", [
    (_with(lambda s: s[CAL]["free"].update(friction_angle_deg=[20, 95])), [CAL, "free", "friction_angle_deg", "high"],
     "friction_angle_deg ≤ 89"),
    (_with(lambda s: s[CAL]["free"].update(beta_r=[0.5, 0.2])), [CAL, "free", "beta_r"], "below high"),
    (_with(lambda s: s[CAL]["free"].update(porosity=[0.3, 0.4])), [CAL, "free", "porosity"], "not a numeric parameter"),
    (_with(lambda s: s[CAL].update(match={"youngs_modulus": 1})), [CAL, "target", 0], "none of the matched"),
    (_with(lambda s: s[CAL]["target"][0]["curves"].update(deviatoric_stress=[0, 1e5])),
     [CAL, "target", 0, "curves"], "unequal lengths"),
    (_with(lambda s: s[CAL]["target"][0]["curves"].update(axial_strain=[0, 0.01, 0.005, 0.02, 0.03])),
     [CAL, "target", 0, "curves"], "must increase"),
    (_with(lambda s: s[CAL]["target"][0].update(curves=None, csv={"text": "axial_strain,q\n0,0\n1,oops\n",
                                                                  "stress_unit": "kPa", "strain_unit": "%"})),
     [CAL, "target", 0, "csv", "text"], "row 3 is not numeric"),
    (_with(lambda s: s[CAL]["target"][0].update(curves=None, csv="lab.csv")), [CAL, "target", 0, "csv"],
     "grainlab calibrate"),
    (_with(lambda s: s[CAL].update(trials=501)), [CAL, "trials"], "1002 cases; at most 1000"),
    (_with(lambda s: s[CAL].update(trials=5000)), [CAL, "trials"], "2 ≤ trials ≤ 1000"),
    (_with(lambda s: s["base"].update(axial_strain_max=0.01)), ["base", "axial_strain_max"], "below the targets'"),
    (_with(lambda s: s.update(sweep={"grid": {"seed": [1, 2]}})), [CAL], "not both"),
    (_with(lambda s: s.update(kind="impact", base={})), [CAL], "of the kind triaxial"),
])
def test_bad_calibrations_get_422_naming_the_field(client, auth, spec, where, words):
    r = client.post("/api/studies", json=spec, headers=auth)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert any(d["loc"] == where for d in detail), detail
    assert words in json.dumps(detail, ensure_ascii=False), detail


def test_nan_in_a_yaml_target_is_refused(client, auth):
    text = ("name: nan\nkind: triaxial\ncalibrate:\n  free: {beta_r: [0, 1]}\n  trials: 4\n"
            "  match: {deviatoric_stress: 1}\n  target:\n    - confining_pressure_kpa: 99\n"
            "      curves: {axial_strain: [0, 0.01, 0.02], deviatoric_stress: [0, .nan, 1e5]}\n")
    r = client.post("/api/studies", content=text, headers={**auth, "Content-Type": "application/yaml"})
    assert r.status_code == 422 and "NaN" in r.text, r.text


def test_the_study_list_filters_a_calibration_by_its_own_state(client, auth):
    study_id = client.post("/api/studies", json=SPEC, headers=auth).json()["id"]

    def listed(state: str) -> bool:
        r = client.get("/api/studies", params={"state": state})
        assert r.status_code == 200, r.text
        return study_id in [s["id"] for s in r.json()["items"]]

    assert listed("queued") and not listed("running")
    # a calibration finished with one failed trial: done, though its cases alone would say failed
    with session_scope() as session:
        cases = session.scalars(select(Case).where(Case.study_id == study_id).order_by(Case.id)).all()
        session.execute(update(Case).where(Case.id == cases[0].id).values(state="failed"))
        session.execute(update(Case).where(Case.id.in_([c.id for c in cases[1:]])).values(state="done"))
        session.execute(update(Study).where(Study.id == study_id).values(calibration_state="done"))
    assert client.get(f"/api/studies/{study_id}").json()["state"] == "done"
    assert listed("done") and not listed("failed") and not listed("queued")
    # still proposing after those trials: running, as the study itself says
    with session_scope() as session:
        session.execute(update(Study).where(Study.id == study_id).values(calibration_state="running"))
    assert client.get(f"/api/studies/{study_id}").json()["state"] == "running"
    assert listed("running") and not listed("done") and not listed("failed")

