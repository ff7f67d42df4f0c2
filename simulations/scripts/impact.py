"""grainlab impact case: a projectile dropped on a deposited granular layer
(Zhang et al. 2014, section 4, Fig 5 and Table 2).

Run by the worker as::

    yade -n -j <threads> -x simulations/scripts/impact.py <job.json>

job.json: {"kind": "impact", "params": {...}, "specimen_path": "...",
"mode": "prepare" | "run", "output_dir": "..."}.

mode "prepare": deposit the layer (frictionless, no rolling stiffness) in a box
    with a rigid smooth bottom and smooth lateral walls, until it is at rest;
    trim it to layer_size_m[2]; settle again; save it atomically to
    specimen_path; write output_dir/specimen.json.
mode "run": load the layer if it exists (else deposit and save it first),
    switch friction and rolling resistance to the case values, place the
    projectile just above the surface at the centre with velocity
    -impact_velocity_m_s, gravity on; record every <= record_interval_s until
    the projectile is at rest (or duration_s) -> output_dir/result.npz,
    output_dir/result.json.

job.json carries every parameter of simulations.ImpactParams (PARAMS below
names them; the script has no defaults of its own), the layer's key and the
parameters it depends on (specimen_key, specimen_fields: the service's).
Friction, beta_r, rolling_law, damping, the projectile, the impact's numerics
and recording do not touch the layer, so every impact case of a study on the
same layer shares one deposition.

Sign conventions (z up, the bottom at z = 0):
    projectile_force_z   vertical contact force ON the projectile, positive up
                         (gravity not included): F_boul
    projectile_velocity_z vertical velocity (negative downwards)
    projectile_penetration Z = z_contact - z: downward displacement since the
                         projectile first touched the layer
    bottom_force_z       downward force of the layer ON the bottom (positive
                         when the layer presses on it): F_bot
    dissipated_energy    friction (sliding) + local damping + the bending energy
                         of contacts that opened (the contact ledger),
                         cumulated since the release
    energy_balance_error (E(t) - E(0)) / E(0), E = kinetic + strain +
                         potential (from the positions at release) + dissipated

Exit codes: 0 ok, 2 bad job file, 3 divergence, 1 any other exception.
"""

import json
import math
import os
import sys
import time
import traceback

# Under `yade -x` the script is exec'd in the launcher's globals: __file__ is
# /usr/bin/yade; the code object knows the real path.
SCRIPT_PATH = os.path.abspath(sys._getframe().f_code.co_filename)
sys.path.insert(0, os.path.dirname(SCRIPT_PATH))

import numpy as np  # noqa: E402

import yade_common as yc  # noqa: E402
from yade import pack  # noqa: E402

# The parameters the script reads: exactly simulations.ImpactParams' (tests/simulations/test_script_contract.py)
PARAMS = (
    "seed", "mean_radius_m", "radius_spread", "particle_density_kg_m3", "normal_modulus_mpa",
    "stiffness_ratio", "friction_angle_deg", "beta_r", "rolling_law", "damping", "layer_size_m",
    "projectile_radius_m", "impact_velocity_m_s", "projectile_density_kg_m3", "duration_s",
    "deposition_method", "deposition_damping", "deposition_max_dt_pwave", "deposition_renewal_steps",
    "impact_max_dt_pwave", "impact_collider", "impact_renewal_steps", "contact_ledger_pass_after_fine_s",
    "record_interval_s", "fine_time_step_factor", "fine_phase_s",
)

G = 9.81
# Deposition constants (part of the script version, not parameters).
POROSITY_GUESS = 0.37        # frictionless deposit: sets the number of particles
EXTRA_PARTICLES = 0.04       # deposited in excess, trimmed off at the target depth
CLOUD_POROSITY = (0.66, 0.7, 0.75, 0.8, 0.85)  # loose cloud the layer falls from
ACCEL_GRAVITY_FACTOR = 10.0  # "accelerated": gravity x10 while falling, then x1
PLAIN_CLOUD_POROSITY = (0.8, 0.85, 0.9)  # "plain": the loose cloud a new user makes
PACK_CELL_PARTICLES = 4000   # "packed": about this many grains in the periodic cell tiled
#   over the layer (3545 measured, 6.7 s)
PACK_CLOUD_POROSITY = 0.75   # ... randomPeriPack fills its initial cell to about this porosity
PACK_EXTRA_DEPTH = 1.2       # ... tiled this x the depth high, trimmed at the depth once settled
PACK_FRICTION_DEG = math.degrees(0.1)
#   ... and settled at randomPeriPack's friction (0.1 rad): it keeps the packing's porosity,
#   0.38-0.39 (the paper's 1605 kg/m³), where frictionless settling densifies it to 0.37
#   and hovers at a high unbalanced force (IMPACT.md)
FORMED_UNBALANCED = 0.1      # bed formed (end of the fall): unbalanced force ratio below
FORMED_SPEED_FRAC = 0.02     # ... and rms speed below this x sqrt(G g d_mean)
REST_UNBALANCED = 0.05       # layer at rest: unbalanced force ratio below this (a
#   frictionless packing under gravity hovers at 0.01-0.04 for > 10 s of simulated
#   time once its kinetic energy is gone and F_bot = weight to 0.1 %: measured, IMPACT.md)
REST_BOTTOM_TOL = 0.01       # ... and |F_bot - weight| / weight below this
REST_SPEED_FRAC = 0.01       # ... and rms speed below this x sqrt(g d_mean)
DEPOSITION_MAX_TIME_S = 60.0  # simulated; beyond it the layer is kept with a warning
SAFETY_DT = 0.8              # GlobalStiffnessTimeStepper safety coefficient
CONTACT_GAP_FRAC = 0.01      # projectile released this x mean radius above the grains
REST_WINDOW_S = 0.02         # projectile at rest: |v| small during this long ...
REST_SPEED_FRAC_V0 = 0.01    # ... |v_z| < this x impact velocity (at least 0.02 m/s)
WALL_EXTRA_HEIGHT_M = 40.0   # lateral walls this far above the cloud (20 m/s ejecta: 20 m)
PREP_WEIGHT_IN_RUN = 0.5     # share of the progress bar for the deposition in "run"
CONTACT_PASS_S = 1.5e-3
#   the contact ledger (see ContactLedger) walks every interaction once per this much
#   simulated time (about 8 normal steps); a pass costs about as much as 2-3 time steps
#   (Python, about 1 us per contact). It only misses contacts that start and end between
#   two passes: Ē was the same at 0.5 ms (bench/README.md, "Where a case's time goes")
IMPACT_VERLET_FRAC = 0.1
#   during the impact the collider enlarges every grain's bounds by this x the smallest
#   grain radius, the same for all (InsertionSortCollider.verletDist, targetInterv 0).
#   YADE's default (0.5, each grain's bounds fitted to its speed over 100 steps, down to a
#   tenth of that for a grain at rest) sorts again whenever a grain at rest starts moving,
#   which the impact's wave does all the time, and its larger bounds of moving grains make
#   more pairs for the contact loop to test (bench/README.md, "The collider during an
#   impact"). It only decides when the collider sorts: the contacts are the same
#   (impact_collider "fixed"; "yade" keeps YADE's default).
t_start = time.time()
progress = yc.Progress()
warnings = []


def warn(msg):
    warnings.append(msg)
    sys.stderr.write("grainlab warning: %s\n" % msg)
    sys.stderr.flush()


# ------------------------------------------------------------------ job

job = yc.read_job(PARAMS)
P = job["params"]
MODE = job["mode"]
FINE_DT_FACTOR = float(P["fine_time_step_factor"])
FINE_DT_S = float(P["fine_phase_s"])
#   during the first FINE_DT_S after release the time step is FINE_DT_FACTOR x the stable
#   one: YADE counts sliding as slip x final shear force, which misses ½|F_trial - F|²/ks
#   per step, a first-order error in dt that is large while grains slide at metres per
#   second (IMPACT.md, "Energy")
OUT = job["output_dir"]
SPECIMEN = job.get("specimen_path")
os.makedirs(OUT, exist_ok=True)
if P["rolling_law"] not in ("paper", "yade"):
    sys.stderr.write("rolling_law must be 'paper' or 'yade'\n")
    sys.exit(yc.EXIT_BAD_INPUT)
if P["deposition_method"] not in ("accelerated", "plain", "packed"):
    sys.stderr.write("deposition_method must be 'accelerated', 'plain' or 'packed'\n")
    sys.exit(yc.EXIT_BAD_INPUT)
# the time step's caps, x PWaveTimeStep: below them the stepper decides (bench/README.md,
# "The deposition's time step", "The impact's time step")
DEPOSITION_MAX_DT_PWAVE = float(P["deposition_max_dt_pwave"])
IMPACT_MAX_DT_PWAVE = float(P["impact_max_dt_pwave"])
# the contact ledger's pass interval after the fine phase (during it: CONTACT_PASS_S)
CONTACT_PASS_AFTER_FINE_S = float(P["contact_ledger_pass_after_fine_s"])
# the contacts made again every this many steps during the impact (0: never), the contact
# ledger passing before and taking the new contact objects after (yade_common.run_renewing)
IMPACT_RENEW_EVERY = int(P["impact_renewal_steps"])
IMPACT_COLLIDER = P["impact_collider"]

LX, LY, H = [float(v) for v in P["layer_size_m"]]
R_MEAN = float(P["mean_radius_m"])
SPREAD = float(P["radius_spread"])
RHO = float(P["particle_density_kg_m3"])
V0 = float(P["impact_velocity_m_s"])
R_P = float(P["projectile_radius_m"])
RHO_P = float(P["projectile_density_kg_m3"])
LAYER_KEY = job["specimen_key"]
LAYER_PARAMS = {k: P[k] for k in job["specimen_fields"]}
PAPER_LAYER = (20.0, 20.0, 3.89)

will_prepare = (MODE == "prepare") or not (SPECIMEN and os.path.exists(SPECIMEN))
if MODE == "prepare":
    PREP_SPAN, RUN_SPAN = (0.0, 1.0), None
elif will_prepare:
    PREP_SPAN, RUN_SPAN = (0.0, PREP_WEIGHT_IN_RUN), (PREP_WEIGHT_IN_RUN, 1.0)
else:
    PREP_SPAN, RUN_SPAN = None, (0.0, 1.0)

BOTTOM, WALLS = 0, [0, 1, 2, 3, 4]


class S:
    """Mutable state reachable from PyRunner commands."""
    phase = "prepare"
    stage = None
    stage_t0 = 0.0
    sphere_ids = []
    prep_fraction = 0.0
    peaks = {}             # largest values of the stage so far, for its progress (slowdown)
    diverged = None
    error = None
    done = False
    wall_height = None
    dep_log = []
    last_quench = 0.0
    quenches = 0
    pack_porosity = None
    pack_cell_particles = 0
    pack_wall_s = 0.0


def find_engine(cls):
    for e in O.engines:
        if isinstance(e, cls):
            return e
    raise RuntimeError("no %s in O.engines" % cls.__name__)


def wall_material():
    """Frictionless, no rolling resistance. A tiny alphaKr (with
    momentRotationLaw off, so no moment ever builds) keeps kr > 0 on wall
    contacts: the law's bendingElastEnergy() sums M^2/kr and would give
    0/0 = NaN there."""
    return CohFrictMat(
        young=float(P["normal_modulus_mpa"]) * 1e6, poisson=float(P["stiffness_ratio"]),
        density=0.0, frictionAngle=0.0, isCohesive=False, momentRotationLaw=False,
        alphaKr=1e-12, alphaKtw=0.0, etaRoll=-1.0, etaTwist=-1.0, label="grainlab_walls")


# ------------------------------------------------------------ deposition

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
    O.tags["grainlab_kind"] = "impact"
    O.tags["grainlab_prep_key"] = LAYER_KEY
    O.tags["grainlab_script_format"] = yc.SCRIPT_FORMAT_VERSION
    O.tags["grainlab_prep_params"] = json.dumps(LAYER_PARAMS, sort_keys=True)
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
        warn("deposition not at rest after %.0f s of simulated time (unbalanced %.3g, rms speed "
             "%.3g m/s): layer kept as it is" % (O.time, unb, v_rms))
        rest = True
    if not rest or since < 0.05:
        return
    S.dep_log.append({"stage": S.stage, "time_s": O.time, "iterations": O.iter,
                      "wall_s": time.time() - t_start, "unbalanced": unb, "rms_speed": v_rms})
    if S.stage == "fall":
        # the bed is formed: trim it to the depth, real gravity, settle to rest
        trim()
        find_engine(NewtonIntegrator).gravity = Vector3(0, 0, -G)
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
        warn("the deposited layer (top centre at %.3f m) is lower than layer_size_m[2] - R_m = "
             "%.3f m: nothing trimmed" % (zc.max(), cut))
        return
    remove = [i for i, z in zip(S.sphere_ids, zc) if z > cut]
    for i in remove:
        O.bodies.erase(i)
    S.sphere_ids = [i for i, z in zip(S.sphere_ids, zc) if z <= cut]
    S.layer_mass = sum(O.bodies[i].state.mass for i in S.sphere_ids)
    S.trimmed = len(remove)


def surface_profile():
    """Mean height of the top of the highest grain in each R_m-wide column of
    the central half of the layer: the layer depth actually obtained."""
    pos = np.array([[O.bodies[i].state.pos[0], O.bodies[i].state.pos[1],
                     O.bodies[i].state.pos[2] + O.bodies[i].shape.radius] for i in S.sphere_ids])
    cell = 2.0 * R_MEAN
    nx, ny = max(1, int(LX / cell)), max(1, int(LY / cell))
    ix = np.clip((pos[:, 0] / LX * nx).astype(int), 0, nx - 1)
    iy = np.clip((pos[:, 1] / LY * ny).astype(int), 0, ny - 1)
    top = np.full((nx, ny), -np.inf)
    np.maximum.at(top, (ix, iy), pos[:, 2])
    cx0, cx1 = nx // 4, max(nx // 4 + 1, 3 * nx // 4)
    cy0, cy1 = ny // 4, max(ny // 4 + 1, 3 * ny // 4)
    central = top[cx0:cx1, cy0:cy1]
    central = central[np.isfinite(central)]
    return float(np.mean(central)), float(np.std(central))


def layer_porosity(depth):
    """Porosity and bulk density in the inner region, one diameter away from
    the walls, the bottom and the surface (voxel count)."""
    m = 2.0 * R_MEAN
    lo = Vector3(m, m, m)
    hi = Vector3(LX - m, LY - m, max(2 * m, depth - m))
    try:
        n = float(utils.voxelPorosity(200, lo, hi))
    except Exception:
        n = float("nan")
    return n


def prepare():
    build_scene()
    S.layer_mass = sum(O.bodies[i].state.mass for i in S.sphere_ids)
    S.trimmed = 0
    yc.run_renewing(lambda: S.stage == "deposited" or bool(S.diverged) or bool(S.error),
                    every=int(P["deposition_renewal_steps"]))
    check_error()
    if S.diverged:
        die_diverged()
    radii = np.array([O.bodies[i].shape.radius for i in S.sphere_ids])
    depth, rough = surface_profile()
    n_inner = layer_porosity(depth)
    vs = float(np.sum(4.0 / 3.0 * math.pi * radii ** 3))
    n_bulk = 1.0 - vs / (LX * LY * depth)
    weight = S.layer_mass * G
    f_bot = -float(O.forces.f(BOTTOM)[2])
    unb, v_rms = layer_state()
    dep_wall = time.time() - t_start
    if abs(depth - H) > 0.05 * H:
        warn("layer depth obtained %.3f m differs from layer_size_m[2] = %.3f m by more than 5 %%"
             % (depth, H))
    paper = tuple(PAPER_LAYER)
    smaller = LX * LY * H < 0.99 * paper[0] * paper[1] * paper[2]
    info = {
        "prep_key": LAYER_KEY,
        "particle_count": len(S.sphere_ids),
        "particles_trimmed": int(S.trimmed),
        "layer_size_m": [LX, LY, H],
        "layer_depth_m": depth,
        "surface_roughness_m": rough,
        "porosity": n_bulk,
        "inner_porosity": n_inner,
        "bulk_density_kg_m3": (1.0 - n_bulk) * RHO,
        "inner_bulk_density_kg_m3": (1.0 - n_inner) * RHO if n_inner == n_inner else float("nan"),
        "paper_bulk_density_kg_m3": 1605.0,
        "mean_radius_m": float(radii.mean()),
        "min_radius_m": float(radii.min()),
        "max_radius_m": float(radii.max()),
        "layer_weight_n": weight,
        "static_bottom_force_n": f_bot,
        "unbalanced_force": unb,
        "rms_speed_m_s": v_rms,
        "deposition_method": P["deposition_method"],
        "deposition_damping": float(P["deposition_damping"]),
        "deposition_gravity_factor": S.gravity_factor,
        "cloud_porosity": S.cloud_porosity,
        "cloud_height_m": S.cloud_height,
        "pack_cell_porosity": S.pack_porosity,
        "pack_cell_particles": S.pack_cell_particles,
        "pack_wall_time_s": S.pack_wall_s,
        "deposition_stages": S.dep_log,
        "deposition_quenches": S.quenches,
        "deposition_iterations": int(O.iter),
        "deposition_simulated_time_s": float(O.time),
        "deposition_wall_time_s": dep_wall,
        "deposition_particle_steps_per_s": len(S.sphere_ids) * O.iter / dep_wall if dep_wall else 0.0,
        "wall_height_m": S.wall_height,
        "smaller_than_paper": bool(smaller),
        "scale_note": ("layer %.3g x %.3g x %.3g m (%d particles), smaller than the paper's "
                       "20 x 20 x 3.89 m (200,000 particles): same particle size, smaller extent"
                       % (LX, LY, H, len(S.sphere_ids))) if smaller else "paper scale",
        "warnings": list(warnings),
        "yade_version": yc.yade_version(),
        "prep_params": LAYER_PARAMS,
    }
    O.tags["grainlab_specimen_info"] = json.dumps(info, sort_keys=True)
    if SPECIMEN:
        yc.atomic_save_scene(SPECIMEN)
    else:
        warn("no specimen_path given: layer not saved")
    yc.atomic_write_json(os.path.join(OUT, "specimen.json"), info)
    return info


def load_layer():
    note = yc.renewal_warning(yc.load_scene(SPECIMEN))   # O.load, contacts laid out afresh
    if note:
        warn(note)
    key = O.tags["grainlab_prep_key"] if "grainlab_prep_key" in O.tags.keys() else None
    if key != LAYER_KEY:
        raise RuntimeError(
            "layer %s was deposited with other parameters (key %s, expected %s): %s"
            % (SPECIMEN, key, LAYER_KEY,
               O.tags["grainlab_prep_params"] if "grainlab_prep_params" in O.tags.keys() else "?"))
    S.sphere_ids = [b.id for b in O.bodies if isinstance(b.shape, Sphere)]
    info = json.loads(O.tags["grainlab_specimen_info"])
    if len(S.sphere_ids) != int(info["particle_count"]):
        raise RuntimeError("layer holds %d spheres, its record says %d"
                           % (len(S.sphere_ids), info["particle_count"]))
    S.layer_mass = sum(O.bodies[i].state.mass for i in S.sphere_ids)
    return info


# ------------------------------------------------------------------ impact

class R:
    """Impact state."""
    pid = None
    mass = None
    inertia = None
    z_contact = None
    t0 = None
    rec = None
    impulse = 0.0          # sum of F_z dt over every step (exact, see impulse_tick)
    impulse_time = 0.0
    first_contact_t = None
    last_contact_t = None
    rest_since = None
    at_rest = False
    e_total0 = None
    f_bot_static = None
    timing = None          # the impact phase's yade_common.PhaseTiming (its fine phase's end is marked)
    last_record = None     # O.time of the last record
    record_interval = None  # record_interval_s, a hair larger against rounding
    stepper = None
    n_records = 0
    next_pass = 0.0
    fine = False
    max_dt = None          # the stepper's cap outside the fine phase
    safety = SAFETY_DT


class ContactLedger:
    """Bending energy that vanishes with the contacts, counted as dissipated.

    YADE's law stores ½|M|²/kr in each contact and bendingElastEnergy() sums it over the
    contacts that exist. The paper's rolling spring has no threshold: when a contact
    opens, the law erases it with its moment, and that energy is counted nowhere (Ē -25
    to -36 % without this ledger). Every CONTACT_PASS_S of simulated time one pass over
    the interactions notes each contact by (id1, id2, iterMadeReal), so that a contact that
    opened and closed again between two passes counts as a new one, and keeps a reference
    to the physics object of each contact it sees for the first time. A key seen at the
    previous pass and absent now is a contact that opened. YADE drops an opening contact's
    physics without touching it again, so the reference still holds the moment of the
    contact's last step: its ½|M|²/kr goes to ``lost_bending``. Only a contact that both
    starts and ends between two passes is missed.

    The keys are packed into one integer and the physics fetched for new contacts only:
    a pass then costs a fraction of one that builds a dict of tuples and physics wrappers
    for every contact (bench/README.md, "The contact ledger").

    Shear and normal energy are not counted here. Fn goes to 0 as a contact opens and
    Fs <= tan(φ) Fn follows it down, and YADE's shearDissip already counts that
    release as the contact slides. Counting their last-seen energy again
    over-counts: measured +26 % of E(0) on the test layer.
    """
    keys = set()      # the contacts at the last pass, as packed keys
    phys = {}         # key -> the contact's physics object, kept from its first pass
    lost_bending = 0.0
    opened = 0
    made = 0
    passes = 0
    wall = 0.0
    bending = False
    ID_BITS = 21      # a key packs two body ids of this many bits: checked in start()

    @classmethod
    def start(cls, n_bodies):
        if n_bodies >= 1 << cls.ID_BITS:
            raise RuntimeError("the contact ledger packs body ids in %d bits: %d bodies"
                               % (cls.ID_BITS, n_bodies))
        cls.bending = float(P["beta_r"]) > 0.0   # as strain_energy() counts it

    @classmethod
    def run_pass(cls):
        t0 = time.time()
        if not cls.bending:
            cls.passes += 1
            return
        b = cls.ID_BITS
        before, phys = cls.keys, cls.phys
        cur = set()
        add = cur.add
        for I in O.interactions:
            k = (I.iterMadeReal << 2 * b) | (I.id1 << b) | I.id2
            add(k)
            if k not in before:
                phys[k] = I.phys
                cls.made += 1
        for k in before - cur:
            cls.count_opened(phys.pop(k))
        cls.keys = cur
        cls.passes += 1
        cls.wall += time.time() - t0

    @classmethod
    def rebase(cls):
        """After a contact renewal (yade_common.run_renewing): the contacts are new objects, keyed
        and referenced afresh. A pass must come just before it. A contact the renewal did not
        make again (its overlap gone at that step) opened there: its energy is counted."""
        t0 = time.time()
        if cls.bending:
            b, low = cls.ID_BITS, (1 << cls.ID_BITS) - 1
            old, cls.phys, back = cls.phys, {}, set()
            for I in O.interactions:
                cls.phys[(I.iterMadeReal << 2 * b) | (I.id1 << b) | I.id2] = I.phys
                back.add((min(I.id1, I.id2), max(I.id1, I.id2)))
            cls.keys = set(cls.phys)
            for k, ph in old.items():
                i, j = (k >> b) & low, k & low
                if (min(i, j), max(i, j)) not in back:
                    cls.count_opened(ph)
        cls.wall += time.time() - t0

    @classmethod
    def count_opened(cls, ph):
        """An opened contact's last bending energy, from its kept physics object."""
        if ph.kr > 0:
            cls.lost_bending += 0.5 * ph.moment_bending.squaredNorm() / ph.kr
            cls.opened += 1


def renew_during_impact():
    ContactLedger.run_pass()
    yc.renew_contacts()
    ContactLedger.rebase()


def place_projectile():
    """Projectile centre above the centre of the layer, 1 % of R_m above the
    first grain it would touch falling vertically."""
    cx, cy = 0.5 * LX, 0.5 * LY
    z_touch = -1e9
    for i in S.sphere_ids:
        b = O.bodies[i]
        dx, dy = b.state.pos[0] - cx, b.state.pos[1] - cy
        reach = R_P + b.shape.radius
        d2 = dx * dx + dy * dy
        if d2 < reach * reach:
            z_touch = max(z_touch, b.state.pos[2] + math.sqrt(reach * reach - d2))
    if z_touch < 0:
        z_touch = H + R_P
    gap = CONTACT_GAP_FRAC * R_MEAN
    pm = yc.grain_material(dict(P, particle_density_kg_m3=RHO_P), 0.0, 0.0,
                           label="grainlab_projectile")
    O.materials.append(pm)
    proj = utils.sphere((cx, cy, z_touch + gap), R_P, material=pm)
    R.pid = O.bodies.append(proj)
    b = O.bodies[R.pid]
    b.state.vel = Vector3(0, 0, -V0)
    R.mass = float(b.state.mass)
    R.inertia = float(b.state.inertia[0])
    R.z_contact = z_touch
    return z_touch + gap


def start_impact():
    S.phase = "impact"
    z_release = place_projectile()
    # friction and rolling resistance of the case, on grains and projectile
    # (the projectile gets alphaKr = beta_r R_p under the 'paper' law, i.e. the
    # same law as a grain of its size); existing contacts updated
    yc.apply_grain_law(P, S.sphere_ids + [R.pid], float(P["friction_angle_deg"]))
    # wall contacts made during the deposition have kr = 0 (grains then had
    # alphaKr = 0): give them a tiny kr, as new wall contacts get from the
    # walls' alphaKr, so that bendingElastEnergy() (sum of M^2/kr) stays finite;
    # momentRotationLaw is off on them, M stays 0
    for w in WALLS:
        for I in O.interactions.withBody(w):
            if I.isReal and I.phys.kr == 0.0:
                I.phys.kr = 1e-30
    if IMPACT_COLLIDER != "yade":
        collider = find_engine(InsertionSortCollider)
        collider.verletDist = -IMPACT_VERLET_FRAC   # x the smallest radius, at the next sort
        collider.targetInterv = 0
    newton = find_engine(NewtonIntegrator)
    newton.damping = float(P["damping"])
    newton.gravity = Vector3(0, 0, -G)
    stepper = find_engine(GlobalStiffnessTimeStepper)
    stepper.active = True
    stepper.timeStepUpdateInterval = 20
    stepper.maxDt = min(IMPACT_MAX_DT_PWAVE * utils.PWaveTimeStep(), float(P["record_interval_s"]))
    R.stepper = stepper
    R.record_interval = float(P["record_interval_s"]) * (1.0 + 1e-9)
    R.max_dt = float(stepper.maxDt)
    R.safety = float(stepper.timestepSafetyCoefficient)
    for e in O.engines:   # (O.engines is never reassigned once the scene exists)
        if isinstance(e, PyRunner) and e.command == "grainlab_impulse()":
            e.dead = False   # every step: impulse, contact ledger, fine phase, records
        if isinstance(e, PyRunner) and e.command == "grainlab_tick()":
            e.dead = True    # the deposition's checks; the records now follow simulated time
    set_fine_dt(FINE_DT_FACTOR < 1.0 and FINE_DT_S > 0.0)
    R.law = find_engine(InteractionLoop).lawDispatcher.functors[0]
    ContactLedger.start(len(O.bodies))
    O.trackEnergy = True
    O.energy.clear()
    R.t0 = O.time
    R.z_release = z_release
    R.iter0 = O.iter
    R.wall0 = time.time()
    R.rec = {k: [] for k in (
        "time", "projectile_force_z", "projectile_velocity_z", "projectile_penetration",
        "bottom_force_z", "layer_kinetic_energy", "dissipated_energy", "energy_balance_error",
        "projectile_kinetic_energy", "strain_energy", "potential_energy",
        "friction_dissipation", "damping_dissipation", "projectile_contacts",
        "projectile_impulse", "contact_opening_bending_loss")}


def set_fine_dt(on):
    """Time step FINE_DT_FACTOR x the stable one (on) or the stable one (off), at once:
    the stepper otherwise lets dt grow by at most 5 % per update (every 20 steps), and
    climbing back from a quarter took about 570 steps at the end of the fine phase."""
    f = FINE_DT_FACTOR if on else 1.0
    stepper = R.stepper
    stepper.timestepSafetyCoefficient = R.safety * f
    stepper.maxDt = R.max_dt * f
    stepper.previousDt = stepper.maxDt   # its next update applies min(stable x f, cap) in full
    if on:
        O.dt = min(float(O.dt), R.max_dt) * f
    R.fine = bool(on)


def strain_energy():
    law = R.law
    e = law.normElastEnergy() + law.shearElastEnergy()
    if float(P["beta_r"]) > 0.0:
        eb = law.bendingElastEnergy()
        if eb == eb:
            e += eb
        else:
            R.bending_nan = True
    return e


def energy_terms():
    en = dict(O.energy.items())
    b = O.bodies[R.pid]
    v = b.state.vel
    w = b.state.angVel
    ek_p = 0.5 * R.mass * v.dot(v) + 0.5 * R.inertia * w.dot(w)
    ek_all = utils.kineticEnergy()
    es = strain_energy()
    ep = float(en.get("gravWork", 0.0))  # = potential energy change since the release
    fric = float(en.get("shearDissip", 0.0))
    damp = float(en.get("nonviscDamp", 0.0))
    return ek_all, ek_p, es, ep, fric, damp, ContactLedger.lost_bending


def impulse_tick():
    """Every step: F_z(t) dt, the exact discrete impulse Newton applied."""
    R.impulse += float(O.forces.f(R.pid)[2]) * O.dt
    R.impulse_time += O.dt
    if O.time >= R.next_pass:
        ContactLedger.run_pass()
        R.next_pass = O.time + (CONTACT_PASS_S if R.fine else CONTACT_PASS_AFTER_FINE_S)
    if R.fine and O.time - R.t0 >= FINE_DT_S:
        set_fine_dt(False)
        R.timing.mark("fine_phase_end")
    # a record whenever waiting one more step could leave more than record_interval_s
    # since the last: at most that far apart, whatever the stepper does with dt (its next
    # update sets at most min(maxDt, 1.05 previousDt))
    st = R.stepper
    dt_next = max(O.dt, min(st.maxDt, 1.05 * st.previousDt))
    if R.last_record is not None and O.time + dt_next - R.last_record > R.record_interval:
        impact_tick()


def record():
    b = O.bodies[R.pid]
    t = O.time - R.t0
    R.last_record = O.time
    fz = float(O.forces.f(R.pid)[2])
    vz = float(b.state.vel[2])
    z = float(b.state.pos[2])
    fbot = -float(O.forces.f(BOTTOM)[2])
    ek_all, ek_p, es, ep, fric, damp, lost_b = energy_terms()
    total = ek_all + es + ep + fric + damp + lost_b
    if R.e_total0 is None:
        R.e_total0 = total
        R.f_bot_static = fbot
    ncont = len([i for i in O.interactions.withBody(R.pid) if i.isReal])
    r = R.rec
    r["time"].append(t)
    r["projectile_force_z"].append(fz)
    r["projectile_velocity_z"].append(vz)
    r["projectile_penetration"].append(R.z_contact - z)
    r["bottom_force_z"].append(fbot)
    r["layer_kinetic_energy"].append(ek_all - ek_p)
    r["dissipated_energy"].append(fric + damp + lost_b)
    r["energy_balance_error"].append((total - R.e_total0) / R.e_total0)
    r["projectile_kinetic_energy"].append(ek_p)
    r["strain_energy"].append(es)
    r["potential_energy"].append(ep)
    r["friction_dissipation"].append(fric)
    r["damping_dissipation"].append(damp)
    r["contact_opening_bending_loss"].append(lost_b)
    r["projectile_contacts"].append(ncont)
    r["projectile_impulse"].append(R.impulse)
    R.n_records += 1
    return t, vz, ncont


def impact_tick():
    t, vz, ncont = record()
    if ncont > 0:
        if R.first_contact_t is None:
            R.first_contact_t = t
        R.last_contact_t = t
    slow = abs(vz) < max(0.02, REST_SPEED_FRAC_V0 * V0)
    if R.first_contact_t is not None and ncont > 0 and slow:
        if R.rest_since is None:
            R.rest_since = t
        elif t - R.rest_since >= REST_WINDOW_S:
            R.at_rest = True
            S.done = True
            O.pause()
            return
    else:
        R.rest_since = None
    if t >= float(P["duration_s"]):
        S.done = True
        O.pause()
        return
    if R.n_records % 50 == 0:
        check_divergence_impact()


def check_divergence_impact():
    b = O.bodies[R.pid]
    mn, mx = utils.aabbExtrema(centers=True)
    tol = 4.0 * R_MEAN
    msg = None
    if not yc.all_finite(O.dt, b.state.pos[2], b.state.vel[2], *mn, *mx):
        msg = "NaN/inf in the simulation"
    elif mn[2] < -tol or mn[0] < -tol or mn[1] < -tol or mx[0] > LX + tol or mx[1] > LY + tol:
        msg = "particles escaped the layer: centres %s..%s" % (tuple(mn), tuple(mx))
    elif b.state.pos[2] < 0.0:
        msg = "the projectile went through the bottom"
    if msg:
        S.diverged = msg
        O.pause()


# --------------------------------------------------------- engine hooks

def grainlab_tick():
    try:
        if S.phase == "prepare":
            prep_tick()
        else:
            impact_tick()
    except Exception:
        S.error = traceback.format_exc()
        O.pause()


def grainlab_impulse():
    try:
        impulse_tick()
    except Exception:
        S.error = traceback.format_exc()
        O.pause()


def grainlab_progress():
    if S.phase == "prepare":
        if PREP_SPAN is None:
            return
        a, b = PREP_SPAN
        progress.emit(a + (b - a) * S.prep_fraction, "prepare", stage=S.stage)
    else:
        a, b = RUN_SPAN
        t = O.time - (R.t0 or 0.0)
        progress.emit(a + (b - a) * min(1.0, t / float(P["duration_s"])), "impact")


builtins_ns = __import__("builtins")
builtins_ns.grainlab_tick = grainlab_tick
builtins_ns.grainlab_progress = grainlab_progress
builtins_ns.grainlab_impulse = grainlab_impulse




def die_diverged():
    sys.stderr.write("grainlab: simulation diverged at iteration %d (t=%.4g s): %s\n"
                     % (O.iter, O.time, S.diverged))
    sys.stderr.flush()
    sys.exit(yc.EXIT_DIVERGED)


def check_error():
    if S.error:
        sys.stderr.write(S.error)
        raise RuntimeError("exception inside the simulation loop (traceback above)")


# ------------------------------------------------------------- analysis

def first_above(t, y, level):
    idx = np.nonzero(y >= level)[0]
    return float(t[idx[0]]) if len(idx) else float("nan")


def analyse(a, layer):
    t = a["time"]
    f = a["projectile_force_z"]
    v = a["projectile_velocity_z"]
    zpen = a["projectile_penetration"]
    fbot = a["bottom_force_z"]
    dfb = fbot - R.f_bot_static
    ib = int(np.argmax(f))
    idb = int(np.argmax(dfb))
    m = R.mass
    t_end = float(O.time - R.t0)
    # impulse balance over the whole run, from the records (trapezoid) and from
    # every step; momentum change of the projectile: m (v_end - v_release)
    v_end = float(O.bodies[R.pid].state.vel[2])
    dmom = m * (v_end - (-V0))
    weight_t = m * G * R.impulse_time
    impulse_rec = float(np.trapz(f, t))
    ref = m * V0
    e_bar = a["energy_balance_error"]
    e0 = R.e_total0
    t_boul_on = first_above(t, f, 0.05 * f[ib]) if f[ib] > 0 else float("nan")
    t_bot_on = first_above(t, dfb, 0.05 * dfb[idb]) if dfb[idb] > 0 else float("nan")
    wall = time.time() - R.wall0
    n_iter = O.iter - R.iter0
    n_part = len(S.sphere_ids)
    # rebound: time without contact after the first contact
    cont = a["projectile_contacts"] > 0
    after = t >= (R.first_contact_t if R.first_contact_t is not None else t[-1])
    flight = float(np.sum(np.diff(t)[(~cont[1:]) & after[1:]])) if len(t) > 1 else 0.0
    attrs = {
        "max_projectile_force": float(f[ib]),
        "max_bottom_force_increase": float(dfb[idb]),
        "final_penetration": float(zpen[-1]),
        "max_penetration": float(np.max(zpen)),
        "time_of_max_projectile_force": float(t[ib]),
        "time_of_max_bottom_force_increase": float(t[idb]),
        "projectile_force_onset_time": t_boul_on,
        "bottom_force_onset_time": t_bot_on,
        "bottom_force_lag": t_bot_on - t_boul_on,
        "bottom_to_projectile_force_ratio": float(dfb[idb] / f[ib]) if f[ib] > 0 else float("nan"),
        "static_bottom_force": float(R.f_bot_static),
        "layer_weight": float(S.layer_mass * G),
        "projectile_mass": m,
        "projectile_kinetic_energy_at_release": 0.5 * m * V0 * V0,
        "projectile_at_rest": bool(R.at_rest),
        "end_time": t_end,
        "rebound_flight_time": flight,
        "first_contact_time": float(R.first_contact_t) if R.first_contact_t is not None else float("nan"),
        "impulse_projectile_force": float(R.impulse),
        "impulse_momentum_change_plus_weight": dmom + weight_t,
        "impulse_balance_error": (float(R.impulse) - (dmom + weight_t)) / ref,
        "impulse_balance_error_records": (impulse_rec - (dmom + weight_t)) / ref,
        "max_abs_energy_balance_error": float(np.max(np.abs(e_bar))),
        "final_energy_balance_error": float(e_bar[-1]),
        "initial_total_energy": float(e0),
        "final_dissipated_energy": float(a["dissipated_energy"][-1]),
        "final_friction_dissipation": float(a["friction_dissipation"][-1]),
        "final_damping_dissipation": float(a["damping_dissipation"][-1]),
        "final_contact_opening_bending_loss": float(a["contact_opening_bending_loss"][-1]),
        "contacts_opened": int(ContactLedger.opened),
        "contacts_made": int(ContactLedger.made),
        "contact_ledger_pass_interval_s": CONTACT_PASS_S,
        "contact_ledger_pass_interval_after_fine_s": CONTACT_PASS_AFTER_FINE_S,
        "fine_time_step_factor": FINE_DT_FACTOR,
        "fine_time_step_duration_s": FINE_DT_S,
        "contact_ledger_wall_time_s": float(ContactLedger.wall),
        "max_layer_kinetic_energy": float(np.max(a["layer_kinetic_energy"])),
        "impact_damping": float(P["damping"]),
        "layer_particle_count": n_part,
        "layer_porosity": float(layer.get("porosity", float("nan"))),
        "layer_inner_porosity": float(layer.get("inner_porosity", float("nan"))),
        "layer_bulk_density": float(layer.get("bulk_density_kg_m3", float("nan"))),
        "paper_bulk_density": 1605.0,
        "layer_depth": float(layer.get("layer_depth_m", float("nan"))),
        "layer_deposition_wall_time_s": float(layer.get("deposition_wall_time_s", float("nan"))),
        "layer_deposition_method": layer.get("deposition_method", ""),
        "smaller_than_paper": bool(layer.get("smaller_than_paper", True)),
        "scale_note": layer.get("scale_note", ""),
        "record_interval": float(np.max(np.diff(t))) if len(t) > 1 else float("nan"),
        "time_step_s": float(O.dt),
        "impact_iterations": int(n_iter),
        "impact_wall_time_s": wall,
        "particle_steps_per_s": n_part * n_iter / wall if wall > 0 else float("nan"),
        "total_wall_time_s": time.time() - t_start,
        "layer_deposited_in_this_run": bool(will_prepare),
    }
    if not R.at_rest:
        warnings.append("projectile not at rest at duration_s = %.3g s (|v_z| = %.3g m/s): "
                        "final_penetration is the position at the end" % (t_end, abs(v_end)))
    if getattr(R, "bending_nan", False):
        warnings.append("bending elastic energy was NaN at some records and left out of E")
    if layer.get("smaller_than_paper", True):
        warnings.append(layer.get("scale_note", "layer smaller than the paper's"))
    return attrs


# ------------------------------------------------------------------- main

OUTPUT_NAMES = ("time", "projectile_force_z", "projectile_velocity_z", "projectile_penetration",
                "bottom_force_z", "layer_kinetic_energy", "dissipated_energy",
                "energy_balance_error", "projectile_kinetic_energy", "strain_energy",
                "potential_energy", "friction_dissipation", "damping_dissipation",
                "projectile_contacts", "projectile_impulse", "contact_opening_bending_loss")


def main():
    if will_prepare:
        timing = yc.PhaseTiming("prepare")
        layer = prepare()
        timing.dump(particles=len(S.sphere_ids))
        if MODE == "run" and SPECIMEN:
            # impact from the file just written, exactly as a later case will
            layer = load_layer()
    else:
        layer = load_layer()
    if MODE == "prepare":
        progress.emit(1.0, "prepare", stage="done")
        return 0

    start_impact()
    timing = R.timing = yc.PhaseTiming("impact")
    O.run(1, True)       # forces are not saved with the layer: one step, then the
    check_error()        # reference record (E(0), static F_bot)
    impact_tick()
    yc.run_renewing(lambda: S.done or bool(S.diverged) or bool(S.error), every=IMPACT_RENEW_EVERY,
                    renew=renew_during_impact)
    timing.dump(particles=len(S.sphere_ids), ledger_wall_s=ContactLedger.wall)
    check_error()
    if S.diverged:
        die_diverged()
    if not S.done:
        raise RuntimeError("impact stopped before the projectile came to rest or duration_s")
    arrays = {k: np.asarray(R.rec[k], dtype=np.float64) for k in OUTPUT_NAMES}
    attrs = analyse(arrays, layer)
    yc.atomic_save_npz(os.path.join(OUT, "result.npz"), **arrays)
    result = {
        "attrs": attrs,
        "warnings": list(dict.fromkeys(list(layer.get("warnings", [])) + warnings)),
        "yade_version": yc.yade_version(),
        "rolling_law": P["rolling_law"],
        "layer": layer,
        "prep_key": LAYER_KEY,
        "script_sha256": yc.script_sha256(SCRIPT_PATH),
        "sign_conventions": {
            "projectile_force_z": "contact force on the projectile, positive up, gravity excluded",
            "bottom_force_z": "force of the layer on the bottom, positive downwards (compression)",
            "projectile_penetration": "z at first contact minus z, positive downwards",
        },
    }
    yc.atomic_write_json(os.path.join(OUT, "result.json"), result)
    progress.emit(1.0, "impact")
    return 0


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
