"""The `paper` rolling law's scale: alphaKr = β_r·r̄, so a case far from the paper's grain size is warned."""

import pytest

from simulations import IMPACT, TRIAXIAL
from simulations.base import PAPER_MEAN_RADIUS_M, ROLLING_SCALE_FACTOR, rolling_scale_warnings


def params(**over):
    return {"rolling_law": "paper", "beta_r": 0.2, "mean_radius_m": PAPER_MEAN_RADIUS_M, **over}


def test_the_papers_grain_size_is_not_warned():
    assert rolling_scale_warnings(params()) == []
    inside = PAPER_MEAN_RADIUS_M * ROLLING_SCALE_FACTOR * 0.99
    assert rolling_scale_warnings(params(mean_radius_m=inside)) == []


@pytest.mark.parametrize("radius", [1e-3, PAPER_MEAN_RADIUS_M / ROLLING_SCALE_FACTOR,
                                    PAPER_MEAN_RADIUS_M * ROLLING_SCALE_FACTOR, 1.0])
def test_far_from_the_papers_grain_size_is_warned(radius):
    [warning] = rolling_scale_warnings(params(mean_radius_m=radius))
    assert f"alphaKr = beta_r·r = {0.2 * radius:.3g}" in warning and "ROLLING_LAW.md" in warning


@pytest.mark.parametrize("over", [{"rolling_law": "yade"}, {"beta_r": 0.0}])
def test_no_warning_where_the_grain_size_does_not_enter(over):
    """YADE's own law takes β_r as alphaKr, and without rolling resistance there is nothing to scale."""
    assert rolling_scale_warnings(params(mean_radius_m=1e-3, **over)) == []


@pytest.mark.parametrize("kind", [IMPACT, TRIAXIAL])
def test_the_warning_reaches_the_stored_case(kind):
    """with_derived, which the service applies as it stores a case, adds it after the script's warnings."""
    attrs = kind.with_derived({"warnings": ["from the script"]}, {}, params(mean_radius_m=1e-3)) \
        if kind is IMPACT else None
    if kind is TRIAXIAL:   # its derive needs curves: none recorded leaves its outputs out, with warnings
        attrs = kind.with_derived({"warnings": ["from the script"]},
                                  {"axial_strain": [], "deviatoric_stress": [], "volumetric_strain": []},
                                  params(mean_radius_m=1e-3, confining_pressure_kpa=99.0))
    assert attrs["warnings"][0] == "from the script"
    assert "scales the rolling stiffness with the grain size" in attrs["warnings"][-1]
