"""The deposited layer: deposited and measured (depth, porosity, rest), saved; or read back.
"""

import math
import time

import numpy as np

import yade_common as yc
import yade_job as yj
from yade import *  # noqa: F401,F403  (O, the engines and materials)
from yade import pack, utils  # noqa: F401
from yade.minieigenHP import Vector3
from impact_case import BOTTOM, G, H, LX, LY, PAPER_LAYER, P, R_MEAN, RHO, S, job
from impact_deposition import build_scene, layer_state


def surface_profile():
    """Mean height of the top of the highest grain in each R_m-wide column of
    the central half of the layer: the layer depth actually obtained."""
    pos = np.array([[O.bodies[i].state.pos[0], O.bodies[i].state.pos[1],
                     O.bodies[i].state.pos[2] + O.bodies[i].shape.radius] for i in S.sphere_ids])
    cell = 2.0 * R_MEAN
    nx, ny = max(1, int(LX / cell)), max(1, int(LY / cell))
    ix = np.clip((pos[:, 0] / LX * nx).astype(int), 0, nx - 1)
    iy = np.clip((pos[:, 1] / LY * ny).astype(int), 0, ny - 1)
    top = np.full((nx, ny), -np.inf)
    np.maximum.at(top, (ix, iy), pos[:, 2])
    cx0, cx1 = nx // 4, max(nx // 4 + 1, 3 * nx // 4)
    cy0, cy1 = ny // 4, max(ny // 4 + 1, 3 * ny // 4)
    central = top[cx0:cx1, cy0:cy1]
    central = central[np.isfinite(central)]
    return float(np.mean(central)), float(np.std(central))


def layer_porosity(depth):
    """Porosity and bulk density in the inner region, one diameter away from
    the walls, the bottom and the surface (voxel count)."""
    m = 2.0 * R_MEAN
    lo = Vector3(m, m, m)
    hi = Vector3(LX - m, LY - m, max(2 * m, depth - m))
    try:
        n = float(utils.voxelPorosity(200, lo, hi))
    except Exception:
        n = float("nan")
    return n


def prepare():
    build_scene()
    S.layer_mass = sum(O.bodies[i].state.mass for i in S.sphere_ids)
    S.trimmed = 0
    yc.run_renewing(lambda: S.stage == "deposited" or bool(S.diverged) or bool(S.error),
                    every=int(P["deposition_renewal_steps"]))
    yj.check_error(S)
    if S.diverged:
        yj.die_diverged(S)
    radii = np.array([O.bodies[i].shape.radius for i in S.sphere_ids])
    depth, rough = surface_profile()
    n_inner = layer_porosity(depth)
    vs = float(np.sum(4.0 / 3.0 * math.pi * radii ** 3))
    n_bulk = 1.0 - vs / (LX * LY * depth)
    weight = S.layer_mass * G
    f_bot = -float(O.forces.f(BOTTOM)[2])
    unb, v_rms = layer_state()
    dep_wall = time.time() - job.t_start
    if abs(depth - H) > 0.05 * H:
        yj.warn("layer depth obtained %.3f m differs from layer_size_m[2] = %.3f m by more than 5 %%"
             % (depth, H))
    paper = tuple(PAPER_LAYER)
    smaller = LX * LY * H < 0.99 * paper[0] * paper[1] * paper[2]
    info = {
        "particle_count": len(S.sphere_ids),
        "particles_trimmed": int(S.trimmed),
        "layer_size_m": [LX, LY, H],
        "layer_depth_m": depth,
        "surface_roughness_m": rough,
        "porosity": n_bulk,
        "inner_porosity": n_inner,
        "bulk_density_kg_m3": (1.0 - n_bulk) * RHO,
        "inner_bulk_density_kg_m3": (1.0 - n_inner) * RHO if n_inner == n_inner else float("nan"),
        "paper_bulk_density_kg_m3": 1605.0,
        "mean_radius_m": float(radii.mean()),
        "min_radius_m": float(radii.min()),
        "max_radius_m": float(radii.max()),
        "layer_weight_n": weight,
        "static_bottom_force_n": f_bot,
        "unbalanced_force": unb,
        "rms_speed_m_s": v_rms,
        "deposition_method": P["deposition_method"],
        "deposition_damping": float(P["deposition_damping"]),
        "deposition_gravity_factor": S.gravity_factor,
        "cloud_porosity": S.cloud_porosity,
        "cloud_height_m": S.cloud_height,
        "pack_cell_porosity": S.pack_porosity,
        "pack_cell_particles": S.pack_cell_particles,
        "pack_wall_time_s": S.pack_wall_s,
        "deposition_stages": S.dep_log,
        "deposition_quenches": S.quenches,
        "deposition_iterations": int(O.iter),
        "deposition_simulated_time_s": float(O.time),
        "deposition_wall_time_s": dep_wall,
        "deposition_particle_steps_per_s": len(S.sphere_ids) * O.iter / dep_wall if dep_wall else 0.0,
        "wall_height_m": S.wall_height,
        "smaller_than_paper": bool(smaller),
        "scale_note": ("layer %.3g x %.3g x %.3g m (%d particles), smaller than the paper's "
                       "20 x 20 x 3.89 m (200,000 particles): same particle size, smaller extent"
                       % (LX, LY, H, len(S.sphere_ids))) if smaller else "paper scale",
    }
    return yj.save_prepared(job, info, "layer")


def load_layer():
    info, S.sphere_ids = yj.load_prepared(job, "layer", "deposited")
    if len(S.sphere_ids) != int(info["particle_count"]):
        raise RuntimeError("layer holds %d spheres, its record says %d"
                           % (len(S.sphere_ids), info["particle_count"]))
    S.layer_mass = sum(O.bodies[i].state.mass for i in S.sphere_ids)
    return info
