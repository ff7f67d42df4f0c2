"""The impact child's script with one thing changed at the release, run inside YADE
(bench/bench_magnitudes.py; bench/README.md, "Table 2's magnitudes"):

    yade -n -j 1 -x bench/yade/impact_variant.py VARIANT JOB.json

It runs simulations/scripts/impact.py itself on JOB.json, with one change made right after the
script's own `apply_grain_law` at the release (the projectile placed, no contact of it yet):

- `none`: nothing (the product's case as it is);
- `projectile_no_rolling`: the projectile's contacts without rolling resistance (its material's
  momentRotationLaw off, which Ip2 ANDs over the pair, and a tiny alphaKr as the walls have, so
  that the law's bending energy stays finite);
- `projectile_kn=F`: the projectile's modulus chosen so that eq 4's k_n (and eq 5's k_s, eq 7's
  k_r with it) of a projectile-grain contact is F times the default's for a grain of mean radius
  (F < (R_b + R_m)/R_b: F -> that limit is a rigid projectile);
- `wall_friction`: the bottom and the lateral walls at the grains' friction angle (no rolling);
- `release_gap=G`: the projectile released G m above the first grain it would touch instead of
  the script's 1 % of R_m (Z is still counted from the touching height).

Whatever the variant, it writes the layer's state at the release into JOB's folder,
layer_state.json: coordination number and fabric of the grain-grain contacts, in the whole layer
and inside (centres 2 diameters from the walls, the bottom and the surface), and the
projectile-grain stiffnesses the variant gives at the mean radius.
"""
import json
import math
import os
import sys

# under `yade -x` __file__ is the launcher's; the code object knows this file's path
HERE = os.path.dirname(os.path.abspath(sys._getframe().f_code.co_filename))
SCRIPTS = os.path.normpath(os.path.join(HERE, "..", "..", "simulations", "scripts"))
sys.path.insert(0, SCRIPTS)
VARIANT = sys.argv.pop(1)   # the script reads the job file from what is left
JOB_PATH = [a for a in sys.argv[1:] if a.endswith(".json")][0]

import numpy as np  # noqa: E402
import yade_common as yc  # noqa: E402
from yade import O, utils  # noqa: E402
from yade.minieigenHP import Vector3  # noqa: E402

NAME, _, VALUE = VARIANT.partition("=")
if NAME not in ("none", "projectile_no_rolling", "projectile_kn", "wall_friction", "release_gap"):
    raise SystemExit("unknown variant %r" % VARIANT)
with open(JOB_PATH) as f:
    P = json.load(f)["params"]
K = float(P["normal_modulus_mpa"]) * 1e6
R_M = float(P["mean_radius_m"])
R_B = float(P["projectile_radius_m"])
WALLS = [0, 1, 2, 3, 4]


def pair_kn(e_b):
    """Eq 4 (Ip2's k_n) of the projectile (modulus e_b) against a grain of mean radius."""
    a, b = e_b * R_B, K * R_M
    return 2.0 * a * b / (a + b)


def layer_state(grains):
    """Coordination and fabric (mean n_i n_j) of the grain-grain contacts; inside, also in the lower and
    upper halves of the depth (by the grain's centre, or a contact's first grain), with their bulk density."""
    ids = set(grains)
    lx, ly, h = (float(v) for v in P["layer_size_m"])
    d = 2.0 * R_M
    pos = {i: O.bodies[i].state.pos for i in grains}
    inner = {i for i, p in pos.items()
             if 2 * d < p[0] < lx - 2 * d and 2 * d < p[1] < ly - 2 * d and 2 * d < p[2] < h - 2 * d}
    count = dict.fromkeys(grains, 0)
    normals, inner_normals, inner_pairs = [], [], []
    for inter in O.interactions:
        if not inter.isReal or inter.id1 not in ids or inter.id2 not in ids:
            continue
        count[inter.id1] += 1
        count[inter.id2] += 1
        n = inter.geom.normal
        normals.append((n[0], n[1], n[2]))
        if inter.id1 in inner and inter.id2 in inner:
            inner_normals.append((n[0], n[1], n[2]))
            inner_pairs.append((inter.id1, inter.id2))

    def fabric(rows):
        if not rows:
            return None
        n = np.array(rows)
        f = n.T @ n / len(n)
        return {"Fzz": float(f[2, 2]), "Fxx": float(f[0, 0]), "Fyy": float(f[1, 1]),
                "deviator_z": float(f[2, 2] - 0.5 * (f[0, 0] + f[1, 1]))}

    inner_counts = [count[i] for i in inner]
    mid = 0.5 * h
    halves = {}
    for name, (z0, z1) in (("lower", (2 * d, mid)), ("upper", (mid, h - 2 * d))):
        half = [i for i in inner if z0 <= pos[i][2] < z1]
        rows = [r for r, ids_ in zip(inner_normals, inner_pairs) if z0 <= pos[ids_[0]][2] < z1]
        try:
            porosity = float(utils.voxelPorosity(200, Vector3(2 * d, 2 * d, z0), Vector3(lx - 2 * d, ly - 2 * d, z1)))
        except Exception:
            porosity = float("nan")
        halves[name] = {"z_m": [z0, z1], "inner_grains": len(half),
                        "inner_coordination": float(np.mean([count[i] for i in half])) if half else None,
                        "inner_rattlers_share": float(np.mean([count[i] < 2 for i in half])) if half else None,
                        "inner_bulk_density_kg_m3": (1.0 - porosity) * float(P["particle_density_kg_m3"]),
                        "inner_fabric_deviator_z": (fabric(rows) or {}).get("deviator_z")}
    return {"halves": halves, "grains": len(grains), "inner_grains": len(inner),
            "coordination": 2.0 * len(normals) / max(1, len(grains)),
            "inner_coordination": float(np.mean(inner_counts)) if inner_counts else None,
            "inner_rattlers_share": float(np.mean([c < 2 for c in inner_counts])) if inner_counts else None,
            "fabric": fabric(normals), "inner_fabric": fabric(inner_normals)}


def own_material(body, params, friction_deg):
    """A material of the projectile's own (at beta_r = 0 it shares the grains' one)."""
    old = body.material
    mat = yc.grain_material(dict(params, particle_density_kg_m3=old.density), friction_deg, old.alphaKr)
    O.materials.append(mat)
    body.material = mat   # its mass and inertia stay (set when it was made)
    return mat


def change(params, pid, friction_deg):
    """The variant's one change; returns what it set."""
    body = O.bodies[pid]
    if NAME == "projectile_no_rolling":
        mat = own_material(body, params, friction_deg)
        mat.momentRotationLaw = False
        mat.alphaKr = 1e-12
        return {"projectile_alphaKr": mat.alphaKr, "projectile_momentRotationLaw": False}
    if NAME == "projectile_kn":
        f = float(VALUE)
        kn0, b = pair_kn(K), K * R_M
        target = f * kn0
        if not 0.0 < target < 2.0 * b:
            raise SystemExit("projectile_kn=%g: k_n must stay below 2 K R_m (a rigid projectile)" % f)
        mat = own_material(body, params, friction_deg)
        mat.young = target * b / (2.0 * b - target) / R_B
        return {"projectile_young_pa": mat.young}
    if NAME == "wall_friction":
        phi = math.radians(friction_deg)
        for w in WALLS:
            O.bodies[w].material.frictionAngle = phi
        tan_phi = math.tan(phi)
        touched = 0
        for w in WALLS:
            for inter in O.interactions.withBody(w):
                if inter.isReal:
                    inter.phys.tangensOfFrictionAngle = tan_phi
                    touched += 1
        return {"wall_friction_deg": friction_deg, "wall_contacts_changed": touched}
    if NAME == "release_gap":
        from impact_case import CONTACT_GAP_FRAC  # the script's gap, x R_m (read once the job is)
        gap = float(VALUE)
        old = body.state.pos[2]
        body.state.pos = Vector3(body.state.pos[0], body.state.pos[1], old - CONTACT_GAP_FRAC * R_M + gap)
        return {"release_gap_m": gap, "release_z_m": body.state.pos[2]}
    return {}


original = yc.apply_grain_law


def apply_grain_law(params, ids, friction_deg):
    """The script's call at the release (grains, then the projectile), then the variant's change."""
    n = original(params, ids, friction_deg)
    grains, pid = list(ids[:-1]), ids[-1]
    state = layer_state(grains)
    state["variant"] = VARIANT
    state["changed"] = change(params, pid, friction_deg)
    young = O.bodies[pid].material.young
    kn = pair_kn(young)
    state["projectile_grain_kn_n_m"] = kn
    state["projectile_grain_ks_n_m"] = kn * float(P["stiffness_ratio"])
    state["grain_grain_kn_n_m"] = K * R_M
    state["projectile_contact_moment_law"] = bool(O.bodies[pid].material.momentRotationLaw)
    with open(os.path.join(os.path.dirname(os.path.abspath(JOB_PATH)), "layer_state.json"), "w") as f:
        json.dump(state, f, indent=2)
    return n


yc.apply_grain_law = apply_grain_law
SCRIPT = os.path.join(SCRIPTS, "impact.py")
with open(SCRIPT) as f:
    code = compile(f.read(), SCRIPT, "exec")
exec(code, globals())
