"""docker-compose.yml is valid and has the services DESIGN.md names (no engine runs here to start it)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent


def test_compose_file_is_valid():
    tool = shutil.which("docker-compose")
    if tool is None:
        pytest.fail("docker-compose is missing; `make test` installs Debian's package")
    out = subprocess.run([tool, "-f", str(ROOT / "docker-compose.yml"), "config"], capture_output=True, text=True,
                         cwd=ROOT, check=False)
    assert out.returncode == 0, out.stderr
    config = yaml.safe_load(out.stdout)
    assert {"redis", "api", "worker"} <= set(config["services"])
    assert "ports" not in config["services"]["worker"]  # scalable: --scale worker=N needs no fixed port
    for service in ("api", "worker"):  # both see the same results volume
        assert any(":/data" in str(v) or (isinstance(v, dict) and v.get("target") == "/data")
                   for v in config["services"][service]["volumes"]), service
    assert config["volumes"]


def test_dockerfile_uses_debian_12_and_yade_package():
    text = (ROOT / "Dockerfile").read_text()
    assert "FROM debian:12" in text and " yade " in text
