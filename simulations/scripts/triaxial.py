"""grainlab triaxial case: drained triaxial compression (Zhang et al. 2014).

Run by the worker as::

    yade -n -j <threads> -x simulations/scripts/triaxial.py <job.json>

job.json: {"kind": "triaxial", "params": {...}, "specimen_path": "...",
"mode": "prepare" | "run", "output_dir": "...", "specimen_key": "...",
"specimen_fields": [...]} (simulations/runner.write_job).

mode "prepare": cloud -> radius expansion to sigma3 (internal compaction,
    compaction friction lowered step by step until target porosity) ->
    wall-controlled isotropic equilibrium at sigma3 -> atomic save of the
    specimen -> output_dir/specimen.json.
mode "run": load the specimen if it exists (else prepare and save it), then
    drained shear: x and z walls stress-controlled at sigma3, y strain-rate
    controlled, up to axial_strain_max -> output_dir/result.npz, result.json.
    The shear checkpoints into job.json's checkpoint_dir at its start and every
    checkpoint_interval_s, and resumes from the newest checkpoint of this job
    found there (yade_checkpoint.py; simulations/TRIAXIAL.md, "Checkpoints").

job.json carries every parameter of simulations.TriaxialParams (PARAMS below
names them; the script has no defaults of its own), the specimen's key and the
parameters it depends on (specimen_key, specimen_fields: the service's). Those
not among them (friction_angle_deg, beta_r, rolling_law, axial_strain_max,
inertial_number, shear_renewal_steps) apply after the specimen is built/loaded.

Exit codes: yade_job.
"""

import math
import os
import sys
import time

# under `yade -x` __file__ is the launcher's (/usr/bin/yade); the code object knows this file's path
sys.path.insert(0, os.path.dirname(os.path.abspath(sys._getframe().f_code.co_filename)))

import numpy as np  # noqa: E402

import yade_checkpoint as yk  # noqa: E402
import yade_common as yc  # noqa: E402
import yade_job as yj  # noqa: E402
from yade import pack  # noqa: E402

# The parameters the script reads: exactly simulations.TriaxialParams' (tests/simulations/test_script_contract.py)
PARAMS = yj.MATERIAL_PARAMS + (
    "n_particles", "sample_size_m", "confining_pressure_kpa", "target_porosity", "axial_strain_max",
    "inertial_number", "preparation_renewal_steps", "shear_renewal_steps")

# Preparation constants (not parameters: changing one moves figures, a physics_version bump).
COMPACTION_FRICTION_DEG = 30.0     # friction at the start of radius expansion
FRICTION_DECAY = 0.7               # factor applied per friction-lowering step
MIN_COMPACTION_FRICTION_DEG = 0.05  # below this: friction 0, last try
STRESS_TOL = 0.01                  # relative tolerance on sigma3 at equilibrium
UNBALANCED_TOL = 0.01              # unbalanced force ratio at equilibrium
N_RECORDS = 400                    # records evenly spaced in axial strain
PREP_WEIGHT_IN_RUN = 0.25          # share of the progress bar for preparation

# ------------------------------------------------------------------ job

job = yj.Job(PARAMS, PREP_WEIGHT_IN_RUN)
P = job.params
warn = yj.warn
find_engine = yc.find_engine

N = int(P["n_particles"])
SIGMA3 = float(P["confining_pressure_kpa"]) * 1e3
RHO = float(P["particle_density_kg_m3"])
E_N = float(P["normal_modulus_mpa"]) * 1e6
if P["rolling_law"] not in ("paper", "yade"):
    yj.bad_input("rolling_law must be 'paper' or 'yade', got %r" % (P["rolling_law"],))
if not P["sample_size_m"]:
    yj.bad_input("sample_size_m must be given (the service fills it)")
SIZE = [float(v) for v in P["sample_size_m"]]


# -------------------------------------------------------------- shared state

class S:
    """Mutable state reachable from PyRunner commands (they run in __main__)."""
    phase = "prepare"
    stage = None
    stage_iter0 = 0
    fric_deg = COMPACTION_FRICTION_DEG
    porosity0 = None
    diverged = None
    error = None
    done = False
    wall_ids = list(range(6))
    sphere_ids = []
    prep_fraction = 0.0
    # shear
    h0 = w0 = d0 = None
    vs = None
    d_mean = None
    eps_dot = None
    next_record = 0.0
    rec = None
    last_eps = None
    checkpoint_due = None   # without renewals: asked at each tick of the shear (main)
    last_t = None


def box_dims():
    b = O.bodies
    w = b[1].state.pos[0] - b[0].state.pos[0]
    h = b[3].state.pos[1] - b[2].state.pos[1]
    d = b[5].state.pos[2] - b[4].state.pos[2]
    return w, h, d


def wall_stresses():
    """Compressive-positive principal stresses (sxx, syy, szz) from walls."""
    w, h, d = box_dims()
    f = O.forces
    sxx = 0.5 * (-f.f(0)[0] + f.f(1)[0]) / (h * d)
    syy = 0.5 * (-f.f(2)[1] + f.f(3)[1]) / (w * d)
    szz = 0.5 * (-f.f(4)[2] + f.f(5)[2]) / (w * h)
    return sxx, syy, szz


def check_divergence():
    """Sets S.diverged and pauses on NaN or escaping particles."""
    unb = utils.unbalancedForce() if O.interactions.countReal() > 0 else 1.0
    w, h, d = box_dims()
    mn, mx = utils.aabbExtrema(centers=True)
    b = O.bodies
    lo = (b[0].state.pos[0], b[2].state.pos[1], b[4].state.pos[2])
    hi = (b[1].state.pos[0], b[3].state.pos[1], b[5].state.pos[2])
    tol = 2.0 * (S.d_mean or 2 * float(P["mean_radius_m"]))
    msg = None
    if not yc.all_finite(unb, O.dt, w, h, d, *mn, *mx):
        msg = "NaN/inf in the simulation (unbalanced=%r, dt=%r)" % (unb, O.dt)
    elif any(mn[i] < lo[i] - tol or mx[i] > hi[i] + tol for i in range(3)):
        msg = "particles escaped the box: centres %s..%s, walls %s..%s" % (
            tuple(mn), tuple(mx), lo, hi)
    elif O.dt <= 0 or O.dt < 1e-12:
        msg = "time step collapsed to %r" % O.dt
    if msg:
        S.diverged = msg
        O.pause()
    return unb


# ------------------------------------------------------------ preparation

def build_scene():
    O.reset()
    yj.tag_scene(job, "triaxial")
    wm = yc.wall_material(P)
    O.materials.append(wm)
    gm = yc.grain_material(P, COMPACTION_FRICTION_DEG, 0.0, label="grainlab_grains_prep")
    O.materials.append(gm)
    mn, mx = Vector3(0, 0, 0), Vector3(*SIZE)
    walls = utils.aabbWalls([mn, mx], thickness=0, material=wm)
    ids = O.bodies.append(walls)
    assert list(ids) == [0, 1, 2, 3, 4, 5], ids
    sp = None
    for cloud_porosity in (0.7, 0.8, 0.9, 0.95):
        sp = pack.SpherePack()
        n = sp.makeCloud(mn, mx, -1, float(P["radius_spread"]), N, False,
                         cloud_porosity, seed=int(P["seed"]))
        if n == N and len(sp) == N:
            break
    if len(sp) != N:
        raise RuntimeError("makeCloud made %d particles instead of %d" % (len(sp), N))
    S.sphere_ids = list(yc.in_sweep_order(sp).toSimulation(material=gm))
    assert len(S.sphere_ids) == N
    r_cloud = float(np.mean([O.bodies[i].shape.radius for i in S.sphere_ids]))
    O.tags["grainlab_cloud_mean_radius"] = repr(r_cloud)

    # growth per radius-control step: stress jump ~ E*delta ~ 2 sigma3
    delta = min(5e-3, max(1e-4, 2.0 * SIGMA3 / E_N))
    triax = TriaxialStressController(
        maxMultiplier=1.0 + delta, finalMaxMultiplier=1.0 + delta / 4.0,
        thickness=0, stressMask=7, internalCompaction=True,
        goal1=-SIGMA3, goal2=-SIGMA3, goal3=-SIGMA3, label="triax")
    O.engines = [
        ForceResetter(),
        InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Box_Aabb()]),
        InteractionLoop(
            [yc.sphere_geometry(), Ig2_Box_Sphere_ScGeom6D()],
            [Ip2_CohFrictMat_CohFrictMat_CohFrictPhys()],
            [Law2_ScGeom6D_CohFrictPhys_CohesionMoment(
                always_use_moment_law=True, useIncrementalForm=True)]),
        GlobalStiffnessTimeStepper(active=True, timeStepUpdateInterval=100,
                                   timestepSafetyCoefficient=0.8,
                                   defaultDt=0.5 * utils.PWaveTimeStep()),
        triax,
        NewtonIntegrator(damping=float(P["damping"]), label="newton"),
        PyRunner(iterPeriod=50, command="grainlab_tick()", label="grainlab_tick"),
        PyRunner(realPeriod=1.5, command="grainlab_progress()",
                 label="grainlab_progress"),
    ]
    O.dt = 0.5 * utils.PWaveTimeStep()
    S.stage = "compact"
    S.stage_iter0 = O.iter
    S.fric_deg = COMPACTION_FRICTION_DEG


def prep_tick():
    triax = find_engine(TriaxialStressController)
    unb = check_divergence()
    if S.diverged:
        return
    n = triax.porosity
    target = float(P["target_porosity"])
    if S.porosity0 is None:
        S.porosity0 = n
    since = O.iter - S.stage_iter0
    s_mean = abs(triax.meanStress)
    stress_ok = abs(s_mean - SIGMA3) / SIGMA3 < STRESS_TOL
    if S.stage == "compact":
        span = max(1e-9, S.porosity0 - target)
        S.prep_fraction = max(S.prep_fraction, 0.6 * min(1.0, (S.porosity0 - n) / span))
        if stress_ok and unb < UNBALANCED_TOL:
            S.stage, S.stage_iter0 = "friction", O.iter
        elif since > 400000:
            warn("isotropic compaction did not stabilise (unbalanced %.3g)" % unb)
            S.stage, S.stage_iter0 = "friction", O.iter
    elif S.stage == "friction":
        S.prep_fraction = max(S.prep_fraction, 0.6 + 0.3 * min(1.0, max(
            0.0, math.log(COMPACTION_FRICTION_DEG / max(S.fric_deg, 1e-3)) /
            math.log(COMPACTION_FRICTION_DEG / 1.0))))
        if n <= target:
            S.stage, S.stage_iter0 = "stabilise", O.iter
            start_wall_control()
        elif (since >= 300 and stress_ok and unb < 2 * UNBALANCED_TOL) or since >= 30000:
            if S.fric_deg <= 0.0:
                warn("target porosity %.4f not reached: %.4f with frictionless "
                     "compaction" % (target, n))
                S.stage, S.stage_iter0 = "stabilise", O.iter
                start_wall_control()
            else:
                S.fric_deg *= FRICTION_DECAY
                if S.fric_deg < MIN_COMPACTION_FRICTION_DEG:
                    S.fric_deg = 0.0
                yc.set_grain_friction(S.sphere_ids, S.fric_deg)
                S.stage_iter0 = O.iter
    elif S.stage == "stabilise":
        S.prep_fraction = max(S.prep_fraction, 0.9 + 0.1 * min(1.0, since / 5000.0))
        sx, sy, sz = wall_stresses()
        ok = all(abs(s - SIGMA3) / SIGMA3 < STRESS_TOL for s in (sx, sy, sz))
        if (ok and unb < UNBALANCED_TOL and since >= 200) or since > 200000:
            if not ok or unb >= UNBALANCED_TOL:
                warn("isotropic state not fully stabilised (stresses %.4g %.4g %.4g Pa, "
                     "unbalanced %.3g)" % (sx, sy, sz, unb))
            S.stage = "prepared"
            O.pause()


def inner_porosity(r_mean):
    """Porosity of the box shrunk by one mean diameter on each side (voxels),
    free of the loose layer along the walls; for information only."""
    b = O.bodies
    m = 2.0 * r_mean
    lo = Vector3(b[0].state.pos[0] + m, b[2].state.pos[1] + m, b[4].state.pos[2] + m)
    hi = Vector3(b[1].state.pos[0] - m, b[3].state.pos[1] - m, b[5].state.pos[2] - m)
    try:
        return float(utils.voxelPorosity(200, lo, hi))
    except Exception:
        return float("nan")


def start_wall_control():
    triax = find_engine(TriaxialStressController)
    triax.internalCompaction = False
    triax.stressMask = 7
    triax.goal1 = triax.goal2 = triax.goal3 = -SIGMA3


def prepare():
    build_scene()
    yc.run_renewing(lambda: S.stage == "prepared" or bool(S.diverged) or bool(S.error),
                    every=int(P["preparation_renewal_steps"]))
    if S.diverged:
        yj.die_diverged(S)
    triax = find_engine(TriaxialStressController)
    radii = np.array([O.bodies[i].shape.radius for i in S.sphere_ids])
    sx, sy, sz = wall_stresses()
    n = float(triax.porosity)
    target = float(P["target_porosity"])
    if abs(n - target) > 0.005 and not any("target porosity" in w for w in yj.WARNINGS):
        warn("porosity reached %.4f differs from target %.4f" % (n, target))
    r_mean = float(radii.mean())
    if abs(r_mean - float(P["mean_radius_m"])) > 0.1 * float(P["mean_radius_m"]):
        warn("mean radius after expansion %.4g m differs by more than 10%% from "
             "mean_radius_m %.4g m (the box size and porosity fix the radius)"
             % (r_mean, float(P["mean_radius_m"])))
    info = {
        "porosity": n,
        "target_porosity": target,
        "coordination_number": yc.sphere_coordination(len(S.sphere_ids), S.wall_ids),
        "inner_porosity": inner_porosity(r_mean),
        "particle_count": len(S.sphere_ids),
        "mean_radius_m": r_mean,
        "min_radius_m": float(radii.min()),
        "max_radius_m": float(radii.max()),
        "stress_reached_pa": [sx, sy, sz],
        "mean_stress_pa": (sx + sy + sz) / 3.0,
        "unbalanced_force": float(utils.unbalancedForce()),
        "compaction_friction_deg": S.fric_deg,
        "sample_size_m": list(box_dims()),
        "iterations": int(O.iter),
        "simulated_time_s": float(O.time),
        "wall_time_s": time.time() - job.t_start,
    }
    return yj.save_prepared(job, info, "specimen")


def load_specimen():
    info, S.sphere_ids = yj.load_prepared(job, "specimen", "prepared")
    if len(S.sphere_ids) != N:
        raise RuntimeError("specimen holds %d spheres, expected %d" % (len(S.sphere_ids), N))
    S.stage = "prepared"
    return info


# ------------------------------------------------------------------ shear

def start_shear():
    S.phase = "shear"
    radii = np.array([O.bodies[i].shape.radius for i in S.sphere_ids])
    S.d_mean = 2.0 * float(radii.mean())
    S.vs = float(np.sum(4.0 / 3.0 * math.pi * radii ** 3))
    S.eps_dot = float(P["inertial_number"]) * math.sqrt(SIGMA3 / RHO) / S.d_mean
    yc.apply_grain_law(P, S.sphere_ids, float(P["friction_angle_deg"]))
    triax = find_engine(TriaxialStressController)
    triax.internalCompaction = False
    triax.stressMask = 5            # x, z stress-controlled; y strain-controlled
    triax.goal1 = -SIGMA3
    triax.goal3 = -SIGMA3
    triax.goal2 = -S.eps_dot        # negative: compression
    # TriaxialStressController does not save its wall stiffnesses: after O.load
    # they are 0 until the next iteration multiple of stiffnessUpdateInterval,
    # and meanwhile the stress-controlled walls move at max_vel (1 m/s). That
    # kick gave unbalanced force 0.2-0.35 just after loading. Update them at
    # every step until the first tick.
    triax.stiffnessUpdateInterval = 1
    newton = find_engine(NewtonIntegrator)
    newton.damping = float(P["damping"])
    ts = find_engine(GlobalStiffnessTimeStepper)
    ts.active = True
    for e in O.engines:
        if isinstance(e, PyRunner) and e.command == "grainlab_tick()":
            e.iterPeriod = 10
    S.w0, S.h0, S.d0 = box_dims()
    S.next_record = 0.0
    S.rec = {k: [] for k in ("axial_strain", "deviatoric_stress", "volumetric_strain",
                             "mean_stress", "porosity", "coordination_number",
                             "inertial_number", "unbalanced_force",
                             "lateral_strain_x", "lateral_strain_z", "time")}
    S.last_eps, S.last_t = 0.0, O.time
    S.t_shear0 = time.time()
    S.iter_shear0 = O.iter
    S.first_record_pending = True   # forces are not saved with the scene:
    # the first record is taken at the first tick, 10 steps into the shear




def strains():
    w, h, d = box_dims()
    ea = 1.0 - h / S.h0                 # engineering, compression positive
    ev = 1.0 - (w * h * d) / (S.w0 * S.h0 * S.d0)  # contraction positive
    return ea, ev, w, h, d


def record(force=False):
    ea, ev, w, h, d = strains()
    if not force and ea < S.next_record:
        return ea
    sx, sy, sz = wall_stresses()
    p = (sx + sy + sz) / 3.0
    q = sy - 0.5 * (sx + sz)
    dt = O.time - S.last_t
    rate = (ea - S.last_eps) / dt if dt > 0 else S.eps_dot
    inertial = abs(rate) * S.d_mean / math.sqrt(max(p, 1e-9) / RHO)
    unb = utils.unbalancedForce()
    r = S.rec
    r["axial_strain"].append(ea)
    r["deviatoric_stress"].append(q)
    r["volumetric_strain"].append(ev)
    r["mean_stress"].append(p)
    r["porosity"].append(1.0 - S.vs / (w * h * d))
    r["coordination_number"].append(yc.sphere_coordination(len(S.sphere_ids), S.wall_ids))
    r["inertial_number"].append(inertial)
    r["unbalanced_force"].append(unb)
    r["lateral_strain_x"].append(1.0 - w / S.w0)
    r["lateral_strain_z"].append(1.0 - d / S.d0)
    r["time"].append(O.time)
    S.last_eps, S.last_t = ea, O.time
    step = float(P["axial_strain_max"]) / N_RECORDS
    S.next_record = (math.floor(ea / step + 1e-9) + 1) * step
    return ea


# what the shear's records need to continue, besides the scene (yade_checkpoint.py)
SHEAR_STATE = ("h0", "w0", "d0", "vs", "d_mean", "eps_dot", "next_record", "last_eps", "last_t",
               "iter_shear0", "first_record_pending")


def case_fraction():
    """How far the case is, as its progress bar counts it."""
    a, b = job.run_span
    return a + (b - a) * min(1.0, (S.last_eps or 0.0) / float(P["axial_strain_max"]))


def checkpoint(ck, spec, at):
    """The shear's state saved with the scene; `at` names the point ("shear_start", "shear")."""
    state = {k: getattr(S, k) for k in SHEAR_STATE}
    state.update(at=at, spec=spec, warnings=list(yj.WARNINGS), will_prepare=bool(job.will_prepare),
                 run_span=list(job.run_span), progress=job.progress.last, fraction=case_fraction(),
                 shear_wall_s=time.time() - S.t_shear0, iteration=int(O.iter), time=float(O.time))
    ck.save(state, {k: np.asarray(v, dtype=np.float64) for k, v in S.rec.items()})


def resume(folder, state, arrays):
    """The shear continued from a checkpoint: its scene loaded as a specimen is (its contacts
    made again, as the uninterrupted run makes them at that pause) and S put back."""
    note = yc.renewal_warning(yc.load_scene(os.path.join(folder, yk.SCENE)))
    if note:
        warn(note)
    S.phase, S.stage = "shear", "prepared"
    S.sphere_ids = [b.id for b in O.bodies if isinstance(b.shape, Sphere)]
    for k in SHEAR_STATE:
        setattr(S, k, state[k])
    S.rec = {k: [float(x) for x in arrays[k]] for k in arrays}
    S.t_shear0 = time.time() - state["shear_wall_s"]
    yk.restore_frame(job, state)
    if not S.first_record_pending:
        # the controller's wall stiffnesses are not saved (start_shear): computed at every
        # step until the next tick instead of 0 for up to stiffnessUpdateInterval steps
        find_engine(TriaxialStressController).stiffnessUpdateInterval = 1
        S.stiffness_pending = True
    return state["spec"], {"at": state["at"], "iteration": state["iteration"], "time": state["time"],
                           "fraction": state["fraction"]}


def shear_tick():
    if getattr(S, "stiffness_pending", False):
        S.stiffness_pending = False
        find_engine(TriaxialStressController).stiffnessUpdateInterval = 10
    if S.first_record_pending:
        S.first_record_pending = False
        find_engine(TriaxialStressController).stiffnessUpdateInterval = 10
        ea = record(force=True)
    else:
        ea = record()
    if ea >= float(P["axial_strain_max"]):
        if S.rec["axial_strain"][-1] < ea:   # make the last record the end point
            record(force=True)
        S.done = True
        O.pause()
        return
    if O.iter % 500 < 10:
        check_divergence()
    if S.checkpoint_due is not None and S.checkpoint_due():
        O.pause()   # at the end of this step: main writes the checkpoint and runs on


# --------------------------------------------------------- engine hooks

yj.install_hooks(
    globals(), S, grainlab_tick=yj.by_phase(S, prep_tick, shear_tick),
    grainlab_progress=yj.progress_hook(job, S, "shear",
                                       lambda: (S.last_eps or 0.0) / float(P["axial_strain_max"])))


# ------------------------------------------------------------------- main

def main():
    ck = yk.Checkpoints(job, "triaxial") if job.mode == "run" else None
    found = ck.latest() if ck else None
    resumed_from = None
    if found and found[1]["at"] == "shear_start" and job.specimen and os.path.exists(job.specimen):
        # at the start of the shear the specimen is the better checkpoint: loaded and sheared
        # as the uninterrupted run did, it gives its figures to the bit (TRIAXIAL.md, "Checkpoints")
        state = found[1]
        spec = load_specimen()
        start_shear()
        job.will_prepare, job.run_span = state["will_prepare"], tuple(state["run_span"])
        resumed_from = {"at": "shear_start", "iteration": state["iteration"], "time": state["time"],
                        "fraction": state["fraction"], "scene": "specimen"}
    elif found:
        spec, resumed_from = resume(*found)
    if resumed_from:
        job.progress.note(resumed_from=resumed_from)
    else:
        spec = yj.starting_specimen(job, S, prepare, load_specimen)
        if spec is None:
            return 0
        start_shear()
        checkpoint(ck, spec, "shear_start")

    renewals = int(P["shear_renewal_steps"]) > 0

    def between():
        if not renewals or ck.due():   # without renewals the tick paused the scene: one is due
            checkpoint(ck, spec, "shear")

    if not renewals:
        S.checkpoint_due = ck.due
    timing = yc.PhaseTiming("shear")
    # the contacts made again every shear_renewal_steps, exactly (yade_common.run_renewing);
    # a checkpoint, when due, at the pause before a renewal, or without renewals at a pause
    # the tick makes
    yc.run_renewing(lambda: S.done or bool(S.diverged) or bool(S.error), every=int(P["shear_renewal_steps"]),
                    between=between)
    timing.dump()
    yj.check_error(S)
    if S.diverged:
        yj.die_diverged(S)
    if not S.done:
        raise RuntimeError("shear stopped before axial_strain_max")

    wall = time.time() - S.t_shear0
    n_iter = O.iter - S.iter_shear0
    arrays = {k: np.asarray(v, dtype=np.float64) for k, v in S.rec.items()}
    q = arrays["deviatoric_stress"]
    ea = arrays["axial_strain"]
    ev = arrays["volumetric_strain"]
    ip = int(np.argmax(q))
    i_min = int(np.argmax(ev))  # max contraction
    attrs = {
        "peak_deviatoric_stress": float(q[ip]),
        "axial_strain_at_peak": float(ea[ip]),
        "peak_stress_ratio_q_over_sigma3": float(q[ip] / SIGMA3),
        "peak_friction_angle_deg": float(math.degrees(math.asin(
            q[ip] / (q[ip] + 2 * SIGMA3)))),
        "final_deviatoric_stress": float(q[-1]),
        "final_volumetric_strain": float(ev[-1]),
        "max_contraction": float(ev[i_min]),
        "axial_strain_at_max_contraction": float(ea[i_min]),
        "initial_porosity": float(arrays["porosity"][0]),
        "final_porosity": float(arrays["porosity"][-1]),
        "coordination_after_consolidation": float(arrays["coordination_number"][0]),
        "specimen_particle_count": len(S.sphere_ids),
        "mean_radius_m": S.d_mean / 2.0,
        "axial_strain_rate_per_s": S.eps_dot,
        "max_inertial_number": float(np.max(arrays["inertial_number"][1:]))
        if len(q) > 1 else float("nan"),
        "mean_unbalanced_force": float(np.mean(arrays["unbalanced_force"][1:]))
        if len(q) > 1 else float("nan"),
        "shear_iterations": int(n_iter),
        "shear_wall_time_s": wall,
        "particle_steps_per_s": N * n_iter / wall if wall > 0 else float("nan"),
        "time_step_s": float(O.dt),
        "total_wall_time_s": time.time() - job.t_start,
        "specimen_prepared_in_this_run": bool(job.will_prepare),
    }
    if ip == len(q) - 1:
        yj.WARNINGS.append("no peak before axial_strain_max: peak is the last record")
    out = {k: arrays[k] for k in ("axial_strain", "deviatoric_stress", "volumetric_strain",
                                  "mean_stress", "porosity", "coordination_number",
                                  "inertial_number", "unbalanced_force")}
    out.update({k: arrays[k] for k in ("lateral_strain_x", "lateral_strain_z", "time")})
    yj.write_result(
        job, out, attrs, spec,
        volumetric_strain_sign="contraction_positive",
        axial_strain_definition="engineering, 1 - h/h0 from the start of shear, compression positive",
        volumetric_strain_definition="1 - V/V0 from the start of shear (contraction positive, dilation negative)",
        specimen=spec, resumed_from=resumed_from,
        checkpoints={"written": ck.written, "save_wall_s": ck.save_wall_s, "interval_s": ck.interval})
    ck.remove_all()
    job.progress.emit(1.0, "shear")
    return 0


yj.run_main(main)
