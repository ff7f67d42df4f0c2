"""A mixed fleet (faked with GRAINLAB_YADE_VERSION): a case is hashed at submission with the fleet's YADE
version, filed under the version of the worker that ran it, and served only to submissions hashed with
that version (simulations/IDENTITY.md)."""

from __future__ import annotations

import httpx
import xarray as xr

from simulations import TRIAXIAL
from tests.stack import Stack, wait_for

SPEC = {"name": "mixed-fleet", "kind": "triaxial", "base": {"n_particles": 300, "axial_strain_max": 0.02}}
OLD, NEW = "2023.02a-fake-old", "2023.02a-fake-new"


def _fleet(stack: Stack) -> str | None:
    return httpx.get(f"{stack.url}/api/health", timeout=5).json()["yade_version"]


def _submit(stack: Stack) -> dict:
    with stack.client() as c:
        r = c.post("/api/studies", json=SPEC)
        assert r.status_code == 201, r.text
        return r.json()["cases"][0]


def test_a_case_is_filed_under_the_yade_version_that_ran_it(tmp_path, redis_url):
    stack = Stack(data_dir=tmp_path / "stack", extra_env={"GRAINLAB_HEARTBEAT_S": "1"}).start_api_alone()
    params = TRIAXIAL.validate(SPEC["base"])
    try:
        stack.start_worker("old", GRAINLAB_YADE_VERSION=OLD)
        wait_for(lambda: _fleet(stack) == OLD, 90, "the old worker's version in /api/health")
        stack.stop("old")  # its version stays the fleet's: the last one reported
        submitted = _submit(stack)
        assert submitted["hash"] == TRIAXIAL.case_hash(params, yade_version=OLD)
        assert submitted["cache_hit"] is False

        stack.start_worker("new", GRAINLAB_YADE_VERSION=NEW)  # the only worker left runs it anyway
        stack.wait_study(submitted["study_id"], timeout=300)
        with stack.client() as c:
            case = c.get(f"/api/cases/{submitted['id']}").json()
            assert case["state"] == "done", case
            assert case["hash"] == TRIAXIAL.case_hash(params, yade_version=NEW)  # re-filed
            path = tmp_path / "case.nc"
            path.write_bytes(c.get(f"/api/cases/{case['id']}/result.nc").content)
            ds = xr.open_dataset(path, engine="netcdf4")
            assert (ds.attrs["yade_version"], ds.attrs["case_hash"]) == (NEW, case["hash"])
            assert "specimen_yade_version" not in ds.attrs  # the new worker prepared its specimen too

        # the fleet now runs NEW: an identical submission is served the result NEW made
        wait_for(lambda: _fleet(stack) == NEW, 30, "the new worker's version in /api/health")
        again = _submit(stack)
        assert again["cache_hit"] is True and again["hash"] == case["hash"]

        # back on OLD, the same submission is a new case: nothing OLD made exists
        stack.stop("new")
        stack.start_worker("old2", GRAINLAB_YADE_VERSION=OLD)
        wait_for(lambda: _fleet(stack) == OLD, 90, "the old version back in /api/health")
        stack.stop("old2")  # nobody runs it: only its identity is asked
        third = _submit(stack)
        assert third["cache_hit"] is False and third["hash"] == submitted["hash"]
    finally:
        stack.stop_all()
