"""The impact's summary: peaks, onsets, impulse and energy balances, from the records."""

import time

import numpy as np

import yade_common as yc
import yade_job as yj
from yade import *  # noqa: F401,F403  (O, the engines and materials)
from yade import pack, utils  # noqa: F401
from impact_case import CONTACT_PASS_AFTER_FINE_S, CONTACT_PASS_S, FINE_DT_FACTOR, FINE_DT_S, G, P, V0, S, job
from impact_ledger import ContactLedger
from impact_run import R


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
        "total_wall_time_s": time.time() - job.t_start,
        "layer_deposited_in_this_run": bool(job.will_prepare),
    }
    if not R.at_rest:
        yj.WARNINGS.append("projectile not at rest at duration_s = %.3g s (|v_z| = %.3g m/s): "
                        "final_penetration is the position at the end" % (t_end, abs(v_end)))
    if getattr(R, "bending_nan", False):
        yj.WARNINGS.append("bending elastic energy was NaN at some records and left out of E")
    if layer.get("smaller_than_paper", True):
        yj.WARNINGS.append(layer.get("scale_note", "layer smaller than the paper's"))
    return attrs
