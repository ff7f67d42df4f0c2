"""`make reliability`: run the reliability tests N times and publish the table in docs/reliability.md.

    python -m tests.reliability.report --runs 3 [--out docs/reliability.md] [-- extra pytest args]

Each test appends its figures (cases, done, failed, lost, duplicates, bad files, requests, ...) to a
JSON-lines file; each run's pytest outcome is read from a JUnit XML report. A test that fails counts
as a failed trial, and whatever its audit found lost is added to the table.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from collections import OrderedDict
from datetime import datetime, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
FILES = ["tests/reliability/test_faults.py", "tests/reliability/test_bad_input.py",
         "tests/reliability/test_security.py"]


def run_once(index: int, workdir: Path, extra: list[str]) -> tuple[Path, Path, float]:
    records = workdir / f"records-{index}.jsonl"
    junit = workdir / f"junit-{index}.xml"
    env = dict(os.environ, GRAINLAB_RELIABILITY_RECORD=str(records))
    t0 = time.monotonic()
    subprocess.run([sys.executable, "-m", "pytest", *FILES, "-q", "-p", "no:cacheprovider",
                    f"--junitxml={junit}", *extra], cwd=ROOT, env=env)
    return records, junit, time.monotonic() - t0


def outcomes(junit: Path) -> dict[str, int]:
    out = {"passed": 0, "failed": 0, "skipped": 0}
    if not junit.exists():
        return out
    for case in ET.parse(junit).getroot().iter("testcase"):
        if case.find("failure") is not None or case.find("error") is not None:
            out["failed"] += 1
        elif case.find("skipped") is not None:
            out["skipped"] += 1
        else:
            out["passed"] += 1
    return out


def failures(junit: Path) -> list[str]:
    if not junit.exists():
        return ["(no report: pytest did not run)"]
    names = []
    for case in ET.parse(junit).getroot().iter("testcase"):
        if case.find("failure") is not None or case.find("error") is not None:
            names.append(f"{case.get('classname')}::{case.get('name')}")
    return names


def table(records: list[dict], runs: int) -> str:
    rows: OrderedDict[tuple[str, str], dict] = OrderedDict()
    for rec in records:
        key = (rec["category"], rec["what"])
        row = rows.setdefault(key, {"trials": 0, "cases": 0, "done": 0, "failed": 0, "lost": 0, "duplicates": 0,
                                    "bad_files": 0, "files_checked": 0, "requests": 0, "let_in": 0, "stored": 0,
                                    "server_errors": 0, "extra": {}})
        row["trials"] += 1
        for k in ("cases", "done", "failed", "lost", "duplicates", "bad_files", "files_checked", "requests",
                  "let_in", "stored", "server_errors"):
            row[k] += int(rec.get(k, 0) or 0)
        for k in ("outage_s", "restarts", "preparations", "declined", "workers_used", "limited", "seconds"):
            if k in rec:
                row["extra"].setdefault(k, []).append(rec[k])
    lines = ["| class | what was tried | trials | cases (done / failed with a reason) or requests | "
             "files verified | lost | duplicated | corrupt or partial files | notes |",
             "| --- | --- | ---: | --- | ---: | ---: | ---: | ---: | --- |"]
    for (category, what), row in rows.items():
        if row["cases"]:
            work = f"{row['cases']} cases ({row['done']} / {row['failed']})"
        else:
            work = f"{row['requests']} requests"
        # lost: cases never finished (faults); refused input that was stored anyway (bad input); requests
        # let in without the right credentials (security; the flood row counts accepted submissions apart)
        lost = row["lost"] + row["stored"] + (row["let_in"] if category == "security" and "flood" not in what else 0)
        notes = []
        if category == "security":
            notes.append(f"let in: {row['let_in']}" if "flood" not in what else
                         f"accepted {row['let_in']}, limited {sum(row['extra'].get('limited', []))} (429)")
        if category == "bad input":
            notes.append(f"stored: {row['stored']}, 5xx: {row['server_errors']}")
        for k, values in row["extra"].items():
            if k in ("limited",):
                continue
            notes.append(f"{k}: {', '.join(str(v) for v in values)}")
        lines.append(f"| {category} | {what} | {row['trials']} | {work} | {row['files_checked']} | {lost} | "
                     f"{row['duplicates']} | {row['bad_files']} | {'; '.join(notes)} |")
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=int(os.environ.get("RUNS", "3")))
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "reliability.md")
    parser.add_argument("pytest_args", nargs="*")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="grainlab-reliability-"))
    records: list[dict] = []
    summary = []
    started = datetime.now(timezone.utc)
    for i in range(args.runs):
        rec_file, junit, seconds = run_once(i, work, args.pytest_args)
        if rec_file.exists():
            records += [json.loads(line) for line in rec_file.read_text().splitlines() if line.strip()]
        summary.append((i + 1, outcomes(junit), failures(junit), seconds))
    total_failed = sum(o["failed"] for _, o, _, _ in summary)
    doc = [
        "# Reliability and security figures",
        "",
        "Produced by `make reliability` (`python -m tests.reliability.report --runs N`), which runs",
        "`tests/reliability/` N times against real processes (Celery worker, Redis, uvicorn API, YADE",
        "children) and tallies what each test's audit found. The audit reads the stack's own database and",
        "data directory: every case finished (done, or failed/cancelled *with a reason*), no case with two",
        "results, every stored result and specimen re-hashed against its recorded sha256 and opened with",
        "xarray, and no temporary file left behind. **Lost** counts cases that never reached a final state",
        "or failed without a reason; for bad input and security, what was stored or let in.",
        "",
        f"Last run: {started:%Y-%m-%d %H:%M} UTC, {args.runs} run(s), on {platform.node()} "
        f"({os.cpu_count()} cores, Python {platform.python_version()}).",
        "",
        table(records, args.runs),
        "",
        "## Runs",
        "",
        "| run | passed | failed | skipped | wall time (s) | failed tests |",
        "| ---: | ---: | ---: | ---: | ---: | --- |",
    ]
    for n, o, failed, seconds in summary:
        doc.append(f"| {n} | {o['passed']} | {o['failed']} | {o['skipped']} | {seconds:.0f} | "
                   f"{', '.join(failed) or '-'} |")
    notes = ROOT / "tests" / "reliability" / "NOTES.md"
    if notes.exists():
        doc += ["", notes.read_text().strip()]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(doc) + "\n")
    print(f"wrote {args.out} ({len(records)} records, {total_failed} failed test(s) over {args.runs} run(s))")
    return 1 if total_failed else 0


if __name__ == "__main__":
    sys.exit(main())
