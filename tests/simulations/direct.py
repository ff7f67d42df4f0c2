"""A case's script run directly in a real ``yade`` child, with the scripts' timing file."""

import json
import tempfile
from pathlib import Path

from devkit.direct import run_direct
from simulations.runner import read_result


def run_timed(kind, params, work, env, **kw):
    """Every array the script recorded (result.npz) and its timing file's phases."""
    timing = Path(tempfile.mkdtemp(dir=work)) / "timing.jsonl"
    out = run_direct(kind, params, work, env={**env, "GRAINLAB_TIMING": str(timing)}, **kw)["out"]
    arrays, _ = read_result(out)
    return arrays, [json.loads(line) for line in timing.read_text().splitlines()]
