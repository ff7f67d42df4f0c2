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
from yade import pack  # noqa: E402

scene, out = sys.argv[1], sys.argv[2]
moving = scene.replace(".yade", "-moving.yade")
mat = CohFrictMat(young=1e8, poisson=0.3, frictionAngle=0.5, density=2600, alphaKr=0.5, alphaKtw=0,
                  momentRotationLaw=True, etaRoll=-1, etaTwist=-1, isCohesive=False)
O.materials.append(mat)
O.bodies.append(utils.aabbWalls([(0, 0, 0), (1, 1, 2)], thickness=0.05, material=mat))
sp = pack.SpherePack()
sp.makeCloud((0, 0, 0), (1, 1, 2), 0.05, 0.25, 400, False, -1, seed=1)
sp.toSimulation(material=mat)
O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Box_Aabb()]),
    InteractionLoop([Ig2_Sphere_Sphere_ScGeom6D(), Ig2_Box_Sphere_ScGeom6D()],
                    [Ip2_CohFrictMat_CohFrictMat_CohFrictPhys()],
                    [Law2_ScGeom6D_CohFrictPhys_CohesionMoment(always_use_moment_law=True,
                                                               useIncrementalForm=True)]),
    NewtonIntegrator(damping=0.2, gravity=(0, 0, -9.81)),
]
O.dt = 0.5 * utils.PWaveTimeStep()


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
