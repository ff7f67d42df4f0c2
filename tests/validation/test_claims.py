"""The validation reports' checks of the paper's claims, and their regeneration from a report's cases.json."""

import copy
import json
from pathlib import Path

import pytest

from validation import impact, triaxial
from validation.claims import SECTION, Check, replace_section, section

ROOT = Path(__file__).resolve().parents[2]
IMPACT_CASES = ROOT / "docs" / "validation" / "impact-paper-fast" / "cases.json"
TRIAXIAL_CASES = ROOT / "docs" / "validation" / "triaxial-10000-fig3" / "cases.json"


def by_claim(checks, start):
    found = [c for c in checks if c.claim.startswith(start)]
    assert len(found) == 1, [c.claim for c in checks]
    return found[0]


# ------------------------------------------------------------------ the README section

def test_replace_section_keeps_the_rest_of_the_readme():
    text = "# Report\n\nintro\n\n" + SECTION + "\n\nold table\n\n## Table 2\n\nkept\n\n![fig5.png](fig5.png)\n"
    new = replace_section(text, [SECTION, "", "new table", ""])
    assert "old table" not in new and "new table" in new
    assert new.startswith("# Report\n\nintro\n\n") and new.endswith("## Table 2\n\nkept\n\n![fig5.png](fig5.png)\n")
    # a README without the section gets it at the end
    assert replace_section("# Report\n", [SECTION, "", "t"]).endswith(SECTION + "\n\nt\n")


def test_section_counts_and_says_not_checked():
    lines = section([Check("a", "t", "m", True), Check("b | c", "t", "m", False), Check("d", "t", "m", None)],
                    "python -m validation.x --from-cases DIR/cases.json")
    text = "\n".join(lines)
    assert "**1 of 2 checks hold**, 1 not checked" in text
    assert "| b \\| c | t | m | **no** |" in text and "| d | t | m | not checked |" in text


# ------------------------------------------------------------------ impact

@pytest.fixture
def impact_rows():
    return impact.rows_from_cases(IMPACT_CASES)


def test_impact_checks_state_a_tolerance_and_a_verdict(impact_rows):
    checks = impact._claims(impact_rows)
    assert len(checks) >= 14
    for c in checks:
        assert c.claim and c.tolerance and c.measured and c.holds in (True, False, None), c


def test_impact_ratio_check_follows_table2_within_its_tolerance(impact_rows):
    """The check compares each case's ΔF_bot/F_boul with Table 2's ratio of that test: moved onto the
    paper's ratio it holds, moved past the tolerance it fails."""
    def with_ratio(factor):
        rows = copy.deepcopy(impact_rows)
        for r in rows:
            f = impact.PAPER_TABLE2[r["test"]][3][r["beta_r"]]
            r["attrs"]["bottom_to_projectile_force_ratio"] = factor * f[1] / f[0]
        return by_claim(impact._claims(rows), "max ΔF_bot ≈ 3").holds

    assert with_ratio(1.0) is True
    assert with_ratio(1 + impact.RATIO_TOL * 0.9) is True
    assert with_ratio(1 + impact.RATIO_TOL * 1.1) is False


def test_impact_lag_scales_with_the_depth(impact_rows):
    rows = copy.deepcopy(impact_rows)
    for r in rows:
        r["params"] = dict(r["params"], layer_size_m=[4.0, 4.0, 1.2])
        r["attrs"]["bottom_force_lag"] = impact.PAPER_LAG_S * 1.2 / impact.PAPER_LAG_DEPTH_M
    assert by_claim(impact._claims(rows), "ΔF_bot starts rising").holds is True
    for r in rows:
        r["attrs"]["bottom_force_lag"] += 1.1 * impact.LAG_TOL_S
    assert by_claim(impact._claims(rows), "ΔF_bot starts rising").holds is False


def test_impact_orderings_fail_on_a_reversal(impact_rows):
    rows = copy.deepcopy(impact_rows)
    b0 = next(r for r in rows if r["test"] == 3 and r["beta_r"] == 0.0)
    b2 = next(r for r in rows if r["test"] == 3 and r["beta_r"] == 0.2)
    assert by_claim(impact._claims(rows), "without rolling resistance max ΔF_bot is smaller").holds is True
    b0["attrs"]["max_bottom_force_increase"] = 1.005 * b2["attrs"]["max_bottom_force_increase"]
    assert by_claim(impact._claims(rows), "without rolling resistance max ΔF_bot is smaller").holds is False


def test_impact_checks_without_test3_are_not_checked(impact_rows):
    rows = [r for r in impact_rows if r["test"] != 3]
    checks = impact._claims(rows)
    for start in ("F_boul peaks about 14 ms", "with rolling resistance the projectile rebounds",
                  "without rolling resistance both the kinetic energy", "test 3 (small and fast)"):
        assert by_claim(checks, start).holds is None


def test_impact_from_cases_rewrites_only_the_claims_section(tmp_path):
    (tmp_path / "cases.json").write_text(IMPACT_CASES.read_text())
    readme = tmp_path / "README.md"
    readme.write_text("# Impact\n\nhand-written notes\n\n" + SECTION + "\n\n| old |\n\n## Table 2\n\nkept\n")
    impact.main(["--from-cases", str(tmp_path / "cases.json")])
    text = readme.read_text()
    assert "hand-written notes" in text and text.endswith("## Table 2\n\nkept\n") and "| old |" not in text
    assert "| max ΔF_bot ≈ 3 × max F_boul" in text and "--from-cases" in text
    assert str(tmp_path) not in text   # no machine path in the report


# ------------------------------------------------------------------ triaxial

@pytest.fixture
def triaxial_rows():
    return json.loads(TRIAXIAL_CASES.read_text())


def test_triaxial_softening_is_checked_when_q_at_the_end_is_stored(triaxial_rows):
    assert by_claim(triaxial._claims(triaxial_rows), "Fig 2: 'the post-peak softening").holds is None
    rows = copy.deepcopy(triaxial_rows)
    for r in rows:
        r["strain_end"] = 0.2
        r["q_end_kpa"] = r["q_peak_kpa"] * (0.46 if r["beta_r"] == 0.0 else 0.48)
    check = by_claim(triaxial._claims(rows), "Fig 2: 'the post-peak softening")
    assert check.holds is True and "54.0 % without, 52.0 % with" in check.measured
    for r in rows:
        r["q_end_kpa"] = r["q_peak_kpa"] * (0.475 if r["beta_r"] == 0.0 else 0.48)
    assert by_claim(triaxial._claims(rows), "Fig 2: 'the post-peak softening").holds is False


def test_triaxial_peak_drop_band_is_the_papers(triaxial_rows):
    rows = copy.deepcopy(triaxial_rows)
    with_rr = next(r for r in rows if r["sigma3_kpa"] == 99 and r["beta_r"] == 0.2)
    without = next(r for r in rows if r["sigma3_kpa"] == 99 and r["beta_r"] == 0.0)
    for drop, holds in ((0.40, True), (0.44, True), (0.46, False), (0.30, False)):
        without["q_peak_kpa"] = (1 - drop) * with_rr["q_peak_kpa"]
        assert by_claim(triaxial._claims(rows), "Fig 2: without rolling resistance the peak is").holds is holds


def test_triaxial_from_cases_keeps_the_notes(tmp_path):
    (tmp_path / "cases.json").write_text(TRIAXIAL_CASES.read_text())
    readme = tmp_path / "README.md"
    readme.write_text("# Triaxial\n\n" + SECTION + "\n\n| old |\n\n## What this shows\n\nnotes\n")
    triaxial.main(["--from-cases", str(tmp_path / "cases.json")])
    text = readme.read_text()
    assert "| old |" not in text and text.endswith("## What this shows\n\nnotes\n")
    assert "q_peak/σ3 = 4.00" in text


# ------------------------------------------------------------------ a whole report, from synthetic curves

def _curves(n=50, **arrays):
    import numpy as np
    import xarray as xr

    t = np.linspace(0.0, 0.2, n)
    return xr.Dataset({k: ("t", np.asarray(f(t), dtype=float)) for k, f in arrays.items()} | {"time": ("t", t)})


def assert_regenerates_the_same(module, readme):
    """The cases.json a report writes beside its README regenerates the same README (`--from-cases`)."""
    before = readme.read_text()
    module.from_cases(readme.parent / "cases.json")
    assert readme.read_text() == before


def test_triaxial_report_writes_the_section_and_the_softening(tmp_path, triaxial_rows):
    import numpy as np

    rows = copy.deepcopy(triaxial_rows)
    for r in rows:
        q_peak, drop = r["q_peak_kpa"] * 1e3, 0.5 if r["beta_r"] == 0.0 else 0.3
        def q(t, q_peak=q_peak, drop=drop):   # up to the peak at 5 %, then down by `drop` at 20 %
            return q_peak * np.where(t < 0.05, t / 0.05, 1 - drop * (t - 0.05) / 0.15)

        r["ds"] = _curves(axial_strain=lambda t: t, volumetric_strain=lambda t: -t / 2, deviatoric_stress=q)
        r["q_end_kpa"], r["strain_end"] = q_peak * (1 - drop) / 1e3, 0.2
    path = triaxial.report(rows, tmp_path, 10000, 60.0)
    text = path.read_text()
    assert "Fig 2: 'the post-peak softening" in text and "50.0 % without, 30.0 % with | yes |" in text
    assert {p.name for p in tmp_path.glob("*.png")} == {"fig2.png", "fig3.png", "laws.png"}
    assert_regenerates_the_same(triaxial, path)


def test_impact_report_writes_the_section_it_regenerates(tmp_path, impact_rows):
    import numpy as np

    rows = copy.deepcopy(impact_rows)
    for r in rows:
        r["ds"] = _curves(**{name: (lambda t: np.sin(40 * t)) for name in (
            "projectile_force_z", "projectile_velocity_z", "projectile_penetration", "bottom_force_z",
            "layer_kinetic_energy", "dissipated_energy", "energy_balance_error", "strain_energy")})
    path = impact.report(rows, tmp_path, 600.0, 1, "python -m validation.impact --study 1")
    text = path.read_text()
    assert "| max ΔF_bot ≈ 3 × max F_boul" in text and "## Table 2" in text
    assert {p.name for p in tmp_path.glob("*.png")} == {"fig5.png", "bottom_force.png", "energy_terms.png"}
    assert_regenerates_the_same(impact, path)
