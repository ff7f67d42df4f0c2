"""yade -n -x load_scene_check.py scene.yade.gz result.json

Builds a small heap of rolling-resistant grains (the scripts' own material and
contact law), saves it while grains still tumble onto it and again once settled,
and compares, for both, one step after a plain O.load with one step after
yade_common.load_scene. Writes the differences as JSON.
"""
import json
import os
import sys

# this file is tests/simulations/yade/: the scripts are in simulations/scripts/
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(sys.argv[0])), "..", "..", "..",
                                "simulations", "scripts"))
import yade_common as yc  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(sys.argv[0])))
from heap import heap  # noqa: E402

scene, out = sys.argv[1], sys.argv[2]
moving = scene.replace(".yade", "-moving.yade")
heap(400, 2.0)


def snapshot():
    return [(O.forces.f(b.id), O.forces.t(b.id), b.state.vel) for b in O.bodies]


def worst(a, b, k):
    scale = max(x[k].norm() for x in a) or 1.0
    return max((x[k] - y[k]).norm() for x, y in zip(a, b)) / scale


def compare(path):
    """One step after a plain O.load against one after load_scene."""
    O.load(path)
    real = O.interactions.countReal()
    moments = sum(1 for i in O.interactions if i.isReal and i.phys.moment_bending.norm() > 0)
    speed = max(b.state.vel.norm() for b in O.bodies)
    t0 = O.time
    O.step()
    a = snapshot()
    counts = yc.load_scene(path)
    t1 = O.time
    O.step()
    b = snapshot()
    return {"real": real, "with_moment": moments, "counts": list(counts), "time_shift": t1 - t0,
            "max_speed": speed, "force": worst(a, b, 0), "torque": worst(a, b, 1),
            "velocity": worst(a, b, 2)}


# the heap while its grains still tumble onto it, then settled
O.run(9000, True)
O.save(moving)
O.run(21000, True)
O.save(scene)
result = compare(scene)
result["moving"] = compare(moving)
with open(out, "w") as f:
    json.dump(result, f)
