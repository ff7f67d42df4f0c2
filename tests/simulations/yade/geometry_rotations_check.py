"""yade -n -j 1 -x geometry_rotations_check.py result.json

The same heap of rolling-resistant grains (the scripts' contact law, in its incremental
form) run twice from the same cloud: with the sphere-sphere geometry functor the scripts
use (yade_common.sphere_geometry: updateRotations off) and with YADE's default (on).
Writes whether every position, velocity, force and torque came out the same to the bit,
and, as a control, whether they do in the law's total form, which reads the rotations.
"""
import json
import os
import sys

# this file is tests/simulations/yade/: the scripts are in simulations/scripts/
HERE = os.path.dirname(os.path.abspath(sys._getframe().f_code.co_filename))
sys.path.insert(0, os.path.join(HERE, "..", "..", "..", "simulations", "scripts"))
sys.path.insert(0, HERE)
import yade_common as yc  # noqa: E402
from heap import heap  # noqa: E402

out = sys.argv[1]
STEPS = 6000


def run(geometry, incremental=True):
    heap(300, 1.0, geometry, incremental)
    O.run(STEPS, True)
    moments = sum(1 for i in O.interactions if i.isReal and i.phys.moment_bending.norm() > 0)
    state = [tuple(float(x) for v in (b.state.pos, b.state.vel, b.state.angVel, O.forces.f(b.id), O.forces.t(b.id))
                   for x in v) for b in O.bodies]
    return state, O.interactions.countReal(), moments


def bits(state):
    return [x.hex() for row in state for x in row]


scripts = yc.sphere_geometry()
fast, contacts, moments = run(scripts)
slow, _, _ = run(Ig2_Sphere_Sphere_ScGeom6D())
control = bits(run(yc.sphere_geometry(), incremental=False)[0]) == bits(run(Ig2_Sphere_Sphere_ScGeom6D(),
                                                                            incremental=False)[0])
with open(out, "w") as f:
    json.dump({"scripts_update_rotations": bool(scripts.updateRotations),
               "yade_default_update_rotations": bool(Ig2_Sphere_Sphere_ScGeom6D().updateRotations),
               "steps": STEPS, "contacts": contacts, "with_moment": moments,
               "same_bits": bits(fast) == bits(slow), "total_form_same_bits": control,
               "bodies_differing": sum(1 for a, b in zip(fast, slow) if a != b)}, f)
