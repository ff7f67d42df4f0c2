"""The golden records: small cases of each kind, run as real YADE children, and their figures.

    make goldens                                  # rewrite every record in tests/goldens/
    .venv/bin/python -m tests.goldens.make --twice   # run everything twice, compare, write nothing

Each golden is one child run by devkit.direct.run_direct on one thread (``yade -j 1``): a triaxial
specimen's preparation and a shear from it, two impact layers' depositions (`packed`, the
default, and `accelerated`) and an impact on the `packed` one. Its record is
``<name>.json`` (the kind's physics_version, the YADE version, the parameters given, every
scalar the child reported) and, for a run, ``<name>.npz`` (every array it recorded).
Wall times and the other measures of the machine's speed are left out: they are not figures.

tests/simulations/test_goldens.py runs the same cases and compares their figures with the
records to the bit (tests/README.md, "Golden records").
"""

from __future__ import annotations

import argparse
import json
import math
import struct
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from devkit.direct import run_direct
from devkit.figures import scalars
from simulations import get_kind

HERE = Path(__file__).resolve().parent

# the smallest cases that still go through every phase: the triaxial compaction, its friction
# steps, the wall-controlled equilibrium and a shear past one contact renewal; the layer's fall,
# trim and settling; the impact's fine time step and the normal one after it, the contact ledger
TRIAXIAL = {"n_particles": 300, "axial_strain_max": 0.03}
IMPACT = {"layer_size_m": [2.0, 2.0, 0.9], "projectile_radius_m": 0.3, "duration_s": 0.04,
          "fine_phase_s": 0.01}


@dataclass(frozen=True)
class Golden:
    name: str
    kind: str
    mode: str                       # "prepare" or "run"
    params: dict[str, Any]
    specimen_of: str | None = None  # a run: the golden whose specimen or layer it starts from
    threads: int = field(default=1)


GOLDENS = (
    Golden("triaxial-specimen", "triaxial", "prepare", TRIAXIAL),
    Golden("triaxial-run", "triaxial", "run", TRIAXIAL, specimen_of="triaxial-specimen"),
    Golden("impact-layer-packed", "impact", "prepare", IMPACT),
    Golden("impact-layer-accelerated", "impact", "prepare", {**IMPACT, "deposition_method": "accelerated"}),
    Golden("impact-run", "impact", "run", IMPACT, specimen_of="impact-layer-packed"),
)

def figures(out: Path, mode: str) -> dict[str, Any]:
    """What one child left in ``out``: its scalars, its arrays (a run) and its YADE version."""
    meta = json.loads((out / ("result.json" if mode == "run" else "specimen.json")).read_text())
    arrays = {}
    if mode == "run":
        with np.load(out / "result.npz") as z:
            arrays = {k: z[k].copy() for k in sorted(z.files)}
    return {"scalars": scalars(meta), "arrays": arrays, "yade_version": meta.get("yade_version", "unknown")}


def run_all(work: Path, parallel: int = 2) -> dict[str, dict[str, Any]]:
    """Every golden's figures, the preparations first (``parallel`` children at a time)."""
    work.mkdir(parents=True, exist_ok=True)
    specimens = {g.name: work / f"{g.name}.yade.gz" for g in GOLDENS if g.mode == "prepare"}

    def one(g: Golden) -> tuple[str, dict[str, Any]]:
        specimen = specimens[g.specimen_of] if g.specimen_of else specimens[g.name]
        run = run_direct(g.kind, g.params, work, mode=g.mode, specimen=specimen, threads=g.threads)
        return g.name, figures(run["out"], g.mode)

    results: dict[str, dict[str, Any]] = {}
    with ThreadPoolExecutor(parallel) as pool:
        for stage in ("prepare", "run"):
            results.update(pool.map(one, [g for g in GOLDENS if g.mode == stage]))
    return results


def record_path(name: str) -> Path:
    return HERE / f"{name}.json"


def write(golden: Golden, figs: dict[str, Any]) -> None:
    record = {"name": golden.name, "kind": golden.kind, "mode": golden.mode,
              "physics_version": get_kind(golden.kind).physics_version, "yade_version": figs["yade_version"],
              "params": golden.params, "specimen_of": golden.specimen_of, "scalars": figs["scalars"],
              "arrays": sorted(figs["arrays"])}
    record_path(golden.name).write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
    npz = HERE / f"{golden.name}.npz"
    if figs["arrays"]:
        np.savez_compressed(npz, **figs["arrays"])
    else:
        npz.unlink(missing_ok=True)


def read(golden: Golden) -> dict[str, Any]:
    """A stored record, its arrays loaded."""
    record = json.loads(record_path(golden.name).read_text())
    arrays = {}
    if record["arrays"]:
        with np.load(HERE / f"{golden.name}.npz") as z:
            arrays = {k: z[k].copy() for k in z.files}
    return {**record, "arrays": arrays}


def _bits(value: Any) -> Any:
    """A scalar as its exact bits: -0.0 is not 0.0, and a NaN equals itself."""
    return ("float", struct.pack("<d", value)) if isinstance(value, float) else (type(value).__name__, value)


def layout_changes(stored: dict[str, Any], now: dict[str, Any]) -> list[str]:
    """Figures a run reports that the record lacks, or the other way round."""
    lines = []
    for what in ("scalars", "arrays"):
        a, b = stored[what], now[what]
        if gone := sorted(set(a) - set(b)):
            lines.append(f"{what} no longer reported: {', '.join(gone)}")
        if new := sorted(set(b) - set(a)):
            lines.append(f"{what} not in the record: {', '.join(new)}")
    return lines


def differences(stored: dict[str, Any], now: dict[str, Any], most: int = 8) -> list[str]:
    """The figures both report that differ, to the bit, as readable lines (at most ``most``)."""
    lines = []
    for key in sorted(set(stored["scalars"]) & set(now["scalars"])):
        a, b = stored["scalars"][key], now["scalars"][key]
        if _bits(a) != _bits(b):
            rel = abs(b - a) / abs(a) if isinstance(a, (int, float)) and a and not isinstance(a, bool) \
                and math.isfinite(a) and math.isfinite(b) else None
            lines.append(f"{key}: recorded {a!r}, now {b!r}" + (f" (relative {rel:.2g})" if rel else ""))
    for key in sorted(set(stored["arrays"]) & set(now["arrays"])):
        a, b = stored["arrays"][key], now["arrays"][key]
        if a.dtype != b.dtype or a.shape != b.shape:
            lines.append(f"{key}: recorded {a.dtype}{list(a.shape)}, now {b.dtype}{list(b.shape)}")
        elif a.tobytes() != b.tobytes():
            same = ((a == b) & (np.signbit(a) == np.signbit(b))) | (np.isnan(a) & np.isnan(b))
            moved = np.flatnonzero(~same)
            i = int(moved[0])
            lines.append(f"{key}: {len(moved)} of {len(a)} values differ, first at [{i}]: recorded {a[i]!r}, "
                         f"now {b[i]!r}")
    return lines[:most] + ([f"... and {len(lines) - most} more"] if len(lines) > most else [])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--twice", action="store_true",
                    help="run every golden twice and report whether the two agree to the bit; writes nothing")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        first = run_all(Path(tmp) / "a")
        if args.twice:
            second = run_all(Path(tmp) / "b")
            same = True
            for g in GOLDENS:
                diff = layout_changes(first[g.name], second[g.name]) + differences(first[g.name], second[g.name])
                same &= not diff
                print(f"{g.name}: " + ("the same to the bit" if not diff else "differs:\n  " + "\n  ".join(diff)))
            return 0 if same else 1
    for g in GOLDENS:
        write(g, first[g.name])
        print(f"wrote {record_path(g.name).relative_to(HERE.parents[1])}: {len(first[g.name]['scalars'])} scalars, "
              f"{len(first[g.name]['arrays'])} arrays (physics_version {get_kind(g.kind).physics_version})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
