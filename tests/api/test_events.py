"""Live progress: the server-sent event stream of a running study, from a real worker; and a
reconnecting client resuming from its Last-Event-ID, against a real API process (no YADE)."""

from __future__ import annotations

import json
import time

import httpx
import pytest

from api.events import RETRY_MS, SLACK, event_id
from storage import cases as case_store
from storage.db import session_scope
from tests.stack import Stack


def test_events_stream_progress_until_the_study_ends(stack):
    # long enough a shear (about 10 s of YADE) that several 1 s progress records land while it runs
    with stack.client() as c:
        study = c.post("/api/studies", json={"name": "sse", "kind": "triaxial", "rerun": True,
                                             "base": {"n_particles": 400, "axial_strain_max": 0.3}}).json()
    events: list[tuple[str, dict]] = []
    with httpx.stream("GET", f"{stack.url}/api/studies/{study['id']}/events", timeout=300) as r:
        assert r.headers["content-type"].startswith("text/event-stream")
        name = None
        for line in r.iter_lines():
            if line.startswith("event: "):
                name = line[7:]
            elif line.startswith("data: "):
                events.append((name, json.loads(line[6:])))
                if name == "end":
                    break
    states = [data["state"] for kind, data in events if kind == "study"]
    assert states[-1] == "done" and "running" in states
    progress = [data["progress"] for kind, data in events if kind == "case"]
    assert any(0 < p < 1 for p in progress), progress  # seen part-way, not only start and end
    assert progress == sorted(progress)
    running = [data for kind, data in events if kind == "case" and data["state"] == "running" and data["status"]]
    assert running and {"iteration", "time"} <= set(running[-1]["status"])


@pytest.fixture
def api_alone(settings_env):
    """A real API process (uvicorn) on the test's database, queue and data directory, no worker:
    the test moves cases as a worker would, through storage."""
    s = Stack(data_dir=settings_env.data_dir, database_url=settings_env.database_url,
              queue=settings_env.queue).start_api_alone()
    yield s
    s.stop_all()


def _blocks(response: httpx.Response):
    """The stream's blocks, each a dict of its fields (`event`, `id`, `data` decoded, `retry`); comments left out."""
    fields: dict = {}
    for line in response.iter_lines():
        if line == "":
            if fields:
                yield fields
            fields = {}
        elif not line.startswith(":"):
            name, _, value = line.partition(": ")
            fields[name] = json.loads(value) if name == "data" else value
    raise AssertionError("the stream ended")


def _until(blocks, event: str) -> list[dict]:
    """The blocks up to and with the first event named ``event``."""
    out = []
    for block in blocks:
        out.append(block)
        if block.get("event") == event:
            return out


def _caught_up(blocks, study_id: int) -> str:
    """Read on until the stream's id reaches the study's newest update (SLACK after it); that id."""
    with session_scope() as s:
        newest = max(c.updated_at for c in case_store.cases_updated_after(session=s, study_id=study_id, after=None))
    for block in blocks:
        assert set(block) == {"id"}, block  # nothing but the cursor moving on
        if block["id"] == event_id(newest):
            return block["id"]


def _stream(stack: Stack, study_id: int, last_id: str | None = None):
    headers = {"Last-Event-ID": last_id} if last_id else {}
    return httpx.stream("GET", f"{stack.url}/api/studies/{study_id}/events", headers=headers, timeout=30)


def test_a_reconnecting_client_gets_only_what_changed_since_its_last_event_id(api_alone):
    with api_alone.client() as c:
        study = c.post("/api/studies", json={"name": "resume", "kind": "triaxial", "base": {"n_particles": 300},
                                             "sweep": {"grid": {"beta_r": [0, 0.1, 0.2]}}}).json()
    sid, ids = study["id"], [case["id"] for case in study["cases"]]

    with _stream(api_alone, sid) as r:  # a first connection: every case, then the study
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/event-stream")
        blocks = _blocks(r)
        first = _until(blocks, "study")
        assert first[0] == {"retry": str(RETRY_MS)}
        assert [e["data"]["id"] for e in first if e.get("event") == "case"] == ids
        sent = [int(e["id"]) for e in first[1:]]
        assert sent == sorted(sent)  # ids never go back
        seen = _caught_up(blocks, sid)

    with session_scope() as s:  # the middle case moves, as a worker's progress record does it
        attempt = case_store.claim_case(session=s, case_id=ids[1], worker="test")
        case_store.record_progress(session=s, case_id=ids[1], attempt_id=attempt.id, progress=0.5,
                                   status={"iteration": 10})
    with _stream(api_alone, sid, seen) as r:
        blocks = _blocks(r)
        resumed = _until(blocks, "study")
        cases = [e["data"] for e in resumed if e.get("event") == "case"]
        assert [(c["id"], c["state"], c["progress"]) for c in cases] == [(ids[1], "running", 0.5)]
        assert resumed[-1]["data"]["state"] == "running" and int(resumed[-1]["id"]) >= int(seen)
        seen = _caught_up(blocks, sid)

    with _stream(api_alone, sid, seen) as r:  # nothing changed since: nothing until the cancel
        blocks = _blocks(r)
        assert next(blocks) == {"retry": str(RETRY_MS)}
        time.sleep(SLACK.total_seconds())  # polls that find nothing say nothing
        with api_alone.client() as c:
            assert c.post(f"/api/studies/{sid}/cancel").status_code == 200
        rest = _until(blocks, "end")
    assert [(e["event"], e["data"].get("state")) for e in rest] == [("case", "cancelled")] * 3 + [
        ("study", "cancelled"), ("end", None)]

    # a finished study ends a resumed stream at once; its last changes, within SLACK of the id, may come again
    with _stream(api_alone, sid, rest[-1]["id"]) as r:
        again = _until(_blocks(r), "end")
    assert {(e["event"], e["data"]["state"]) for e in again[1:-1]} <= {("case", "cancelled"), ("study", "cancelled")}


def test_a_last_event_id_not_of_this_stream_is_refused_by_name(api_alone):
    for bad in ("abc", "-5", "1" * 40):
        with _stream(api_alone, 1, bad) as r:
            r.read()
            assert r.status_code == 400 and "Last-Event-ID" in r.json()["detail"], (bad, r.status_code)
