"""pyproject.toml's package list: what `pip install -e .` (make install) builds without warnings."""

from __future__ import annotations

import json
import os
import shutil
import tomllib
from pathlib import Path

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


def _requirements() -> list:
    """pyproject.toml's requirements, runtime and test extra, as packaging Requirements."""
    from packaging.requirements import Requirement

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    return [Requirement(r) for r in project["dependencies"] + project["optional-dependencies"]["test"]]


def _pins(path) -> dict[str, str]:
    from packaging.utils import canonicalize_name

    pins = {}
    for line in path.read_text().splitlines():
        if line and not line[0].isspace() and not line.startswith("#"):
            name, _, version = line.split(";")[0].strip().rstrip("\\").strip().partition("==")
            pins[canonicalize_name(name.split("[")[0])] = version
    return pins


def test_the_lock_pins_every_range_with_hashes():
    """requirements.lock (make lock) holds a version inside each of pyproject.toml's ranges, every pin
    with its hashes; constraints.txt the same versions."""
    from packaging.utils import canonicalize_name

    lock = ROOT / "requirements.lock"
    pins = _pins(lock)
    for requirement in _requirements():
        version = pins.get(canonicalize_name(requirement.name))
        assert version and requirement.specifier.contains(version, prereleases=True), (str(requirement), version)
    blocks = [b for b in lock.read_text().split("\n") if b and not b[0].isspace() and not b.startswith("#")]
    assert len(blocks) == len(pins) and all(b.endswith("\\") for b in blocks)  # a hash line follows each pin
    assert lock.read_text().count("--hash=sha256:") >= len(pins)
    assert _pins(ROOT / "constraints.txt") == pins
    assert "python-multipart" not in pins  # nothing imports it, and no form is read


def _runtime_closure() -> set[str]:
    """The distributions grainlab's runtime dependencies bring, as installed here."""
    from importlib import metadata

    from packaging.requirements import Requirement
    from packaging.utils import canonicalize_name

    runtime = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    todo, seen = [Requirement(r) for r in runtime], set()
    while todo:
        requirement = todo.pop()
        name = canonicalize_name(requirement.name)
        if name in seen:
            continue
        seen.add(name)
        for extra in requirement.extras or {""}:
            for sub in metadata.requires(name) or []:
                sub = Requirement(sub)
                if sub.marker is None or sub.marker.evaluate({"extra": extra}):
                    todo.append(sub)
    return seen


def test_shipped_code_imports_only_runtime_dependencies():
    """Every third-party module a shipped package imports (in a function too) comes with a plain
    `pip install grainlab`: matplotlib for validation/ is a runtime dependency, not a test one."""
    import ast
    import sys
    from importlib import metadata

    from packaging.utils import canonicalize_name

    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    ours = {p.split(".")[0] for p in config["packages"]}
    # simulations/scripts run under YADE's own Python (the Debian package), not grainlab's environment
    folders = {p for p in config["packages"] if p != "simulations.scripts"}
    providers = metadata.packages_distributions()
    closure, missing = _runtime_closure(), {}
    for package in folders:
        for path in (ROOT / package.replace(".", "/")).glob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                    [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module else []
                for top in {n.split(".")[0] for n in names} - ours - set(sys.stdlib_module_names):
                    dists = {canonicalize_name(d) for d in providers.get(top, [])}
                    if not dists & closure:
                        missing.setdefault(top, set()).add(str(path.relative_to(ROOT)))
    # devkit/browser.py drives Debian's Chromium for the dashboard tests and the pages bench: it needs the
    # test extra and a system browser, neither of which a service install has
    assert missing.pop("selenium", None) == {"devkit/browser.py"}
    assert not missing, missing


def test_a_non_editable_install_serves_without_its_checkout(tmp_path, redis_url):
    """`pip install .` into a fresh environment (grainlab's dependencies reached through a path entry, so
    nothing is downloaded but the build backend): the wheel builds without setuptools warnings, and the
    API it installs, run far from the checkout, keeps its data in the user's data directory and serves the
    ready study files, the dashboard and its static files from the installed packages."""
    import subprocess
    import sys
    import sysconfig
    import uuid

    import httpx

    from tests.stack import TOKEN, free_port, wait_for

    # from a copy of the checkout's files: a build in place would leave build/ there, and reuse it
    source = tmp_path / "source"
    listed = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-z", "-co", "--exclude-standard"],
                            capture_output=True, check=True).stdout.decode().split("\0")
    for name in filter(None, listed):
        if (ROOT / name).is_file() and not (ROOT / name).is_symlink():
            (source / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, source / name)
    built = subprocess.run([sys.executable, "-m", "pip", "wheel", "-v", "--no-deps", "-w", str(tmp_path / "dist"),
                            str(source)], capture_output=True, text=True, timeout=300)
    assert built.returncode == 0, built.stdout[-3000:] + built.stderr[-3000:]
    warnings = [line for line in (built.stdout + built.stderr).splitlines()
                if ("warning" in line.lower() or "absent from the `packages`" in line)
                and "byte-compiling is disabled" not in line and "Location 'file:" not in line]
    assert not warnings, warnings
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    python = venv / "bin" / "python"
    site = subprocess.run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    (Path(site) / "grainlab-deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    wheel = next((tmp_path / "dist").glob("grainlab-*.whl"))
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q", "--no-deps",
                    str(wheel)], check=True, timeout=300)

    home, cwd = tmp_path / "home", tmp_path / "elsewhere"
    cwd.mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith(("GRAINLAB_", "PYTHON", "XDG_"))}
    env.update(HOME=str(home), GRAINLAB_API_TOKEN=TOKEN, GRAINLAB_REDIS_URL=redis_url,
               GRAINLAB_QUEUE=f"test-{uuid.uuid4().hex[:10]}")
    where = subprocess.run([python, "-c", "import api, web, studies; print([*api.__path__, *web.__path__, "
                            "*studies.__path__])"], cwd=cwd, env=env, capture_output=True, text=True, check=True)
    assert json.loads(where.stdout.replace("'", '"')) == [f"{site}/api", f"{site}/web", f"{site}/studies"]
    port = free_port()
    log = open(tmp_path / "api.log", "wb")
    api = subprocess.Popen([python, "-m", "uvicorn", "api.main:app", "--host", "127.0.0.1", "--port", str(port)],
                           cwd=cwd, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        url = f"http://127.0.0.1:{port}"

        def answers():
            try:
                return httpx.get(f"{url}/api/study-files", timeout=2)
            except httpx.HTTPError:
                return None

        files = wait_for(answers, 60, "the installed API answering").json()
        assert "demo-triaxial.yaml" in json.dumps(files), files
        assert httpx.get(f"{url}/api/study-files/calibration-ticino-like.yaml").status_code == 200  # its csv too
        page = httpx.get(f"{url}/", timeout=10)
        assert page.status_code == 200 and "/static/" in page.text
        assert httpx.get(f"{url}/static/study.js", timeout=10).status_code == 200
        r = httpx.post(f"{url}/api/studies", json={"name": "installed", "kind": "triaxial",
                                                   "base": {"n_particles": 300}},
                       headers={"Authorization": f"Bearer {TOKEN}"}, timeout=30)
        assert r.status_code == 201, r.text
    finally:
        api.terminate()
        api.wait(timeout=30)
        log.close()
        from tests.conftest import _drop_queue

        _drop_queue(env["GRAINLAB_QUEUE"])
    assert (home / ".local" / "share" / "grainlab" / "grainlab.sqlite").is_file()
    assert not (Path(site) / "var").exists()
