"""The YADE child's side of its protocol with the service: the job file in, progress lines
and the result files out, and the frame every case script shares around them.

The service's side is simulations/runner.py (it writes job.json, reads the progress lines)
and storage/results.py (it reads result.npz and result.json). Imported inside a ``yade``
process, like yade_common: only the standard library, numpy and yade.

A script exits 0 when done, EXIT_BAD_INPUT (2) on a job file it cannot run, EXIT_DIVERGED
(3) when the simulation blew up, EXIT_STOPPED (75) when it saved a checkpoint and stopped
because the service asked (a STOP_REQUEST file in its output folder), 1 on any other
exception (run_main).
"""

import hashlib
import json
import os
import sys
import time
import traceback

import yade_common as yc
from yade import *  # noqa: F401,F403  (O, Sphere)

EXIT_DIVERGED = 3
EXIT_BAD_INPUT = 2
EXIT_STOPPED = 75             # simulations.runner.EXIT_STOPPED
STOP_REQUEST = "stop-requested"   # simulations.runner.STOP_REQUEST


# ----------------------------------------------------------------- job i/o

# the parameters of simulations.base.MaterialParams, which every case script reads (a
# script's PARAMS adds its kind's own: tests/simulations/test_script_contract.py)
MATERIAL_PARAMS = ("seed", "mean_radius_m", "radius_spread", "particle_density_kg_m3", "normal_modulus_mpa",
                   "stiffness_ratio", "friction_angle_deg", "beta_r", "rolling_law", "damping")
# what simulations/runner.write_job puts in every job file besides the parameters
JOB_KEYS = ("kind", "mode", "output_dir", "specimen_path", "specimen_key", "specimen_fields", "threads",
            "checkpoint_dir", "checkpoint_interval_s", "checkpoint_max_share", "checkpoint_keep", "physics_version")


def bad_input(message):
    """Stop the child: its job file is not one it can run (EXIT_BAD_INPUT)."""
    sys.stderr.write("grainlab: bad job file: %s\n" % message)
    sys.stderr.flush()
    sys.exit(EXIT_BAD_INPUT)


def read_job(names, argv=None):
    """Read the job file named on the command line; its params must be exactly `names`.

    The service writes every parameter of the case (simulations/runner.write_job): the
    script has no default to fall back on, and a name it does not know is refused rather
    than ignored. ``yade -x script.py job.json`` gives ``sys.argv == ['script.py',
    'job.json']`` (verified on YADE 2023.02a).
    """
    argv = sys.argv if argv is None else argv
    args = [a for a in argv[1:] if a.endswith(".json")] or argv[1:]
    if not args:
        sys.stderr.write("usage: yade -n -x %s <job.json>\n" % argv[0])
        sys.exit(EXIT_BAD_INPUT)
    try:
        with open(args[0]) as f:
            job = json.load(f)
    except (OSError, ValueError) as exc:
        bad_input("cannot read %s: %s" % (args[0], exc))
    if not isinstance(job, dict) or not isinstance(job.get("params"), dict):
        bad_input("%s is not a job: an object with a params object is expected" % args[0])
    for key in ("params",) + JOB_KEYS:
        if key not in job:
            bad_input("%s lacks %r" % (args[0], key))
    params = job["params"]
    missing = [name for name in names if name not in params]
    if missing:
        bad_input("%s: params lacks %s (every parameter must be given)"
                  % (args[0], ", ".join(repr(name) for name in missing)))
    unknown = sorted(set(params) - set(names))
    if unknown:
        bad_input("%s: params has %s, which this script does not know (it reads %s)"
                  % (args[0], ", ".join(repr(name) for name in unknown), ", ".join(names)))
    outside = sorted(set(job["specimen_fields"]) - set(names))
    if outside:
        bad_input("%s: specimen_fields names %s, not a parameter" % (args[0], ", ".join(map(repr, outside))))
    if job["mode"] not in ("prepare", "run"):
        bad_input("job mode must be 'prepare' or 'run', got %r" % (job["mode"],))
    # the thread count moves a run's last digits: the job states the one it is recorded with
    if job["threads"] != O.numThreads:
        bad_input("%s: threads is %r, but YADE runs %d (yade -j)" % (args[0], job["threads"], O.numThreads))
    interval = job["checkpoint_interval_s"]
    if isinstance(interval, bool) or not isinstance(interval, (int, float)) or not interval > 0:
        bad_input("%s: checkpoint_interval_s must be a number > 0, got %r" % (args[0], interval))
    share = job["checkpoint_max_share"]
    if isinstance(share, bool) or not isinstance(share, (int, float)) or not 0 < share <= 1:
        bad_input("%s: checkpoint_max_share must be a number in (0, 1], got %r" % (args[0], share))
    if not isinstance(job["checkpoint_keep"], bool):
        bad_input("%s: checkpoint_keep must be true or false, got %r" % (args[0], job["checkpoint_keep"]))
    if not isinstance(job["checkpoint_dir"], str):
        bad_input("%s: checkpoint_dir must be a path or \"\" (none), got %r" % (args[0], job["checkpoint_dir"]))
    return job


def yade_version():
    try:
        from yade.config import version
        return str(version)
    except Exception:  # pragma: no cover
        return "unknown"


def script_sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        h.update(f.read())
    return h.hexdigest()


# --------------------------------------------------------------- progress

class Progress:
    """Prints ``GRAINLAB_PROGRESS {json}`` lines; fraction never decreases. Fields given to
    note() (where the run resumed from, its newest checkpoint) go into every line after."""

    def __init__(self):
        self.last = 0.0
        self.phase = None
        self.noted = {}

    def note(self, **fields):
        """Fields every later line carries; a line with them goes out at once (before the
        first progress line its phase is null)."""
        self.noted.update(fields)
        self.emit(self.last, self.phase)

    def emit(self, fraction, phase, **extra):
        fraction = float(min(1.0, max(self.last, fraction)))
        self.last, self.phase = fraction, phase
        rec = {"fraction": round(fraction, 4), "iteration": int(O.iter),
               "time": float(O.time), "phase": phase}
        rec.update(self.noted)
        rec.update(extra)
        sys.stdout.write("GRAINLAB_PROGRESS " + json.dumps(rec) + "\n")
        sys.stdout.flush()


# ------------------------------------------------------- a case script's frame

WARNINGS = []   # this child's warnings, in order (specimen.json, result.json)


def warn(msg):
    WARNINGS.append(msg)
    sys.stderr.write("grainlab warning: %s\n" % msg)
    sys.stderr.flush()


class Job:
    """A case script's job file, read and checked (read_job), and what follows from it.

    `names`: the parameters the script reads; `prep_weight_in_run`: the share of the
    progress bar a preparation takes in a run that has to make its specimen first. Made by
    the entry script, whose sha256 goes into result.json: under `yade -x` its __file__ is
    the launcher's, but the code object that calls Job knows its path.
"""

    current = None   # the job this child runs, for the modules of a script split in parts

    def __init__(self, names, prep_weight_in_run):
        Job.current = self
        self.t_start = time.time()
        self.script_path = os.path.abspath(sys._getframe(1).f_code.co_filename)
        self.progress = Progress()
        job = read_job(names)
        self.params = job["params"]
        self.mode = job["mode"]
        self.out = job["output_dir"]
        self.specimen = job["specimen_path"]
        self.specimen_key = job["specimen_key"]   # the service's CaseKind.specimen_key
        self.threads = job["threads"]
        self.checkpoint_dir = job["checkpoint_dir"]          # "": this run keeps no checkpoints
        self.checkpoint_interval_s = float(job["checkpoint_interval_s"])
        self.checkpoint_max_share = float(job["checkpoint_max_share"])
        self.checkpoint_keep = job["checkpoint_keep"]   # true: the caller removes them after the result
        self.physics_version = job["physics_version"]
        self.specimen_params = {k: self.params[k] for k in job["specimen_fields"]}
        os.makedirs(self.out, exist_ok=True)
        # a run makes its specimen first when no file holds it yet
        self.will_prepare = self.mode == "prepare" or not (self.specimen and os.path.exists(self.specimen))
        if self.mode == "prepare":
            self.prep_span, self.run_span = (0.0, 1.0), None
        elif self.will_prepare:
            self.prep_span, self.run_span = (0.0, prep_weight_in_run), (prep_weight_in_run, 1.0)
        else:
            self.prep_span, self.run_span = None, (0.0, 1.0)


def install_hooks(namespace, state, **hooks):
    """Put each hook under its name into `namespace`, the case script's globals, where the
    PyRunners' commands ("grainlab_tick()", ...) find it. Not into builtins: YADE puts each
    labelled engine there under its label, and the PyRunners carry their hook's name as
    label, so "grainlab_tick()" would call the engine, which runs its command again. An
    exception inside a hook is kept in state.error and pauses the scene: check_error
    raises it once O.run returns."""
    def guarded(hook):
        def run():
            try:
                hook()
            except Exception:
                state.error = traceback.format_exc()
                O.pause()
        return run

    for name, hook in hooks.items():
        namespace[name] = guarded(hook)


def by_phase(state, prepare, run):
    """A tick that calls prepare() while state.phase is "prepare", run() after."""
    return lambda: prepare() if state.phase == "prepare" else run()


def progress_hook(job, state, run_phase, run_fraction):
    """The progress line: the preparation's state.prep_fraction, then run_fraction() of
    the run, each over its share of the bar (Job.prep_span, Job.run_span)."""
    def emit():
        if state.phase == "prepare":
            if job.prep_span is None:
                return
            a, b = job.prep_span
            job.progress.emit(a + (b - a) * state.prep_fraction, "prepare", stage=state.stage)
        else:
            a, b = job.run_span
            job.progress.emit(a + (b - a) * min(1.0, run_fraction()), run_phase)
    return emit


def die_diverged(state):
    sys.stderr.write("grainlab: simulation diverged at iteration %d (t=%.4g s): %s\n"
                     % (O.iter, O.time, state.diverged))
    sys.stderr.flush()
    sys.exit(EXIT_DIVERGED)


def check_error(state):
    if state.error:
        sys.stderr.write(state.error)
        raise RuntimeError("exception inside the simulation loop (traceback above)")


def tag_scene(job, kind):
    """What a saved specimen says of itself: its kind and the key of its parameters."""
    O.tags["grainlab_kind"] = kind
    O.tags["grainlab_prep_key"] = job.specimen_key
    O.tags["grainlab_script_format"] = yc.SCRIPT_FORMAT_VERSION
    O.tags["grainlab_prep_params"] = json.dumps(job.specimen_params, sort_keys=True)


def save_prepared(job, info, what):
    """The prepared scene saved to the job's specimen_path, `info` (with its key, parameters,
    warnings and YADE's version) in its tags and in specimen.json; `what` names it in a
    warning ("specimen", "layer")."""
    info.update(prep_key=job.specimen_key, prep_params=job.specimen_params, warnings=list(WARNINGS),
                yade_version=yade_version())
    O.tags["grainlab_specimen_info"] = json.dumps(info, sort_keys=True)
    if job.specimen:
        yc.atomic_save_scene(job.specimen)
    else:
        warn("no specimen_path given: %s not saved" % what)
    yc.atomic_write_json(os.path.join(job.out, "specimen.json"), info)
    return info


def load_prepared(job, what, made):
    """The saved specimen read back (yade_common.load_scene) and checked to be this case's: (its info,
    its spheres' ids). `what`, `made`: how a refusal names it ("layer", "deposited")."""
    note = yc.renewal_warning(yc.load_scene(job.specimen))   # O.load, contacts laid out afresh
    if note:
        warn(note)
    tags = O.tags.keys()
    key = O.tags["grainlab_prep_key"] if "grainlab_prep_key" in tags else None
    if key != job.specimen_key:
        raise RuntimeError(
            "%s %s was %s with other parameters (key %s, expected %s): %s"
            % (what, job.specimen, made, key, job.specimen_key,
               O.tags["grainlab_prep_params"] if "grainlab_prep_params" in tags else "?"))
    ids = [b.id for b in O.bodies if isinstance(b.shape, Sphere)]
    return json.loads(O.tags["grainlab_specimen_info"]), ids


def starting_specimen(job, state, prepare, load, timing_extra=dict):
    """The specimen a run starts from, prepared here (then read back from its file,
    exactly as a later case reusing it will: both give the same bits) or loaded; None
    in "prepare" mode, whose work ends there. timing_extra(): the preparation's extra
    PhaseTiming figures."""
    if job.will_prepare:
        timing = yc.PhaseTiming("prepare")
        spec = prepare()
        timing.dump(**timing_extra())
        check_error(state)
        if job.mode == "run" and job.specimen:
            spec = load()
    else:
        spec = load()
    if job.mode == "prepare":
        job.progress.emit(1.0, "prepare", stage="done")
        return None
    return spec


def write_result(job, arrays, attrs, prepared, **more):
    """result.npz (the arrays) and result.json: the scalars, the warnings of the prepared
    specimen (its info) and of this run, provenance; `more`: the kind's own keys (the
    specimen's info under its kind's name among them)."""
    yc.atomic_save_npz(os.path.join(job.out, "result.npz"), **arrays)
    result = {
        "attrs": attrs,
        "warnings": list(dict.fromkeys(list(prepared.get("warnings", [])) + WARNINGS)),
        "yade_version": yade_version(),
        "threads": job.threads,   # an execution setting, not hashed (simulations/IDENTITY.md)
        "rolling_law": job.params["rolling_law"],
        "prep_key": job.specimen_key,
        "script_sha256": script_sha256(job.script_path),
    }
    result.update(more)
    yc.atomic_write_json(os.path.join(job.out, "result.json"), result)


def run_main(main):
    """Exit with main()'s code; any exception: its traceback on stderr, exit code 1."""
    try:
        rc = main()
    except SystemExit:
        raise
    except BaseException:
        traceback.print_exc()
        sys.stderr.flush()
        sys.exit(1)
    sys.stdout.flush()
    sys.exit(rc)
