"""The contact ledger: the bending energy of the contacts that open, counted as dissipated."""

import time

import yade_common as yc
from yade import *  # noqa: F401,F403  (O, the engines and materials)
from yade import pack, utils  # noqa: F401
from impact_case import P


class ContactLedger:
    """Bending energy that vanishes with the contacts, counted as dissipated.

    YADE's law stores ½|M|²/kr in each contact and bendingElastEnergy() sums it over the
    contacts that exist. The paper's rolling spring has no threshold: when a contact
    opens, the law erases it with its moment, and that energy is counted nowhere (Ē
    without this ledger: IMPACT.md). Every CONTACT_PASS_S of simulated time one pass over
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
    over-counts (IMPACT.md).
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


def renew_during_impact(between=None):
    """The ledger's pass, between() (a checkpoint: the scene as a resumed run loads it, the ledger
    as its pass left it), the contacts made again, the ledger rebased on them."""
    ContactLedger.run_pass()
    if between:
        between()
    yc.renew_contacts()
    ContactLedger.rebase()
