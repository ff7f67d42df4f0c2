"""The Ticino-like target at 99 kPa, written as CSV (axial strain %, deviatoric stress kPa).

The seed paper gives no numbers for its Fig 2 curves. What its text gives: σ3 = 99 kPa, Ticino sand's
friction angle 41.8°, so a peak q = 2 sin φ / (1 − sin φ) σ3 = 4.00 σ3 = 396 kPa, and the peak at about
5 % axial strain. The curve built from those two facts (README.md says why each piece):

* up to the peak, q = q_p (2x − x²) with x = ε_a / 5 %: it rises from 0 with slope 2 q_p / 5 %
  and reaches q_p at 5 % with zero slope;
* after it, q eases towards 0.8 q_p with a decay length of 5 % of strain (post-peak softening);
* every 0.5 % of strain from 0 to 10 % (twice the peak strain: the peak and the start of the softening).

    python3 docs/validation/calibration-ticino-like/target.py > studies/targets/ticino-like-99kpa.csv
"""

import math

SIGMA3_KPA = 99.0
PHI_DEG = 41.8
PEAK_STRAIN = 0.05
RESIDUAL = 0.8  # the post-peak level, as a share of the peak
DECAY = 0.05


def q_kpa(strain: float) -> float:
    s = math.sin(math.radians(PHI_DEG))
    peak = 2 * s / (1 - s) * SIGMA3_KPA
    if strain <= PEAK_STRAIN:
        x = strain / PEAK_STRAIN
        return peak * (2 * x - x * x)
    return peak * (RESIDUAL + (1 - RESIDUAL) * math.exp(-(strain - PEAK_STRAIN) / DECAY))


if __name__ == "__main__":
    print("# Ticino-like drained triaxial test at 99 kPa, from the seed paper's text (target.py)")
    print("axial_strain_percent,deviatoric_stress_kpa")
    for i in range(21):
        e = 0.005 * i
        print(f"{100 * e:.1f},{q_kpa(e):.2f}")
