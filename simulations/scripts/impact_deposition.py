"""The impact layer's deposition: the scene, its engines and the ticks that take it to rest.

The layer falls (a loose cloud, or a tiled dense packing), is trimmed to its depth once
formed, then settles under g until it is at rest (simulations/IMPACT.md, "The layer").
"""

import math
import time

import numpy as np

import yade_common as yc
import yade_job as yj
from yade import *  # noqa: F401,F403  (O, the engines and materials)
from yade import pack, utils  # noqa: F401
from yade.minieigenHP import Vector3
from impact_case import (ACCEL_GRAVITY_FACTOR, BOTTOM, CLOUD_POROSITY, DEPOSITION_MAX_DT_PWAVE,
                         DEPOSITION_MAX_TIME_S, EXTRA_PARTICLES, FORMED_SPEED_FRAC, FORMED_UNBALANCED, G, H, LX,
                         LY, PACK_CELL_PARTICLES, PACK_CLOUD_POROSITY, PACK_EXTRA_DEPTH, PACK_FRICTION_DEG, P,
                         PLAIN_CLOUD_POROSITY, POROSITY_GUESS, R_MEAN, REST_BOTTOM_TOL, REST_SPEED_FRAC,
                         REST_UNBALANCED, SAFETY_DT, SPREAD, WALL_EXTRA_HEIGHT_M, WALLS, S, job, wall_material)


def packed_layer():
    """'packed' deposition, step 1: a random dense periodic packing repeated over the layer
    (yade_common.tiled_packing), keeping the grains that lie wholly inside the walls, up
    to PACK_EXTRA_DEPTH x H: the grains next to the walls and the bottom, where the cut
    left gaps, settle first; trim() then cuts the bed at H. The periodic cell's porosity,
    0.38-0.39, is the paper's (1605 kg/m³ is 0.383 for grains of 2600 kg/m³)."""
    n = int(round(LX * LY * H * (1.0 - POROSITY_GUESS) / yc.mean_grain_volume(R_MEAN, SPREAD)))
    kept, cell = yc.tiled_packing(max(200, min(PACK_CELL_PARTICLES, n)), R_MEAN, SPREAD, int(P["seed"]),
                                  (LX, LY, H * PACK_EXTRA_DEPTH), PACK_CLOUD_POROSITY)
    S.pack_porosity = cell["porosity"]
    S.pack_cell_particles = cell["particles"]
    S.pack_wall_s = cell["wall_s"]
    return kept


def build_scene():
    packed = packed_layer() if P["deposition_method"] == "packed" else None
    O.reset()
    yj.tag_scene(job, "impact")
    wm = wall_material()
    O.materials.append(wm)
    friction = PACK_FRICTION_DEG if packed is not None else 0.0
    gm = yc.grain_material(P, friction, 0.0, label="grainlab_grains_deposition")
    O.materials.append(gm)

    v_mean = yc.mean_grain_volume(R_MEAN, SPREAD)
    if packed is not None:
        sp, h0, cloud_porosity = packed, H * PACK_EXTRA_DEPTH, S.pack_porosity
    else:
        n = int(round(LX * LY * H * (1.0 - POROSITY_GUESS) / v_mean * (1.0 + EXTRA_PARTICLES)))
        porosities = CLOUD_POROSITY if P["deposition_method"] == "accelerated" else PLAIN_CLOUD_POROSITY
        sp = None
        for cloud_porosity in porosities:
            h0 = n * v_mean / (LX * LY * (1.0 - cloud_porosity))
            sp = pack.SpherePack()
            got = sp.makeCloud(Vector3(0, 0, 0), Vector3(LX, LY, h0), R_MEAN, SPREAD, n, False,
                               -1, seed=int(P["seed"]))
            if got == n and len(sp) == n:
                break
        if len(sp) != n:
            raise RuntimeError("makeCloud made %d particles instead of %d" % (len(sp), n))
    S.cloud_height = h0
    S.cloud_porosity = cloud_porosity
    t = 2.0 * R_MEAN
    top = h0 + 2 * R_MEAN + WALL_EXTRA_HEIGHT_M   # ejecta must not fly over the walls
    S.wall_height = top
    cz = 0.5 * top
    walls = [
        utils.box((0.5 * LX, 0.5 * LY, -t), (0.5 * LX + 2 * t, 0.5 * LY + 2 * t, t), fixed=True,
                  material=wm),                                            # bottom, z = 0
        utils.box((-t, 0.5 * LY, cz), (t, 0.5 * LY + 2 * t, 0.5 * top), fixed=True, material=wm),
        utils.box((LX + t, 0.5 * LY, cz), (t, 0.5 * LY + 2 * t, 0.5 * top), fixed=True, material=wm),
        utils.box((0.5 * LX, -t, cz), (0.5 * LX + 2 * t, t, 0.5 * top), fixed=True, material=wm),
        utils.box((0.5 * LX, LY + t, cz), (0.5 * LX + 2 * t, t, 0.5 * top), fixed=True, material=wm),
    ]
    ids = O.bodies.append(walls)
    assert list(ids) == WALLS, ids
    S.sphere_ids = list(yc.in_sweep_order(sp).toSimulation(material=gm))
    factor = ACCEL_GRAVITY_FACTOR if P["deposition_method"] == "accelerated" else 1.0
    O.engines = engines(gravity=factor * G, damping=float(P["deposition_damping"]))
    O.dt = DEPOSITION_MAX_DT_PWAVE * utils.PWaveTimeStep()
    S.stage = "fall"
    S.stage_t0 = O.time
    S.gravity_factor = factor


def engines(gravity, damping):
    max_dt = DEPOSITION_MAX_DT_PWAVE * utils.PWaveTimeStep()
    return [
        ForceResetter(),
        InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Box_Aabb()], label="collider"),
        InteractionLoop(
            [yc.sphere_geometry(), Ig2_Box_Sphere_ScGeom6D()],
            [Ip2_CohFrictMat_CohFrictMat_CohFrictPhys()],
            [Law2_ScGeom6D_CohFrictPhys_CohesionMoment(
                always_use_moment_law=True, useIncrementalForm=True, label="law")]),
        GlobalStiffnessTimeStepper(active=True, timeStepUpdateInterval=50,
                                   timestepSafetyCoefficient=SAFETY_DT,
                                   maxDt=max_dt, defaultDt=max_dt,
                                   label="stepper"),
        NewtonIntegrator(damping=damping, gravity=(0, 0, -gravity), label="newton"),
        PyRunner(iterPeriod=1, command="grainlab_impulse()", dead=True, label="grainlab_impulse"),
        PyRunner(iterPeriod=100, command="grainlab_tick()", label="grainlab_tick"),
        PyRunner(realPeriod=1.5, command="grainlab_progress()", label="grainlab_progress"),
    ]


def layer_state():
    """(unbalanced force ratio, rms speed of the grains, max centre height)."""
    unb = utils.unbalancedForce() if O.interactions.countReal() > 0 else 1.0
    ek = utils.kineticEnergy()
    v_rms = math.sqrt(2.0 * ek / S.layer_mass) if S.layer_mass > 0 else 0.0
    return unb, v_rms


def check_divergence_layer():
    mn, mx = utils.aabbExtrema(centers=True)
    tol = 4.0 * R_MEAN
    msg = None
    if not yc.all_finite(O.dt, *mn, *mx):
        msg = "NaN/inf in the simulation (dt=%r)" % O.dt
    elif mn[0] < -tol or mn[1] < -tol or mn[2] < -tol or mx[0] > LX + tol or mx[1] > LY + tol:
        msg = "particles escaped the box: centres %s..%s" % (tuple(mn), tuple(mx))
    elif O.dt < 1e-12:
        msg = "time step collapsed to %r" % O.dt
    if msg:
        S.diverged = msg
        O.pause()
    return mx[2]


def at_rest(stage):
    """The layer is formed (under the deposition gravity: the bed has stopped
    falling) or at rest (under real gravity: static equilibrium). Returns (ok, the
    criteria: name -> (value, the bound it must fall below))."""
    unb, v_rms = layer_state()
    d = 2.0 * R_MEAN
    if stage == "fall":
        crit = {"unbalanced": (unb, FORMED_UNBALANCED),
                "speed": (v_rms, FORMED_SPEED_FRAC * math.sqrt(S.gravity_factor * G * d))}
    else:
        weight = S.layer_mass * G
        crit = {"unbalanced": (unb, REST_UNBALANCED),
                "speed": (v_rms, REST_SPEED_FRAC * math.sqrt(G * d)),
                "bottom": (abs(-float(O.forces.f(BOTTOM)[2]) - weight), REST_BOTTOM_TOL * weight)}
    return all(value < bound for value, bound in crit.values()), crit


def slowdown(key, value, target):
    """How far `value` has come down from its peak of this stage towards `target`, on a log
    scale: 0 until it falls below its peak, 1 at the target. The progress of a stage that
    ends when things stop moving; S.peaks keeps each stage's peaks."""
    peak = S.peaks[key] = max(S.peaks.get(key, 0.0), value)
    if value <= target:
        return 1.0
    return math.log(peak / value) / math.log(peak / target)   # peak >= value > target > 0


def prep_tick():
    zmax = check_divergence_layer()
    if S.diverged:
        return
    since = O.time - S.stage_t0
    rest, crit = at_rest(S.stage)
    unb, v_rms = crit["unbalanced"][0], crit["speed"][0]
    # fraction: the fall up to 0.6 (the top of the cloud coming down to H, or the grains
    # slowing down: a tiled packing hardly comes down), then the settling: the slowest of
    # its rest criteria
    if S.stage == "fall":
        drop = max(1e-9, S.cloud_height - H)
        fell = min(1.0, max(0.0, (S.cloud_height - zmax) / drop))
        S.prep_fraction = max(S.prep_fraction, 0.6 * max(fell, slowdown("fall_speed", *crit["speed"])))
    elif since >= 0.05:    # (just after the quench everything is still)
        settled = min(slowdown("settle_" + name, *vb) for name, vb in crit.items())
        S.prep_fraction = max(S.prep_fraction, 0.6 + 0.4 * settled)
    if O.time > DEPOSITION_MAX_TIME_S and not rest:
        yj.warn("deposition not at rest after %.0f s of simulated time (unbalanced %.3g, rms speed "
             "%.3g m/s): layer kept as it is" % (O.time, unb, v_rms))
        rest = True
    if not rest or since < 0.05:
        return
    S.dep_log.append({"stage": S.stage, "time_s": O.time, "iterations": O.iter,
                      "wall_s": time.time() - job.t_start, "unbalanced": unb, "rms_speed": v_rms})
    if S.stage == "fall":
        # the bed is formed: trim it to the depth, real gravity, settle to rest
        trim()
        yc.find_engine(NewtonIntegrator).gravity = Vector3(0, 0, -G)
        S.stage, S.stage_t0 = "settle", O.time
        quench()
    else:
        S.stage = "deposited"
        O.pause()


def quench():
    """Kinetic-energy quench when the bed is formed and gravity goes back to g:
    every grain's velocity set to zero (a relaxation device, not physics)."""
    zero = Vector3(0, 0, 0)
    for i in S.sphere_ids:
        st = O.bodies[i].state
        st.vel = zero
        st.angVel = zero
    S.last_quench = O.time
    S.quenches += 1


def trim():
    """Remove the grains whose centre lies above H: the solid volume left is
    then, on average, that of a layer of depth H at the deposit's porosity
    (grains crossing the plane z = H balance the holes below it)."""
    cut = H
    zc = np.array([O.bodies[i].state.pos[2] for i in S.sphere_ids])
    if zc.max() < cut:
        yj.warn("the deposited layer (top centre at %.3f m) is lower than layer_size_m[2] - R_m = "
             "%.3f m: nothing trimmed" % (zc.max(), cut))
        return
    remove = [i for i, z in zip(S.sphere_ids, zc) if z > cut]
    for i in remove:
        O.bodies.erase(i)
    S.sphere_ids = [i for i, z in zip(S.sphere_ids, zc) if z <= cut]
    S.layer_mass = sum(O.bodies[i].state.mass for i in S.sphere_ids)
    S.trimmed = len(remove)
