"""A Docker daemon and the base images the compose stack needs, on a machine without a registry.

Where `docker pull` works, the real `debian:12-slim`, `redis:7` and `postgres:15` are used. Where it does
not, local stand-ins get their names: Debian 12 made by debootstrap from the host's own apt mirror, and
Debian's redis-server and PostgreSQL 15 on it, started as the official images start theirs. The
stand-in base trusts what the host trusts and uses the host's apt source, read from the host when the
test runs (its locally added CA certificates, its deb822 apt source and the apt.conf.d file that turns
off the archive's Valid-Until check), so that `apt-get` and `pip` in the Dockerfile reach the archive
and PyPI as the host does.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest

BASE, REDIS, POSTGRES = "debian:12-slim", "redis:7", "postgres:15"
HOST_CAS = Path("/usr/local/share/ca-certificates")
HOST_SOURCES = Path("/etc/apt/sources.list.d")
HOST_APT_CONF = Path("/etc/apt/apt.conf.d")
# the official image's entrypoint lets other containers in (no config file, no password): so does this
REDIS_ENTRYPOINT = """#!/bin/sh
if [ "${1#-}" != "$1" ] || [ "$1" = "redis-server" ]; then
  [ "$1" = "redis-server" ] && shift
  exec redis-server --protected-mode no "$@"
fi
exec "$@"
"""
REDIS_DOCKERFILE = f"""FROM {BASE}
RUN apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends redis-server \\
 && rm -rf /var/lib/apt/lists/*
COPY entrypoint.sh /usr/local/bin/docker-entrypoint.sh
ENTRYPOINT ["docker-entrypoint.sh"]
EXPOSE 6379
CMD ["redis-server"]
"""

# the official image's start-up, for what docker-compose.postgres.yml uses: on first start a cluster
# whose superuser is POSTGRES_USER with POSTGRES_PASSWORD (password logins over TCP) and POSTGRES_DB
POSTGRES_ENTRYPOINT = """#!/bin/sh
set -e
if [ "$(id -u)" = 0 ]; then
  mkdir -p "$PGDATA" /var/run/postgresql
  chown -R postgres:postgres "$PGDATA" /var/run/postgresql
  chmod 700 "$PGDATA"
  exec setpriv --reuid=postgres --regid=postgres --init-groups "$0" "$@"
fi
if [ ! -s "$PGDATA/PG_VERSION" ]; then
  user=${POSTGRES_USER:-postgres}
  printf '%s\\n' "$POSTGRES_PASSWORD" > /tmp/pw
  initdb -D "$PGDATA" -U "$user" --pwfile=/tmp/pw --auth-local=trust --auth-host=scram-sha-256 -E UTF8 --locale=C.UTF-8
  rm -f /tmp/pw
  echo "host all all all scram-sha-256" >> "$PGDATA/pg_hba.conf"
  if [ -n "$POSTGRES_DB" ] && [ "$POSTGRES_DB" != postgres ]; then
    pg_ctl -D "$PGDATA" -o "-c listen_addresses=''" -w start
    psql -v ON_ERROR_STOP=1 -U "$user" -d postgres -c "CREATE DATABASE \\"$POSTGRES_DB\\""
    pg_ctl -D "$PGDATA" -m fast -w stop
  fi
fi
[ "$1" = postgres ] && set -- "$@" -c listen_addresses='*'
exec "$@"
"""
POSTGRES_DOCKERFILE = f"""FROM {BASE}
RUN apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends postgresql-15 \\
 && rm -rf /var/lib/apt/lists/*
ENV PATH=/usr/lib/postgresql/15/bin:$PATH PGDATA=/var/lib/postgresql/data
COPY entrypoint.sh /usr/local/bin/docker-entrypoint.sh
ENTRYPOINT ["docker-entrypoint.sh"]
EXPOSE 5432
CMD ["postgres"]
"""


def docker(*args: str, timeout: float = 120, check: bool = False, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(["docker", *args], capture_output=True, text=True, timeout=timeout, check=check, **kw)


class Daemon:
    """The Docker daemon: the one that answers, or one started here (and stopped by its PID after)."""

    def __init__(self, folder: Path):
        self.log = folder / "dockerd.log"
        self.proc: subprocess.Popen | None = None

    def answers(self) -> bool:
        try:
            return docker("info", "--format", "{{.ServerVersion}}", timeout=20).returncode == 0
        except subprocess.TimeoutExpired:
            return False

    def start(self, timeout: float = 60) -> None:
        if self.answers():
            return
        if shutil.which("dockerd") is None:
            pytest.fail("no Docker daemon answers and dockerd is not installed (Debian's docker.io)")
        with open(self.log, "ab") as log:
            self.proc = subprocess.Popen(["dockerd"], stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                         start_new_session=True)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                pytest.fail(f"dockerd could not start (exit {self.proc.returncode}); it said:\n{self._said()}")
            if self.answers():
                return
            time.sleep(0.5)
        self.stop()
        pytest.fail(f"dockerd did not answer within {timeout:.0f} s; it said:\n{self._said()}")

    def _said(self, lines: int = 15) -> str:
        return "\n".join(self.log.read_text(errors="replace").splitlines()[-lines:])

    def stop(self) -> None:
        if self.proc is None or self.proc.poll() is not None:
            return
        os.kill(self.proc.pid, signal.SIGTERM)
        try:
            self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=10)


def _present(image: str) -> bool:
    return docker("image", "inspect", image).returncode == 0


def _pulled(image: str) -> bool:
    try:
        return docker("pull", image, timeout=90).returncode == 0
    except subprocess.TimeoutExpired:
        return False


def host_mirror() -> str:
    """The first archive URI of the host's deb822 apt sources."""
    for source in sorted(HOST_SOURCES.glob("*.sources")):
        for line in source.read_text().splitlines():
            if line.startswith("URIs:"):
                return line.split()[1]
    pytest.fail(f"no deb822 apt source with URIs: in {HOST_SOURCES} to make the base image from")


def _make_base(folder: Path) -> None:
    """Debian 12 (minbase) with the host's CAs, apt source and Valid-Until setting, imported as BASE."""
    rootfs = folder / "rootfs"
    done = subprocess.run(["debootstrap", "--variant=minbase", "--include=ca-certificates", "bookworm", str(rootfs),
                           host_mirror()], capture_output=True, text=True, timeout=900)
    if done.returncode != 0:
        pytest.fail(f"debootstrap failed:\n{done.stdout[-2000:]}{done.stderr[-2000:]}")
    for cert in HOST_CAS.glob("*.crt"):
        shutil.copy(cert, rootfs / "usr/local/share/ca-certificates" / cert.name)
    subprocess.run(["chroot", str(rootfs), "update-ca-certificates"], check=True, capture_output=True, timeout=120)
    (rootfs / "etc/apt/sources.list").unlink(missing_ok=True)
    for source in HOST_SOURCES.glob("*.sources"):
        shutil.copy(source, rootfs / "etc/apt/sources.list.d" / source.name)
    for conf in HOST_APT_CONF.iterdir():
        if conf.is_file() and "Check-Valid-Until" in conf.read_text(errors="replace"):
            shutil.copy(conf, rootfs / "etc/apt/apt.conf.d" / conf.name)
    # no fsync per file while the Dockerfile installs YADE (an image layer is written once)
    (rootfs / "etc/dpkg/dpkg.cfg.d/grainlab-unsafe-io").write_text("force-unsafe-io\n")
    for cache in ("var/cache/apt/archives", "var/lib/apt/lists"):
        for item in (rootfs / cache).glob("*"):
            if item.is_file():
                item.unlink()
    tar = subprocess.Popen(["tar", "-C", str(rootfs), "-c", "."], stdout=subprocess.PIPE)
    imported = subprocess.run(["docker", "import", "--change", "ENV PIP_CERT=/etc/ssl/certs/ca-certificates.crt",
                               "--change", 'CMD ["bash"]', "-", BASE], stdin=tar.stdout, capture_output=True,
                              text=True, timeout=600)
    tar.wait(timeout=60)
    shutil.rmtree(rootfs, ignore_errors=True)
    if imported.returncode != 0:
        pytest.fail(f"docker import of the base image failed: {imported.stderr}")


def _stand_in(name: str, dockerfile: str, entrypoint: str, folder: Path) -> None:
    context = folder / name.replace(":", "-")
    context.mkdir()
    (context / "Dockerfile").write_text(dockerfile)
    (context / "entrypoint.sh").write_text(entrypoint)
    (context / "entrypoint.sh").chmod(0o755)
    done = docker("build", "-t", name, str(context), timeout=900, env={**os.environ, "DOCKER_BUILDKIT": "0"})
    if done.returncode != 0:
        pytest.fail(f"building the {name} stand-in failed:\n{done.stdout[-2000:]}{done.stderr[-2000:]}")


def _make_redis(folder: Path) -> None:
    _stand_in(REDIS, REDIS_DOCKERFILE, REDIS_ENTRYPOINT, folder)


def _make_postgres(folder: Path) -> None:
    _stand_in(POSTGRES, POSTGRES_DOCKERFILE, POSTGRES_ENTRYPOINT, folder)


def base_images(folder: Path) -> list[str]:
    """BASE, REDIS and POSTGRES, pulled or made: the names of those made here (to remove after)."""
    made = []
    for image, make in ((BASE, _make_base), (REDIS, _make_redis), (POSTGRES, _make_postgres)):
        if _present(image) or _pulled(image):
            continue
        make(folder)
        made.append(image)
    return made


def remove(names: list[str]) -> None:
    for name in reversed(names):
        docker("image", "rm", "-f", name)
    docker("image", "prune", "-f")
