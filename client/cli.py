"""The ``grainlab`` command: submit, follow and fetch parameter studies from a shell."""

from __future__ import annotations

import argparse
import collections
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .api import (DEFAULT_TOKEN, DEFAULT_URL, ApiError, Client, GrainlabError, ServerError, StudyFailed, WaitTimeout,
                  default_url)

# The DESIGN's summary attributes, shown in `grainlab status ID` when present.
SUMMARY_COLUMNS = ("peak_deviatoric_stress", "axial_strain_at_peak", "max_projectile_force",
                   "max_bottom_force_increase", "final_penetration")
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_SERVER, EXIT_TIMEOUT = 0, 1, 2, 3, 4
EXIT_PIPE = 141  # 128 + SIGPIPE, as a shell reports a command whose reader left

EPILOG = """\
exit codes:
  0  success (for submit --wait / wait: every case done)
  1  a waited-for study ended failed or cancelled
  2  usage or validation error (bad arguments, invalid study file, any 4xx from the API)
  3  connection or server error (API unreachable or 5xx, after retries)
  4  wait --timeout expired before the study finished
  141  stdout closed before the output was written (e.g. `grainlab status --json | head`)

environment:
  GRAINLAB_URL        API address (default http://127.0.0.1:$GRAINLAB_PORT, else http://127.0.0.1:8000)
  GRAINLAB_PORT       the port of a local stack (`GRAINLAB_PORT=N make up`), used when GRAINLAB_URL is unset
  GRAINLAB_API_TOKEN  bearer token for writes (default dev-token, the dev server's)

examples:
  grainlab validate studies/paper-triaxial.yaml
  grainlab submit studies/demo-triaxial.yaml --wait
  grainlab calibrate my-sand.yaml --wait   # a calibrate block; csv: lab.csv is read beside the file
  grainlab status            # recent studies;  grainlab status 3   # one study's cases
  grainlab fetch 3 -o demo.nc && python -c "import xarray; print(xarray.open_dataset('demo.nc'))"
"""


# -- output helpers -------------------------------------------------------------------------------

def _print_json(obj: Any) -> None:
    print(json.dumps(obj, indent=2, default=str))


def _err(msg: str) -> None:
    print(f"grainlab: {msg}", file=sys.stderr)


def _table(rows: list[list[Any]], header: list[str]) -> str:
    text = [[str(c) for c in header]] + [["" if c is None else str(c) for c in row] for row in rows]
    widths = [max(len(r[i]) for r in text) for i in range(len(header))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in text]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _num(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def _counts(study: dict) -> str:
    return " ".join(f"{k}={v}" for k, v in sorted((study.get("counts") or {}).items()) if v)


# -- offline validation ---------------------------------------------------------------------------

def load_spec(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a study file (YAML or JSON) into a dict; ValueError if it is not one."""
    import yaml

    from simulations.study import load_yaml  # YAML 1.2 numbers (1e-3), as the API reads them

    p = Path(path)
    text = p.read_text(encoding="utf-8")
    try:
        data = json.loads(text) if p.suffix.lower() == ".json" else load_yaml(text)
    except (ValueError, yaml.YAMLError) as exc:
        raise ValueError(f"{p} is not valid {'JSON' if p.suffix.lower() == '.json' else 'YAML'}: "
                         f"{str(exc).splitlines()[0]}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{p}: a study spec is a mapping with name, kind, base and sweep")
    return data


def validate_spec(data: dict[str, Any]) -> tuple[Any, list[Any], list[dict[str, Any]]]:
    """Check a spec with the API's own models: (spec, cases, []) or (None, [], field errors)."""
    from pydantic import ValidationError

    from simulations.study import StudySpec, expand, field_errors

    try:
        spec = StudySpec.model_validate(data)
        return spec, expand(spec), []
    except ValidationError as exc:
        kind = data.get("kind")
        return None, [], field_errors(exc, kind if isinstance(kind, str) else None)


def _format_errors(errors: list[dict[str, Any]]) -> str:
    lines = []
    for err in errors:
        where = ".".join(str(p) for p in err.get("loc") or []) or "(spec)"
        msg = err.get("msg", "")
        if err.get("allowed") and "allowed" not in msg:
            msg += f" (allowed: {err['allowed']})"
        lines.append(f"  {where}: {msg}")
    return "\n".join(lines)


# -- commands -------------------------------------------------------------------------------------

def _client(args: argparse.Namespace) -> Client:
    return Client(args.url, args.token, retries=args.retries)


def _follow(client: Client, ids: list[int], args: argparse.Namespace) -> dict[int, dict]:
    bar = sys.stderr.isatty() and not args.quiet

    def report(study: dict) -> None:
        if not bar and not args.quiet:
            print(f"study {study['id']}: {study['state']} {study['progress']:.0%} ({_counts(study)})",
                  file=sys.stderr, flush=True)

    return client.follow(ids, progress=bar, interval=args.interval, timeout=args.timeout, on_update=report)


def _finish(client: Client, studies: dict[int, dict], args: argparse.Namespace, single: bool) -> int:
    code = EXIT_OK
    out = []
    for sid, study in studies.items():
        entry = dict(study)
        if study["state"] != "done":
            code = EXIT_FAILED
            failure = StudyFailed(study, client.failures(sid))
            entry["failures"] = failure.failures
            if not args.json:
                _err(str(failure))
        elif not args.json:
            print(f"study {sid} done: {study['total']} case(s).  Fetch: grainlab fetch {sid} -o study-{sid}.nc")
        # what the simulations warned about is shown where the user looks, not only in summary.warnings
        entry["warnings"] = client.warnings(sid)
        if not args.json:
            _print_warnings(entry["warnings"])
        out.append(entry)
    if args.json:
        _print_json(out[0] if single else out)
    return code


def _print_warnings(cases: list[dict[str, Any]]) -> None:
    if not cases:
        return
    print(f"{sum(len(c['warnings']) for c in cases)} warning(s) in {len(cases)} case(s):")
    for case in cases:
        point = ", ".join(f"{k}={_num(v)}" for k, v in case["point"].items())
        for text in case["warnings"]:
            print(f"  case {case['case_id']}{f' ({point})' if point else ''}: {text}")


def cmd_submit(args: argparse.Namespace) -> int:
    if not Path(args.file).is_file():
        _err(f"no such file: {args.file}")
        return EXIT_USAGE
    spec: Any = args.file
    if args.rerun:   # the file as it is, with rerun set: identical finished cases run again
        try:
            spec = {**load_spec(args.file), "rerun": True}
        except ValueError as exc:
            _err(str(exc))
            return EXIT_USAGE
    with _client(args) as client:
        study = client.submit(spec)
        if not args.json or not args.wait:
            if args.json:
                _print_json(study)
            else:
                hits = sum(1 for c in study.get("cases", []) if c.get("cache_hit"))
                print(f"submitted study {study['id']} '{study['name']}': {study['total']} case(s)"
                      f"{f', {hits} reused from earlier runs' if hits else ''}; state {study['state']}")
        if not args.wait:
            return EXIT_OK
        return _finish(client, _follow(client, [study["id"]], args), args, single=True)


def cmd_calibrate(args: argparse.Namespace) -> int:
    file = Path(args.file)
    if not file.is_file():
        _err(f"no such file: {args.file}")
        return EXIT_USAGE
    try:
        data = load_spec(file)
        if not isinstance(data.get("calibrate"), dict):
            raise ValueError(f"{args.file} has no calibrate block (free, target, match, trials): "
                             "a sweep is submitted with `grainlab submit`")
        from simulations.calibration import inline_targets

        spec = inline_targets(data, file.parent)
    except ValueError as exc:
        _err(str(exc))
        return EXIT_USAGE
    with _client(args) as client:
        study = client.submit(spec)
        cal = study.get("calibration") or {}
        if not args.json or not args.wait:
            if args.json:
                _print_json(study)
            else:
                n = len(spec["calibrate"].get("target") or [])
                print(f"submitted calibration study {study['id']} '{study['name']}': {cal.get('trials')} trials × "
                      f"{n} target(s), {cal.get('method')}; state {study['state']}")
        if not args.wait:
            return EXIT_OK
        study = _follow(client, [study["id"]], args)[study["id"]]
        return _finish_calibration(client, study, args)


def _finish_calibration(client: Client, study: dict, args: argparse.Namespace) -> int:
    """The end of `calibrate --wait`: the best trial and the trials, exit codes as `submit --wait`."""
    sid, cal = study["id"], study.get("calibration") or {}
    code = EXIT_OK if study["state"] == "done" else EXIT_FAILED
    warnings = client.warnings(sid)
    failure = StudyFailed(study, client.failures(sid)) if code != EXIT_OK else None
    if args.json:
        _print_json({**study, "warnings": warnings, **({"failures": failure.failures} if failure else {})})
        return code
    if failure:
        _err(str(failure))
        if cal.get("reason"):
            _err(f"the calibration failed: {cal['reason']}")
    print(f"study {sid} {study['state']}: {cal.get('proposed', 0)} of {cal.get('trials', '?')} trials "
          f"({_counts({'counts': cal.get('counts')})})")
    print(_best_line(cal))
    if cal.get("history"):
        print(_trials_table(cal, list((study.get("spec") or {}).get("calibrate", {}).get("free") or {})))
    if warnings:
        if len(warnings) <= 10:
            _print_warnings(warnings)
        else:
            print(f"{len(warnings)} case(s) reported warnings: `grainlab --json status {sid}` gives them")
    print(f"Fetch: grainlab fetch {sid} -o study-{sid}.nc")
    return code


def _best_line(cal: dict) -> str:
    best = cal.get("best")
    if not best:
        return "best: no trial scored"
    values = ", ".join(f"{k}={_num(v)}" for k, v in best["params"].items())
    return f"best trial {best['number']}: misfit {_num(best['misfit'])}, {values}"


def _trials_table(cal: dict, free: list[str], limit: int = 20) -> str:
    """The trials in order, the best marked; past ``limit`` trials only the ``limit`` best are shown."""
    trials = cal.get("history") or []
    if not free and trials:
        free = list(trials[0]["params"])
    best = (cal.get("best") or {}).get("number")
    shown = trials
    if len(trials) > limit:
        shown = sorted(trials, key=lambda t: (t.get("misfit") is None, t.get("misfit") or 0.0))[:limit]
    rows = [[f"{t['number']}{' *' if t['number'] == best else ''}", t["state"],
             *[_num(t["params"].get(k)) for k in free], _num(t["misfit"]) if t.get("misfit") is not None else "",
             " ".join(map(str, t.get("cases") or [])), (t.get("reason") or "").replace("\n", " ")[:60]]
            for t in sorted(shown, key=lambda t: t["number"])]
    table = _table(rows, ["TRIAL", "STATE", *free, "MISFIT", "CASES", "REASON"])
    if len(trials) > limit:
        table += f"\n({limit} best of {len(trials)} trials shown)"
    return table


def cmd_wait(args: argparse.Namespace) -> int:
    with _client(args) as client:
        return _finish(client, _follow(client, args.ids, args), args, single=len(args.ids) == 1)


def cmd_status(args: argparse.Namespace) -> int:
    with _client(args) as client:
        if args.id is None:
            studies = client.studies(limit=args.limit)
            if args.json:
                _print_json(studies)
                return EXIT_OK
            rows = [[s["id"], s["name"], s["kind"], s["state"], f"{s['progress']:.0%}",
                     f"{(s.get('counts') or {}).get('done', 0)}/{s['total']}", ",".join(s.get("swept") or []),
                     str(s.get("created_at", ""))[:19].replace("T", " ")] for s in studies]
            print(_table(rows, ["ID", "NAME", "KIND", "STATE", "PROGRESS", "DONE", "SWEPT", "CREATED"])
                  if rows else "no studies yet")
            return EXIT_OK
        study = client.study(args.id)
        cases = client.cases(args.id)
        if args.json:
            _print_json({**study, "cases": cases})
            return EXIT_OK
        print(f"study {study['id']} '{study['name']}' ({study['kind']}): {study['state']}, "
              f"{study['progress']:.0%}, {_counts(study)}")
        cal = study.get("calibration")
        if cal:
            print(f"calibration {cal['state']}: {cal['proposed']} of {cal['trials']} trials proposed; "
                  f"{_best_line(cal)}")
        swept = list(study.get("swept") or [])
        numeric = {k for c in cases for k, v in (c.get("summary") or {}).items() if isinstance(v, (int, float))}
        summary_keys = [k for k in SUMMARY_COLUMNS if k in numeric] or sorted(numeric)[:2]
        rows = []
        for c in cases:
            reason = (c.get("reason") or "").replace("\n", " ")
            rows.append([c["id"], c["state"], f"{c['progress']:.0%}"]
                        + [_num((c.get("point") or {}).get(n, c["params"].get(n))) for n in swept]
                        + [_num(c["summary"][k]) if k in (c.get("summary") or {}) else "" for k in summary_keys]
                        + [_attempts(c), "yes" if c.get("cache_hit") else "", reason[:60]])
        print(_table(rows, ["CASE", "STATE", "PROGRESS", *swept, *summary_keys, "ATTEMPTS", "CACHED", "REASON"]))
        return EXIT_OK


def _attempts(case: dict) -> str:
    """A case's attempts, with those that ended through no fault of the case: "2 (1 interrupted)"."""
    attempts = case.get("attempts") or []
    requeued = collections.Counter(a["outcome"] for a in attempts
                                   if a["outcome"] in ("interrupted", "lost", "timed_out"))
    resumed = sum(1 for a in attempts if a.get("resumed_from"))
    if resumed:
        requeued["resumed"] = resumed
    notes = ", ".join(f"{n} {outcome}" for outcome, n in sorted(requeued.items()))
    return f"{len(attempts)} ({notes})" if notes else str(len(attempts) or "")


def cmd_fetch(args: argparse.Namespace) -> int:
    out = args.output or (f"case-{args.id}.nc" if args.case else f"study-{args.id}.nc")
    with _client(args) as client:
        path = client.download_case(args.id, out) if args.case else client.download_dataset(args.id, out)
    size = path.stat().st_size
    if args.json:
        _print_json({"path": str(path), "bytes": size, "case" if args.case else "study": args.id})
    else:
        print(f"wrote {path} ({size / 1e6:.2f} MB)")
    return EXIT_OK


def cmd_cancel(args: argparse.Namespace) -> int:
    with _client(args) as client:
        cancelled = client.cancel(args.id)
    if args.json:
        _print_json({"study": args.id, "cancelled": cancelled})
    else:
        print(f"study {args.id}: cancelled {len(cancelled)} case(s)"
              + (f": {', '.join(map(str, cancelled))}" if cancelled else ""))
    return EXIT_OK


def cmd_retry(args: argparse.Namespace) -> int:
    with _client(args) as client:
        case = client.retry(args.case_id)
    if args.json:
        _print_json(case)
    else:
        print(f"case {case['id']} (study {case['study_id']}): {case['state']}, attempt {len(case['attempts']) + 1}")
    return EXIT_OK


def cmd_workers_slurm(args: argparse.Namespace) -> int:
    """Write the pilots' sbatch script and submit it (workers/slurm.py): on a cluster's login node, with the
    deployment's GRAINLAB_ settings in the environment."""
    from core.config import get_settings
    from workers.slurm import Pilots, SlurmError, submit

    try:
        pilots = Pilots(jobs=args.jobs, time=args.time, cpus_per_job=args.cpus_per_job, partition=args.partition,
                        drain_s=args.drain_s, at_once=args.at_once)
    except ValueError as exc:
        _err(str(exc))
        return EXIT_USAGE
    folder = Path(args.folder) if args.folder else get_settings().data_dir / "slurm"
    try:
        path, job = submit(pilots, folder, dry_run=args.dry_run)
    except SlurmError as exc:
        _err(f"sbatch refused the pilots: {exc}")
        return EXIT_FAILED
    if args.json:
        _print_json({"script": str(path), "job": job, "jobs": pilots.jobs, "logs": str(folder)})
    elif job is None:
        print(f"wrote {path} (not submitted: sbatch {path})")
    else:
        print(f"submitted job {job}: {pilots.jobs} pilot(s) of {pilots.time}; script {path}, logs in {folder}")
    return EXIT_OK


def cmd_validate(args: argparse.Namespace) -> int:
    try:
        # a calibration's csv files are read as `calibrate` reads them, so what passes here submits
        from simulations.calibration import inline_targets

        data = inline_targets(load_spec(args.file), Path(args.file).parent)
    except (OSError, ValueError) as exc:
        if args.json:
            _print_json({"ok": False, "file": args.file, "errors": [{"loc": [], "msg": str(exc), "type": "file"}]})
        else:
            _err(str(exc))
        return EXIT_USAGE
    spec, cases, errors = validate_spec(data)
    if errors:
        if args.json:
            _print_json({"ok": False, "file": args.file, "errors": errors})
        else:
            _err(f"{args.file} is not a valid study:\n{_format_errors(errors)}")
        return EXIT_USAGE
    swept, block = spec.swept(), getattr(spec, "calibrate", None)
    # a calibration's cases are proposed as it runs: as many as its trials run, one per target each
    n_cases = block.trials * len(block.target) if block is not None else len(cases)
    if args.json:
        _print_json({"ok": True, "file": args.file, "name": spec.name, "kind": spec.kind, "n_cases": n_cases,
                     "swept": swept})
    elif block is not None:
        print(f"{args.file}: valid {spec.kind} calibration '{spec.name}', {block.trials} trials × "
              f"{len(block.target)} target(s) = {n_cases} case(s), free: {', '.join(block.free)}")
    else:
        print(f"{args.file}: valid {spec.kind} study '{spec.name}', {n_cases} case(s)"
              + (f", swept: {', '.join(swept)}" if swept else ""))
    return EXIT_OK


# -- parser ---------------------------------------------------------------------------------------

def _globals(parser: argparse.ArgumentParser, suppress: bool) -> None:
    def default(value: Any) -> Any:
        return argparse.SUPPRESS if suppress else value

    g = parser.add_argument_group("connection and output")
    g.add_argument("--url", default=default(default_url()),
                   help="API address (env GRAINLAB_URL, else 127.0.0.1:GRAINLAB_PORT; default %s)" % DEFAULT_URL)
    g.add_argument("--token", default=default(os.environ.get("GRAINLAB_API_TOKEN", DEFAULT_TOKEN)),
                   help="bearer token (env GRAINLAB_API_TOKEN; default the dev server's)")
    g.add_argument("--json", action="store_true", default=default(False), help="machine-readable output on stdout")
    g.add_argument("--quiet", "-q", action="store_true", default=default(False), help="no progress output")
    g.add_argument("--retries", type=int, default=default(5),
                   help="retries on connection errors and 5xx, with exponential backoff (default 5)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="grainlab", description="Run and fetch grainlab DEM parameter studies.",
                                     epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    _globals(parser, suppress=False)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    def command(name: str, help_: str, func) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_, description=help_, epilog=EPILOG,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        _globals(p, suppress=True)
        p.set_defaults(func=func)
        return p

    def waiting(p: argparse.ArgumentParser) -> None:
        p.add_argument("--interval", type=float, default=1.0, help="seconds between polls (default 1)")
        p.add_argument("--timeout", type=float, default=None, help="give up after this many seconds (exit 4)")

    p = command("submit", "submit a study file (YAML or JSON)", cmd_submit)
    p.add_argument("file", help="study file, e.g. studies/demo-triaxial.yaml")
    p.add_argument("--wait", action="store_true", help="follow it to the end with a progress bar")
    p.add_argument("--rerun", action="store_true",
                   help="run every case again, also those identical to a finished one (which are otherwise "
                        "reused: done at once with that case's result); the same as rerun: true in the file")
    waiting(p)

    p = command("calibrate", "submit a calibration study file (a calibrate block); csv: FILE targets are read "
                             "beside it", cmd_calibrate)
    p.add_argument("file", help="study file (YAML or JSON) with a calibrate block; a target's csv may name a CSV "
                                "file (relative to the study file) with its stress_unit and strain_unit beside it")
    p.add_argument("--wait", action="store_true",
                   help="follow it to the end, then print the best parameters and the trials")
    waiting(p)

    p = command("status", "list recent studies, or one study's cases", cmd_status)
    p.add_argument("id", nargs="?", type=int, help="a study id (left out: recent studies)")
    p.add_argument("--limit", type=int, default=20, help="how many studies to list (default 20)")

    p = command("wait", "follow studies to the end with a live progress bar each", cmd_wait)
    p.add_argument("ids", nargs="+", type=int, metavar="ID", help="study id(s)")
    waiting(p)

    p = command("fetch", "download a study's combined netCDF dataset (or a case's with --case)", cmd_fetch)
    p.add_argument("id", type=int, help="study id (case id with --case)")
    p.add_argument("-o", "--output", help="output file (default study-ID.nc / case-ID.nc)")
    p.add_argument("--case", action="store_true", help="ID is a case: fetch its result file")

    p = command("cancel", "cancel every unfinished case of a study", cmd_cancel)
    p.add_argument("id", type=int, help="study id")

    p = command("retry", "run a failed or cancelled case again", cmd_retry)
    p.add_argument("case_id", type=int, help="case id")

    p = command("validate", "check a study file offline and print its number of cases", cmd_validate)
    p.add_argument("file", help="study file (YAML or JSON)")

    p = command("workers", "start workers elsewhere: `grainlab workers slurm` submits them as Slurm jobs",
                lambda a: EXIT_USAGE)
    kinds = p.add_subparsers(dest="where", metavar="WHERE", required=True)
    p = kinds.add_parser("slurm", help="pilot workers as a Slurm job array (docs/cluster.md, 'Slurm')",
                         description="Write an sbatch script of pilot workers for this deployment (its GRAINLAB_ "
                                     "settings) and submit it. Each job runs a Celery worker that takes cases "
                                     "while its walltime lasts and leaves a running one at a checkpoint.")
    _globals(p, suppress=True)
    p.set_defaults(func=cmd_workers_slurm)
    p.add_argument("--jobs", type=int, required=True, help="array tasks, one pilot each")
    p.add_argument("--time", required=True, help="walltime per job, [D-]HH:MM:SS")
    p.add_argument("--partition", help="Slurm partition (default: the cluster's default)")
    p.add_argument("--cpus-per-job", type=int, default=1, help="CPUs per job, one case on each (default 1)")
    p.add_argument("--drain-s", type=float, default=300.0,
                   help="stop the worker this long before the walltime ends, so that its case checkpoints "
                        "(default 300)")
    p.add_argument("--at-once", type=int, help="array tasks running at once (sbatch's --array=1-N%%K)")
    p.add_argument("--folder", help="where the script and the jobs' logs go (default DATA_DIR/slurm)")
    p.add_argument("--dry-run", action="store_true", help="write the script, do not submit it")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``grainlab`` console script; returns the exit code."""
    try:
        try:
            return _main(argv)
        finally:
            sys.stdout.flush()  # here, not at exit, so that a closed pipe is caught below
    except BrokenPipeError:
        # the reader left early (`grainlab ... | head`): stop quietly, and point stdout at
        # /dev/null so that the interpreter's own flush at exit does not fail again
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_PIPE


def _main(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ApiError as exc:
        if args.json:
            _print_json({"error": "api", "status": exc.status, "detail": exc.detail})
        _err(str(exc))
        return EXIT_USAGE
    except ServerError as exc:
        if args.json:
            _print_json({"error": "server", "status": exc.status, "message": str(exc)})
        _err(str(exc))
        return EXIT_SERVER
    except WaitTimeout as exc:
        _err(str(exc))
        return EXIT_TIMEOUT
    except StudyFailed as exc:
        _err(str(exc))
        return EXIT_FAILED
    except GrainlabError as exc:
        _err(str(exc))
        return EXIT_SERVER
    except KeyboardInterrupt:
        _err("interrupted (the study keeps running on the server)")
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
