"""Validate the impact case against the paper's Fig 5 and Table 2 by running it through the service.

    make validate-impact                 (or: python -m validation.impact --url URL --layer 7.4 7.4 3.89)

Submits the Table 2 study (the four (R_b, V) tests × β_r ∈ {0, 0.2}, damping 0, one shared
layer of the paper's particle size on ``--layer``), waits for it (``client.follow``) and writes
into ``--out`` (default var/validation/impact-<N>, N the layer's particle count): Fig 5-style
plots of test 3 (R_b = 0.5 m, V = 20 m/s; in a partial study without it, of the first finished
test), a Table 2-style table beside the paper's numbers,
the paper's claims with the measured values, the layer and the wall time.
``--study ID`` writes the report of a study already submitted (nothing is run).
``--from-cases DIR/cases.json`` rewrites only the claims section of DIR/README.md from the report's
stored cases.json (nothing is run, the service is not asked; the plots and the rest stay).
"""

from __future__ import annotations

import argparse
import json
import time
from datetime import datetime
from pathlib import Path

import numpy as np

from client.api import Client
from simulations.impact import PAPER_LAYER_M, PAPER_PARTICLES, estimated_particles
from validation.claims import Check, regenerate_command, rewrite_readme, section

# Table 2 of Zhang et al. (2014): test -> (R_b m, V m/s, E_k kJ, {beta_r: (max F_boul kN,
# max ΔF_bot kN, final penetration m)})
PAPER_TABLE2 = {
    1: (0.5, 10.0, 68, {0.0: (629, 2404, 0.47), 0.2: (728, 2551, 0.23)}),
    2: (0.7, 10.0, 187, {0.0: (912, 3865, 0.78), 0.2: (1138, 4462, 0.34)}),
    3: (0.5, 20.0, 272, {0.0: (1757, 5537, 0.77), 0.2: (1786, 5736, 0.33)}),
    4: (0.5, 16.6, 187, {0.0: (1403, 4451, 0.69), 0.2: (1446, 4671, 0.34)}),
}
PAPER_DENSITY = 1605.0
DEPOSITION_NOTE = {
    "packed": "a periodic random dense packing tiled over the layer, settled under g at 0.1 rad of friction",
    "accelerated": "frictionless, falling under 10 g, trimmed, settled under g",
    "plain": "frictionless, falling under g",
}
BETAS = (0.0, 0.2)
RUN_ORDER = (3, 1, 4, 2)


def study_spec(layer: list[float], duration: float, name: str | None = None,
               deposition: str = "packed") -> dict:
    # test 3 (Fig 5) first, so that a run stopped early already has the figure
    cases = [{"projectile_radius_m": PAPER_TABLE2[k][0], "impact_velocity_m_s": PAPER_TABLE2[k][1], "beta_r": b}
             for k in RUN_ORDER for b in BETAS]
    n = estimated_particles(layer, 0.1, 0.25)
    return {"name": name or f"validation-impact-{n}", "kind": "impact",
            "description": "Table 2 / Fig 5 of Zhang et al. (2014), validation run",
            "base": {"layer_size_m": list(layer), "projectile_density_kg_m3": 2600.0, "damping": 0.0,
                     "duration_s": duration, "deposition_method": deposition},
            "sweep": {"cases": cases}}


def _test_of(radius: float, velocity: float) -> int:
    for k, (r, v, _, _) in PAPER_TABLE2.items():
        if abs(r - radius) < 1e-9 and abs(v - velocity) < 1e-9:
            return k
    raise ValueError(f"not a Table 2 test: R_b={radius}, V={velocity}")


def _parse_time(text: str | None) -> float | None:
    if not text:
        return None
    return datetime.fromisoformat(text).timestamp()


def _rows(client: Client, study_id: int) -> list[dict]:
    rows = []
    for case in client.cases(study_id):
        if case["state"] != "done":
            rows.append({"case": case["id"], "state": case["state"], "params": case["params"], "ds": None})
            continue
        p = case["params"]
        ds = client.case_dataset(case["id"])
        a = ds.attrs
        rows.append({"case": case["id"], "state": "done", "params": p, "ds": ds, "attrs": dict(a),
                     "test": _test_of(p["projectile_radius_m"], p["impact_velocity_m_s"]),
                     "beta_r": float(p["beta_r"]), "cache_hit": case.get("cache_hit"),
                     "attempts": case.get("attempts") or []})
    return rows


def _wall_time(client: Client, study_id: int, rows: list[dict]) -> float:
    start = _parse_time(client.study(study_id).get("created_at"))
    ends = [_parse_time(at.get("ended_at")) for r in rows for at in r.get("attempts", [])]
    ends = [e for e in ends if e]
    return (max(ends) - start) if start and ends else float("nan")


def _one(rows: list[dict], test: int, beta: float) -> dict | None:
    return next((r for r in rows if r["state"] == "done" and r["test"] == test and r["beta_r"] == beta), None)


# ----------------------------------------------------------------------------------- plots

def _figure_test(rows: list[dict]) -> int | None:
    """The test the figures show: Fig 5's test 3, or in a partial study without it the first finished test."""
    done = sorted({r["test"] for r in rows if r["state"] == "done"})
    return 3 if 3 in done else (done[0] if done else None)


def _plot(rows: list[dict], out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    test = _figure_test(rows)
    if test is None:
        return []
    r_b, v0 = PAPER_TABLE2[test][:2]
    sel = [(b, _one(rows, test, b)) for b in BETAS]
    sel = [(b, r) for b, r in sel if r is not None]
    names = []

    def save(fig, name: str) -> None:
        fig.tight_layout()
        fig.savefig(out / name, dpi=100)
        plt.close(fig)
        names.append(name)

    def dress(ax, ylabel: str, title: str, legend_size: int = 8) -> None:
        ax.set(xlabel="time [ms]", ylabel=ylabel, title=title)
        ax.grid(alpha=.3)
        ax.legend(fontsize=legend_size)

    def panel_per_case():
        """A row of panels, one per β_r of the test: the figure and [(axis, β_r, row)]."""
        fig, axes = plt.subplots(1, len(sel), figsize=(6.5 * len(sel), 4.2), squeeze=False)
        return fig, [(ax, b, r) for ax, (b, r) in zip(axes.flat, sel)]

    # Fig 5: (a) F_boul, (b) V_z, (c) Z, (d) E_k, (e) E_d, (f) Ē
    panels = [("projectile_force_z", 1e-3, "F_boul [kN]", "(a) force on the projectile"),
              ("projectile_velocity_z", 1.0, "V_z [m/s]", "(b) projectile velocity"),
              ("projectile_penetration", 1.0, "Z [m]", "(c) penetration"),
              ("layer_kinetic_energy", 1e-3, "E_k [kJ]", "(d) kinetic energy of the layer"),
              ("dissipated_energy", 1e-3, "E_d [kJ]", "(e) dissipated energy"),
              ("energy_balance_error", 100.0, "Ē [%]", "(f) energy balance error")]
    fig, axes = plt.subplots(2, 3, figsize=(14, 7.5))
    for ax, (var, scale, ylabel, title) in zip(axes.flat, panels):
        for b, r in sel:
            ds = r["ds"]
            ax.plot(ds["time"] * 1e3, ds[var] * scale, label=f"β_r = {b:g}", lw=1.1)
        dress(ax, ylabel, title)
    fig.suptitle(f"Fig 5: R_b = {r_b:g} m, V_z0 = {v0:g} m/s (test {test})"
                 + ("" if test == 3 else "; the paper's Fig 5 is test 3, which has not finished"))
    save(fig, "fig5.png")

    # bottom force against projectile force, first 150 ms
    fig, cells = panel_per_case()
    for ax, b, r in cells:
        ds, a = r["ds"], r["attrs"]
        t = ds["time"].values * 1e3
        keep = t <= 150
        dfb = ds["bottom_force_z"].values - a["static_bottom_force"]
        ax.plot(t[keep], ds["projectile_force_z"].values[keep] / 1e3, label="F_boul")
        ax.plot(t[keep], dfb[keep] / 1e3, label="ΔF_bot")
        dress(ax, "force [kN]", f"test {test}, β_r = {b:g}: ΔF_bot lags F_boul by {a['bottom_force_lag'] * 1e3:.1f} ms")
    save(fig, "bottom_force.png")

    # where the energy goes
    fig, cells = panel_per_case()
    terms = [("projectile_kinetic_energy", "projectile E_k"), ("layer_kinetic_energy", "layer E_k"),
             ("strain_energy", "strain"), ("friction_dissipation", "friction (shearDissip)"),
             ("contact_opening_bending_loss", "bending energy of opened contacts"),
             ("damping_dissipation", "local damping")]
    for ax, b, r in cells:
        ds = r["ds"]
        for var, label in terms:
            if var in ds:
                ax.plot(ds["time"] * 1e3, ds[var] / 1e3, label=label, lw=1.1)
        if "potential_energy" in ds:
            ax.plot(ds["time"] * 1e3, ds["potential_energy"] / 1e3, label="ΔE_pot since release", lw=1.1,
                    ls="--")
        dress(ax, "energy [kJ]", f"test {test}, β_r = {b:g}: energy terms", legend_size=7)
    save(fig, "energy_terms.png")
    return names


# ---------------------------------------------------------------------------------- claims

# Tolerances; their reasons and the measured spreads behind them: simulations/IMPACT.md, "Tolerances"
PEAK_SPREAD = 0.05                 # a peak force, between paper-size layers
RATIO_TOL = 2 * PEAK_SPREAD        # a ratio of two peaks
COURSE_TOL = 0.10                  # what comes after the peak (chaotic): penetrations, flight times
PAPER_LAG_S, PAPER_LAG_DEPTH_M, LAG_TOL_S = 0.018, 3.89, 0.003
PAPER_PEAK_TIME_S, PEAK_TIME_TOL_S = 0.014, 0.0025
# "rather close and constant contact" without rolling resistance: a loss of contact under a tenth
# of the 180 ms rebound the paper contrasts it with
PAPER_REBOUND_S, CONTACT_LOSS_MAX_S = 0.180, 0.018
HIGHER_BY = 1 + RATIO_TOL          # "much higher": higher by more than two values' combined spread
WHY = "simulations/IMPACT.md, 'Tolerances'"


def _notes(rows: list[dict]) -> list[str]:
    moving = any(r["state"] == "done" and not r["attrs"].get("projectile_at_rest") for r in rows)
    return ["\\* the projectile was still moving when the case reached duration_s: the value is the one at that "
            "time."] if moving else []


def _pct(x: float) -> str:
    return f"{x:+.1%}".replace("%", " %")


def _p0(x: float) -> str:
    return f"{x * 100:.0f} %"


def _ms(x: float) -> str:
    return f"{x * 1e3:.1f}"


def _claims(rows: list[dict]) -> list[Check]:
    checks = []
    done = [r for r in rows if r["state"] == "done"]
    if not done:
        return checks
    t = {k: {b: _one(rows, k, b) for b in BETAS} for k in PAPER_TABLE2}

    def paper(k, b, i):
        return PAPER_TABLE2[k][3][b][i]

    def star(r):   # still moving at the end: its final Z and flight are those at duration_s
        return "" if r["attrs"].get("projectile_at_rest") else "*"

    # max F_boul ∝ V: tests 1 (10 m/s) and 3 (20 m/s)
    vals = [(b, t[3][b]["attrs"]["max_projectile_force"] / t[1][b]["attrs"]["max_projectile_force"],
             paper(3, b, 0) / paper(1, b, 0)) for b in BETAS if t[1][b] and t[3][b]]
    checks.append(Check(
        "max F_boul ∝ V: test 3 / test 1 (Table 2: 2.79 at β_r = 0, 2.45 at 0.2; the text says "
        "'proportional', 2)",
        f"±{_p0(RATIO_TOL)} of Table 2's ratio: a ratio of two peaks, each ±{_p0(PEAK_SPREAD)} between "
        f"paper-size layers ({WHY})",
        "; ".join(f"{v:.2f} (β_r={b:g}, {_pct(v / p - 1)})" for b, v, p in vals) or "tests 1 and 3 not both run",
        all(abs(v / p - 1) <= RATIO_TOL for _, v, p in vals) if vals else None))

    # orderings between the two models, every test (Table 2: "always")
    pairs = [(k, t[k][0.0], t[k][0.2]) for k in PAPER_TABLE2 if t[k][0.0] and t[k][0.2]]

    def compare(key, label, larger_without, paper_index, paper_note, spread):
        vals = [(k, a["attrs"][key], b["attrs"][key]) for k, a, b in pairs]
        ok = [(x > y) if larger_without else (x < y) for _, x, y in vals]
        unit, scale, fmt = ("m", 1.0, "{:.2f}") if "penetration" in key else ("kN", 1e-3, "{:.0f}")
        # penetrations can be near 0 or negative (a rebound above the first contact): their difference, not a ratio
        margin = (lambda x, y: f"{x - y:+.2f} m") if unit == "m" else (lambda x, y: _pct(x / y - 1))
        text = "; ".join(f"test {k}: {fmt.format(x * scale)} vs {fmt.format(y * scale)} {unit} ({margin(x, y)})"
                         for k, x, y in vals)
        if paper_index is not None:
            figs = ", ".join(f"{paper(k, 0.0, paper_index) - paper(k, 0.2, paper_index):+.2f} m" if unit == "m"
                             else _pct(paper(k, 0.0, paper_index) / paper(k, 0.2, paper_index) - 1)
                             for k in PAPER_TABLE2)
            paper_note = f"Table 2, tests 1-4: {figs}"
        checks.append(Check(
            f"without rolling resistance {label}, in every test ({paper_note}; β_r = 0 vs 0.2)",
            f"the order only (the paper: 'always'). Both cases share one layer; {spread} ({WHY}), so a margin "
            "below that is this layer's, not established",
            f"{text} ({sum(ok)}/{len(ok)})" if vals else "no test with both cases",
            all(ok) if vals else None))

    course = f"runs that differ in the last bit part by up to {_p0(COURSE_TOL)} in penetration"
    peaks = f"two paper-size layers' peaks differ by up to ±{_p0(PEAK_SPREAD)}"
    compare("final_penetration", "the final penetration is larger", True, 2, "", course)
    compare("max_penetration", "the largest penetration is larger", True, None,
            "Fig 5c: the projectile keeps going down, against 0.28 m then a rebound", course)
    compare("max_projectile_force", "max F_boul is smaller", False, 0, "", peaks)
    compare("max_bottom_force_increase", "max ΔF_bot is smaller", False, 1, "", peaks)

    # ΔF_bot / F_boul, against Table 2's own ratio of the same test
    vals = [(r["test"], r["beta_r"], r["attrs"]["bottom_to_projectile_force_ratio"],
             paper(r["test"], r["beta_r"], 1) / paper(r["test"], r["beta_r"], 0))
            for r in sorted(done, key=lambda r: (r["test"], r["beta_r"]))]
    checks.append(Check(
        "max ΔF_bot ≈ 3 × max F_boul (text, Fig 5; Table 2's own ratios 3.15-4.24 by test)",
        f"±{_p0(RATIO_TOL)} of Table 2's ratio for the case: a ratio of two peaks, each ±{_p0(PEAK_SPREAD)} "
        f"between paper-size layers ({WHY})",
        "; ".join(f"test {k}, β_r={b:g}: {v:.2f} vs {p:.2f} ({_pct(v / p - 1)})" for k, b, v, p in vals),
        all(abs(v / p - 1) <= RATIO_TOL for *_, v, p in vals)))

    # the bottom force's lag, scaled to this layer's depth at the paper's wave speed
    depth = done[0]["params"]["layer_size_m"][2]
    expected = PAPER_LAG_S * depth / PAPER_LAG_DEPTH_M
    lags = [r["attrs"]["bottom_force_lag"] for r in done]
    later = [r["attrs"]["time_of_max_bottom_force_increase"] > r["attrs"]["time_of_max_projectile_force"]
             for r in done]
    checks.append(Check(
        f"ΔF_bot starts rising about 18 ms after F_boul, for 3.89 m (210 m/s); here {depth:g} m deep: "
        f"{expected * 1e3:.1f} ms (onsets at 5 % of the maxima; every case, the wave speed is the layer's)",
        f"±{LAG_TOL_S * 1e3:.0f} ms: the paper's 'about', the 0.5 ms records and the lag's spread between "
        f"paper-size layers ({WHY})",
        f"lag {_ms(min(lags))}-{_ms(max(lags))} ms, {depth / max(lags):.0f}-{depth / min(lags):.0f} m/s; the ΔF_bot "
        f"peak after the F_boul peak in {sum(later)}/{len(later)} cases",
        all(abs(x - expected) <= LAG_TOL_S for x in lags)))

    # F_boul's peak time, test 3
    rise = [(b, t[3][b]["attrs"]["time_of_max_projectile_force"] - t[3][b]["attrs"]["first_contact_time"])
            for b in BETAS if t[3][b]]
    checks.append(Check(
        "F_boul peaks about 14 ms after the impact begins (Fig 5, test 3, both models)",
        f"±{PEAK_TIME_TOL_S * 1e3:.1f} ms: the paper's 'about', the 0.5 ms records and test 3's spread "
        f"between layers ({WHY})",
        ", ".join(f"{_ms(x)} ms (β_r={b:g})" for b, x in rise) or "test 3 not run",
        all(abs(x - PAPER_PEAK_TIME_S) <= PEAK_TIME_TOL_S for _, x in rise) if rise else None))

    # the rebound with rolling resistance, test 3
    r3 = t[3][0.2]
    checks.append(Check(
        "with rolling resistance the projectile rebounds; the rebound lasts about 180 ms, without contact "
        "(Fig 5, test 3)",
        f"±{_p0(COURSE_TOL)}: the course after the peak is chaotic ({WHY}). Measured: the time without "
        "contact after the first contact, all flights summed",
        f"{r3['attrs']['rebound_flight_time'] * 1e3:.0f} ms{star(r3)}" if r3 else "test 3 with β_r = 0.2 not run",
        abs(r3["attrs"]["rebound_flight_time"] / PAPER_REBOUND_S - 1) <= COURSE_TOL if r3 else None))

    # without rolling resistance, no rebound: the projectile stays in contact
    nr = [(k, t[k][0.0]) for k in PAPER_TABLE2 if t[k][0.0]]
    checks.append(Check(
        "without rolling resistance the projectile 'remains in rather close and constant contact with the "
        "granular layer' (Fig 5, test 3; checked in every test)",
        f"time without contact below {CONTACT_LOSS_MAX_S * 1e3:.0f} ms, a tenth of the 180 ms rebound the "
        "paper contrasts it with (the paper gives no figure)",
        "; ".join(f"test {k}: {r['attrs']['rebound_flight_time'] * 1e3:.0f} ms{star(r)}" for k, r in nr)
        or "no case without rolling resistance",
        all(r["attrs"]["rebound_flight_time"] < CONTACT_LOSS_MAX_S for _, r in nr) if nr else None))

    # E_k and E_d much higher without rolling resistance, test 3
    e = [(label, t[3][0.0]["attrs"][key], t[3][0.2]["attrs"][key])
         for label, key in (("max E_k of the layer", "max_layer_kinetic_energy"),
                            ("final E_d", "final_dissipated_energy"))] if t[3][0.0] and t[3][0.2] else []
    checks.append(Check(
        "without rolling resistance both the kinetic energy and the energy dissipation are much higher "
        "(Fig 5d, e, test 3)",
        f"at least {HIGHER_BY:.2f}× ('much' has no figure: higher by more than the two values' combined "
        f"spread, ±{_p0(PEAK_SPREAD)} each between layers; {WHY})",
        "; ".join(f"{label}: {x / 1e3:.0f} vs {y / 1e3:.0f} kJ ({x / y:.2f}×)" for label, x, y in e)
        or "test 3 not run with both models",
        all(x >= HIGHER_BY * y for _, x, y in e) if e else None))

    # test 3's penetration ≈ test 2's (Table 2: 0.77 / 0.78 and 0.33 / 0.34)
    tp = [(b, t[3][b], t[2][b]) for b in BETAS if t[3][b] and t[2][b]]
    checks.append(Check(
        "test 3 (small and fast) penetrates about as far as test 2 (large and slow, less energy): Table 2 "
        "0.77 vs 0.78 m at β_r = 0, 0.33 vs 0.34 m at 0.2",
        f"±{_p0(COURSE_TOL)}: the final penetration's spread between runs ({WHY})",
        "; ".join(f"β_r={b:g}: {x['attrs']['final_penetration']:.2f}{star(x)} vs "
                  f"{y['attrs']['final_penetration']:.2f}{star(y)} m "
                  f"({_pct(x['attrs']['final_penetration'] / y['attrs']['final_penetration'] - 1)})"
                  for b, x, y in tp) or "tests 2 and 3 not both run",
        all(abs(x["attrs"]["final_penetration"] / y["attrs"]["final_penetration"] - 1) <= COURSE_TOL
            for _, x, y in tp) if tp else None))

    # Table 2's magnitudes
    cells, ok = [], []
    for r in done:
        for i, key, tol, unit in ((0, "max_projectile_force", PEAK_SPREAD, 1e3),
                                  (1, "max_bottom_force_increase", PEAK_SPREAD, 1e3),
                                  (2, "final_penetration", COURSE_TOL, 1.0)):   # Table 2: kN, m
            dev = r["attrs"][key] / (paper(r["test"], r["beta_r"], i) * unit) - 1
            ok.append(abs(dev) <= tol)
            cells.append(dev)
    devs = {name: [cells[j] for j in range(i, len(cells), 3)]
            for i, name in enumerate(("max F_boul", "max ΔF_bot", "final Z"))}
    checks.append(Check(
        f"Table 2's magnitudes (at this layer's size: {done[0]['attrs']['layer_particle_count']:.0f} particles, "
        "the paper's 200,000)",
        f"max F_boul and max ΔF_bot ±{_p0(PEAK_SPREAD)} (their spread between paper-size layers), final Z "
        f"±{_p0(COURSE_TOL)} (its spread between runs; {WHY})",
        "; ".join(f"{name} {_pct(min(v))} to {_pct(max(v))}" for name, v in devs.items())
        + f" of the paper's ({sum(ok)}/{len(ok)} within)",
        all(ok)))

    # grainlab's own bookkeeping (not claims of the paper)
    imp = [abs(r["attrs"]["impulse_balance_error_records"]) for r in done]
    checks.append(Check(
        "impulse balance: ∫F_boul dt = m Δv + m g T (grainlab's check of its records, not the paper's)",
        "3 % of m V0: the 0.5 ms records' trapezoid rule (the every-step sum is exact, 1e-14)",
        f"max |error| {max(imp):.2%} of m V0", max(imp) < 0.03))
    eb = [(r["test"], r["beta_r"], r["attrs"]["max_abs_energy_balance_error"]) for r in done]
    worst = max(eb, key=lambda x: x[2])
    checks.append(Check(
        "Ē is 'rather constant' over the whole run (Fig 5f; the paper gives no figure)",
        "max |Ē| below 5 %: the band the physics tests hold the default runs to (YADE's first-order slip "
        "count, simulations/IMPACT.md 'Energy'); without the fine phase it is known to be exceeded",
        f"max |Ē| {worst[2]:.1%} (test {worst[0]}, β_r={worst[1]:g})"
        + ("; test 3: " + ", ".join(f"{t[3][b]['attrs']['max_abs_energy_balance_error']:.1%}"
                                    for b in BETAS if t[3][b]) if any(t[3].values()) else ""),
        worst[2] < 0.05))
    return checks


# ---------------------------------------------------------------------------------- report

def _fmt(x: float | None, scale: float = 1.0, digits: int = 0) -> str:
    if x is None or not np.isfinite(x):
        return "–"
    return f"{x * scale:.{digits}f}"


def report(rows: list[dict], out: Path, wall_s: float, study_id: int, url_cmd: str) -> Path:
    done = [r for r in rows if r["state"] == "done"]
    if not done:
        raise RuntimeError(f"study {study_id}: no case finished")
    pngs = _plot(rows, out)
    a0 = done[0]["attrs"]
    method = a0["layer_deposition_method"]
    inner_density = (1.0 - a0["layer_inner_porosity"]) * done[0]["params"]["particle_density_kg_m3"]
    layer = done[0]["params"]["layer_size_m"]
    n = int(a0["layer_particle_count"])
    lx, ly, h = layer
    wall_dist = min(lx, ly) / 2
    lines = [f"# Impact validation at {n} particles", "",
             f"Study {study_id}, run through the service (`{url_cmd}`) in **{wall_s / 60:.1f} min** of wall time "
             f"(submission to the last case; deposition {a0['layer_deposition_wall_time_s'] / 60:.1f} min of it), "
             "on a 2-core machine."
             + (f" **Partial: {len(done)} of {len(rows)} cases finished when this report was written.**"
                if len(done) < len(rows) else ""), "",
             "## Scale", "",
             f"Layer {lx:g} × {ly:g} × {h:g} m with **{n} particles** of the paper's size (R_m = 0.1 m, ±25 %), "
             f"against the paper's {PAPER_LAYER_M[0]:g} × {PAPER_LAYER_M[1]:g} × {PAPER_LAYER_M[2]:g} m and "
             f"{PAPER_PARTICLES:,}: the particle size is kept and the extent shrunk. The lateral walls are "
             f"{wall_dist:g} m from the impact point, {wall_dist / h:.2f} × the depth (paper 2.5-2.6 ×).", "",
             f"- porosity {a0['layer_porosity']:.3f} (inner, one diameter away from the boundaries: "
             f"{a0['layer_inner_porosity']:.3f}); bulk density {a0['layer_bulk_density']:.0f} kg/m³, "
             f"inner **{inner_density:.0f} kg/m³**, against the paper's {PAPER_DENSITY:.0f} kg/m³ "
             f"({inner_density / PAPER_DENSITY - 1:+.1%} inside; the bulk figure includes the looser grains "
             "along the walls)",
             f"- depth obtained {a0['layer_depth']:.3f} m; deposition `{method}` ({DEPOSITION_NOTE[method]}), "
             "then φ = 45° and β_r of the case", ""]
    lines += section(_claims(rows), regenerate_command("validation.impact", out), _notes(rows))
    lines += ["## Table 2", "",
              "Measured / paper. F in kN, penetration in m; final penetration is Z when the projectile is at "
              "rest (or at the end of the run, marked *).", "",
              "| test | R_b [m] | V [m/s] | E_k [kJ] | max F_boul β_r=0 | β_r=0.2 | max ΔF_bot β_r=0 | β_r=0.2 | "
              "final Z β_r=0 | β_r=0.2 | max Z β_r=0 | β_r=0.2 |", "| " + " --- |" * 12]
    for k, (r_b, v, ek, paper) in PAPER_TABLE2.items():
        cells = [str(k), f"{r_b:g}", f"{v:g}"]
        c = [_one(rows, k, b) for b in BETAS]
        ek_m = next((x["attrs"]["projectile_kinetic_energy_at_release"] for x in c if x), None)
        cells.append(f"{_fmt(ek_m, 1e-3)} / {ek}")
        for col, (key, scale, digits) in enumerate([("max_projectile_force", 1e-3, 0),
                                                     ("max_bottom_force_increase", 1e-3, 0),
                                                     ("final_penetration", 1.0, 2)]):
            for b, x in zip(BETAS, c):
                val = _fmt(x["attrs"][key], scale, digits) if x else "–"
                if key == "final_penetration" and x and not x["attrs"].get("projectile_at_rest"):
                    val += "*"
                cells.append(f"{val} / {paper[b][col]:g}")
        for b, x in zip(BETAS, c):
            cells.append(_fmt(x["attrs"]["max_penetration"], 1.0, 2) if x else "–")
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "## Cases", "",
              "| case | test | β_r | max F_boul [kN] | t(max F_boul) [ms] | max ΔF_bot [kN] | ΔF_bot/F_boul | "
              "lag [ms] | final Z [m] | at rest | end [s] | rebound flight [ms] | impulse err | max abs Ē | "
              "friction [kJ] | bending of opened contacts [kJ] | damping [kJ] | impact wall [min] |",
              "| " + " --- |" * 18]
    for r in sorted(done, key=lambda r: (r["test"], r["beta_r"])):
        a = r["attrs"]
        lines.append(
            f"| {r['case']} | {r['test']} | {r['beta_r']:g} | {a['max_projectile_force'] / 1e3:.0f} "
            f"| {(a['time_of_max_projectile_force'] - a['first_contact_time']) * 1e3:.1f} "
            f"| {a['max_bottom_force_increase'] / 1e3:.0f} | {a['bottom_to_projectile_force_ratio']:.2f} "
            f"| {a['bottom_force_lag'] * 1e3:.1f} | {a['final_penetration']:.3f} "
            f"| {'yes' if a['projectile_at_rest'] else 'no'} | {a['end_time']:.3f} "
            f"| {a['rebound_flight_time'] * 1e3:.0f} | {a['impulse_balance_error_records']:+.2%} "
            f"| {a['max_abs_energy_balance_error']:.1%} | {a['final_friction_dissipation'] / 1e3:.0f} "
            f"| {a.get('final_contact_opening_bending_loss', float('nan')) / 1e3:.0f} "
            f"| {a['final_damping_dissipation'] / 1e3:.0f} | {a['impact_wall_time_s'] / 60:.1f} |")
    failed = [r for r in rows if r["state"] != "done"]
    if failed:
        lines += ["", "Cases not finished when this report was written: "
                  + ", ".join(f"{r['case']} (R_b={r['params']['projectile_radius_m']:g}, "
                              f"V={r['params']['impact_velocity_m_s']:g}, β_r={r['params']['beta_r']:g}: "
                              f"{r['state']})" for r in failed)]
    lines += ["", "Signs: z up; F_boul is the contact force on the projectile (up, gravity excluded), ΔF_bot the "
              "force on the bottom minus its static value (the layer's weight). Ē = (E − E(0))/E(0) with E = "
              "kinetic + strain + potential (from the release) + dissipated (friction + damping + bending energy "
              "of contacts that opened), see simulations/IMPACT.md.", ""]
    warnings = sorted({w for r in done for w in str(r["attrs"].get("warnings", "")).split("; ")
                       if w and not w.startswith("projectile not at rest")})
    not_rest = [r for r in done if not r["attrs"].get("projectile_at_rest")]
    if not_rest:
        warnings.append(f"{len(not_rest)} of {len(done)} cases ended at duration_s with the projectile still "
                        "moving: their final Z is the position at the end (* in Table 2)")
    if warnings:
        lines += ["Warnings recorded in the results:", ""] + [f"- {w}" for w in warnings] + [""]
    lines += [f"![{p}]({p})" for p in pngs]
    path = out / "README.md"
    path.write_text("\n".join(lines) + "\n")
    (out / "cases.json").write_text(json.dumps(
        [{"case": r["case"], "state": r["state"], "params": r["params"], "attrs": r.get("attrs")} for r in rows],
        indent=1, default=lambda x: x.tolist() if hasattr(x, "tolist") else str(x)))
    return path


def rows_from_cases(path: Path) -> list[dict]:
    """The rows of a report's cases.json (written by `report`), without the datasets."""
    rows = []
    for c in json.loads(Path(path).read_text()):
        row = {"case": c["case"], "state": c["state"], "params": c["params"], "ds": None}
        if c["state"] == "done":
            p = c["params"]
            row.update(attrs=c["attrs"], test=_test_of(p["projectile_radius_m"], p["impact_velocity_m_s"]),
                       beta_r=float(p["beta_r"]))
        rows.append(row)
    return rows


def from_cases(path: Path) -> Path:
    """Rewrite the claims section of the README beside `path` (a report's cases.json) from it;
    the rest of the README and the plots stay as they are."""
    path = Path(path)
    rows = rows_from_cases(path)
    if not any(r["state"] == "done" for r in rows):
        raise RuntimeError(f"{path}: no case finished")
    new = section(_claims(rows), regenerate_command("validation.impact", path.parent), _notes(rows))
    return rewrite_readme(path.parent / "README.md", new)


def main(argv: list[str] | None = None) -> Path:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--url", default="http://127.0.0.1:8000")
    ap.add_argument("--token", default=None)
    ap.add_argument("--layer", type=float, nargs=3, default=[7.4, 7.4, 3.89], metavar=("X", "Y", "Z"),
                    help="layer_size_m (default 7.4 7.4 3.89: the paper's depth, about 30,000 particles)")
    ap.add_argument("--duration", type=float, default=0.5,
                    help="duration_s of each case (default 0.5: the impact, the rebound and the landing)")
    ap.add_argument("--deposition", choices=("packed", "accelerated", "plain"), default="packed",
                    help="deposition_method of the layer (default packed: the paper's bulk density, fastest)")
    ap.add_argument("--study", type=int, default=None, help="report on this submitted study; run nothing")
    ap.add_argument("--no-wait", action="store_true",
                    help="with --study: report on the cases finished so far instead of waiting for all")
    ap.add_argument("--out", type=Path, default=None, help="default var/validation/impact-<particles>")
    ap.add_argument("--from-cases", type=Path, default=None, metavar="CASES_JSON",
                    help="rewrite the claims section of the README beside this report's cases.json from it "
                         "(nothing is run, the service is not asked, the plots stay)")
    args = ap.parse_args(argv)
    if args.from_cases is not None:
        path = from_cases(args.from_cases)
        print(f"report: {path}")
        return path
    t0 = time.perf_counter()
    with Client(args.url, args.token) as client:
        if args.study is None:
            study_id = client.submit(study_spec(args.layer, args.duration, deposition=args.deposition))["id"]
            print(f"study {study_id} submitted")
        else:
            study_id = args.study
        if not (args.no_wait and args.study is not None):
            client.follow([study_id])
        rows = _rows(client, study_id)
        wall = _wall_time(client, study_id, rows)
    if not np.isfinite(wall):
        wall = time.perf_counter() - t0
    done = [r for r in rows if r["state"] == "done"]
    n = int(done[0]["attrs"]["layer_particle_count"]) if done else estimated_particles(args.layer, 0.1, 0.25)
    out = args.out or Path("var/validation") / f"impact-{n}"
    out.mkdir(parents=True, exist_ok=True)
    if args.study is None:   # the study was made from these arguments
        cmd = ("python -m validation.impact --layer " + " ".join(f"{x:g}" for x in args.layer)
               + f" --duration {args.duration:g} --deposition {args.deposition}")
    else:   # submitted by other means (a study file, the dashboard): say how it was reported
        cmd = f"python -m validation.impact --study {study_id}" + (" --no-wait" if args.no_wait else "")
    path = report(rows, out, wall, study_id, cmd)
    print(f"report: {path}")
    return path


if __name__ == "__main__":
    main()
