"""The impact: the projectile placed and released, the time step, the records every step.
"""

import math
import time

import yade_common as yc
from yade import *  # noqa: F401,F403  (O, the engines and materials)
from yade import pack, utils  # noqa: F401
from yade.minieigenHP import Vector3
from impact_case import (BOTTOM, CONTACT_GAP_FRAC, CONTACT_PASS_AFTER_FINE_S, CONTACT_PASS_S, FINE_DT_FACTOR,
                         FINE_DT_S, G, H, IMPACT_COLLIDER, IMPACT_MAX_DT_PWAVE, IMPACT_VERLET_FRAC, LX, LY, P,
                         R_MEAN, R_P, REST_SPEED_FRAC_V0, REST_WINDOW_S, RHO_P, SAFETY_DT, V0, WALLS, S)
from impact_ledger import ContactLedger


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
    checkpoint_due = None  # without renewals: asked after each ledger pass (impact.main)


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
        collider = yc.find_engine(InsertionSortCollider)
        collider.verletDist = -IMPACT_VERLET_FRAC   # x the smallest radius, at the next sort
        collider.targetInterv = 0
    newton = yc.find_engine(NewtonIntegrator)
    newton.damping = float(P["damping"])
    newton.gravity = Vector3(0, 0, -G)
    stepper = yc.find_engine(GlobalStiffnessTimeStepper)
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
    R.law = yc.find_engine(InteractionLoop).lawDispatcher.functors[0]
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
        if R.checkpoint_due is not None and R.checkpoint_due():
            # the scene paused at the end of this step, its contacts those the pass noted:
            # impact.main writes the checkpoint and runs on
            O.pause()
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
