"""The impact case's job, constants and shared state: what every phase module reads.

Imported by simulations/scripts/impact.py once it has read the job (yade_job.Job), so its
values exist when the phase modules (impact_deposition, impact_layer, impact_ledger,
impact_run, impact_analysis) import them.
"""

import math

import yade_common as yc
import yade_job as yj
from yade import *  # noqa: F401,F403  (O, the engines and materials)
from yade import pack, utils  # noqa: F401

job = yj.Job.current
P = job.params

G = 9.81
# Deposition constants (not parameters: changing one moves figures, a physics_version bump).
POROSITY_GUESS = 0.37        # frictionless deposit: sets the number of particles
EXTRA_PARTICLES = 0.04       # deposited in excess, trimmed off at the target depth
CLOUD_POROSITY = (0.66, 0.7, 0.75, 0.8, 0.85)  # loose cloud the layer falls from
ACCEL_GRAVITY_FACTOR = 10.0  # "accelerated": gravity x10 while falling, then x1
PLAIN_CLOUD_POROSITY = (0.8, 0.85, 0.9)  # "plain": the loose cloud a new user makes
PACK_CELL_PARTICLES = 4000   # "packed": about this many grains in the periodic cell tiled
#   over the layer
PACK_CLOUD_POROSITY = 0.75   # ... randomPeriPack fills its initial cell to about this porosity
PACK_EXTRA_DEPTH = 1.2       # ... tiled this x the depth high, trimmed at the depth once settled
PACK_FRICTION_DEG = math.degrees(0.1)
#   ... and settled at randomPeriPack's friction (0.1 rad): it keeps the packing's porosity
#   (the paper's bulk density), where frictionless settling densifies it and hovers at a
#   high unbalanced force (IMPACT.md)
FORMED_UNBALANCED = 0.1      # bed formed (end of the fall): unbalanced force ratio below
FORMED_SPEED_FRAC = 0.02     # ... and rms speed below this x sqrt(G g d_mean)
REST_UNBALANCED = 0.05       # layer at rest: unbalanced force ratio below this (a
#   frictionless packing under gravity hovers above 0.01 long after its kinetic energy is
#   gone and F_bot equals its weight: IMPACT.md)
REST_BOTTOM_TOL = 0.01       # ... and |F_bot - weight| / weight below this
REST_SPEED_FRAC = 0.01       # ... and rms speed below this x sqrt(g d_mean)
DEPOSITION_MAX_TIME_S = 60.0  # simulated; beyond it the layer is kept with a warning
SAFETY_DT = 0.8              # GlobalStiffnessTimeStepper safety coefficient
CONTACT_GAP_FRAC = 0.01      # projectile released this x mean radius above the grains
REST_WINDOW_S = 0.02         # projectile at rest: |v| small during this long ...
REST_SPEED_FRAC_V0 = 0.01    # ... |v_z| < this x impact velocity (at least 0.02 m/s)
WALL_EXTRA_HEIGHT_M = 40.0   # lateral walls this far above the cloud (20 m/s ejecta: 20 m)
CONTACT_PASS_S = 1.5e-3
#   the contact ledger (see ContactLedger) walks every interaction once per this much
#   simulated time; it only misses contacts that start and end between two passes (its
#   cost and a finer interval's Ē: bench/README.md, "Where a case's time goes")
IMPACT_VERLET_FRAC = 0.1
#   during the impact the collider enlarges every grain's bounds by this x the smallest
#   grain radius, the same for all (InsertionSortCollider.verletDist, targetInterv 0).
#   YADE's default (0.5, each grain's bounds fitted to its speed over 100 steps, down to a
#   tenth of that for a grain at rest) sorts again whenever a grain at rest starts moving,
#   which the impact's wave does all the time, and its larger bounds of moving grains make
#   more pairs for the contact loop to test (bench/README.md, "The collider during an
#   impact"). It only decides when the collider sorts: the contacts are the same
#   (impact_collider "fixed"; "yade" keeps YADE's default).

FINE_DT_FACTOR = float(P["fine_time_step_factor"])
FINE_DT_S = float(P["fine_phase_s"])
#   during the first FINE_DT_S after release the time step is FINE_DT_FACTOR x the stable
#   one: YADE counts sliding as slip x final shear force, which misses ½|F_trial - F|²/ks
#   per step, a first-order error in dt that is large while grains slide at metres per
#   second (IMPACT.md, "Energy")
if P["rolling_law"] not in ("paper", "yade"):
    yj.bad_input("rolling_law must be 'paper' or 'yade', got %r" % (P["rolling_law"],))
if P["deposition_method"] not in ("accelerated", "plain", "packed"):
    yj.bad_input("deposition_method must be 'accelerated', 'plain' or 'packed', got %r" % (P["deposition_method"],))
# the time step's caps, x PWaveTimeStep: below them the stepper decides (bench/README.md,
# "The deposition's time step", "The impact's time step")
DEPOSITION_MAX_DT_PWAVE = float(P["deposition_max_dt_pwave"])
IMPACT_MAX_DT_PWAVE = float(P["impact_max_dt_pwave"])
# the contact ledger's pass interval after the fine phase (during it: CONTACT_PASS_S)
CONTACT_PASS_AFTER_FINE_S = float(P["contact_ledger_pass_after_fine_s"])
# the contacts made again every this many steps during the impact (0: never), the contact
# ledger passing before and taking the new contact objects after (yade_common.run_renewing)
IMPACT_RENEWAL_STEPS = int(P["impact_renewal_steps"])
IMPACT_COLLIDER = P["impact_collider"]

LX, LY, H = [float(v) for v in P["layer_size_m"]]
R_MEAN = float(P["mean_radius_m"])
SPREAD = float(P["radius_spread"])
RHO = float(P["particle_density_kg_m3"])
V0 = float(P["impact_velocity_m_s"])
R_P = float(P["projectile_radius_m"])
RHO_P = float(P["projectile_density_kg_m3"])
PAPER_LAYER = (20.0, 20.0, 3.89)

BOTTOM, WALLS = 0, [0, 1, 2, 3, 4]


class S:
    """Mutable state reachable from PyRunner commands."""
    phase = "prepare"
    stage = None
    stage_t0 = 0.0
    sphere_ids = []
    prep_fraction = 0.0
    peaks = {}             # largest values of the stage so far, for its progress (slowdown)
    diverged = None
    error = None
    done = False
    wall_height = None
    dep_log = []
    last_quench = 0.0
    quenches = 0
    pack_porosity = None
    pack_cell_particles = 0
    pack_wall_s = 0.0


def wall_material():
    """Frictionless, no rolling resistance. A tiny alphaKr (with
    momentRotationLaw off, so no moment ever builds) keeps kr > 0 on wall
    contacts: the law's bendingElastEnergy() sums M^2/kr and would give
    0/0 = NaN there."""
    return CohFrictMat(
        young=float(P["normal_modulus_mpa"]) * 1e6, poisson=float(P["stiffness_ratio"]),
        density=0.0, frictionAngle=0.0, isCohesive=False, momentRotationLaw=False,
        alphaKr=1e-12, alphaKtw=0.0, etaRoll=-1.0, etaTwist=-1.0, label="grainlab_walls")
