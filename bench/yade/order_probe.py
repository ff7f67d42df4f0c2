"""Body order probe, run inside YADE (bench/README.md, "Body order"):

    yade -n -j 1 -x bench/yade/order_probe.py ORDER LX LY H STEPS OUT.jsonl [PACKING [CONTACTS]]

The same dense packing (YADE's randomPeriPack, about 4000 grains, tiled over LX x LY x H
m), its grains made in ORDER: `random` (shuffled, as makeCloud makes a cloud), `tile`
(cellFill's order), `x` (sorted by x, as the scripts make them), `morton` (a Z-order
curve over cells of one diameter) or `strip` (strips 4 m wide across y, one after the
other, each in order of x: a strip's cross-section is the 4 m test layer's). CONTACTS
`sorted`: after the first steps the contacts are made again by hand in order of their
first body (utils.createInteraction), so that the contact loop walks them in the bodies'
order instead of the collider's sweep along x; `collider` (default): as the collider made
them. Radii 0.1 % larger, so that the packing starts in
contact (PACKING: a file to keep the packing in, or to read it from: every run of one
benchmark then times the same grains); gravity, friction and rolling stiffness on,
damping 0.7. After 5 steps, times
STEPS steps with O.timingEnabled and appends one JSON line to OUT: ms per step and per
engine, contacts and the collider's pairs.
"""
import json
import os
import random
import sys
import time

# under `yade -x` __file__ is the launcher's; the code object knows this file's path
HERE = os.path.dirname(os.path.abspath(sys._getframe().f_code.co_filename))
sys.path.insert(0, os.path.join(HERE, "..", "..", "simulations", "scripts"))
import yade_common as yc  # noqa: E402  (the impact layer's tiling, as `packed` makes it)
from yade import pack  # noqa: E402

order, out = sys.argv[1], sys.argv[6]
LX, LY, H = (float(a) for a in sys.argv[2:5])
steps = int(sys.argv[5])
R, SPREAD = 0.1, 0.25
cache = sys.argv[7] if len(sys.argv) > 7 else None
contacts = sys.argv[8] if len(sys.argv) > 8 else "collider"
STRIP_M = 4.0
# randomPeriPack on two threads makes another packing than on one: the first run keeps
# its packing in the file, and every run reads it back from there (as text: the same
# rounding for all)
if not cache or not os.path.exists(cache):
    packing, _ = yc.tiled_packing(4000, R, SPREAD, 1, (LX, LY, H), 0.75)
    if cache:
        packing.save(cache)
if cache:
    packing = pack.SpherePack()
    packing.load(cache)
grains = list(packing)


def morton(c):
    ix, iy, iz = (int(c[i] / (2 * R)) for i in range(3))
    k = 0
    for b in range(21):
        k |= ((ix >> b) & 1) << (3 * b) | ((iy >> b) & 1) << (3 * b + 1) | ((iz >> b) & 1) << (3 * b + 2)
    return k


if order == "random":
    random.Random(1).shuffle(grains)
elif order == "x":
    grains = list(yc.in_sweep_order(packing))   # as the scripts make their grains
elif order == "morton":
    grains.sort(key=lambda g: morton(g[0]))
elif order == "strip":
    grains.sort(key=lambda g: (int(g[0][1] / STRIP_M), g[0][0]))
elif order != "tile":
    raise SystemExit("ORDER must be random, tile, x, morton or strip, got %r" % order)
if contacts not in ("collider", "sorted"):
    raise SystemExit("CONTACTS must be collider or sorted, got %r" % contacts)

O.reset()
law = {"normal_modulus_mpa": 100.0, "stiffness_ratio": 0.3, "particle_density_kg_m3": 2600.0}
wm = yc.wall_material(law)
gm = yc.grain_material(law, 45.0, alpha_kr=0.02)
O.materials.append(wm)
O.materials.append(gm)
O.bodies.append(utils.box((LX / 2, LY / 2, -2 * R), (LX / 2 + 4 * R, LY / 2 + 4 * R, 2 * R), fixed=True, material=wm))
for c, r in grains:
    O.bodies.append(utils.sphere(c, r * 1.001, material=gm))
O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Box_Aabb()]),
    InteractionLoop([Ig2_Sphere_Sphere_ScGeom6D(), Ig2_Box_Sphere_ScGeom6D()],
                    [Ip2_CohFrictMat_CohFrictMat_CohFrictPhys()],
                    [Law2_ScGeom6D_CohFrictPhys_CohesionMoment(always_use_moment_law=True, useIncrementalForm=True)]),
    NewtonIntegrator(damping=0.7, gravity=(0, 0, -9.81)),
]
O.dt = 0.5 * utils.PWaveTimeStep()
O.run(5, True)
if contacts == "sorted":
    pairs = sorted((min(i.id1, i.id2), max(i.id1, i.id2)) for i in O.interactions if i.isReal)
    O.interactions.clear()   # the collider makes the other (potential) pairs again at the next step
    for a, b in pairs:
        utils.createInteraction(a, b)
    O.run(1, True)
O.timingEnabled = True
base = [e.execTime for e in O.engines]
t0 = time.time()
O.run(steps, True)
wall = time.time() - t0
res = {"order": order, "contact_order": contacts, "threads": O.numThreads, "grains": len(grains),
       "contacts": O.interactions.countReal(),
       "pairs": len(O.interactions), "steps": steps, "ms_per_step": 1e3 * wall / steps,
       "ms_per_step_by_engine": {type(e).__name__: (e.execTime - b) * 1e-6 / steps
                                 for e, b in zip(O.engines, base)}}
print(json.dumps(res))
with open(out, "a") as f:
    f.write(json.dumps(res) + "\n")
