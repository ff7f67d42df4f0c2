"""A case's identity: what its hash covers (kind, parameters, physics version, YADE version) and
what it does not (the bytes of the YADE scripts)."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import sys
from pathlib import Path

import simulations
from simulations import KINDS

ROOT = Path(__file__).resolve().parents[2]
YADE = "2023.02a"

# every kind's case and specimen hash at its defaults, printed as JSON by a fresh interpreter
HASHES = """
import json, simulations
print(json.dumps({"file": simulations.__file__, "hashes": {
    name: [kind.case_hash(kind.validate({}), yade_version=%r), kind.specimen_hash(kind.validate({}), yade_version=%r)]
    for name, kind in simulations.KINDS.items()}}))
""" % (YADE, YADE)


def _hashes(root: Path) -> dict:
    out = subprocess.run([sys.executable, "-c", HASHES], cwd=root, env={"PYTHONPATH": str(root)},
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def test_hash_covers_the_physics_version_and_the_yade_version():
    for kind in KINDS.values():
        params = kind.validate({})
        bumped = dataclasses.replace(kind, physics_version=kind.physics_version + 1)
        hashes = {kind.case_hash(params, yade_version=YADE), kind.case_hash(params, yade_version="2024.1"),
                  bumped.case_hash(params, yade_version=YADE)}
        specimens = {kind.specimen_hash(params, yade_version=YADE), kind.specimen_hash(params, yade_version="2024.1"),
                     bumped.specimen_hash(params, yade_version=YADE)}
        assert len(hashes) == 3 and len(specimens) == 3, kind.name


def test_editing_a_comment_in_the_scripts_leaves_every_hash_unchanged(tmp_path):
    copy = tmp_path / "repo"
    shutil.copytree(ROOT / "simulations", copy / "simulations", ignore=shutil.ignore_patterns("__pycache__"))
    scripts = sorted((copy / "simulations" / "scripts").rglob("*.py"))
    assert scripts
    for script in scripts:
        text = script.read_text()
        script.write_text("# an edited comment\n" + text.replace("\n# ", "\n#  ", 1))
        assert script.read_text() != text
    original, edited = _hashes(ROOT), _hashes(copy)
    assert Path(edited["file"]).is_relative_to(copy)   # the edited copy is the one imported
    assert edited["hashes"] == original["hashes"]
    here = {name: [kind.case_hash(kind.validate({}), yade_version=YADE),
                   kind.specimen_hash(kind.validate({}), yade_version=YADE)] for name, kind in KINDS.items()}
    assert original["hashes"] == here
    assert Path(simulations.__file__).is_relative_to(ROOT)
