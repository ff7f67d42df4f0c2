"""What one worker and one running case cost the shared database and Redis, and how long a queued case
waits for an idle worker: the figures the throughput model of N hosts x C cores rests on
(bench/README.md, "Many hosts, on paper").

    .venv/bin/python -m bench.bench_fleet --out bench/results/fleet_load.json

A stack on PostgreSQL (a schema of the local `test` database) with one worker, at the default
heartbeat. Three windows, each ``--window`` seconds, counted from PostgreSQL's statistics of the
database (`pg_stat_database`: commits, rows fetched and updated) and Redis's (`INFO`: commands):
the worker idle; the worker running one case (a long shear, so that it runs through the window);
and, for the capacity side, `pgbench`'s built-in simple-update script on the same server.
Dispatch: cases of a specimen already prepared are submitted one at a time to the idle worker,
and the time from the submission's answer to the attempt's start is read off the records
(both stamped by the database's clock).
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import tempfile
import time
from datetime import datetime
from pathlib import Path
from typing import Any

import redis
from sqlalchemy import create_engine, text

from devkit.stack import PG_URL, REDIS_URL, Stack, pg_schema_url, wait_for

from .common import record

SHORT = {"n_particles": 300, "axial_strain_max": 0.005}
LONG = {"n_particles": 1000, "axial_strain_max": 0.5}  # runs longer than a window


def counters() -> dict[str, float]:
    """PostgreSQL's commits and rows of the `test` database, and Redis's commands, so far."""
    engine = create_engine(PG_URL)
    with engine.connect() as conn:
        row = conn.execute(text("SELECT xact_commit, tup_fetched, tup_updated, tup_inserted FROM pg_stat_database "
                                "WHERE datname = current_database()")).one()
    engine.dispose()
    commands = redis.Redis.from_url(REDIS_URL).info("stats")["total_commands_processed"]
    return {"commits": row[0], "rows_fetched": row[1], "rows_updated": row[2], "rows_inserted": row[3],
            "redis_commands": commands}


def rates(window_s: float) -> dict[str, float]:
    """Each counter's rate per second over ``window_s``. PostgreSQL flushes its statistics about once a
    second, so the window is read between two flushes' worth of margin."""
    time.sleep(1.5)
    before = counters()
    time.sleep(window_s)
    after = counters()
    # this function's own two reads: one commit each; a Redis INFO each
    return {k: round((after[k] - before[k]) / window_s, 2) for k in before}


def submit(stack: Stack, name: str, base: dict[str, Any]) -> tuple[dict, float]:
    with stack.client() as c:
        r = c.post("/api/studies", json={"name": name, "kind": "triaxial", "base": base})
        r.raise_for_status()
        return r.json(), time.time()


def attempt_started(stack: Stack, case_id: int) -> float:
    def started():
        with stack.client() as c:
            attempts = c.get(f"/api/cases/{case_id}").json()["attempts"]
        return attempts[0]["started_at"] if attempts else None
    return datetime.fromisoformat(wait_for(started, 600, f"case {case_id} starting", step=0.05)).timestamp()


def pgbench_tps(seconds: int, clients: int) -> float:
    """pgbench's simple-update transactions per second on the local server (its own tables, dropped after)."""
    url = PG_URL.replace("postgresql+psycopg://", "postgresql://")
    subprocess.run(["pgbench", "-i", "-q", "-s", "1", url], check=True, capture_output=True)
    try:
        out = subprocess.run(["pgbench", "-N", "-c", str(clients), "-j", "1", "-T", str(seconds), url],
                             check=True, capture_output=True, text=True).stdout
    finally:
        subprocess.run(["pgbench", "-i", "-I", "d", url], capture_output=True)
    return float(re.search(r"tps = ([\d.]+)", out)[1])


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--window", type=float, default=20.0, help="seconds per counting window")
    ap.add_argument("--dispatches", type=int, default=5, help="cases submitted one at a time to the idle worker")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    result: dict[str, Any] = {"window_s": args.window}
    with tempfile.TemporaryDirectory() as tmp:
        stack = Stack(data_dir=Path(tmp) / "stack", database_url=pg_schema_url()).start()
        try:
            for base in (SHORT, {**LONG, "axial_strain_max": 0.001}):  # their specimens prepared before
                first, _ = submit(stack, "warm-up", base)
                assert stack.wait_study(first["id"], timeout=600)["state"] == "done"
            waits = []
            for i in range(args.dispatches):
                study, answered = submit(stack, f"dispatch-{i}", {**SHORT, "beta_r": 0.01 * (i + 1)})
                waits.append(attempt_started(stack, study["cases"][0]["id"]) - answered)
                assert stack.wait_study(study["id"], timeout=600)["state"] == "done"
            result["dispatch_s"] = [round(w, 3) for w in waits]
            result["median_dispatch_s"] = round(statistics.median(waits), 3)
            result["idle_worker"] = rates(args.window)
            study, _ = submit(stack, "running", LONG)
            attempt_started(stack, study["cases"][0]["id"])
            result["one_running_case"] = rates(args.window)
            with stack.client() as c:
                assert c.get(f"/api/studies/{study['id']}").json()["state"] == "running", "the case ended early"
                c.post(f"/api/studies/{study['id']}/cancel")
        finally:
            stack.stop_all()
    result["pgbench_simple_update_tps"] = {str(n): pgbench_tps(10, n) for n in (1, 4)}
    record(result, args.out)
    return result


if __name__ == "__main__":
    main()
