"""The API under load: p50/p99 latency of GET /api/studies/{id} and /cases for a study of 1000
cases with 50 concurrent clients, and the time to build its dataset.nc.

    .venv/bin/python -m bench.bench_api_load --cases 1000 --clients 50 --requests 2000

The 1000 cases are given synthetic finished results (written through storage/, as a worker
would) so that the dataset build is measured without running 1000 simulations.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import re
import shutil
import statistics
import subprocess
import time
from pathlib import Path

import httpx

from .common import record, synthetic_api


async def _load(url: str, path: str, clients: int, requests: int) -> dict:
    latencies: list[float] = []
    per_client = max(1, requests // clients)

    async def one(client: httpx.AsyncClient) -> None:
        for _ in range(per_client):
            t0 = time.perf_counter()
            r = await client.get(path)
            r.raise_for_status()
            latencies.append((time.perf_counter() - t0) * 1000)

    limits = httpx.Limits(max_connections=clients)
    async with httpx.AsyncClient(base_url=url, limits=limits, timeout=60) as client:
        t0 = time.perf_counter()
        await asyncio.gather(*(one(client) for _ in range(clients)))
        wall = time.perf_counter() - t0
    latencies.sort()
    return {"requests": len(latencies), "p50_ms": round(statistics.median(latencies), 1),
            "p99_ms": round(latencies[int(0.99 * (len(latencies) - 1))], 1),
            "throughput_per_s": round(len(latencies) / wall, 1)}


def _wrk(url: str, path: str, clients: int, seconds: float) -> dict:
    """The same measurement with wrk (a C load generator: it leaves the cores to the server)."""
    out = subprocess.run(["wrk", "-t1", f"-c{clients}", f"-d{seconds:g}s", "--latency", url + path],
                         capture_output=True, text=True, check=True).stdout
    unit = {"us": 1e-3, "ms": 1.0, "s": 1e3}
    pct = {p: float(v) * unit[u] for p, v, u in re.findall(r"^\s+(50|99)%\s+([\d.]+)(us|ms|s)\s*$", out, re.M)}
    rate = float(re.search(r"Requests/sec:\s+([\d.]+)", out).group(1))
    errors = re.search(r"Non-2xx or 3xx responses: (\d+)", out)
    return {"tool": "wrk", "requests": int(re.search(r"(\d+) requests in", out).group(1)),
            "p50_ms": round(pct["50"], 2), "p99_ms": round(pct["99"], 2), "throughput_per_s": rate,
            "non_2xx": int(errors.group(1)) if errors else 0}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", type=int, default=1000)
    ap.add_argument("--clients", type=int, default=50)
    ap.add_argument("--requests", type=int, default=2000)
    ap.add_argument("--workers", type=int, default=1, help="uvicorn worker processes")
    ap.add_argument("--tool", choices=("auto", "wrk", "httpx"), default="auto",
                    help="load generator: wrk when installed (auto), else httpx from Python")
    ap.add_argument("--seconds", type=float, default=10.0, help="wrk: seconds per endpoint")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    with synthetic_api("load", {"seed": list(range(args.cases))}, {"n_particles": 300},
                       api_workers=args.workers) as (stack, sid, _):
        use_wrk = args.tool == "wrk" or (args.tool == "auto" and shutil.which("wrk"))
        result = {"cases": args.cases, "clients": args.clients, "cpus": os.cpu_count(),
                  "api_workers": args.workers}
        for name, path in (("get_study", f"/api/studies/{sid}"), ("get_cases", f"/api/studies/{sid}/cases")):
            if use_wrk:
                result[name] = _wrk(stack.url, path, args.clients, args.seconds)
            else:
                n = args.requests if name == "get_study" else max(args.clients, args.requests // 20)
                result[name] = {"tool": "httpx", **asyncio.run(_load(stack.url, path, args.clients, n))}
        t0 = time.perf_counter()
        httpx.get(f"{stack.url}/api/studies/{sid}/dataset.nc", timeout=600).raise_for_status()
        result["dataset_build_s"] = round(time.perf_counter() - t0, 2)
        t0 = time.perf_counter()
        httpx.get(f"{stack.url}/api/studies/{sid}/dataset.nc", timeout=600).raise_for_status()
        result["dataset_cached_s"] = round(time.perf_counter() - t0, 3)
    record(result, args.out)
    return result


if __name__ == "__main__":
    main()
