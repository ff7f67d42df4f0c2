"""Golden records: small cases of each kind, run as real YADE children, give the figures stored in
tests/goldens/ to the bit, as long as their kind's physics_version is the one they were recorded at.

A change that moves a figure must bump the kind's physics_version (simulations/<kind>.py) and
rewrite the records (``make goldens``); one that moves none (a refactoring, a comment) passes
as it is. The cases and the record format: tests/goldens/make.py. On one thread YADE gives the
same bits run after run, so the comparison is exact (tests/README.md, "Golden records").
Skipped without yade, or when this machine's YADE is not the one that wrote the records.
"""

import shutil

import pytest

from simulations import get_kind
from tests.goldens import make

pytestmark = pytest.mark.skipif(shutil.which("yade") is None, reason="yade not installed")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Every golden case run once, two children at a time, at the first test that needs them."""
    return make.run_all(tmp_path_factory.mktemp("goldens"))


@pytest.mark.parametrize("golden", make.GOLDENS, ids=lambda g: g.name)
def test_golden_record(golden, request):
    stored = make.read(golden)
    kind = get_kind(golden.kind)
    assert stored["kind"] == golden.kind and stored["mode"] == golden.mode and stored["params"] == golden.params, (
        f"tests/goldens/{golden.name}.json was made for another case than tests/goldens/make.py defines: "
        "run make goldens")
    assert stored["physics_version"] == kind.physics_version, (
        f"tests/goldens/{golden.name}.json was recorded at {golden.kind} physics_version "
        f"{stored['physics_version']}, the code is at {kind.physics_version}: run make goldens")
    now = request.getfixturevalue("runs")[golden.name]
    if now["yade_version"] != stored["yade_version"]:
        pytest.skip(f"the records were made with YADE {stored['yade_version']}, this machine has "
                    f"{now['yade_version']}")
    diff = make.differences(stored, now)
    assert not diff, (
        f"{golden.name}: the figures moved while {golden.kind}'s physics_version stayed at "
        f"{kind.physics_version}; if the change is meant to move them, bump physics_version in "
        f"simulations/{golden.kind}.py and run make goldens:\n  " + "\n  ".join(diff))
    layout = make.layout_changes(stored, now)
    assert not layout, (
        f"{golden.name}: the child reports other figures than the record holds, none of those both hold "
        "moved: run make goldens (no physics_version bump needed):\n  " + "\n  ".join(layout))
