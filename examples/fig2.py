"""Reproduce Fig 2 of Zhang et al. (2014) from a running grainlab service.

Drained triaxial tests at 99 kPa without (β_r = 0) and with (β_r = 0.2) rolling
resistance: deviatoric stress and volumetric strain against axial strain.

    python examples/fig2.py            # against http://127.0.0.1:8000, 1,000 particles

Settings (environment variables):
    GRAINLAB_URL, GRAINLAB_API_TOKEN   the service (defaults: http://127.0.0.1:8000, dev-token;
                                       GRAINLAB_PORT alone: that port on 127.0.0.1)
    FIG2_PARTICLES                     particles per specimen (paper: 10000; default 1000)
    FIG2_AXIAL_STRAIN_MAX              where shearing stops (paper: 0.2)
    FIG2_OUTPUT                        the PNG written (default fig2.png)
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout without installing
from client.api import Client, default_url  # noqa: E402

URL = default_url()  # GRAINLAB_URL, else GRAINLAB_PORT on 127.0.0.1, else port 8000
TOKEN = os.environ.get("GRAINLAB_API_TOKEN", "dev-token")
PARTICLES = int(os.environ.get("FIG2_PARTICLES", "1000"))
AXIAL_STRAIN_MAX = float(os.environ.get("FIG2_AXIAL_STRAIN_MAX", "0.2"))
OUTPUT = Path(os.environ.get("FIG2_OUTPUT", "fig2.png"))
BETAS = [0.0, 0.2]

SPEC = {
    "name": f"fig2-{PARTICLES}",
    "kind": "triaxial",
    "description": "Fig 2 of Zhang et al. (2014): triaxial at 99 kPa with and without rolling resistance",
    "base": {"n_particles": PARTICLES, "confining_pressure_kpa": 99, "axial_strain_max": AXIAL_STRAIN_MAX},
    "sweep": {"grid": {"beta_r": BETAS}},
}


def main() -> Path:
    with Client(URL, TOKEN) as gl:
        study = gl.submit(SPEC)  # finished identical cases are reused, so running this again is quick
        gl.wait(study["id"])
        ds = gl.dataset(study["id"])

    eps = ds["axial_strain"] * 100
    fig, (ax_q, ax_v) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for beta, style in zip(BETAS, ["-", "--"]):
        case = ds.sel(beta_r=beta)
        ax_q.plot(eps, case["deviatoric_stress"] / 1e3, style, label=f"β_r = {beta:g}")
        ax_v.plot(eps, case["volumetric_strain"] * 100, style, label=f"β_r = {beta:g}")
    ax_q.set(xlabel="axial strain ε_a (%)", ylabel="deviatoric stress q (kPa)", title="(a) deviatoric stress")
    ax_v.set(xlabel="axial strain ε_a (%)", ylabel="volumetric strain ε_v (%, contraction > 0)",
             title="(b) volumetric strain")
    for ax in (ax_q, ax_v):
        ax.grid(alpha=0.3)
        ax.legend()
    fig.suptitle(f"Drained triaxial at 99 kPa, {PARTICLES} particles (study {study['id']})")
    fig.savefig(OUTPUT, dpi=120)
    for beta in BETAS:
        peak = float(ds["peak_deviatoric_stress"].sel(beta_r=beta))
        print(f"beta_r={beta:g}: peak deviatoric stress {peak / 1e3:.1f} kPa")
    print(f"wrote {OUTPUT}")
    return OUTPUT


if __name__ == "__main__":
    main()
