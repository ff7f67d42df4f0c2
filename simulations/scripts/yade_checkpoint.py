"""Checkpoints of a running case, inside the YADE child: save its state, find one to resume from.

A checkpoint is a folder ``<checkpoint_dir>/<iteration>/`` holding the YADE scene (O.save),
the case's recorded arrays (state.npz) and its other state (state.json), and manifest.json,
written last and atomically: what the checkpoint belongs to (kind, specimen key, every
parameter, physics and YADE versions) and the sha256 of each file. A folder without a
manifest, or whose files do not match it, is a checkpoint cut short or damaged: it is
skipped with a warning, as is one of another job. The two newest are kept, so a damaged
newest falls back to the one before. A STOP_REQUEST file in the job's output folder (the
service's stop) makes a checkpoint due at once; once it is written the child exits with
EXIT_STOPPED. simulations/TRIAXIAL.md, "Checkpoints", says what a
resumed run gives. Imported inside a ``yade`` process: only the standard library, numpy, yade.
"""

import hashlib
import json
import os
import shutil
import sys
import time

import numpy as np

import yade_common as yc
import yade_job as yj
from yade import O

FORMAT = "1"          # the layout of a checkpoint folder; another one is never resumed from
SCENE = "scene.yade.gz"
KEEP = 2              # checkpoints kept: the newest and the one before it


def _sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def identity(job, kind):
    """What a checkpoint must share with a job to be resumed by it."""
    return {"format": FORMAT, "kind": kind, "specimen_key": job.specimen_key,
            "params": json.loads(json.dumps(job.params, sort_keys=True)),
            "physics_version": job.physics_version, "yade_version": yj.yade_version(),
            "threads": job.threads}


def restore_frame(job, state):
    """The job's frame as a checkpoint's state saved it: where the run sits on the progress bar
    (its span and place) and the warnings it had given."""
    job.will_prepare = state["will_prepare"]
    job.prep_span, job.run_span = None, tuple(state["run_span"])
    job.progress.last = state["progress"]
    for w in state["warnings"]:
        if w not in yj.WARNINGS:
            yj.WARNINGS.append(w)


class Checkpoints:
    """The checkpoints of one job: `due()` every checkpoint_interval_s of wall time (longer
    when saves are slow, so that they take at most checkpoint_max_share of the run),
    `save(state, arrays)`, `latest()` the newest valid one. Disabled (saves nothing, finds
    nothing) when the job's checkpoint_dir is "" or cannot be written."""

    def __init__(self, job, kind):
        self.dir = job.checkpoint_dir
        self.interval = job.checkpoint_interval_s
        self.max_share = job.checkpoint_max_share
        self.keep = job.checkpoint_keep
        self.identity = identity(job, kind)
        self.stop_file = os.path.join(job.out, yj.STOP_REQUEST) if job.out else None
        self.last = time.time()
        self.written = 0
        self.save_wall_s = []
        if self.dir:
            try:
                os.makedirs(self.dir, exist_ok=True)
            except OSError as exc:
                yj.warn("checkpoint_dir %s cannot be made (%s): this run keeps no checkpoints" % (self.dir, exc))
                self.dir = ""

    def stop_requested(self):
        return bool(self.stop_file) and os.path.exists(self.stop_file)

    def due(self):
        """A checkpoint is due every checkpoint_interval_s of wall time, or the last save's time
        over checkpoint_max_share when that is longer, or at once on a stop request."""
        if not self.dir:
            return False
        interval = max(self.interval, self.save_wall_s[-1] / self.max_share if self.save_wall_s else 0.0)
        return time.time() - self.last >= interval or self.stop_requested()

    def save(self, state, arrays):
        """The scene and the case's state into a new folder named by the iteration, the
        manifest last; then the older folders beyond KEEP removed. A write that fails
        warns and disables checkpoints: it does not fail the case."""
        if not self.dir:
            return
        t0 = time.time()
        folder = os.path.join(self.dir, "%012d" % O.iter)
        try:
            os.makedirs(folder, exist_ok=True)
            yc.atomic_save_scene(os.path.join(folder, SCENE))
            yc.atomic_save_npz(os.path.join(folder, "state.npz"), **arrays)
            yc.atomic_write_json(os.path.join(folder, "state.json"), state)
            files = {n: _sha256(os.path.join(folder, n)) for n in (SCENE, "state.npz", "state.json")}
            manifest = {"identity": self.identity, "files": files, "iteration": int(O.iter),
                        "time": float(O.time), "written_at": time.time()}
            yc.atomic_write_json(os.path.join(folder, "manifest.json"), manifest)
            for old in self._folders()[KEEP:]:
                self._remove(old)
        except OSError as exc:
            yj.warn("checkpoint in %s not written (%s): this run keeps no more checkpoints" % (folder, exc))
            self.dir = ""
            return
        self.written += 1
        self.last = time.time()
        self.save_wall_s.append(self.last - t0)
        if yj.Job.current is not None:   # the service learns where a next attempt can resume
            progress = yj.Job.current.progress
            progress.note(checkpoint={"iteration": int(O.iter), "time": float(O.time),
                                      "fraction": round(progress.last, 4)})
        if self.stop_requested():
            print("checkpoint %s written at iteration %d: stopping as the service asked" % (folder, O.iter))
            sys.stdout.flush()
            sys.exit(yj.EXIT_STOPPED)

    def _remove(self, name):
        """A checkpoint folder removed, its manifest first: cut short, it is never taken as whole."""
        folder = os.path.join(self.dir, name)
        try:
            os.remove(os.path.join(folder, "manifest.json"))
        except OSError:
            pass
        shutil.rmtree(folder, ignore_errors=True)

    def _folders(self):
        """The checkpoint folders, newest (highest iteration) first."""
        try:
            names = [n for n in os.listdir(self.dir) if n.isdigit()]
        except OSError:
            return []
        return sorted(names, reverse=True)

    def latest(self):
        """(folder, state, arrays) of the newest checkpoint that is whole and this job's, or
        None; each one skipped on the way is named in a warning with the reason."""
        if not self.dir:
            return None
        for name in self._folders():
            folder = os.path.join(self.dir, name)
            why = self._invalid(folder)
            if why:
                yj.warn("checkpoint %s skipped: %s" % (folder, why))
                continue
            with open(os.path.join(folder, "state.json")) as f:
                state = json.load(f)
            with np.load(os.path.join(folder, "state.npz")) as z:
                arrays = {k: z[k] for k in z.files}
            return folder, state, arrays
        return None

    def _invalid(self, folder):
        """Why the checkpoint in `folder` cannot be resumed from, or None."""
        try:
            with open(os.path.join(folder, "manifest.json")) as f:
                manifest = json.load(f)
        except (OSError, ValueError) as exc:
            return "no readable manifest (%s)" % exc
        mine = manifest.get("identity") or {}
        other = sorted(k for k in set(mine) | set(self.identity) if mine.get(k) != self.identity.get(k))
        if other:
            if "params" in other:
                params = mine.get("params") or {}
                other.remove("params")
                other += ["params.%s" % k for k in sorted(set(params) | set(self.identity["params"]))
                          if params.get(k) != self.identity["params"].get(k)]
            return "it belongs to another job (%s differ)" % ", ".join(other)
        for name, digest in sorted((manifest.get("files") or {}).items()):
            path = os.path.join(folder, name)
            try:
                actual = _sha256(path)
            except OSError as exc:
                return "%s unreadable (%s)" % (name, exc)
            if actual != digest:
                return "%s does not match its checksum (damaged or cut short)" % name
        if set(manifest.get("files") or {}) != {SCENE, "state.npz", "state.json"}:
            return "its manifest does not list the checkpoint's files"
        return None

    def remove_all(self):
        """The job's checkpoints removed: its result is written (left to the caller with checkpoint_keep)."""
        if self.dir and not self.keep:
            for name in self._folders():
                self._remove(name)
            try:
                os.rmdir(self.dir)   # the folder too, when nothing else is in it
            except OSError:
                pass
