"""A stored result checked as its users read it: the CF checker's verdict, units, and provenance.

The CF checker (the ``cfchecker`` package, on UDUNITS-2 through ``cfunits``) downloads the CF
standard name, area type and region tables unless given files; grainlab's files use none of them,
so it reads the empty ones in ``tests/cf-tables/`` (a standard_name added to a file would then be
reported as unknown: give the real table then).
"""

from __future__ import annotations

import re
import shutil
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

from core.version import ROOT as CHECKOUT

TABLES = Path(__file__).parent / "cf-tables"
# what the files say of the seed paper
PAPER = "Contact law in granular assemblies: from statics to dynamics"


def cf_problems(path: Path) -> list[str]:
    """Every error and warning the CF checker (CF-1.8) reports about a netCDF file, as
    ``"where: CATEGORY: (section): message"``."""
    from cfchecker.cfchecks import CFChecker, FatalCheckerError

    checker = CFChecker(cfStandardNamesXML=str(TABLES / "standard-name-table.xml"),
                        cfAreaTypesXML=str(TABLES / "area-type-table.xml"),
                        cfRegionNamesXML=str(TABLES / "standardized-region-list.xml"),
                        version="1.8", silent=True)
    try:
        checker.checker(str(path))
    except FatalCheckerError:
        pass  # its message is in the results
    results = checker.all_results[str(path)]
    sections = {"global": results["global"], **{f"variable {k}": v for k, v in results["variables"].items()}}
    return [f"{where}: {category}: {message}" for where, found in sections.items()
            for category in ("FATAL", "ERROR", "WARN") for message in found[category]]


def units_problems(ds) -> list[str]:
    """Variables of an xarray Dataset without a long_name, or whose numbers have no units that UDUNITS
    reads in CF's ASCII spelling (``kg m-3``, not ``kg/m³``: UDUNITS takes both)."""
    from cfunits import Units

    problems = []
    for name, var in ds.variables.items():
        if not var.attrs.get("long_name"):
            problems.append(f"{name}: no long_name")
        if var.dtype.kind in "OUS":
            continue  # text has no unit
        units = var.attrs.get("units")
        if units is None or not units.isascii() or not Units(units).isvalid:
            problems.append(f"{name}: units {units!r}")
    return problems


def expected_version_pattern() -> str:
    """What ``grainlab_version`` must look like here: with the commit when this checkout is a git one."""
    base = r"\d+\.\d+\.\d+"
    if (CHECKOUT / ".git").exists() and shutil.which("git"):
        return base + r"\+g[0-9a-f]{7,}(\.dirty)?"
    return base


def assert_provenance(attrs: dict[str, Any], kind, *, yade: bool = True) -> None:
    """The global attributes every file carries (docs/datasets.md), with sensible values.
    ``yade``: the file comes from real YADE runs, so their version is known."""
    assert attrs["Conventions"] == "CF-1.8"
    assert attrs["kind"] == kind.name
    assert kind.title in attrs["title"]
    assert PAPER in attrs["references"] and "2014" in attrs["references"]
    assert re.fullmatch(expected_version_pattern(), attrs["grainlab_version"]), attrs["grainlab_version"]
    assert int(attrs["physics_version"]) == kind.physics_version
    if yade:  # YADE's own spelling: 2023.02a, 2024.1...
        assert re.fullmatch(r"\d{4}\.\d+\w*", str(attrs["yade_version"])), attrs["yade_version"]
    assert f"YADE {attrs['yade_version']}" in attrs["source"]
    stamp, _, what = attrs["history"].partition(" grainlab ")
    written = datetime.strptime(stamp, "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=UTC)
    assert timedelta(0) <= datetime.now(UTC) - written < timedelta(hours=2), attrs["history"]
    assert what.startswith(attrs["grainlab_version"] + ": "), attrs["history"]
    assert "script_hash" not in attrs


def assert_case_file(ds, kind, *, case_hash: str, params: dict[str, Any], yade: bool = True) -> None:
    """A case file's provenance: the attributes every file has, its hash, seed and every parameter."""
    assert_provenance(ds.attrs, kind, yade=yade)
    assert ds.attrs["case_hash"] == case_hash
    assert int(ds.attrs["seed"]) == params["seed"]
    for name, value in params.items():
        stored = ds.attrs[f"param_{name}"]
        if isinstance(value, list):
            assert list(stored) == value, name
        elif isinstance(value, (bool, int, float)):
            assert stored == value, name
        else:
            assert stored == ("" if value is None else value), name
