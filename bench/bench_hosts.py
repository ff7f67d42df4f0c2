"""What the network between hosts adds to a case's dispatch: the same servers, reached by a worker on
their own host and by one on another (bench/README.md, "Many hosts, on paper").

    .venv/bin/python -m bench.bench_hosts --out bench/results/hosts_dispatch.json   # as root

The hosts are network namespaces of this machine (devkit/hosts.py, as in tests/hosts/): a database
host with PostgreSQL and Redis, an API host and a worker host. Two deployments share those servers,
each with its queue:

- **one host**: an API and a worker on the database host, reaching PostgreSQL and Redis at the
  host's own address (the kernel's loopback path);
- **across hosts**: the API on the API host, the worker on the worker host, both reaching the
  database host over the bridge (veth pairs), as separate machines on a network would.

Cases of a prepared specimen are submitted one at a time, alternately to either deployment's API,
and the time from the submission's answer to the attempt's start is read off the records (the
attempt's start stamped by the database's clock; one kernel clock for every namespace). Beside
that, the round trips themselves: Redis PINGs and PostgreSQL ``SELECT 1`` from either worker's host.
"""

from __future__ import annotations

import argparse
import ipaddress
import json
import statistics
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path
from typing import Any

from devkit.hosts import PG_PORT, REDIS_PORT, Cluster, why_not_buildable
from devkit.stack import wait_for

from .common import record

SUBNET = ipaddress.ip_network("10.213.9.0/24")  # not the tests' subnet: the two may run at once
LOCAL_PORT = 58001  # the one-host deployment's API, on the database host
SHORT = {"n_particles": 300, "axial_strain_max": 0.005}

ROUND_TRIPS = """
import json, statistics, sys, time
import psycopg, redis
db, pg_port, redis_port, n = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
r = redis.Redis(host=db, port=redis_port)
r.ping()
t = []
for _ in range(n):
    s = time.perf_counter(); r.ping(); t.append(time.perf_counter() - s)
conn = psycopg.connect(host=db, port=pg_port, user="postgres", dbname="grainlab")
conn.execute("SELECT 1")
p = []
for _ in range(n):
    s = time.perf_counter(); conn.execute("SELECT 1").fetchone(); p.append(time.perf_counter() - s)
print(json.dumps({"redis_ping_us": statistics.median(t) * 1e6, "pg_select_us": statistics.median(p) * 1e6}))
"""


def _started(client, case_id: int) -> float:
    def started():
        attempts = client.get(f"/api/cases/{case_id}").json()["attempts"]
        return attempts[0]["started_at"] if attempts else None
    return datetime.fromisoformat(wait_for(started, 600, f"case {case_id} starting", step=0.02)).timestamp()


def _submit(client, name: str, base: dict[str, Any]) -> tuple[dict, float]:
    r = client.post("/api/studies", json={"name": name, "kind": "triaxial", "base": base})
    r.raise_for_status()
    return r.json(), time.time()


def _wait_done(client, study_id: int) -> None:
    state = wait_for(lambda: (s := client.get(f"/api/studies/{study_id}").json()["state"]) in
                     ("done", "failed", "cancelled") and s, 600, f"study {study_id} finishing", step=0.2)
    assert state == "done", state


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dispatches", type=int, default=10, help="cases submitted one at a time to each deployment")
    ap.add_argument("--round-trips", type=int, default=2000, help="Redis PINGs and SELECT 1s from each worker host")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    if reason := why_not_buildable(SUBNET):
        sys.exit(f"bench_hosts: {reason}")
    result: dict[str, Any] = {"dispatches": args.dispatches}
    with tempfile.TemporaryDirectory() as tmp:
        cluster = Cluster(Path(tmp), subnet=SUBNET, worker_hosts=1)
        try:
            cluster.start_database()
            cluster.start_grainlab()
            local_queue = f"{cluster.queue}-local"
            cluster.start_api(cluster.db, port=LOCAL_PORT, queue=local_queue, name="api-local")
            cluster.start_worker(cluster.db, queue=local_queue, name="worker-local")
            local_url = f"http://{cluster.db.address}:{LOCAL_PORT}"
            cluster.wait_workers(lambda: cluster.client(local_url), {cluster.db.name})
            sides = {"one_host": cluster.client(local_url), "across_hosts": cluster.client()}
            for name, client in sides.items():  # the specimen, prepared once; and each worker's first case
                _wait_done(client, _submit(client, f"warm-up {name}", SHORT)[0]["id"])
            waits: dict[str, list[float]] = {name: [] for name in sides}
            for i in range(args.dispatches):
                for j, (name, client) in enumerate(sides.items()):
                    # β_r above the default 0.2 of the warm-ups: each case new, none served from the cache
                    study, answered = _submit(client, f"dispatch {name} {i}",
                                              {**SHORT, "beta_r": round(0.3 + 0.01 * (2 * i + j), 3)})
                    waits[name].append(_started(client, study["cases"][0]["id"]) - answered)
                    _wait_done(client, study["id"])
            for name, values in waits.items():
                result[name] = {"dispatch_s": [round(w, 4) for w in values],
                                "median_dispatch_s": round(statistics.median(values), 4)}
            for name, host in (("one_host", cluster.db), ("across_hosts", cluster.workers[0])):
                out = cluster.net.exec(host, sys.executable, "-c", ROUND_TRIPS, cluster.db.address, str(PG_PORT),
                                       str(REDIS_PORT), str(args.round_trips))
                result[name].update({k: round(v, 1) for k, v in json.loads(out.stdout).items()})
            for client in sides.values():
                client.close()
        finally:
            cluster.destroy()
    result["dispatch_ratio_across_to_one_host"] = round(
        result["across_hosts"]["median_dispatch_s"] / result["one_host"]["median_dispatch_s"], 2)
    record(result, args.out)
    return result


if __name__ == "__main__":
    main()
