"""docker-compose.yml is valid and has the services DESIGN.md names; `make test-compose` (tests/compose/) builds
and runs it."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from core.config import Settings

ROOT = Path(__file__).resolve().parent.parent


def compose_config(env: dict[str, str] | None = None, files: tuple[str, ...] = ("docker-compose.yml",)) -> dict:
    """`docker-compose config`: the files as the tool resolves them, variables substituted from env."""
    tool = shutil.which("docker-compose")
    if tool is None:
        pytest.fail("docker-compose is missing; `make test` installs Debian's package")
    out = subprocess.run([tool, *(arg for f in files for arg in ("-f", str(ROOT / f))), "config"],
                         capture_output=True, text=True, cwd=ROOT, check=False, env=env)
    assert out.returncode == 0, out.stderr
    return yaml.safe_load(out.stdout)


def test_compose_file_is_valid():
    config = compose_config()
    assert {"redis", "api", "worker"} <= set(config["services"])
    assert "ports" not in config["services"]["worker"]  # scalable: --scale worker=N needs no fixed port
    for service in ("api", "worker"):  # both see the same results volume
        assert any(":/data" in str(v) or (isinstance(v, dict) and v.get("target") == "/data")
                   for v in config["services"][service]["volumes"]), service
    assert config["volumes"]


def test_compose_environment_is_one_the_service_accepts(monkeypatch):
    """Unset variables reach the containers as "" (e.g. GRAINLAB_PREPARE_THREADS): Settings reads them as unset."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("GRAINLAB_")}
    worker_env = compose_config(env)["services"]["worker"]["environment"]
    assert worker_env["GRAINLAB_PREPARE_THREADS"] in ("", None)
    for name in [k for k in os.environ if k.startswith("GRAINLAB_")]:
        monkeypatch.delenv(name)
    for name, value in worker_env.items():
        monkeypatch.setenv(name, "" if value is None else str(value))
    settings = Settings()
    assert settings.prepare_threads is None and settings.yade_threads == 1 and settings.yade_allocator == "jemalloc"


def test_dockerfile_uses_debian_12_and_yade_package():
    text = (ROOT / "Dockerfile").read_text()
    assert "FROM debian:12" in text and " yade " in text and " libjemalloc2 " in text


def test_compose_api_answers_its_healthcheck_and_service_name(monkeypatch):
    """The Host check lets through the healthcheck's address and `api` (the name other containers use)."""
    from urllib.parse import urlsplit

    from api.hosts import TrustedHosts, hostname

    env = {k: v for k, v in os.environ.items() if not k.startswith("GRAINLAB_")}
    api = compose_config(env)["services"]["api"]
    for name in [k for k in os.environ if k.startswith("GRAINLAB_")]:
        monkeypatch.delenv(name)
    for name, value in api["environment"].items():
        monkeypatch.setenv(name, "" if value is None else str(value))
    hosts = TrustedHosts(None, allowed=Settings().allowed_hosts)
    probe = next(word for word in api["healthcheck"]["test"] if word.startswith("http"))
    for host in (urlsplit(probe).netloc, "api:8000", "localhost:8000"):
        assert hosts._allowed(hostname(host), {"server": ("172.18.0.3", 8000)}), host
    assert not hosts._allowed("evil.example", {"server": ("172.18.0.3", 8000)})
    assert "--no-proxy-headers" in api["command"]  # forwarded headers are the app's to believe


def test_compose_migrates_the_database_before_the_api_and_the_worker_start():
    """They refuse a database behind the code: a one-off service upgrades it first (storage/MIGRATIONS.md)."""
    services = compose_config()["services"]
    assert "python -m storage.migrate upgrade head" in " ".join(services["migrate"]["command"])
    for service in ("api", "worker"):
        assert services[service]["depends_on"]["migrate"]["condition"] == "service_completed_successfully", service
    assert services["migrate"]["environment"] == services["api"]["environment"]  # the same database


def test_compose_builds_the_image_for_every_service_that_uses_it_and_binds_loopback():
    """Compose v1 and v2 alike build grainlab:latest instead of pulling it (no registry has it)."""
    services = compose_config({k: v for k, v in os.environ.items() if not k.startswith("GRAINLAB_")})["services"]
    for name, service in services.items():
        if service.get("image", "").startswith("grainlab"):
            assert "build" in service, name
    assert [p["host_ip"] if isinstance(p, dict) else str(p).split(":")[0] for p in services["api"]["ports"]] \
        == ["127.0.0.1"]
    for name in ("redis", "api", "worker"):
        assert services[name]["healthcheck"]["test"], name


def test_the_postgres_file_puts_every_grainlab_service_on_its_healthy_database():
    config = compose_config(files=("docker-compose.yml", "docker-compose.postgres.yml"))
    services = config["services"]
    assert "postgres" in services and "healthcheck" in services["postgres"]
    for name in ("migrate", "api", "worker"):
        url = services[name]["environment"]["GRAINLAB_DATABASE_URL"]
        assert url.startswith("postgresql+psycopg://grainlab:") and url.endswith("@postgres:5432/grainlab"), name
        assert services[name]["depends_on"]["postgres"]["condition"] == "service_healthy", name
    assert "ports" not in services["postgres"]  # reached by the stack's network only
