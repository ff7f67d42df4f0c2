"""Live progress: the server-sent event stream of a running study, from a real worker."""

from __future__ import annotations

import json

import httpx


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
