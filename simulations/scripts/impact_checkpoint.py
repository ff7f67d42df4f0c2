"""The impact's checkpoints (yade_checkpoint.py): what the run needs to continue, saved with the
scene, and a run continued from them (simulations/IMPACT.md, "Checkpoints").

Two points: "release", once the projectile is placed and the case's law applied (before the
first step), and "impact", once a checkpoint is due, after a pass of the contact ledger: at the
pause before a contact renewal (every impact_renewal_steps), or without renewals at a pause the
impact's tick makes after a pass (impact_run.impulse_tick). A run resumed at "impact" loads the
scene and takes the ledger's references from the contacts the file holds (as they were at its
pass); with renewals it makes the contacts again, as the uninterrupted run does at that pause.
At "release" impact.main prefers the layer file (loaded and released again); this module's
resume is for a run whose layer is gone.
"""

import os
import time

import numpy as np

import yade_checkpoint as yk
import yade_common as yc
import yade_job as yj
from yade import *  # noqa: F401,F403  (O, the engines and materials)
from yade import utils  # noqa: F401
from impact_case import IMPACT_RENEWAL_STEPS, P, S, job
from impact_ledger import ContactLedger
from impact_run import R

# R's attributes saved as they are (plain numbers, booleans or None)
RUN_STATE = ("pid", "mass", "inertia", "z_contact", "t0", "impulse", "impulse_time", "first_contact_t",
             "last_contact_t", "rest_since", "at_rest", "e_total0", "f_bot_static", "last_record",
             "record_interval", "n_records", "next_pass", "fine", "max_dt", "safety", "z_release", "iter0")
LEDGER_STATE = ("lost_bending", "opened", "made", "passes", "wall", "bending")
ORDER_HIGH, ORDER_LOW = "ledger_order_iteration", "ledger_order_ids"   # in state.npz, beside the records
LOW_BITS = 2 * ContactLedger.ID_BITS     # a ledger key: iterMadeReal above the two body ids
LOW_MASK = (1 << LOW_BITS) - 1


def case_fraction():
    """How far the case is, as its progress bar counts it."""
    a, b = job.run_span
    return a + (b - a) * min(1.0, max(0.0, (O.time - R.t0) / float(P["duration_s"])))


def checkpoint(ck, layer, at):
    """The impact's state saved with the scene; `at` names the point ("release", "impact")."""
    state = {k: getattr(R, k) for k in RUN_STATE}
    state.update(
        at=at, layer=layer, layer_mass=S.layer_mass,
        bending_nan=bool(getattr(R, "bending_nan", False)), impact_wall_s=time.time() - R.wall0,
        ledger={k: getattr(ContactLedger, k) for k in LEDGER_STATE},
        warnings=list(yj.WARNINGS), will_prepare=bool(job.will_prepare), run_span=list(job.run_span),
        progress=job.progress.last, fraction=case_fraction(), iteration=int(O.iter), time=float(O.time))
    arrays = {k: np.asarray(v, dtype=np.float64) for k, v in R.rec.items()}
    # the order of the ledger's references: the rebase after the renewal sums the energy of the
    # contacts it does not make again in that order (a key is wider than 64 bits: in two parts)
    order = list(ContactLedger.phys)
    arrays[ORDER_HIGH] = np.array([k >> LOW_BITS for k in order], dtype=np.int64)
    arrays[ORDER_LOW] = np.array([k & LOW_MASK for k in order], dtype=np.int64)
    ck.save(state, arrays)


def ledger_from_scene(order):
    """The ledger's keys and references as its pass left them: the contacts the scene holds, in
    the order the ledger held them (`order`, its keys)."""
    b = ContactLedger.ID_BITS
    held = {(I.iterMadeReal << 2 * b) | (I.id1 << b) | I.id2: I.phys for I in O.interactions}
    if set(order) != set(held):
        yj.warn("checkpoint: the ledger's %d contacts are not the scene's %d: taken in the scene's order"
                % (len(order), len(held)))
        order = list(held)
    ContactLedger.phys = {k: held[k] for k in order}
    ContactLedger.keys = set(ContactLedger.phys)


def resume(folder, state, arrays):
    """The impact continued from a checkpoint: the scene loaded and its contacts made again (as the
    uninterrupted run makes them at that pause), the ledger rebased, R and S put back. Returns
    (the layer's info, resumed_from)."""
    O.load(os.path.join(folder, yk.SCENE))
    yc.set_geometry_rotations()
    for k in RUN_STATE:
        setattr(R, k, state[k])
    for k, v in state["ledger"].items():
        setattr(ContactLedger, k, v)
    if state["at"] != "release":
        if ContactLedger.bending:   # else the ledger notes no contact (impact_ledger)
            ledger_from_scene([(int(h) << LOW_BITS) | int(lo)
                               for h, lo in zip(arrays[ORDER_HIGH], arrays[ORDER_LOW])])
        if IMPACT_RENEWAL_STEPS > 0:
            # no renewal_warning: the contacts lost and new here are the ones the uninterrupted
            # run's renewal at this pause loses and makes, in a scene that moves
            yc.renew_contacts()
            ContactLedger.rebase()
        # without renewals the uninterrupted run went on from this pause as the scene was:
        # read back as saved, the ledger holding the contacts its pass noted
    # at the release no renewal: the uninterrupted run makes none there, and one would shift every
    # later iteration by one (the time stepper's updates with them); the scene as O.load gives it
    # steps slower until the first renewal (IMPACT.md, "Checkpoints")
    S.phase = "impact"
    # the layer's grains, in the bodies' order as load_layer lists them: every sphere but the projectile
    S.sphere_ids = [b.id for b in O.bodies if isinstance(b.shape, Sphere) and b.id != R.pid]
    S.layer_mass = state["layer_mass"]
    R.bending_nan = state["bending_nan"]
    R.stepper = yc.find_engine(GlobalStiffnessTimeStepper)
    R.law = yc.find_engine(InteractionLoop).lawDispatcher.functors[0]
    # the records as lists of Python numbers again, as record() appends them
    R.rec = {k: [float(x) for x in arrays[k]] for k in arrays if k not in (ORDER_HIGH, ORDER_LOW)}
    R.wall0 = time.time() - state["impact_wall_s"]
    yk.restore_frame(job, state)
    return state["layer"], {"at": state["at"], "iteration": state["iteration"], "time": state["time"],
                            "fraction": state["fraction"]}
