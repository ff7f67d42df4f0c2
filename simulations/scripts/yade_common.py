"""Helpers shared by grainlab's YADE child scripts.

This module is imported *inside* a ``yade`` process (Debian's YADE under
/usr/bin/python3.11), next to the case script::

    yade -n -j <threads> -x simulations/scripts/<kind>.py <job.json>

It must therefore only depend on the standard library, numpy and yade. It
knows nothing of the service (no pydantic, HTTP, Celery, database).

Contents: phase timings (GRAINLAB_TIMING), atomic writes (files and YADE scenes),
loading a scene and renewing its contacts, the impact layer's packing, the Table-1
contact law (CohFrictMat + the rolling-law mapping, see simulations/ROLLING_LAW.md),
and small measurement helpers. The job file, progress lines and result files, the
child's side of the protocol, are yade_job's.
"""

import atexit
import json
import math
import os
import shutil
import sys
import tempfile
import time

import numpy as np

# yade names (O, CohFrictMat, ...) are injected in builtins by the launcher;
# import them explicitly so this module also works when imported.
from yade import *  # noqa: F401,F403
from yade import pack, utils  # noqa: F401
from yade.minieigenHP import Vector3  # not exported by `from yade import *`

SCRIPT_FORMAT_VERSION = "1"

# YADE makes a scratch directory /tmp/yade-XXXXXX when it starts and removes it only when its own
# shell ends (O.exitNoBacktrace); a `yade -x` script ends by sys.exit, which skips that and left one
# empty directory in /tmp per case. Python's exit handlers do run: remove it there.
atexit.register(shutil.rmtree, os.path.dirname(O.tmpFilename()), True)



TIMING_FILE = os.environ.get("GRAINLAB_TIMING")
#   when set, a file: each timed phase appends one JSON line of YADE's engine
#   timings (O.timingEnabled; bench/bench_profile.py reads them)


class PhaseTiming:
    """YADE's per-engine wall times over one phase of a script (GRAINLAB_TIMING).

    Engines are matched to the phase's start by position and type: an engine built
    during the phase counts from 0, which is right for the preparations (they build
    their engines inside the phase); the runs change their engines' attributes and never
    replace one (replacing the NewtonIntegrator mid-run stops collision detection).
    """

    def __init__(self, phase):
        self.phase = phase
        if not TIMING_FILE:
            return
        O.timingEnabled = True
        self.wall0 = time.time()
        self.iter0 = O.iter
        self.base = [(type(e).__name__, e.execTime, e.execCount) for e in O.engines]
        self.renewals0 = dict(RENEWALS)
        self.marks = {}

    def mark(self, name):
        """Note the steps and wall time so far in the phase (a change of regime inside it)."""
        if TIMING_FILE:
            self.marks[name] = {"iterations": O.iter - self.iter0, "wall_s": time.time() - self.wall0}

    def dump(self, **extra):
        if not TIMING_FILE:
            return
        rows = []
        for i, e in enumerate(O.engines):
            name = type(e).__name__
            t0, n0 = 0, 0
            if i < len(self.base) and self.base[i][0] == name:
                t0, n0 = self.base[i][1], self.base[i][2]
            rows.append({"engine": name, "label": e.label, "time_s": (e.execTime - t0) * 1e-9,
                         "count": e.execCount - n0})
        line = {"phase": self.phase, "wall_s": time.time() - self.wall0,
                "iterations": O.iter - self.iter0, "bodies": len(O.bodies), "threads": O.numThreads,
                "interactions": O.interactions.countReal(), "engines": rows,
                "renewals": RENEWALS["count"] - self.renewals0["count"],
                "renewal_wall_s": RENEWALS["wall_s"] - self.renewals0["wall_s"],
                "x_order": x_order(), "marks": self.marks}
        colliders = [e for e in O.engines if isinstance(e, InsertionSortCollider)]
        if colliders:   # its bounds' settings at the phase's end (verletDist: in metres by then)
            line["collider"] = {"verletDist": colliders[0].verletDist, "targetInterv": colliders[0].targetInterv}
            line["allocator"] = allocator()
        line.update(extra)
        with open(TIMING_FILE, "a") as f:
            f.write(json.dumps(line) + "\n")


def allocator():
    """'jemalloc' when this process has it loaded (the service preloads it: runner.child_env),
    else 'system' (glibc's malloc)."""
    with open("/proc/self/maps") as maps:
        return "jemalloc" if any("libjemalloc" in line for line in maps) else "system"


def x_order():
    """Rank correlation of the spheres' ids (their order in memory) with their centres'
    x: about 1 when made in_sweep_order and still so, about 0 in random order."""
    xs = np.array([b.state.pos[0] for b in O.bodies if isinstance(b.shape, Sphere)])
    if len(xs) < 2:
        return None
    return float(np.corrcoef(np.arange(len(xs)), np.argsort(np.argsort(xs)))[0, 1])


class Diverged(RuntimeError):
    """The simulation blew up (NaN, particles escaping the box)."""


# ---------------------------------------------------------- atomic writes

def _written_then_renamed(tmp, path, write):
    """write(tmp), fsync it, rename it to path; on any failure the temporary file goes."""
    try:
        write(tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_bytes(path, data):
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=d)
    os.close(fd)

    def write(name):
        with open(name, "wb") as f:
            f.write(data)

    _written_then_renamed(tmp, path, write)


def atomic_write_json(path, obj):
    atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode())


def atomic_save_npz(path, **arrays):
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".npz", dir=d)
    os.close(fd)
    _written_then_renamed(tmp, path, lambda name: np.savez(name, **arrays))


def atomic_save_scene(path):
    """O.save to a temporary name in the same folder, fsync, then rename.

    The temporary name keeps the final suffix (``.yade.gz``) because YADE
    chooses the compression from the file name.
    """
    path = os.path.abspath(path)
    d, base = os.path.split(path)
    os.makedirs(d, exist_ok=True)
    _written_then_renamed(os.path.join(d, ".tmp-%d-%s" % (os.getpid(), base)), path, O.save)


# ------------------------------------------------------------ loading a scene

# What a CohFrictPhys contact carries from step to step (the rest, such as the
# contact normal and the overlap, YADE recomputes from the positions).
CONTACT_STATE = ("kn", "ks", "kr", "ktw", "tangensOfFrictionAngle", "momentRotationLaw",
                 "maxRollPl", "maxTwistPl", "unp", "cohesionBroken",
                 "shearForce", "moment_bending", "moment_twist")


# Ig2_Sphere_Sphere_ScGeom6D's updateRotations: YADE's default (True) makes every contact
# work out at every step its total twist and bending since it was made, from the two grains'
# orientations (ScGeom6D.precomputeRotations: quaternion products, an acos). The contact
# law reads them only in its total form; in the incremental form the scripts use
# (useIncrementalForm=True, the paper's dM = -k_r dtheta) it reads the relative angular
# velocity, the normal and its own stored moments, so with False the forces are the same
# to the bit and each contact costs less (bench/README.md, "The contacts' rotations").
GEOM_ROTATIONS = False


def sphere_geometry():
    """The sphere-sphere geometry functor of the scripts' InteractionLoop."""
    return Ig2_Sphere_Sphere_ScGeom6D(updateRotations=GEOM_ROTATIONS)


def sphere_geometry_functors():
    """The scene's sphere-sphere geometry functors (one per InteractionLoop)."""
    return [f for e in O.engines if isinstance(e, InteractionLoop)
            for f in e.geomDispatcher.functors if isinstance(f, Ig2_Sphere_Sphere_ScGeom6D)]


def set_geometry_rotations():
    """GEOM_ROTATIONS on the scene's sphere-sphere functors: a scene read back from a file
    (its engines included) may have been saved with another setting."""
    for f in sphere_geometry_functors():
        f.updateRotations = GEOM_ROTATIONS


def in_sweep_order(sp):
    """The SpherePack's spheres sorted by the x of their centres.

    YADE keeps bodies in memory in the order they are made (O.load reads them back in
    that order), and InsertionSortCollider makes its contacts sweeping along x (its
    sortAxis 0), so the interaction loop walks the contacts in order of x. Made in
    order of x, consecutive contacts read neighbouring bodies; made in random order (a
    makeCloud cloud), each contact reads two bodies from anywhere in the scene's
    gigabytes. Grains falling or being compressed move little across x, so the order
    holds for the rest of the run (yade_common.x_order, tests/bench). The gain, at the
    paper's size and on the `packed` layer whose tiles already come nearly in order of
    x: bench/README.md, "Body order".
    """
    out = pack.SpherePack()   # SpherePack(list) would make a periodic packing
    for c, r in sorted(sp, key=lambda cr: cr[0][0]):
        out.add(c, r)
    return out


def mean_grain_volume(radius, spread):
    """Mean grain volume when radii are uniform in radius x [1 - spread, 1 + spread]."""
    return 4.0 / 3.0 * math.pi * radius ** 3 * (1.0 + spread ** 2)


def tiled_packing(n_cell, radius, spread, seed, extent, cloud_porosity):
    """A random dense packing of about n_cell grains in a periodic cube, repeated over a
    box: (the grains wholly inside [0, lx] x [0, ly] x [0, top], where extent = (lx, ly,
    top); the cell: its porosity, grain count and the wall time it took).

    The cell is YADE's own pack.randomPeriPack (a loose periodic cloud of mean radius
    `radius`, relative spread `spread`, filling its first cell to `cloud_porosity`,
    compressed isotropically with PeriIsoCompressor at a friction of 0.1 rad, in a scene
    of its own). A periodic packing tiles space without seams, so SpherePack.cellFill
    can repeat it over a box of any extent; the grains come out tile after tile along x.
    """
    side = (n_cell * mean_grain_volume(radius, spread) / (1.0 - cloud_porosity)) ** (1.0 / 3.0)
    t0 = time.time()
    sp = pack.randomPeriPack(radius=radius, initSize=Vector3(side, side, side), rRelFuzz=spread,
                             seed=seed, noPrint=True)
    size = sp.cellSize
    vs = sum(4.0 / 3.0 * math.pi * r ** 3 for _, r in sp)
    cell = {"porosity": 1.0 - vs / (size[0] * size[1] * size[2]), "particles": len(sp),
            "wall_s": time.time() - t0}
    wrapped = pack.SpherePack()   # centres into [0, size): cellFill repeats from the origin
    for c, r in sp:
        wrapped.add(Vector3(*(c[i] % size[i] for i in range(3))), r)
    wrapped.cellSize = size
    lx, ly, top = extent
    wrapped.cellFill(Vector3(lx, ly, top + 2.0 * radius))
    kept = pack.SpherePack()
    for c, r in wrapped:
        if r <= c[0] <= lx - r and r <= c[1] <= ly - r and r <= c[2] <= top:
            kept.add(c, r)
    return kept, cell


def _plain(v):
    return tuple(float(x) for x in v) if isinstance(v, Vector3) else v


def load_scene(path):
    """O.load, then every contact made again, with its state: the same scene, faster.

    A scene read back by O.load steps 1.5-2.3 times slower than the same scene
    once its contacts are made again (bench/README.md, "Cost growth"; 10,000 grains: 24-30
    ms per step against 11-13). The slow part is the interaction loop, the time
    going into reading the contacts from memory, so the contacts as the archive
    lays them out are the suspect; we did not dig further.

    So: note each contact's state, clear the contacts, and run one step with
    dt = 0 in which only the force resetter, the collider, the interaction loop
    and the integrator work. Nothing moves and the time does not advance (the
    iteration count does, by one); the collider makes the contacts again, and the
    shear forces and moments a new contact starts without are put back (with
    their sign changed where the collider pairs the two bodies the other way
    round). The next step's forces agree with a plain O.load to round-off
    (tests/simulations/test_load_scene.py). Returns (contacts kept, contacts
    lost, contacts new); a contact the file holds while it is opening (overlap
    no longer positive) is not made again.
    """
    O.load(path)
    set_geometry_rotations()
    return renew_contacts()


def run_renewing(finished, every, renew=None, between=None):
    """O.run until finished() says the script paused the scene for good (its stage
    is done, or it failed), making the contacts again every `every` iterations (the
    case's parameter; 0: never).

    A scene whose contacts have come and gone for thousands of steps (a cloud
    compacted, a layer settling) slows down like one read back from a file
    (load_scene): the same renewal brings it back. Each renewal is exact to
    round-off, in a moving scene as in one at rest (test_load_scene.py). It makes
    new contact objects, so a phase that keys anything on the contacts' identity
    must note them again (the impact's contact ledger: impact.renew_during_impact,
    passed as `renew` in place of renew_contacts); and it takes one zero-time
    iteration, which shifts iteration-periodic engines by one. between(): called at each
    pause before the renewal (a checkpoint, yade_checkpoint.py), where the scene is as a
    resumed run's O.load finds it. Without renewals (every 0) between() is called whenever
    the script paused the scene without finishing it (to write a checkpoint), and the run
    goes on from there."""
    if every <= 0:
        while True:
            O.run()
            O.wait()
            if finished() or between is None:
                return
            between()
    while True:
        O.run(every, True)   # returns early when the script pauses the scene
        if finished():
            # a run the script paused before its `every` steps keeps its stop
            # iteration, which would end the script's next O.run() there
            O.stopAtIter = 0
            return
        if between:
            between()
        (renew or renew_contacts)()


RENEWALS = {"count": 0, "wall_s": 0.0}   # in this process, for PhaseTiming


def renew_contacts():
    """The scene's contacts made again in one zero-time step, with their state (load_scene)."""
    t0 = time.time()
    try:
        return _renew_contacts()
    finally:
        RENEWALS["count"] += 1
        RENEWALS["wall_s"] += time.time() - t0


def _renew_contacts():
    saved = {}
    for I in O.interactions:
        if I.isReal:
            ph = I.phys
            # plain numbers: a Vector3 read from a contact would keep the old
            # contact's memory alive, and the new contacts slow (measured)
            saved[(I.id1, I.id2)] = (tuple(_plain(getattr(ph, a)) for a in CONTACT_STATE),
                                     _plain(I.geom.normal))
    if not saved:
        return 0, 0, 0
    keep = (ForceResetter, InsertionSortCollider, InteractionLoop, NewtonIntegrator)
    dead = [(e, e.dead) for e in O.engines]
    for e, _ in dead:
        e.dead = not isinstance(e, keep)
    dt = O.dt
    O.interactions.clear()
    try:
        O.dt = 0.0          # the integrator runs (YADE expects it to) but moves nothing
        O.step()
    finally:
        O.dt = dt
        for e, was in dead:
            e.dead = was
    kept = new = 0
    for I in O.interactions:
        if not I.isReal:
            continue
        sign = 1.0
        state = saved.pop((I.id1, I.id2), None)
        if state is None:   # made with the bodies the other way round: vectors change sign
            sign, state = -1.0, saved.pop((I.id2, I.id1), None)
        if state is None:
            new += 1
            continue
        values, normal = state
        ph = I.phys
        for a, v in zip(CONTACT_STATE, values):
            setattr(ph, a, Vector3(*(sign * x for x in v)) if isinstance(v, tuple) else v)
        # the normal of the step the state belongs to: the next step turns the
        # shear force and the moments from it onto its own plane, as it would
        # have without the renewal (a new contact has only its current normal)
        I.geom.normal = Vector3(*(sign * x for x in normal))
        kept += 1
    return kept, len(saved), new


def renewal_warning(counts, share=0.01):
    """A warning when more than `share` of the stored contacts did not come back
    as they were (load_scene's counts), else None."""
    kept, lost, new = counts
    if lost + new <= share * max(kept, 1):
        return None
    return ("on loading, %d of %d stored contacts were not made again and %d new ones start "
            "without shear force or moment" % (lost, kept + lost, new))


# ------------------------------------------------------------ contact law

def grain_material(params, friction_deg, alpha_kr=0.0, label=None):
    """Table-1 law as a YADE CohFrictMat.

    Ip2_CohFrictMat_CohFrictMat_CohFrictPhys computes (checked in
    pkg/dem/CohesiveFrictionalContactLaw.cpp)::

        kn = 2 Ea Ra Eb Rb / (Ea Ra + Eb Rb)                 -> eq 4, K^n = young
        ks = 2 Ea Ra Va Eb Rb Vb / (Ea Ra Va + Eb Rb Vb)     -> eq 5, K^s = young*poisson
        kr = Ra Rb ks * 2 aA aB / (aA + aB)   (0 if aA or aB is 0)
        tan(phi) = tan(min(phiA, phiB))

    so young = K^n (Pa) and poisson = K^s/K^n (a stiffness ratio here, not a
    Poisson ratio).
    """
    kw = dict(
        young=float(params["normal_modulus_mpa"]) * 1e6,
        poisson=float(params["stiffness_ratio"]),
        density=float(params["particle_density_kg_m3"]),
        frictionAngle=math.radians(friction_deg),
        isCohesive=False,
        momentRotationLaw=True,
        alphaKr=float(alpha_kr),
        alphaKtw=0.0,
        etaRoll=-1.0,
        etaTwist=-1.0,
    )
    if label:
        kw["label"] = label
    return CohFrictMat(**kw)


def wall_material(params):
    """Frictionless walls without rolling resistance."""
    return CohFrictMat(
        young=float(params["normal_modulus_mpa"]) * 1e6,
        poisson=float(params["stiffness_ratio"]),
        density=0.0, frictionAngle=0.0, isCohesive=False,
        momentRotationLaw=False, alphaKr=0.0, alphaKtw=0.0,
        etaRoll=-1.0, etaTwist=-1.0, label="grainlab_walls")


def alpha_kr_for(rolling_law, beta_r, radius):
    """YADE alphaKr of one particle (see simulations/ROLLING_LAW.md).

    ``paper``: the paper's eq 8 uses a rolling *displacement*
    (omega_A r_A - omega_B r_B) dt, YADE a relative rotation *angle*; giving
    each particle alphaKr_i = beta_r * r_i makes YADE's harmonic mean of the
    two alphaKr equal beta_r * r_h, r_h = 2 rA rB/(rA+rB), i.e. the contact
    moment increment beta_r ks rA rB * r_h * dtheta (r in metres).
    ``yade``: alphaKr = beta_r.
    """
    if rolling_law == "paper":
        return float(beta_r) * float(radius)
    if rolling_law == "yade":
        return float(beta_r)
    raise ValueError("rolling_law must be 'paper' or 'yade', got %r" % (rolling_law,))


def contact_alpha(a1, a2):
    """Same combination as Ip2_CohFrictMat_CohFrictMat_CohFrictPhys."""
    if a1 and a2:
        return 2.0 * a1 * a2 / (a1 + a2)
    return 0.0


def apply_grain_law(params, sphere_ids, friction_deg):
    """Give spheres the shear-time law (friction, rolling) and update the
    physics of existing contacts, which Ip2 does not recompute.

    Returns the number of materials created.
    """
    law = params["rolling_law"]
    beta = float(params["beta_r"])
    bodies = O.bodies
    if law == "yade" or beta == 0.0:
        m = grain_material(params, friction_deg, alpha_kr_for(law, beta, 1.0) if beta else 0.0,
                           label="grainlab_grains_shear")
        O.materials.append(m)
        for i in sphere_ids:
            bodies[i].material = m
        n_mat = 1
    else:
        # one material per particle: alphaKr_i = beta_r * r_i
        for i in sphere_ids:
            b = bodies[i]
            m = grain_material(params, friction_deg, alpha_kr_for(law, beta, b.shape.radius))
            O.materials.append(m)
            b.material = m
        n_mat = len(sphere_ids)
    tan_phi = math.tan(math.radians(friction_deg))
    sphere_set = set(sphere_ids)
    for I in O.interactions:
        if not I.isReal:
            continue
        i1, i2 = I.id1, I.id2
        if i1 in sphere_set and i2 in sphere_set:
            b1, b2 = bodies[i1], bodies[i2]
            ph = I.phys
            ph.tangensOfFrictionAngle = tan_phi
            a = contact_alpha(b1.material.alphaKr, b2.material.alphaKr)
            ph.kr = b1.shape.radius * b2.shape.radius * ph.ks * a
            ph.ktw = 0.0
            ph.momentRotationLaw = True
            ph.moment_bending = Vector3(0, 0, 0)
            ph.moment_twist = Vector3(0, 0, 0)
    return n_mat


def set_grain_friction(sphere_ids, friction_deg):
    """Change friction of the spheres' materials and their contacts
    (walls keep theirs, contacts take the min as Ip2 does)."""
    phi = math.radians(friction_deg)
    seen = set()
    for i in sphere_ids:
        m = O.bodies[i].material
        if id(m) not in seen:
            m.frictionAngle = phi
            seen.add(id(m))
    for I in O.interactions:
        if not I.isReal:
            continue
        m1 = O.bodies[I.id1].material
        m2 = O.bodies[I.id2].material
        I.phys.tangensOfFrictionAngle = math.tan(min(m1.frictionAngle, m2.frictionAngle))


# ---------------------------------------------------------- measurements

def find_engine(cls):
    for e in O.engines:
        if isinstance(e, cls):
            return e
    raise RuntimeError("no %s in O.engines" % cls.__name__)



def all_finite(*values):
    for v in values:
        try:
            if not math.isfinite(float(v)):
                return False
        except (TypeError, ValueError):
            return False
    return True


def sphere_coordination(n_spheres, wall_ids):
    """Z = 2 C / N counting sphere-sphere contacts only."""
    n_real = O.interactions.countReal()
    n_wall = sum(len(O.interactions.withBody(w)) for w in wall_ids)
    return 2.0 * (n_real - n_wall) / max(1, n_spheres)


class Ticker:
    """Wall-clock helper."""

    def __init__(self):
        self.t0 = time.time()

    def elapsed(self):
        return time.time() - self.t0
