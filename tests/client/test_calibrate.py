"""`grainlab calibrate` and ``Client.calibration`` against the live stack: a lab CSV next to the study
file inlined with its units, a calibration followed to the end, its best trial and its dataset.

Kept small: 300 particles sheared to 3 %, 4 trials two at a time (about a minute on two cores).
"""

from __future__ import annotations

import re

import numpy as np
import pytest
import xarray as xr
import yaml

from client.api import CalibrationResult, GrainlabError
from devkit import synthetic
from tests.stack import ROOT, free_port

from .conftest import AXIAL_STRAIN_MAX, N_PARTICLES
from .test_cli import run

FREE = {"friction_angle_deg": [20, 50], "beta_r": [0.0, 1.0]}
STRAIN_PCT = np.linspace(0.0, 100 * AXIAL_STRAIN_MAX, 13)


def lab_csv() -> str:
    """A plausible drained test of a dense sand at 99 kPa, in kPa and %: q rising to about 300 kPa by 3 %."""
    q = 310 * (1 - np.exp(-STRAIN_PCT / 0.8))
    ev = 0.25 * STRAIN_PCT - 0.06 * STRAIN_PCT ** 2
    rows = [f"{e:.2f},{s:.2f},{v:.4f}" for e, s, v in zip(STRAIN_PCT, q, ev)]
    return "# lab test, drained, 99 kPa\naxial_strain_pct,deviatoric_stress_kpa,volumetric_strain_pct\n" + \
        "\n".join(rows) + "\n"


def study_file(folder, name: str = "cli-calibration", **target) -> dict:
    """A calibration study file in ``folder`` whose target reads lab/test.csv; ``target`` overrides its keys
    (None removes one)."""
    (folder / "lab").mkdir(exist_ok=True)
    (folder / "lab" / "test.csv").write_text(lab_csv())
    entry = {"confining_pressure_kpa": 99, "csv": "lab/test.csv", "stress_unit": "kPa", "strain_unit": "%",
             **target}
    spec = {"name": name, "kind": "triaxial",
            "base": {"n_particles": N_PARTICLES, "seed": 31, "axial_strain_max": AXIAL_STRAIN_MAX},
            "calibrate": {"free": FREE, "target": [{k: v for k, v in entry.items() if v is not None}],
                          "match": {"deviatoric_stress": 1.0, "volumetric_strain": 0.5}, "trials": 4,
                          "parallel": 2}}
    (folder / "study.yaml").write_text(yaml.safe_dump(spec, sort_keys=False))
    return spec


@pytest.fixture(scope="module")
def calibrated(stack, tmp_path_factory) -> tuple[object, int]:
    """`grainlab calibrate FILE --wait` run once from another directory: (its result, the study id)."""
    folder = tmp_path_factory.mktemp("calibrate")
    study_file(folder)
    out = run("calibrate", str(folder / "study.yaml"), "--wait", url=stack.url, cwd=tmp_path_factory.mktemp("cwd"),
              timeout=900)
    found = re.search(r"submitted calibration study (\d+)", out.stdout)
    assert found, f"no study id in {out.stdout!r}; stderr {out.stderr}"
    return out, int(found.group(1))


def test_calibrate_inlines_the_csv_and_prints_the_best(stack, calibrated):
    out, study_id = calibrated
    assert out.returncode == 0, out.stderr
    with stack.client() as c:
        study = c.get(f"/api/studies/{study_id}").json()
    cal = study["calibration"]
    assert study["state"] == "done" and cal["counts"] == {"done": 4}
    # the file's kPa and % reached the service as SI curves, read relative to the study file
    (target,) = study["spec"]["calibrate"]["target"]
    assert target["csv"] is None and target["confining_pressure_kpa"] == 99
    assert np.allclose(target["curves"]["axial_strain"], STRAIN_PCT / 100)
    assert 295e3 < max(target["curves"]["deviatoric_stress"]) < 310e3
    best = cal["best"]
    params = ", ".join(f"{k}={v:.4g}" for k, v in best["params"].items())
    assert f"best trial {best['number']}: misfit {best['misfit']:.4g}, {params}" in out.stdout
    assert best["misfit"] == min(t["misfit"] for t in cal["history"])
    # the table: one row per trial, the best marked
    rows = [line.split() for line in out.stdout.splitlines() if re.match(r"^\d+( \*)?\s+(done|failed|cancelled)", line)]
    assert [r[0] for r in rows] == ["0", "1", "2", "3"]
    assert [r for r in rows if r[1] == "*"] == [[str(best["number"]), "*", "done",
                                                 *[f"{v:.4g}" for v in best["params"].values()],
                                                 f"{best['misfit']:.4g}", *map(str, best["cases"])]]
    # `status ID` says the best too
    status = run("status", str(study_id), url=stack.url)
    assert status.returncode == 0 and f"best trial {best['number']}: misfit" in status.stdout


@pytest.mark.parametrize("missing", ["stress_unit", "strain_unit"])
def test_a_missing_unit_is_named_before_anything_is_sent(tmp_path, missing):
    study_file(tmp_path, **{missing: None})
    out = run("calibrate", str(tmp_path / "study.yaml"), url=f"http://127.0.0.1:{free_port()}")  # nothing listens
    assert out.returncode == 2
    assert missing in out.stderr and "calibrate.target.0" in out.stderr and "lab/test.csv" in out.stderr
    assert "cannot reach" not in out.stderr


def test_an_unreadable_csv_and_a_sweep_are_usage_errors(tmp_path):
    dead = f"http://127.0.0.1:{free_port()}"
    study_file(tmp_path, csv="lab/none.csv")
    out = run("calibrate", str(tmp_path / "study.yaml"), url=dead)
    assert out.returncode == 2 and "none.csv" in out.stderr and "cannot read" in out.stderr
    (tmp_path / "sweep.yaml").write_text(yaml.safe_dump({"name": "s", "kind": "triaxial",
                                                         "sweep": {"grid": {"beta_r": [0.0, 0.2]}}}))
    out = run("calibrate", str(tmp_path / "sweep.yaml"), url=dead)
    assert out.returncode == 2 and "no calibrate block" in out.stderr


def test_client_calibration_gives_the_best_and_the_dataset(gl, calibrated, tmp_path):
    _, study_id = calibrated
    cal = gl.study(study_id)["calibration"]
    result = gl.calibration(study_id, tmp_path / "cal.nc")
    assert isinstance(result, CalibrationResult)
    assert result.best == cal["best"]["params"] and set(result.best) == set(FREE)
    assert result.misfit == cal["best"]["misfit"] == min(result.history)
    assert result.history == [t["misfit"] for t in sorted(cal["history"], key=lambda t: t["number"])]
    assert result.path == tmp_path / "cal.nc" and result.path.is_file()
    ds = result.dataset
    assert isinstance(ds, xr.Dataset) and ds.misfit.dims == ("trial",)
    assert list(ds.trial.values) == [0, 1, 2, 3]
    best = ds.misfit.sel(trial=cal["best"]["number"])
    assert float(best) == pytest.approx(result.misfit, rel=1e-6)
    for name, value in result.best.items():  # the free parameters are coordinates along trial
        assert ds[name].dims == ("trial",) and float(ds[name].sel(trial=cal["best"]["number"])) == pytest.approx(value)
    assert float(ds.target_confining_pressure_kpa[0]) == 99
    assert np.nanmax(ds.target_deviatoric_stress.values) == pytest.approx(
        max(gl.study(study_id)["spec"]["calibrate"]["target"][0]["curves"]["deviatoric_stress"]))
    # without a path: read from a temporary file, the same data
    again = gl.calibration(study_id)
    assert again.path is None and again.dataset.misfit.equals(ds.misfit)


def test_client_calibration_of_a_sweep_says_so(gl, stack):
    study_id, _ = synthetic.seed_into(stack.env, "client-not-calibration", {"beta_r": [0.0, 0.2]}, {"seed": 4646})
    with pytest.raises(GrainlabError, match="is a sweep, not a calibration"):
        gl.calibration(study_id)


README = (ROOT / "README.md").read_text()
README_SECTION = README.partition("## Calibrating against lab tests")[2].partition("\n## ")[0]


def test_the_readme_calibration_file_validates_with_its_csv(tmp_path):
    """The README's study file, its CSV where the file says: `grainlab validate` reads it as `calibrate` does."""
    text = re.search(r"```yaml\n(.*?)```", README_SECTION, re.S).group(1)
    spec = yaml.safe_load(text)
    (tmp_path / "my-sand.yaml").write_text(text)
    csv = tmp_path / spec["calibrate"]["target"][0]["csv"]
    csv.parent.mkdir(parents=True)
    csv.write_text(lab_csv())
    out = run("validate", str(tmp_path / "my-sand.yaml"), url=f"http://127.0.0.1:{free_port()}")
    assert out.returncode == 0, out.stderr
    assert "40 trials × 1 target(s) = 40 case(s)" in out.stdout
    csv.unlink()
    out = run("validate", str(tmp_path / "my-sand.yaml"), url=f"http://127.0.0.1:{free_port()}")
    assert out.returncode == 2 and "drained-99.csv" in out.stderr


def test_the_readme_python_lines_run(stack, calibrated, monkeypatch):
    _, study_id = calibrated
    code = re.search(r"From Python:\n\n```python\n(.*?)```", README_SECTION, re.S).group(1)
    monkeypatch.setenv("GRAINLAB_URL", stack.url)
    namespace: dict = {}
    exec(code.replace("(12)", f"({study_id})"), namespace)
    cal = namespace["cal"]
    assert isinstance(cal, CalibrationResult) and cal.best and cal.dataset.misfit.dims == ("trial",)


def test_the_ready_calibration_study_validates_with_its_csv():
    """studies/calibration-ticino-like.yaml names its CSV beside it (studies/targets/), read from any cwd."""
    out = run("validate", str(ROOT / "studies" / "calibration-ticino-like.yaml"), url=f"http://127.0.0.1:{free_port()}",
              cwd=ROOT / "docs")
    assert out.returncode == 0, out.stderr
    assert "16 trials × 1 target(s) = 16 case(s), free: friction_angle_deg, beta_r" in out.stdout
