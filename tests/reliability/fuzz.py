"""Schemathesis over the live API: every stock check, fuzzing and stateful links (create a study,
then read, cancel and retry its cases, read its dataset), with grainlab's hooks (fuzz_hooks.py).

The suite runs it small (tests/reliability/test_bad_input.py); ``make fuzz`` runs it long on an
API-only stack (no worker: generated studies are stored and queued, never run) and prints the
figures that docs/reliability.md records:

    python -m tests.reliability.fuzz --examples 200 --seed 37 --phases examples,coverage,fuzzing,stateful
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
ST = str(Path(sys.executable).parent / "st")
PHASES = "examples,fuzzing,stateful"


@dataclass
class FuzzRun:
    returncode: int
    output: str
    seconds: float

    @property
    def requests(self) -> int:
        """Test cases Schemathesis generated and sent (each one request, a stateful step one each)."""
        found = re.search(r"(\d+) generated", self.output)
        return int(found.group(1)) if found else 0

    @property
    def operations(self) -> str:
        found = re.search(r"Tested: (\d+)", self.output)
        return found.group(1) if found else "?"

    @property
    def failures(self) -> list[str]:
        """The summary's failure lines (``❌ ST202 ...: 2``); none when the run passed."""
        summary = self.output.rsplit("Failures:", 1)
        if len(summary) < 2:
            return []
        return [line.strip() for line in summary[1].splitlines() if line.strip().startswith("❌")]


def run(url: str, token: str, *, examples: int, seed: int, phases: str = PHASES, cwd: Path | None = None,
        timeout: float = 600, extra: tuple[str, ...] = (), workers: int = 2) -> FuzzRun:
    """One Schemathesis run against ``url`` (its /openapi.json)."""
    argv = [ST, "--config-file", str(HERE / "schemathesis.toml"), "run", f"{url}/openapi.json",
            "-H", f"Authorization: Bearer {token}", "--phases", phases, "--max-examples", str(examples),
            "--seed", str(seed), "--workers", str(workers), "--request-timeout", "20", "--no-color",
            "--exclude-path", "/api/health", "--exclude-path-regex", r"/events$", *extra]
    env = {**os.environ, "SCHEMATHESIS_HOOKS": "tests.reliability.fuzz_hooks",
           "PYTHONPATH": os.pathsep.join([str(HERE.parents[1]), os.environ.get("PYTHONPATH", "")])}
    t0 = time.monotonic()
    out = subprocess.run(argv, capture_output=True, text=True, timeout=timeout, cwd=cwd or HERE, env=env)
    return FuzzRun(out.returncode, out.stdout + out.stderr, round(time.monotonic() - t0, 1))


def answers(url: str) -> bool:
    import httpx

    try:
        return httpx.get(f"{url}/openapi.json", timeout=2).status_code == 200
    except httpx.HTTPError:
        return False


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--examples", type=int, default=200, help="examples per operation (and stateful steps)")
    ap.add_argument("--seed", type=int, default=37)
    ap.add_argument("--phases", default=PHASES)
    args = ap.parse_args(argv)

    from tests.stack import TOKEN, Stack, wait_for

    with tempfile.TemporaryDirectory(prefix="grainlab-fuzz-") as tmp:
        stack = Stack(data_dir=Path(tmp), extra_env={"GRAINLAB_RATE_LIMIT_PER_MIN": "0"})
        stack.start_api()
        try:
            wait_for(lambda: answers(stack.url), 60, "the API answering")
            result = run(stack.url, TOKEN, examples=args.examples, seed=args.seed, phases=args.phases,
                         cwd=Path(tmp), timeout=3600)
            log = (Path(tmp) / "api.log").read_text()
        finally:
            stack.stop_all()
    print(result.output[-20000:])
    server_errors = len(re.findall(r'" 5\d\d ', log))
    print(f"figures: seed {args.seed}, {args.examples} examples per operation, phases {args.phases}: "
          f"{result.requests} test cases over {result.operations} operations in {result.seconds} s; "
          f"5xx in the API log: {server_errors}; failures: {result.failures or 'none'}")
    return result.returncode


if __name__ == "__main__":
    raise SystemExit(main())
