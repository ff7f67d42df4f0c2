"""Body order alone: one dense packing, its grains made in each order, the same steps timed.

    .venv/bin/python -m bench.bench_order_probe --layer 20 20 3.89 --steps 100 --repeat 2 \\
        --out bench/results/order_probe_paper.json

Runs bench/yade/order_probe.py in YADE once per order, one after the other (so the runs do
not share the memory bus), `--repeat` rounds. No deposition and no case: the packing is
made in seconds, so this isolates what the order of the bodies in memory costs the contact
loop, where bench_order measures the real preparation and case.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
from pathlib import Path

from simulations.runner import child_env

from .common import record

PROBE = Path(__file__).parent / "yade" / "order_probe.py"
ORDERS = ("random", "tile", "x", "morton")


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--layer", type=float, nargs=3, default=[20.0, 20.0, 3.89], metavar=("X", "Y", "Z"))
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--orders", nargs="*", choices=ORDERS, default=list(ORDERS))
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        lines = Path(tmp) / "probe.jsonl"
        for _ in range(args.repeat):
            for order in args.orders:
                subprocess.run(["yade", "-n", "-j", "1", "-x", str(PROBE), order,
                                *(str(v) for v in args.layer), str(args.steps), str(lines)],
                               env=child_env(1), check=True, capture_output=True)
        rows = [json.loads(t) for t in lines.read_text().splitlines()]
    result = {"layer_size_m": args.layer, "steps": args.steps, "rows": rows,
              "ms_per_step": {o: sorted(r["ms_per_step"] for r in rows if r["order"] == o) for o in args.orders}}
    record(result, args.out)
    return result


if __name__ == "__main__":
    main()
