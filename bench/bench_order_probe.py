"""Body order alone: one dense packing, its grains made in each order, the same steps timed.

    .venv/bin/python -m bench.bench_order_probe --layer 20 20 3.89 --steps 100 --repeat 2 \\
        --out bench/results/order_probe_paper.json

Runs bench/yade/order_probe.py in YADE once per order, one after the other (so the runs do
not share the memory bus), `--repeat` rounds; with `--threads 1 2` each order once on one
OpenMP thread and once on two, one after the other (what a second core gives one scene); with
`--contacts collider sorted` each order once with the collider's contacts and once with them made
again in order of their first body. No deposition and no case: the packing is
made in seconds, so this isolates what the order of the bodies in memory costs the contact
loop (bench_order, which timed the real preparation and case in both orders, runs at c2ba5b0).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
from pathlib import Path

from .common import direct_env, record

PROBE = Path(__file__).parent / "yade" / "order_probe.py"
ORDERS = ("random", "tile", "x", "morton", "strip")


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--layer", type=float, nargs=3, default=[20.0, 20.0, 3.89], metavar=("X", "Y", "Z"))
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--orders", nargs="*", choices=ORDERS, default=list(ORDERS))
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--threads", type=int, nargs="*", default=[1],
                    help="OpenMP threads per run; each order runs with each count in turn")
    ap.add_argument("--contacts", nargs="*", choices=("collider", "sorted"), default=["collider"],
                    help="the contacts as the collider made them, or made again in order of their first body")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        lines = Path(tmp) / "probe.jsonl"
        packing = Path(tmp) / "packing.txt"   # made by the first run, read by the others
        for _ in range(args.repeat):
            for order in args.orders:
                for contacts in args.contacts:
                    for n in args.threads:
                        subprocess.run(["yade", "-n", "-j", str(n), "-x", str(PROBE), order,
                                        *(str(v) for v in args.layer), str(args.steps), str(lines), str(packing),
                                        contacts], env=direct_env(n), check=True, capture_output=True)
        rows = [json.loads(t) for t in lines.read_text().splitlines()]
    runs = [(o, n) for o in args.orders for n in args.threads]
    result = {"layer_size_m": args.layer, "steps": args.steps, "rows": rows,
              "ms_per_step": {o: sorted(r["ms_per_step"] for r in rows if r["order"] == o) for o in args.orders}}
    if args.contacts != ["collider"]:
        result["ms_per_step_by_contacts"] = {
            f"{o} {c}": sorted(r["ms_per_step"] for r in rows if (r["order"], r["contact_order"]) == (o, c))
            for o in args.orders for c in args.contacts}
    if args.threads != [1]:
        result["ms_per_step_by_threads"] = {
            f"{o} x{n}": sorted(r["ms_per_step"] for r in rows if (r["order"], r["threads"]) == (o, n)) for o, n in runs}
    record(result, args.out)
    return result


if __name__ == "__main__":
    main()
