"""One contract with the YADE child: job.json carries every parameter, the scripts read nothing else.

The scripts read no environment variable that could change a figure (only the timing file's
name, plumbing), hold no defaults, and read exactly their kind's parameters: a job file that
lacks one or carries one they do not know is refused with EXIT_BAD_INPUT and the field's
name (checked with real YADE children; skipped without yade).
"""

from __future__ import annotations

import ast
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from simulations import KINDS
from simulations.base import SCRIPTS, MaterialParams
from simulations.runner import child_env, command, write_job

from .test_declared_units import script_sources

# what the scripts may read from their environment: where to write the engines' timings
# (bench/bench_profile.py), which cannot change a figure
ALLOWED_ENVIRONMENT = {"GRAINLAB_TIMING"}
# GRAINLAB_ names a script may spell: the timing file's variable and the progress lines' prefix
ALLOWED_NAMES = ALLOWED_ENVIRONMENT | {"GRAINLAB_PROGRESS"}
EXIT_BAD_INPUT = 2   # yade_job.EXIT_BAD_INPUT


def script_files() -> list[Path]:
    return sorted(SCRIPTS.rglob("*.py"))


def _environment_reads(tree: ast.AST) -> list[tuple[int, str | None]]:
    """(line, variable) of every os.environ.get(X), os.environ[X], os.getenv(X) and
    environ.get(X); the variable is None when it is not a literal string."""
    def literal(node):
        return node.value if isinstance(node, ast.Constant) and isinstance(node.value, str) else None

    def is_environ(node):
        return ast.unparse(node) in ("os.environ", "environ")

    reads = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            func = node.func
            if (isinstance(func, ast.Attribute) and func.attr in ("get", "pop", "setdefault")
                    and is_environ(func.value)) or ast.unparse(func) in ("os.getenv", "getenv"):
                reads.append((node.lineno, literal(node.args[0]) if node.args else None))
        elif isinstance(node, ast.Subscript) and is_environ(node.value):
            reads.append((node.lineno, literal(node.slice)))
    return reads


def test_the_scripts_read_only_plumbing_from_their_environment():
    found = {}
    for path in script_files():
        for line, name in _environment_reads(ast.parse(path.read_text())):
            found[f"{path.name}:{line}"] = name
    assert found, "no environment read found at all: the parser no longer sees them"
    assert set(found.values()) <= ALLOWED_ENVIRONMENT, (
        f"the scripts read {found}; anything that can change a figure goes through job.json "
        "(a parameter of simulations/<kind>.py)")


def test_the_scripts_spell_no_other_grainlab_variable():
    spelled = {(path.name, name) for path in script_files()
               for name in re.findall(r"GRAINLAB_[A-Z0-9_]+", path.read_text())}
    assert {name for _, name in spelled} <= ALLOWED_NAMES, sorted(spelled)


def test_the_parser_sees_every_form_of_environment_read():
    source = ("import os\nfrom os import environ\na = os.environ.get('A')\nb = os.environ['B']\n"
              "c = os.getenv('C', '1')\nd = environ.get(name)\n")
    assert [name for _, name in _environment_reads(ast.parse(source))] == ["A", "B", "C", None]


def _assigned(path: Path, name: str) -> ast.expr:
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Assign) and ast.unparse(node.targets[0]) == name:
            return node.value
    raise AssertionError(f"{path.name} assigns no {name}")


def script_params(kind) -> tuple[str, ...]:
    """The PARAMS name list of the kind's entry script, read from its source: yade_job's
    MATERIAL_PARAMS and the kind's own names."""
    value = _assigned(kind.script_path, "PARAMS")
    assert isinstance(value, ast.BinOp) and ast.unparse(value.left) == "yj.MATERIAL_PARAMS", ast.unparse(value)
    return ast.literal_eval(_assigned(SCRIPTS / "yade_job.py", "MATERIAL_PARAMS")) + ast.literal_eval(value.right)


def test_the_shared_name_list_is_the_material_parameters():
    names = ast.literal_eval(_assigned(SCRIPTS / "yade_job.py", "MATERIAL_PARAMS"))
    assert set(names) == set(MaterialParams.model_fields) and len(names) == len(set(names))


@pytest.mark.parametrize("name", sorted(KINDS))
def test_the_script_reads_exactly_the_kinds_parameters(name):
    kind = KINDS[name]
    names = script_params(kind)
    assert len(names) == len(set(names))
    assert set(names) == set(kind.params_model.model_fields)
    assert set(kind.specimen_fields) <= set(names)


@pytest.mark.parametrize("name", sorted(KINDS))
def test_the_scripts_hold_no_defaults_of_their_own(name):
    for source in script_sources(KINDS[name]):
        for stale in ("DEFAULTS", "PREP_PARAMS", "LAYER_PARAMS", "params_key", "params.get(", "P.get("):
            assert stale not in source, stale


def test_the_job_file_carries_every_validated_parameter_and_the_specimen_key(tmp_path):
    kind = KINDS["impact"]
    given = {"layer_size_m": [2.0, 2.0, 0.9], "deposition_method": "plain"}
    job = json.loads(write_job(kind=kind, params=given, mode="prepare", specimen_path=tmp_path / "layer.yade.gz",
                               output_dir=tmp_path).read_text())
    model = kind.validate(given)
    assert job["params"] == model.model_dump(mode="json")
    assert set(job["params"]) == set(kind.params_model.model_fields)
    assert job["params"]["deposition_max_dt_pwave"] == 0.5 and job["params"]["deposition_damping"] == 0.7
    assert job["specimen_key"] == kind.specimen_key(model) and job["specimen_fields"] == list(kind.specimen_fields)


# ------------------------------------------------------------- bad job files, real children

def _run_child(kind, job: dict, work: Path) -> subprocess.CompletedProcess:
    path = work / "job.json"
    path.write_text(json.dumps(job))
    return subprocess.run(command(kind=kind, job_path=path), env=child_env(), capture_output=True, text=True,
                          timeout=120, stdin=subprocess.DEVNULL)


SMALL = {"triaxial": {"n_particles": 300, "axial_strain_max": 0.01},
         "impact": {"layer_size_m": [2.0, 2.0, 0.9], "projectile_radius_m": 0.3, "duration_s": 0.01}}


def _good_job(kind, tmp_path: Path) -> dict:
    out = tmp_path / "out"
    path = write_job(kind=kind, params=SMALL[kind.name], mode="run", specimen_path=out / "specimen.yade.gz",
                     output_dir=out)
    return json.loads(path.read_text())


@pytest.mark.skipif(shutil.which("yade") is None, reason="yade not installed")
@pytest.mark.parametrize("name", sorted(KINDS))
def test_a_job_missing_a_parameter_is_refused_naming_it(name, tmp_path):
    kind = KINDS[name]
    job = _good_job(kind, tmp_path)
    del job["params"]["beta_r"]
    proc = _run_child(kind, job, tmp_path)
    assert proc.returncode == EXIT_BAD_INPUT, proc.stderr[-2000:]
    assert "lacks 'beta_r'" in proc.stderr, proc.stderr[-2000:]
    assert not (Path(job["output_dir"]) / "result.json").exists()


@pytest.mark.skipif(shutil.which("yade") is None, reason="yade not installed")
@pytest.mark.parametrize("name", sorted(KINDS))
def test_a_job_with_an_unknown_parameter_is_refused_naming_it(name, tmp_path):
    kind = KINDS[name]
    job = _good_job(kind, tmp_path)
    job["params"]["time_step_factor"] = 0.5
    proc = _run_child(kind, job, tmp_path)
    assert proc.returncode == EXIT_BAD_INPUT, proc.stderr[-2000:]
    assert "'time_step_factor', which this script does not know" in proc.stderr, proc.stderr[-2000:]
    assert not (Path(job["output_dir"]) / "result.json").exists()


@pytest.mark.skipif(shutil.which("yade") is None, reason="yade not installed")
def test_a_job_file_that_is_not_json_is_refused(tmp_path):
    kind = KINDS["triaxial"]
    path = tmp_path / "job.json"
    path.write_text('{"params": {')
    proc = subprocess.run(command(kind=kind, job_path=path), env=child_env(), capture_output=True, text=True,
                          timeout=120, stdin=subprocess.DEVNULL)
    assert proc.returncode == EXIT_BAD_INPUT and "cannot read" in proc.stderr, proc.stderr[-2000:]


@pytest.mark.skipif(shutil.which("yade") is None, reason="yade not installed")
def test_a_job_whose_threads_differ_from_yades_is_refused(tmp_path):
    # the thread count moves a run's last digits (simulations/IDENTITY.md): the job and -j must agree
    kind = KINDS["triaxial"]
    job = _good_job(kind, tmp_path)
    assert job["threads"] == 1
    job["threads"] = 2
    proc = _run_child(kind, job, tmp_path)   # yade -j 1
    assert proc.returncode == EXIT_BAD_INPUT, proc.stderr[-2000:]
    assert "threads is 2, but YADE runs 1" in proc.stderr, proc.stderr[-2000:]


@pytest.mark.skipif(shutil.which("yade") is None, reason="yade not installed")
@pytest.mark.parametrize("key", ["checkpoint_dir", "checkpoint_interval_s", "checkpoint_max_share",
                                 "checkpoint_keep", "physics_version"])
def test_a_job_lacking_a_checkpoint_key_is_refused_naming_it(key, tmp_path):
    kind = KINDS["triaxial"]
    job = _good_job(kind, tmp_path)
    del job[key]
    proc = _run_child(kind, job, tmp_path)
    assert proc.returncode == EXIT_BAD_INPUT, proc.stderr[-2000:]
    assert f"lacks {key!r}" in proc.stderr, proc.stderr[-2000:]


@pytest.mark.skipif(shutil.which("yade") is None, reason="yade not installed")
def test_a_job_with_a_checkpoint_interval_not_above_zero_is_refused(tmp_path):
    kind = KINDS["triaxial"]
    job = _good_job(kind, tmp_path)
    job["checkpoint_interval_s"] = 0
    proc = _run_child(kind, job, tmp_path)
    assert proc.returncode == EXIT_BAD_INPUT, proc.stderr[-2000:]
    assert "checkpoint_interval_s must be a number > 0, got 0" in proc.stderr, proc.stderr[-2000:]


def test_write_job_states_where_and_how_often_the_child_checkpoints(tmp_path):
    kind = KINDS["triaxial"]
    job = _good_job(kind, tmp_path)
    assert job["checkpoint_dir"] == ""   # none unless asked for
    assert job["checkpoint_interval_s"] > 0 and job["physics_version"] == kind.physics_version
    asked = write_job(kind=kind, params=SMALL["triaxial"], mode="run", specimen_path=tmp_path / "s.yade.gz",
                      output_dir=tmp_path / "asked", checkpoint_dir=tmp_path / "ck")
    assert json.loads(asked.read_text())["checkpoint_dir"] == str(tmp_path / "ck")
    with pytest.raises(ValueError, match="checkpoint_interval_s"):
        write_job(kind=kind, params=SMALL["triaxial"], mode="run", specimen_path=tmp_path / "s.yade.gz",
                  output_dir=tmp_path, checkpoint_interval_s=0)


def test_the_stop_protocol_is_the_same_on_both_sides():
    """The stop request's file name and exit code, as runner.py and yade_job.py each state them."""
    import ast

    from simulations import runner
    from simulations.base import SCRIPTS
    tree = ast.parse((SCRIPTS / "yade_job.py").read_text())
    child = {t.id: node.value.value for node in tree.body if isinstance(node, ast.Assign)
             for t in node.targets if isinstance(t, ast.Name) and isinstance(node.value, ast.Constant)}
    assert (child["STOP_REQUEST"], child["EXIT_STOPPED"]) == (runner.STOP_REQUEST, runner.EXIT_STOPPED)
