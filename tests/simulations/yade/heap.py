"""A small heap of rolling-resistant grains falling into a box, for the checks run inside YADE
(load_scene_check.py, geometry_rotations_check.py): the scripts' contact law and engines."""
from yade import *  # noqa: F401,F403  (O, the engines and materials)
from yade import pack, utils


def heap(grains, height, geometry=None, incremental=True):
    """The scene reset to `grains` grains of radius 0.05 m (±25 %) in a 1 × 1 × `height` m box
    under gravity, not yet run. `geometry`: the sphere-sphere functor (YADE's default when
    None); `incremental`: the contact law's form (the scripts': True)."""
    O.reset()
    mat = CohFrictMat(young=1e8, poisson=0.3, frictionAngle=0.5, density=2600, alphaKr=0.5, alphaKtw=0,
                      momentRotationLaw=True, etaRoll=-1, etaTwist=-1, isCohesive=False)
    O.materials.append(mat)
    O.bodies.append(utils.aabbWalls([(0, 0, 0), (1, 1, height)], thickness=0.05, material=mat))
    sp = pack.SpherePack()
    sp.makeCloud((0, 0, 0), (1, 1, height), 0.05, 0.25, grains, False, -1, seed=1)
    sp.toSimulation(material=mat)
    O.engines = [
        ForceResetter(),
        InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Box_Aabb()]),
        InteractionLoop([geometry or Ig2_Sphere_Sphere_ScGeom6D(), Ig2_Box_Sphere_ScGeom6D()],
                        [Ip2_CohFrictMat_CohFrictMat_CohFrictPhys()],
                        [Law2_ScGeom6D_CohFrictPhys_CohesionMoment(always_use_moment_law=True,
                                                                   useIncrementalForm=incremental)]),
        NewtonIntegrator(damping=0.2, gravity=(0, 0, -9.81)),
    ]
    O.dt = 0.5 * utils.PWaveTimeStep()
