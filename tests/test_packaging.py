"""pyproject.toml's package list: what `pip install -e .` (make install) builds without warnings."""

from __future__ import annotations

import tomllib

from tests.stack import ROOT


def test_every_folder_that_ships_files_is_a_listed_package():
    """setuptools warns once per file ("Package 'web.static' is absent from the `packages`
    configuration") when package data lives in a folder that is not itself listed."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    packages = set(config["packages"])
    shipped = []
    for package, patterns in config["package-data"].items():
        assert package in packages, package
        folder = ROOT / package.replace(".", "/")
        shipped += [path for pattern in patterns for path in folder.glob(pattern) if path.is_file()]
    assert shipped
    unlisted = {".".join(p.parent.relative_to(ROOT).parts) for p in shipped} - packages
    assert not unlisted, f"folders with package data missing from packages: {sorted(unlisted)}"


def test_the_schema_revisions_ship():
    """An installed grainlab migrates its database (python -m storage.migrate): Alembic's environment,
    its template and every revision are package data."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    data = config["package-data"]
    folder = ROOT / "storage" / "migrations"
    shipped = {p for pattern in data["storage.migrations"] for p in folder.glob(pattern)}
    assert {folder / "env.py", folder / "script.py.mako"} <= shipped
    revisions = {p for pattern in data["storage.migrations.versions"] for p in (folder / "versions").glob(pattern)}
    assert revisions == set((folder / "versions").glob("*.py")) and len(revisions) >= 2
