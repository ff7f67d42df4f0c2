"""A case's script run directly in a real ``yade`` child, with the scripts' timing file."""

import json
import tempfile
from pathlib import Path

import numpy as np

from devkit.direct import run_direct


def run_timed(kind, params, work, env, **kw):
    """Every array the script recorded (result.npz) and its timing file's phases."""
    timing = Path(tempfile.mkdtemp(dir=work)) / "timing.jsonl"
    out = run_direct(kind, params, work, env={**env, "GRAINLAB_TIMING": str(timing)}, **kw)["out"]
    with np.load(out / "result.npz") as z:
        arrays = {k: z[k].copy() for k in z.files}
    return arrays, [json.loads(line) for line in timing.read_text().splitlines()]
