"""Validate the triaxial case against the paper's Fig 2 and Fig 3 by running it through the service.

    make validate-triaxial N=10000        (or: python -m validation.triaxial --particles 10000)

Submits the Fig 3 study (σ3 ∈ {99, 200, 300} kPa × β_r ∈ {0, 0.2}, the paper's law), one case
with YADE's own alphaKr = 0.2 at 99 kPa (``rolling_law: yade``) and, optionally, one at half the
strain rate; writes PNG plots and a Markdown table beside the paper's claims into ``--out``.
``--studies ID ...`` reports on studies already run; ``--from-cases DIR/cases.json`` rewrites only the
claims section of DIR/README.md from the report's stored cases.json (nothing is run, the service is not
asked; the plots and the rest stay).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from client.api import Client
from validation.claims import Check, regenerate_command, rewrite_readme, section

PHI_TICINO = math.radians(41.8)
PAPER_RATIO = 2 * math.sin(PHI_TICINO) / (1 - math.sin(PHI_TICINO))  # q_peak/σ3 ≈ 4.0


def studies(n: int, strain: float, rate_check: bool) -> list[dict]:
    base = {"n_particles": n, "axial_strain_max": strain}
    out = [{"name": f"validation-fig3-{n}", "kind": "triaxial", "base": base,
            "sweep": {"grid": {"confining_pressure_kpa": [99, 200, 300], "beta_r": [0.0, 0.2]}}},
           {"name": f"validation-yade-law-{n}", "kind": "triaxial",
            "base": {**base, "rolling_law": "yade", "beta_r": 0.2}}]
    if rate_check:
        out.append({"name": f"validation-half-rate-{n}", "kind": "triaxial",
                    "base": {**base, "beta_r": 0.2, "inertial_number": 5e-4}})
    return out


def case_rows(client: Client, study_ids: list[int]) -> list[dict]:
    rows = []
    for sid in study_ids:
        for case in client.cases(sid):
            if case["state"] != "done":
                continue
            p, s = case["params"], case["summary"]
            ds = client.case_dataset(case["id"])
            rows.append({"case": case["id"], "sigma3_kpa": p["confining_pressure_kpa"], "beta_r": p["beta_r"],
                         "law": p["rolling_law"], "inertial_number": p["inertial_number"],
                         "q_peak_kpa": s["peak_deviatoric_stress"] / 1e3,
                         "strain_at_peak": s["axial_strain_at_peak"],
                         "ratio": s["peak_deviatoric_stress"] / (p["confining_pressure_kpa"] * 1e3),
                         "final_vol_strain": float(ds["volumetric_strain"].values[-1]),
                         "q_end_kpa": float(ds["deviatoric_stress"].values[-1]) / 1e3,
                         "strain_end": float(ds["axial_strain"].values[-1]),
                         "max_contraction": float(ds["volumetric_strain"].max()),
                         "porosity": s.get("initial_porosity"),
                         "coordination": s.get("coordination_after_consolidation"),
                         "max_inertial": float(np.nanmax(ds["inertial_number"].values)),
                         "median_unbalanced": float(np.nanmedian(ds["unbalanced_force"].values)),
                         "warnings": ds.attrs.get("warnings", ""), "ds": ds})
    return rows


def _plot(rows: list[dict], out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def panel(selected, label, name, title):
        fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
        for r in selected:
            ds = r["ds"]
            a.plot(ds["axial_strain"] * 100, ds["deviatoric_stress"] / 1e3, label=label(r))
            b.plot(ds["axial_strain"] * 100, ds["volumetric_strain"] * 100, label=label(r))
        a.set(xlabel="axial strain [%]", ylabel="deviatoric stress q [kPa]", title=f"{title} (a)")
        b.set(xlabel="axial strain [%]", ylabel="volumetric strain, contraction + [%]", title=f"{title} (b)")
        for ax in (a, b):
            ax.grid(alpha=.3)
            ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        return name

    fig3 = [r for r in rows if r["law"] == "paper" and r["inertial_number"] == 1e-3]
    at99 = [r for r in rows if r["sigma3_kpa"] == 99]
    # the title names only what the plot holds: the YADE-law case and the rate check may not have run
    extra = [text for text, present in (("YADE's alphaKr", any(r["law"] == "yade" for r in at99)),
                                        ("half the strain rate", any(r["inertial_number"] != 1e-3 for r in at99)))
             if present]
    laws_title = "99 kPa: the paper's law" + (" against " + " and ".join(extra) if extra else ", β_r = 0 and 0.2")
    return [
        panel([r for r in fig3 if r["sigma3_kpa"] == 99], lambda r: f"β_r = {r['beta_r']}", "fig2.png",
              "Fig 2: 99 kPa, with and without rolling resistance"),
        panel(sorted([r for r in fig3 if r["beta_r"] == 0.2], key=lambda r: r["sigma3_kpa"]),
              lambda r: f"σ3 = {r['sigma3_kpa']:g} kPa", "fig3.png", "Fig 3: β_r = 0.2 at three pressures"),
        panel(at99, lambda r: f"β_r={r['beta_r']} law={r['law']} I={r['inertial_number']:g}", "laws.png",
              laws_title),
    ]


# Tolerances; their reasons and the measured spreads behind them: simulations/TRIAXIAL.md, "Tolerances"
RATIO_TOL = 0.05                                 # q_peak/σ3 about the paper's target
PAPER_DROP, DROP_TOL = 0.40, 0.05                # "about 40 %": one significant digit
PAPER_STRAIN_AT_PEAK, STRAIN_TOL = 0.02, 0.005   # "around 2 %": one significant digit
SOFTENING_MARGIN = 0.01                          # two runs of one specimen part after the peak
WHY = "simulations/TRIAXIAL.md, 'Tolerances'"


def _pc(x: float, spec: str) -> str:
    """x as a percentage, with the space the reports use: 0.126, '+.1f' -> '+12.6 %'."""
    return f"{x * 100:{spec}} %"


def _claims(rows: list[dict]) -> list[Check]:
    def one(**kw):
        return next((r for r in rows if all(r[k] == v for k, v in kw.items())), None)

    std = {"law": "paper", "inertial_number": 1e-3}
    with_rr, without = one(sigma3_kpa=99, beta_r=0.2, **std), one(sigma3_kpa=99, beta_r=0.0, **std)
    if with_rr is None or without is None:
        return [Check("the 99 kPa cases with and without rolling resistance finished", "", "no", False)]
    drop = 1 - without["q_peak_kpa"] / with_rr["q_peak_kpa"]
    fig3 = [(s, one(sigma3_kpa=s, beta_r=0.2, **std)) for s in (99, 200, 300)]
    fig3 = [(s, r) for s, r in fig3 if r]
    ratio_why = (f"±{RATIO_TOL * 100:.0f} %: the paper gives no figure; the peak's spread over the specimens "
                 f"measured ({WHY})")
    checks = [
        Check(f"Fig 2: with β_r = 0.2 at 99 kPa the peak agrees 'good' with the experiment: q_peak/σ3 = "
              f"{PAPER_RATIO:.2f} (inferred from Ticino sand's φ = 41.8°; the paper gives no ratio)",
              ratio_why, f"{with_rr['ratio']:.2f} ({_pc(with_rr['ratio'] / PAPER_RATIO - 1, '+.1f')})",
              abs(with_rr["ratio"] / PAPER_RATIO - 1) <= RATIO_TOL),
        Check("Fig 2: without rolling resistance the peak is 'reduced by about 40 %'",
              f"{_pc(PAPER_DROP - DROP_TOL, '.0f')} to {_pc(PAPER_DROP + DROP_TOL, '.0f')}: a figure of one "
              "significant digit",
              f"{_pc(drop, '.1f')} lower", abs(drop - PAPER_DROP) <= DROP_TOL),
        Check("Fig 2: without rolling resistance the peak 'is reached at a smaller axial strain around 2 %'",
              f"{_pc(PAPER_STRAIN_AT_PEAK - STRAIN_TOL, '.1f')} to {_pc(PAPER_STRAIN_AT_PEAK + STRAIN_TOL, '.1f')} "
              "(one significant digit), and below the peak strain with rolling resistance",
              f"{_pc(without['strain_at_peak'], '.2f')} vs {_pc(with_rr['strain_at_peak'], '.2f')} with it",
              abs(without["strain_at_peak"] - PAPER_STRAIN_AT_PEAK) <= STRAIN_TOL
              and without["strain_at_peak"] < with_rr["strain_at_peak"]),
    ]
    soft = {}
    for name, r in (("without", without), ("with", with_rr)):
        if r.get("q_end_kpa") is not None:
            soft[name] = (1 - r["q_end_kpa"] / r["q_peak_kpa"], r["strain_end"])
    checks.append(Check(
        "Fig 2: 'the post-peak softening is more pronounced without rolling resistance' (no figure): the drop "
        "from the peak to the end of the shear, at the same axial strain",
        f"without larger than with by more than {SOFTENING_MARGIN * 100:.0f} %: two runs of one specimen part by about "
        f"that in q after the peak ({WHY})",
        (f"at {_pc(soft['with'][1], '.0f')} strain: {_pc(soft['without'][0], '.1f')} without, "
         f"{_pc(soft['with'][0], '.1f')} with"
         if len(soft) == 2 else "q at the end of the shear is not in this report's cases.json (a report "
         "written from the service, `--studies`, records it)"),
        soft["without"][0] > soft["with"][0] + SOFTENING_MARGIN if len(soft) == 2 else None))
    checks += [
        Check("Fig 2b: the dense specimen contracts, then dilates (β_r = 0.2, 99 kPa)",
              "the signs only: a contraction at the start, a dilation at the end",
              f"max contraction {_pc(with_rr['max_contraction'], '.2f')}, "
              f"final {_pc(with_rr['final_vol_strain'], '.2f')}",
              with_rr["max_contraction"] > 0 > with_rr["final_vol_strain"]),
        Check(f"Fig 3: the peaks at 99, 200 and 300 kPa are 'in accordance with experimental values': q_peak/σ3 = "
              f"{PAPER_RATIO:.2f} at each (φ = 41.8° inferred as above; the experiment's own pressure dependence "
              "is not given)", ratio_why,
              ", ".join(f"{r['ratio']:.2f} at {s:g} kPa ({_pc(r['ratio'] / PAPER_RATIO - 1, '+.1f')})"
                        for s, r in fig3),
              len(fig3) == 3 and all(abs(r["ratio"] / PAPER_RATIO - 1) <= RATIO_TOL for _, r in fig3)),
        Check("quasi-static shear: inertial number ≤ 1e-3 (grainlab's set-point, not a claim of the paper)",
              "5 %: the measured I uses the mean stress, which rises above σ3 under shear",
              f"max {max(r['max_inertial'] for r in rows):.1e}", max(r["max_inertial"] for r in rows) <= 1.05e-3),
    ]
    half = [r for r in rows if r["inertial_number"] == 5e-4]
    if half:
        change = half[0]["q_peak_kpa"] / with_rr["q_peak_kpa"] - 1
        checks.append(Check("halving the strain rate leaves the peak unchanged (grainlab's check of quasi-statics)",
                            f"5 %: the peak's spread over specimens ({WHY})", _pc(change, '+.1f'), abs(change) < 0.05))
    return checks


def report(rows: list[dict], out: Path, n: int, wall_s: float, how: str = "") -> Path:
    pngs = _plot(rows, out)
    how = how or f"`make validate-triaxial N={n}`"
    lines = [f"# Triaxial validation at {n} particles", "",
             f"Run through the service ({how}) in {wall_s / 60:.1f} min of wall time.",
             ""] + section(_claims(rows), regenerate_command("validation.triaxial", out))
    lines += ["## Cases", "",
              "| case | σ3 [kPa] | β_r | law | I | q_peak [kPa] | ε_a at peak | q_peak/σ3 | final ε_v | "
              "porosity | coordination |", "| " + " --- |" * 11]
    for r in sorted(rows, key=lambda r: (r["law"], r["inertial_number"], r["beta_r"], r["sigma3_kpa"])):
        lines.append(f"| {r['case']} | {r['sigma3_kpa']:g} | {r['beta_r']:g} | {r['law']} | {r['inertial_number']:g} "
                     f"| {r['q_peak_kpa']:.0f} | {r['strain_at_peak']:.2%} | {r['ratio']:.2f} "
                     f"| {r['final_vol_strain']:.2%} | {r['porosity'] or float('nan'):.3f} "
                     f"| {r['coordination'] or float('nan'):.2f} |")
    warnings = sorted({w for r in rows for w in str(r["warnings"]).split("; ") if w})
    lines += ["", "Volumetric strain is 1 − V/V0 from the start of shear (contraction positive).", ""]
    if warnings:
        lines += ["Warnings recorded in the results:", ""] + [f"- {w}" for w in warnings] + [""]
    lines += [f"![{p}]({p})" for p in pngs]
    path = out / "README.md"
    path.write_text("\n".join(lines) + "\n")
    (out / "cases.json").write_text(json.dumps([{k: v for k, v in r.items() if k != "ds"} for r in rows], indent=1,
                                               default=str))
    return path


def from_cases(path: Path) -> Path:
    """Rewrite the claims section of the README beside `path` (a report's cases.json) from it;
    the rest of the README and the plots stay as they are."""
    path = Path(path)
    rows = json.loads(path.read_text())
    if not rows:
        raise RuntimeError(f"{path}: no case")
    return rewrite_readme(path.parent / "README.md",
                          section(_claims(rows), regenerate_command("validation.triaxial", path.parent)))


def main(argv: list[str] | None = None) -> Path:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--url", default="http://127.0.0.1:8000")
    ap.add_argument("--token", default=None)
    ap.add_argument("--particles", type=int, default=10000)
    ap.add_argument("--strain", type=float, default=0.2, help="axial_strain_max")
    ap.add_argument("--rate-check", action=argparse.BooleanOptionalAction, default=True)
    ap.add_argument("--out", type=Path, default=None, help="default var/validation/triaxial-N")
    ap.add_argument("--studies", type=int, nargs="+", default=None,
                    help="report on these studies (their finished cases) instead of submitting new ones")
    ap.add_argument("--wall-s", type=float, default=None, help="with --studies: the wall time to report")
    ap.add_argument("--from-cases", type=Path, default=None, metavar="CASES_JSON",
                    help="rewrite the claims section of the README beside this report's cases.json from it "
                         "(nothing is run, the service is not asked, the plots stay)")
    args = ap.parse_args(argv)
    if args.from_cases is not None:
        path = from_cases(args.from_cases)
        print(f"report: {path}")
        return path
    out = args.out or Path("var/validation") / f"triaxial-{args.particles}"
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with Client(args.url, args.token) as client:
        ids = args.studies or [client.submit(spec)["id"]
                               for spec in studies(args.particles, args.strain, args.rate_check)]
        if not args.studies:
            client.follow(ids)
        rows = case_rows(client, ids)
    path = report(rows, out, args.particles, args.wall_s or time.perf_counter() - t0)
    print(f"report: {path}")
    return path


if __name__ == "__main__":
    main()
