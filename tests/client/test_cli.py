"""The ``grainlab`` console script: exit codes, --json, offline validate, fetch, against the live stack."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import xarray as xr
import yaml

from tests.stack import ROOT, TOKEN, free_port

from .conftest import FIG2_SPEC, TRIAXIAL_VARIABLES, small_spec

GRAINLAB = Path(sys.executable).parent / "grainlab"


def cli_env(url: str | None = None, token: str | None = TOKEN, **extra: str) -> dict[str, str]:
    """The environment of a ``grainlab`` run: none of the caller's GRAINLAB_URL/PORT/API_TOKEN, and
    this checkout's code first on the path (the installed script may belong to another checkout)."""
    env = {k: v for k, v in os.environ.items() if k not in ("GRAINLAB_URL", "GRAINLAB_PORT", "GRAINLAB_API_TOKEN")}
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    if url:
        env["GRAINLAB_URL"] = url
    if token is not None:
        env["GRAINLAB_API_TOKEN"] = token
    return {**env, **extra}


def run(*args: str, url: str | None = None, token: str | None = TOKEN, cwd: Path = ROOT,
        timeout: float = 300, **env: str) -> subprocess.CompletedProcess:
    """Run the installed ``grainlab`` script (``python -m client.cli`` if it is not installed);
    ``env`` adds variables (``GRAINLAB_PORT="8123"``)."""
    argv = [str(GRAINLAB)] if GRAINLAB.exists() else [sys.executable, "-m", "client.cli"]
    return subprocess.run([*argv, *args], cwd=cwd, env=cli_env(url, token, **env), capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture
def small_file(tmp_path) -> Path:
    path = tmp_path / "small.yaml"
    path.write_text(yaml.safe_dump({**FIG2_SPEC, "name": "cli-small"}))
    return path


def test_help_documents_exit_codes():
    out = run("--help")
    assert out.returncode == 0
    for line in ("0  success", "1  a waited-for study", "2  usage", "3  connection"):
        assert line in out.stdout
    assert run().returncode == 2  # no command: usage error


@pytest.mark.parametrize("name,n_cases", [("demo-triaxial.yaml", 2), ("paper-triaxial.yaml", 6),
                                          ("calibration-triaxial.yaml", 16), ("demo-impact.yaml", 4),
                                          ("paper-impact.yaml", 8), ("paper-impact-fast.yaml", 8),
                                          ("validation-impact.yaml", 8)])
def test_validate_study_files_offline(name, n_cases):
    dead = f"http://127.0.0.1:{free_port()}"  # offline: no API involved
    out = run("validate", f"studies/{name}", url=dead)
    assert out.returncode == 0, out.stderr
    assert f"{n_cases} case(s)" in out.stdout
    data = json.loads(run("--json", "validate", f"studies/{name}", url=dead).stdout)
    assert data["ok"] and data["n_cases"] == n_cases


def study_file(name: str) -> dict:
    return yaml.safe_load((ROOT / "studies" / name).read_text())


def table2_cases(spec: dict) -> list[tuple[float, float, float]]:
    """A Table 2 study's cases as (R_b, V, β_r), in the file's order."""
    return [(c["projectile_radius_m"], c["impact_velocity_m_s"], c["beta_r"]) for c in spec["sweep"]["cases"]]


def test_paper_study_is_fig3():
    spec = study_file("paper-triaxial.yaml")
    assert spec["base"]["n_particles"] == 10000
    assert spec["sweep"]["grid"] == {"confining_pressure_kpa": [99, 200, 300], "beta_r": [0.0, 0.2]}


def test_paper_impact_study_is_table2_with_the_long_cases_first():
    """Table 2's four (R_b, V) tests, each with and without rolling resistance, on the paper's
    layer. The cases with rolling resistance come first: the workers take a study's cases in
    its order, and those are the longest (bench/README.md, "Full scale")."""
    spec = study_file("paper-impact.yaml")
    assert spec["base"]["layer_size_m"] == [20.0, 20.0, 3.89]
    cases = table2_cases(spec)
    tests = {(0.5, 10.0), (0.7, 10.0), (0.5, 20.0), (0.5, 16.6)}
    assert sorted(cases) == sorted((r, v, b) for r, v in tests for b in (0.0, 0.2))
    assert [b for _, _, b in cases] == [0.2] * 4 + [0.0] * 4


def test_paper_impact_fast_study_is_table2_at_the_stable_time_step():
    """The same layer and eight cases as paper-impact.yaml, without the fine phase: the one
    difference is fine_phase_s 0 (bench/README.md, "Full scale")."""
    default, fast = study_file("paper-impact.yaml"), study_file("paper-impact-fast.yaml")
    assert fast["base"] == {**default["base"], "fine_phase_s": 0.0}
    assert "fine_phase_s" not in default["base"]
    cases = table2_cases(fast)
    assert sorted(cases) == sorted(table2_cases(default))
    assert [b for _, _, b in cases] == [0.2] * 4 + [0.0] * 4


def test_closed_pipe_ends_quietly():
    """`grainlab --json ... | head`: the reader is gone before the output is written."""
    argv = [str(GRAINLAB)] if GRAINLAB.exists() else [sys.executable, "-m", "client.cli"]
    proc = subprocess.Popen([*argv, "--json", "validate", "studies/paper-triaxial.yaml"], cwd=ROOT, env=cli_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the only reader: every write of the child now fails with EPIPE
    stderr = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 141, stderr
    assert stderr == ""


def test_validate_invalid_file_names_field_and_range(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nkind: triaxial\nbase: {n_particles: 300}\n"
                   "sweep: {grid: {beta_r: [0.0, 12]}}\n")
    out = run("validate", str(bad))
    assert out.returncode == 2
    assert "sweep.grid.beta_r.1" in out.stderr and "0.0 ≤ beta_r ≤ 10.0" in out.stderr
    data = json.loads(run("validate", str(bad), "--json").stdout)
    assert not data["ok"] and data["errors"][0]["loc"] == ["sweep", "grid", "beta_r", 1]

    kind = tmp_path / "kind.json"
    kind.write_text(json.dumps({"name": "k", "kind": "shear-box"}))
    out = run("validate", str(kind))
    assert out.returncode == 2 and "kind" in out.stderr and "triaxial" in out.stderr

    broken = tmp_path / "broken.yaml"
    broken.write_text("name: [unclosed\n")
    assert run("validate", str(broken)).returncode == 2
    assert run("validate", str(tmp_path / "missing.yaml")).returncode == 2


def test_submit_wait_status_fetch(stack, done_study, small_file, tmp_path):
    # the form `make demo` uses: global --url before the command, --wait after the file
    out = run("--url", stack.url, "submit", str(small_file), "--wait")
    assert out.returncode == 0, out.stderr
    assert "submitted study" in out.stdout and "done" in out.stdout

    out = run("submit", str(small_file), "--wait", "--json", url=stack.url)
    assert out.returncode == 0, out.stderr
    study = json.loads(out.stdout)
    assert study["state"] == "done" and study["total"] == 2

    # the same file again: both cases are reused, unless --rerun asks for them to run again
    out = run("submit", str(small_file), url=stack.url)
    assert out.returncode == 0 and "2 reused from earlier runs" in out.stdout, out.stdout
    out = run("submit", str(small_file), "--rerun", "--wait", "--json", url=stack.url)
    assert out.returncode == 0, out.stderr
    rerun = json.loads(out.stdout)
    assert rerun["state"] == "done" and rerun["total"] == 2
    cases = json.loads(run("status", str(rerun["id"]), "--json", url=stack.url).stdout)["cases"]
    assert [c["cache_hit"] for c in cases] == [False, False] and all(c["attempts"] for c in cases)
    broken = tmp_path / "broken.yaml"
    broken.write_text("name: [unclosed\n")
    out = run("submit", str(broken), "--rerun", url=stack.url)
    assert out.returncode == 2 and "not valid YAML" in out.stderr, out.stderr

    out = run("status", url=stack.url)
    assert out.returncode == 0 and "STATE" in out.stdout.splitlines()[0]
    assert any(line.split()[0] == str(study["id"]) for line in out.stdout.splitlines()[2:])
    listed = json.loads(run("status", "--json", url=stack.url).stdout)
    assert study["id"] in [s["id"] for s in listed]

    out = run("status", str(study["id"]), url=stack.url)
    assert out.returncode == 0 and "beta_r" in out.stdout and "done" in out.stdout
    detail = json.loads(run("status", str(study["id"]), "--json", url=stack.url).stdout)
    assert len(detail["cases"]) == 2

    out = run("wait", str(study["id"]), "--json", url=stack.url)
    assert out.returncode == 0 and json.loads(out.stdout)["state"] == "done"

    target = tmp_path / "out" / "study.nc"
    out = run("fetch", str(study["id"]), "-o", str(target), url=stack.url)
    assert out.returncode == 0, out.stderr
    with xr.open_dataset(target) as ds:
        assert all(name in ds for name in TRIAXIAL_VARIABLES)
        assert ds.sel(beta_r=0.2)["deviatoric_stress"].dims == ("axial_strain",)

    case_id = detail["cases"][0]["id"]
    out = run("fetch", str(case_id), "--case", "-o", str(tmp_path / "case.nc"), "--json", url=stack.url)
    assert out.returncode == 0 and json.loads(out.stdout)["bytes"] > 0
    with xr.open_dataset(tmp_path / "case.nc") as ds:
        assert "step" in ds.dims


def test_api_errors_exit_2(stack, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(small_spec("cli-bad", confining_pressure_kpa=0.5)))
    out = run("submit", str(bad), url=stack.url)
    assert out.returncode == 2
    assert "base.confining_pressure_kpa" in out.stderr and "1.0 ≤ confining_pressure_kpa" in out.stderr
    out = run("--json", "submit", str(bad), url=stack.url)
    assert out.returncode == 2 and json.loads(out.stdout)["status"] == 422

    assert run("status", "987654", url=stack.url).returncode == 2
    assert run("fetch", "987654", "-o", str(tmp_path / "x.nc"), url=stack.url).returncode == 2
    assert not (tmp_path / "x.nc").exists()
    out = run("cancel", "1", url=stack.url, token="wrong-token")
    assert out.returncode == 2 and "401" in out.stderr


def test_unreachable_server_exits_3():
    out = run("--retries", "1", "status", url=f"http://127.0.0.1:{free_port()}")
    assert out.returncode == 3 and "cannot reach" in out.stderr
    out = run("status", "--json", "--retries", "0", url=f"http://127.0.0.1:{free_port()}")
    assert out.returncode == 3 and json.loads(out.stdout)["error"] == "server"


def test_cancelled_study_exits_1_and_retry(stack, tmp_path):
    path = tmp_path / "cancel.yaml"
    path.write_text(yaml.safe_dump(small_spec("cli-cancel", seed=202)))
    study = json.loads(run("submit", str(path), "--json", url=stack.url).stdout)
    out = run("cancel", str(study["id"]), "--json", url=stack.url)
    assert out.returncode == 0 and json.loads(out.stdout)["cancelled"]
    out = run("wait", str(study["id"]), "--interval", "0.3", url=stack.url)
    assert out.returncode == 1 and "cancelled" in out.stderr
    case_id = study["cases"][0]["id"]
    out = run("retry", str(case_id), url=stack.url)
    assert out.returncode == 0 and f"case {case_id}" in out.stdout
    assert run("retry", str(case_id), url=stack.url).returncode == 2  # queued: not retryable (409)
    run("cancel", str(study["id"]), url=stack.url)


def test_grainlab_port_alone_reaches_the_local_stack(stack):
    """`GRAINLAB_PORT=N make up` then `grainlab status` in the same shell: the port is enough."""
    out = run("--json", "status", GRAINLAB_PORT=str(stack.port))
    assert out.returncode == 0, out.stderr
    assert isinstance(json.loads(out.stdout), list)
    # GRAINLAB_URL, when set, wins over the port
    dead = f"http://127.0.0.1:{free_port()}"
    out = run("--retries", "0", "status", url=dead, GRAINLAB_PORT=str(stack.port))
    assert out.returncode == 3 and dead in out.stderr


POROSITY_WARNING = "target porosity 0.3730 not reached: 0.4050 with frictionless compaction"


def test_wait_ends_with_each_cases_warnings(stack, tmp_path):
    """Issue 33: the simulations' warnings were only in summary.warnings. `grainlab wait` and
    `grainlab submit --wait` end by printing them, case by case (the study is seeded with
    synthetic results, no YADE run; its resubmission is answered from the cache)."""
    from devkit import synthetic

    grid, base = {"beta_r": [0.0, 0.2]}, {"seed": 4343}
    study_id, ids = synthetic.seed_into(stack.env, "cli-warnings", grid, base, warnings={1: [POROSITY_WARNING]})
    out = run("wait", str(study_id), url=stack.url)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert "1 warning(s) in 1 case(s):" in lines
    assert f"  case {ids[1]} (beta_r=0.2): {POROSITY_WARNING}" in lines
    assert not any(f"case {ids[0]} " in line for line in lines)  # the case without warnings is not listed

    path = tmp_path / "warned.yaml"
    path.write_text(yaml.safe_dump({"name": "cli-warnings-again", "kind": "triaxial",
                                    "base": {**synthetic.BASE, **base}, "sweep": {"grid": grid}}))
    out = run("submit", str(path), "--wait", url=stack.url)
    assert out.returncode == 0, out.stderr
    assert "2 reused from earlier runs" in out.stdout and POROSITY_WARNING in out.stdout.splitlines()[-1]
    data = json.loads(run("submit", str(path), "--wait", "--json", url=stack.url).stdout)
    assert [w["warnings"] for w in data["warnings"]] == [[POROSITY_WARNING]]
