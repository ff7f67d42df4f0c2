"""grainlab impact case: a projectile dropped on a deposited granular layer
(Zhang et al. 2014, section 4, Fig 5 and Table 2).

Run by the worker as::

    yade -n -j <threads> -x simulations/scripts/impact.py <job.json>

job.json: {"kind": "impact", "params": {...}, "specimen_path": "...",
"mode": "prepare" | "run", "output_dir": "...", "specimen_key": "...",
"specimen_fields": [...]} (simulations/runner.write_job).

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

Its phases live beside it: impact_case (the job, constants, shared state),
impact_deposition and impact_layer (the layer), impact_ledger (the contact
ledger), impact_run (the impact) and impact_analysis (the summary).

A run checkpoints into job.json's checkpoint_dir at the release and, every
checkpoint_interval_s, at the pause before a contact renewal (impact_renewal_steps), or
without renewals at a pause after a contact ledger's pass, and resumes from the newest
checkpoint of this job found there (impact_checkpoint.py; simulations/IMPACT.md,
"Checkpoints").

Exit codes: yade_job.
"""

import os
import sys

# under `yade -x` __file__ is the launcher's (/usr/bin/yade); the code object knows this file's path
sys.path.insert(0, os.path.dirname(os.path.abspath(sys._getframe().f_code.co_filename)))

import numpy as np  # noqa: E402

import yade_checkpoint as yk  # noqa: E402
import yade_common as yc  # noqa: E402
import yade_job as yj  # noqa: E402

# The parameters the script reads: exactly simulations.ImpactParams' (tests/simulations/test_script_contract.py)
PARAMS = yj.MATERIAL_PARAMS + (
    "layer_size_m", "projectile_radius_m", "impact_velocity_m_s", "projectile_density_kg_m3", "duration_s",
    "deposition_method", "deposition_damping", "deposition_max_dt_pwave", "deposition_renewal_steps",
    "impact_max_dt_pwave", "impact_collider", "impact_renewal_steps", "contact_ledger_pass_after_fine_s",
    "record_interval_s", "fine_time_step_factor", "fine_phase_s")
PREP_WEIGHT_IN_RUN = 0.5     # share of the progress bar for the deposition in "run"

job = yj.Job(PARAMS, PREP_WEIGHT_IN_RUN)

# the phase modules read the job as they are imported (impact_case)
from impact_analysis import analyse  # noqa: E402
from impact_checkpoint import checkpoint, resume  # noqa: E402
from impact_case import IMPACT_RENEWAL_STEPS, P, S  # noqa: E402
from impact_deposition import prep_tick  # noqa: E402
from impact_layer import load_layer, prepare  # noqa: E402
from impact_ledger import ContactLedger, renew_during_impact  # noqa: E402
from impact_run import R, impact_tick, impulse_tick, start_impact  # noqa: E402

yj.install_hooks(globals(), S, grainlab_tick=yj.by_phase(S, prep_tick, impact_tick), grainlab_impulse=impulse_tick,
                 grainlab_progress=yj.progress_hook(job, S, "impact",
                                                    lambda: (O.time - (R.t0 or 0.0)) / float(P["duration_s"])))

OUTPUT_NAMES = ("time", "projectile_force_z", "projectile_velocity_z", "projectile_penetration",
                "bottom_force_z", "layer_kinetic_energy", "dissipated_energy",
                "energy_balance_error", "projectile_kinetic_energy", "strain_energy",
                "potential_energy", "friction_dissipation", "damping_dissipation",
                "projectile_contacts", "projectile_impulse", "contact_opening_bending_loss")


def main():
    ck = yk.Checkpoints(job, "impact") if job.mode == "run" else None
    found = ck.latest() if ck else None
    resumed_from = None
    if found and found[1]["at"] == "release" and job.specimen and os.path.exists(job.specimen):
        # at the release the layer is the better checkpoint: loaded and released as the
        # uninterrupted run did, it gives its figures to the bit (IMPACT.md, "Checkpoints")
        state = found[1]
        layer = load_layer()
        start_impact()
        job.will_prepare, job.prep_span, job.run_span = state["will_prepare"], None, tuple(state["run_span"])
        resumed_from = {"at": "release", "iteration": state["iteration"], "time": state["time"],
                        "fraction": state["fraction"], "scene": "layer"}
    elif found:
        layer, resumed_from = resume(*found)
    else:
        layer = yj.starting_specimen(job, S, prepare, load_layer, lambda: {"particles": len(S.sphere_ids)})
        if layer is None:
            return 0
        start_impact()
        checkpoint(ck, layer, "release")
    if resumed_from:
        job.progress.note(resumed_from=resumed_from)

    def at_renewal():
        if ck.due():
            checkpoint(ck, layer, "impact")

    def at_pause():   # the tick paused the scene after a ledger pass: a checkpoint is due
        checkpoint(ck, layer, "impact")

    if IMPACT_RENEWAL_STEPS <= 0:   # no renewal pauses: the tick pauses the scene when one is due
        R.checkpoint_due = ck.due
    timing = R.timing = yc.PhaseTiming("impact")
    if resumed_from is None or resumed_from["at"] == "release":
        O.run(1, True)       # forces are not saved with the layer: one step, then the
        yj.check_error(S)    # reference record (E(0), static F_bot)
        impact_tick()
    yc.run_renewing(lambda: S.done or bool(S.diverged) or bool(S.error), every=IMPACT_RENEWAL_STEPS,
                    renew=lambda: renew_during_impact(at_renewal),
                    between=at_pause if IMPACT_RENEWAL_STEPS <= 0 else None)
    timing.dump(particles=len(S.sphere_ids), ledger_wall_s=ContactLedger.wall)
    yj.check_error(S)
    if S.diverged:
        yj.die_diverged(S)
    if not S.done:
        raise RuntimeError("impact stopped before the projectile came to rest or duration_s")
    arrays = {k: np.asarray(R.rec[k], dtype=np.float64) for k in OUTPUT_NAMES}
    attrs = analyse(arrays, layer)
    yj.write_result(job, arrays, attrs, layer, layer=layer, sign_conventions={
        "projectile_force_z": "contact force on the projectile, positive up, gravity excluded",
        "bottom_force_z": "force of the layer on the bottom, positive downwards (compression)",
        "projectile_penetration": "z at first contact minus z, positive downwards",
    }, resumed_from=resumed_from,
        checkpoints={"written": ck.written, "save_wall_s": ck.save_wall_s, "interval_s": ck.interval})
    ck.remove_all()
    job.progress.emit(1.0, "impact")
    return 0


yj.run_main(main)
