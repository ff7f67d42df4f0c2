"""Small-strain and peak outputs of a drained triaxial case, computed from its recorded curves.

Pure functions of the arrays the YADE script records (simulations/scripts/triaxial.py): the
service calls them as it stores a case (CaseKind.with_derived). The strains they are taken at and
why: simulations/TRIAXIAL.md, "Small-strain outputs".
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .base import Variable

# the secant modulus and Poisson's ratio are taken at this axial strain (two records at the default spacing)
SECANT_STRAIN = 1e-3
# the initial tangent modulus: the slope at the first record of a least-squares parabola through the
# records up to this axial strain, and the fewest records it is fitted to
TANGENT_STRAIN = 5e-3
MIN_TANGENT_RECORDS = 4
# the dilatancy angle: the slope of a least-squares line through the records within this axial strain
# of the peak's, either side, and the fewest records it is fitted to
DILATANCY_HALF_WINDOW = 5e-3
MIN_DILATANCY_RECORDS = 3



def _pct(strain: float) -> str:
    return f"{strain * 100:.3g} %"


# the triaxial kind's summary attributes computed here (public names)
SUMMARY = {
    "youngs_modulus": Variable("Pa", f"secant Young's modulus Δq/Δε_a from the first record to "
                                     f"{_pct(SECANT_STRAIN)} axial strain"),
    "initial_tangent_modulus": Variable("Pa", f"initial tangent modulus dq/dε_a at the first record, of a "
                                              f"least-squares parabola through the records up to "
                                              f"{_pct(TANGENT_STRAIN)} axial strain"),
    "poissons_ratio": Variable("1", f"Poisson's ratio −Δε_lat/Δε_a from the first record to {_pct(SECANT_STRAIN)} "
                                    "axial strain, ε_lat the mean of the two lateral strains"),
    "peak_friction_angle_deg": Variable("degree", "peak friction angle asin(q/(q + 2σ3)) at the peak of q"),
    "dilatancy_angle_deg": Variable("degree", f"dilatancy angle asin(−ε̇_v/(2ε̇_a − ε̇_v)) at the peak of q, the "
                                              f"slope of ε_v on ε_a within ±{_pct(DILATANCY_HALF_WINDOW)} axial "
                                              "strain of it"),
}
NAMES = tuple(SUMMARY)


def _at(strain: float, ea: np.ndarray, y: np.ndarray) -> float | None:
    """y at ``strain``, linear between the two records around it; None when the records do not span it."""
    above = np.flatnonzero(ea >= strain)
    if not above.size or above[0] == 0 or ea[above[0]] <= ea[above[0] - 1]:
        return None
    i = int(above[0])
    return float(y[i - 1] + (y[i] - y[i - 1]) * (strain - ea[i - 1]) / (ea[i] - ea[i - 1]))


def _slope(x: np.ndarray, y: np.ndarray) -> float | None:
    """Least-squares slope of y on x; None when x does not vary."""
    dx = x - x.mean()
    spread = float(np.dot(dx, dx))
    return float(np.dot(dx, y - y.mean()) / spread) if spread > 0 else None


def _initial_slope(x: np.ndarray, y: np.ndarray) -> float | None:
    """dy/dx at x[0] of the least-squares parabola through (x, y); None when it is not determined."""
    u = (x - x[0]) / TANGENT_STRAIN  # scaled to about 1 for a well-conditioned fit
    design = np.column_stack([np.ones_like(u), u, u * u])
    coef, _, rank, _ = np.linalg.lstsq(design, y, rcond=None)
    return float(coef[1] / TANGENT_STRAIN) if rank == 3 else None


def small_strain_outputs(arrays: dict[str, Any], confining_pressure_pa: float
                         ) -> tuple[dict[str, float | None], list[str]]:
    """The five outputs of NAMES from a case's records, and a warning for each one left out (None).

    Strains are the script's: compression positive, ``volumetric_strain`` 1 − V/V0 contraction positive,
    ``lateral_strain_x``/``_z`` 1 − w/w0 (negative as the specimen bulges). The secant modulus and
    Poisson's ratio count from the first record, 10 steps into the shear, the nearest to its start.
    """
    ea = np.asarray(arrays["axial_strain"], dtype=float)
    q = np.asarray(arrays["deviatoric_stress"], dtype=float)
    ev = np.asarray(arrays["volumetric_strain"], dtype=float)
    lateral = None
    if "lateral_strain_x" in arrays and "lateral_strain_z" in arrays:
        lateral = 0.5 * (np.asarray(arrays["lateral_strain_x"], dtype=float)
                         + np.asarray(arrays["lateral_strain_z"], dtype=float))
    out: dict[str, float | None] = dict.fromkeys(NAMES)
    warnings: list[str] = []
    if not ea.size:
        return out, [f"{', '.join(NAMES)} left out: the case recorded no point"]

    # secant modulus and Poisson's ratio at SECANT_STRAIN, from the first record
    q_s = _at(SECANT_STRAIN, ea, q)
    if q_s is None or ea[0] >= SECANT_STRAIN:
        warnings.append(f"youngs_modulus and poissons_ratio left out: the records do not span the axial strain "
                        f"of {_pct(SECANT_STRAIN)} they are taken at (from {ea[0]:.3g} to {ea[-1]:.3g})")
    else:
        run = SECANT_STRAIN - ea[0]
        out["youngs_modulus"] = (q_s - q[0]) / run
        if lateral is None:
            warnings.append("poissons_ratio left out: the case recorded no lateral strains")
        else:
            out["poissons_ratio"] = -(_at(SECANT_STRAIN, ea, lateral) - lateral[0]) / run

    # initial tangent modulus: a parabola through the records up to TANGENT_STRAIN, its slope at the first
    first = ea <= TANGENT_STRAIN
    if first.sum() < MIN_TANGENT_RECORDS:
        warnings.append(f"initial_tangent_modulus left out: {int(first.sum())} record(s) up to an axial strain "
                        f"of {_pct(TANGENT_STRAIN)}, the fit needs {MIN_TANGENT_RECORDS} (a smaller "
                        "axial_strain_max records more finely)")
    else:
        out["initial_tangent_modulus"] = _initial_slope(ea[first], q[first])

    # peak friction angle and dilatancy angle at the peak of q
    ip = int(np.argmax(q))
    q_p = float(q[ip])
    if not q_p > 0:
        warnings.append("peak_friction_angle_deg and dilatancy_angle_deg left out: no positive deviatoric "
                        "stress was recorded")
    else:
        out["peak_friction_angle_deg"] = math.degrees(math.asin(q_p / (q_p + 2.0 * confining_pressure_pa)))
        near = np.abs(ea - ea[ip]) <= DILATANCY_HALF_WINDOW
        rate = _slope(ea[near], ev[near]) if near.sum() >= MIN_DILATANCY_RECORDS else None
        if rate is None:
            warnings.append(f"dilatancy_angle_deg left out: {int(near.sum())} record(s) within "
                            f"{_pct(DILATANCY_HALF_WINDOW)} axial strain of the peak, a fitted line needs "
                            f"{MIN_DILATANCY_RECORDS}")
        elif rate > 1.0:  # contraction faster than axial strain: the lateral strains shrink, sin ψ < −1
            warnings.append(f"dilatancy_angle_deg left out: the volumetric strain rises {rate:.3g} times as "
                            "fast as the axial strain around the peak, which no dilatancy angle gives")
        else:
            out["dilatancy_angle_deg"] = math.degrees(math.asin(-rate / (2.0 - rate)))

    for name, value in out.items():
        if value is not None and not math.isfinite(value):
            out[name] = None
            warnings.append(f"{name} left out: it is not finite (the records it is taken from are not)")
    return {k: None if v is None else float(v) for k, v in out.items()}, warnings
