"""A checkpoint's cost, run inside YADE (bench/README.md, "Checkpoints"):

    yade -n -j 1 -x bench/yade/checkpoint_cost.py N STEPS REPEAT DIR

About N grains of radius 0.1 m in a hexagonal packing in a box, each touching up to 12
neighbours (more contacts per grain than a triaxial specimen has: an upper bound), with the
triaxial kind's contact law; REPEAT checkpoints written into DIR after the first step,
exactly as the triaxial shear writes them (yade_checkpoint.Checkpoints.save: the scene, the
state, the sha256 manifest), then STEPS steps timed. Prints one JSON line: ms per step,
seconds per checkpoint, contacts, the scene file's size.
"""
import json
import os
import sys
import time

# under `yade -x` __file__ is the launcher's; the code object knows this file's path
HERE = os.path.dirname(os.path.abspath(sys._getframe().f_code.co_filename))
sys.path.insert(0, os.path.join(HERE, "..", "..", "simulations", "scripts"))
import numpy as np  # noqa: E402

import yade_checkpoint as yk  # noqa: E402
from yade import pack  # noqa: E402

n, steps, repeat, ck_dir = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
side = (n * 4.0 * 2 ** 0.5 * 0.1 ** 3) ** (1.0 / 3.0)   # a hexagonal packing of n grains of 0.1 m
O.materials.append(CohFrictMat(young=1e8, poisson=0.3, frictionAngle=0.5, density=2600,
                               momentRotationLaw=True, alphaKr=0.2))
O.bodies.append(utils.aabbWalls([Vector3(0, 0, 0), Vector3(side, side, side)], thickness=0))
# overlapping by 1 % of the diameter: every grain touches its 12 neighbours from the first step
O.bodies.append(pack.regularHexa(pack.inAlignedBox((0, 0, 0), (side, side, side)), radius=0.1, gap=-2e-3))
O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Box_Aabb()]),
    InteractionLoop([Ig2_Sphere_Sphere_ScGeom6D(), Ig2_Box_Sphere_ScGeom6D()],
                    [Ip2_CohFrictMat_CohFrictMat_CohFrictPhys()],
                    [Law2_ScGeom6D_CohFrictPhys_CohesionMoment(always_use_moment_law=True,
                                                               useIncrementalForm=True)]),
    GlobalStiffnessTimeStepper(active=True, timeStepUpdateInterval=100, timestepSafetyCoefficient=0.8),
    NewtonIntegrator(damping=0.7),
]
O.dt = 0.5 * utils.PWaveTimeStep()
O.step()   # the collider makes the contacts
contacts = O.interactions.countReal()


class Job:   # what Checkpoints reads of a job
    checkpoint_dir, checkpoint_interval_s, checkpoint_max_share, checkpoint_keep = ck_dir, 1.0, 1.0, False
    specimen_key, params, physics_version, threads = "bench", {"n_particles": n}, 0, O.numThreads
    out = None   # no output folder: no stop request to look for


ck = yk.Checkpoints(Job, "bench")
records = {k: np.zeros(400) for k in ("axial_strain", "deviatoric_stress", "volumetric_strain", "time")}
for _ in range(repeat):
    ck.save({"bench": True}, records)
    O.run(1, True)   # a new iteration: a new folder
folder = os.path.join(ck_dir, sorted(os.listdir(ck_dir))[-1])
t0 = time.time()
O.run(steps, True)
ms_per_step = (time.time() - t0) / steps * 1e3
print("CHECKPOINT_COST " + json.dumps({
    "particles": len(O.bodies) - 6, "contacts": contacts, "ms_per_step": ms_per_step,
    "save_s": ck.save_wall_s, "scene_bytes": os.path.getsize(os.path.join(folder, yk.SCENE))}))
ck.remove_all()
