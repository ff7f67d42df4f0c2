"""grainlab across hosts on one machine (issue 30): a database host (PostgreSQL and Redis), an API host
and worker hosts, each a network namespace (devkit/netns.py) on a private subnet, reaching each other
by address only; the data directory is the one path they share. Used by tests/hosts/ and
bench/bench_hosts.py; docs/cluster.md says what each part needs of the shared data directory."""

from __future__ import annotations

import glob
import ipaddress
import os
import shutil
import subprocess
import sys
import tempfile
import uuid
from pathlib import Path

import httpx

from .netns import Host, Network, subnet_in_use, why_not_available
from .stack import ROOT, TOKEN, stack_env, wait_for

SUBNET = ipaddress.ip_network("10.213.7.0/24")  # private, and checked unused before the hosts are built
PG_PORT, REDIS_PORT, API_PORT = 55432, 56379, 58000  # each host's own; nothing else listens on its address
PG_BIN = sorted(glob.glob("/usr/lib/postgresql/*/bin"))


def why_not_buildable(subnet: ipaddress.IPv4Network = SUBNET) -> str | None:
    """Why the hosts cannot be built here (None when they can)."""
    reason = why_not_available()
    if reason:
        return reason
    if not PG_BIN or not shutil.which("redis-server") or not shutil.which("runuser"):
        return "Debian's PostgreSQL server (postgresql-15), redis-server and runuser are needed"
    if subnet_in_use(subnet):
        return f"the subnet {subnet} is in use on this machine"
    return None


class Cluster:
    """The hosts, their servers and grainlab's parts: :meth:`start_database`, then :meth:`start_grainlab`;
    :meth:`destroy` removes them all. ``env``: settings every grainlab part gets."""

    def __init__(self, base: Path, subnet: ipaddress.IPv4Network = SUBNET, env: dict[str, str] | None = None,
                 worker_hosts: int = 2):
        self.base = base
        self.subnet = subnet
        self.extra_env = dict(env or {})
        self.shared = base / "shared"            # the data directory: the one path every grainlab host sees
        self.logs = base / "logs"                # the test's own, per process
        self.shared.mkdir()
        self.logs.mkdir()
        self.queue = f"hosts-{uuid.uuid4().hex[:8]}"
        self.net = Network(subnet, marker=str(self.shared))
        self.db = self.net.add_host("db-host")
        self.api = self.net.add_host("api-host")
        self.workers = [self.net.add_host(f"worker-{chr(ord('a') + i)}") for i in range(worker_hosts)]
        self.procs: dict[str, subprocess.Popen] = {}
        # PostgreSQL refuses to run as root, and its files must be the postgres user's: a folder of its own
        self.pg_dir = Path(tempfile.mkdtemp(prefix="grainlab-db-host-"))
        shutil.chown(self.pg_dir, "postgres", "postgres")

    @property
    def database_url(self) -> str:
        return f"postgresql+psycopg://postgres@{self.db.address}:{PG_PORT}/grainlab"

    @property
    def redis_url(self) -> str:
        return f"redis://{self.db.address}:{REDIS_PORT}/0"

    @property
    def api_url(self) -> str:
        return f"http://{self.api.address}:{API_PORT}"

    def env(self) -> dict[str, str]:
        return stack_env(self.shared, self.queue, self.database_url, self.redis_url, **self.extra_env)

    def _spawn(self, name: str, host: Host, argv: list[str], **kw) -> subprocess.Popen:
        proc = self.net.spawn(host, argv, env=kw.pop("env", None) or self.env(), log=self.logs / f"{name}.log",
                              **kw)
        self.procs[name] = proc
        return proc

    def start_database(self) -> None:
        data = self.pg_dir / "data"
        subprocess.run(["runuser", "-u", "postgres", "--", f"{PG_BIN[-1]}/initdb", "-D", str(data), "-A", "trust",
                        "-U", "postgres", "-E", "UTF8", "--no-sync"], check=True, capture_output=True, timeout=60)
        with open(data / "pg_hba.conf", "a") as hba:
            hba.write(f"host all all {self.subnet} trust\n")   # the test subnet's hosts, no one else
        env = {"PATH": os.environ["PATH"], "LANG": "C.UTF-8"}
        self._spawn("postgres", self.db, [f"{PG_BIN[-1]}/postgres", "-D", str(data), "-h", self.db.address,
                                          "-p", str(PG_PORT), "-k", str(self.pg_dir), "-c", "fsync=off",
                                          "-c", "full_page_writes=off", "-c", "max_connections=200"],
                    env=env, user="postgres")
        self._spawn("redis", self.db, ["redis-server", "--bind", self.db.address, "--port", str(REDIS_PORT),
                                       "--protected-mode", "no", "--save", "", "--appendonly", "no",
                                       "--dir", str(self.pg_dir)], env=env)
        from sqlalchemy import create_engine, text

        admin = self.database_url.rsplit("/", 1)[0] + "/postgres"

        def created() -> bool:
            engine = create_engine(admin, isolation_level="AUTOCOMMIT", connect_args={"connect_timeout": 2})
            try:
                with engine.connect() as conn:
                    conn.execute(text("CREATE DATABASE grainlab"))
                return True
            except Exception:  # noqa: BLE001 - not accepting connections yet
                return False
            finally:
                engine.dispose()

        wait_for(created, 60, "PostgreSQL on the db host")

    def start_api(self, host: Host, port: int = API_PORT, queue: str | None = None, name: str = "api") -> None:
        """uvicorn serving the API on ``host``'s address; ``queue``: another deployment's, on the same servers."""
        env = {**self.env(), "GRAINLAB_QUEUE": queue} if queue else None
        self._spawn(name, host, [sys.executable, "-m", "uvicorn", "api.main:app", "--host", host.address,
                                 "--port", str(port), "--no-proxy-headers"], cwd=ROOT, env=env)

    def start_worker(self, host: Host, queue: str | None = None, name: str | None = None) -> None:
        """A Celery worker on ``host`` (one case at a time), of this cluster's queue or ``queue``."""
        env = {**self.env(), "GRAINLAB_QUEUE": queue} if queue else None
        self._spawn(name or host.name, host, [sys.executable, "-m", "celery", "-A", "workers.app", "worker",
                                              "--loglevel=INFO", "--concurrency=1", "--prefetch-multiplier=1",
                                              "-Q", queue or self.queue, "--hostname", f"{name or host.name}@%h",
                                              "--without-gossip", "--without-mingle"], cwd=ROOT, env=env)

    def start_grainlab(self) -> None:
        """The API on the API host and a worker on each worker host, once every worker is in /api/health."""
        self.start_api(self.api)
        for host in self.workers:
            self.start_worker(host)
        self.wait_workers(self.client, {h.name for h in self.workers})

    def wait_workers(self, client, hosts: set[str]) -> dict:
        """Until the workers of ``hosts`` are those ``client()``'s API lists in /api/health."""
        def every_worker_live():
            try:
                with client() as c:
                    health = c.get("/api/health", timeout=3).json()
            except (httpx.HTTPError, ValueError):
                return None
            names = health.get("workers") or []
            return health if {n.split(":")[0] for n in names} == hosts else None

        return wait_for(every_worker_live, 90, f"the workers of {sorted(hosts)} in /api/health (logs in {self.logs})",
                        step=0.5)

    def client(self, url: str | None = None) -> httpx.Client:
        # from the root namespace, over the bridge; never through a proxy of the machine's environment
        return httpx.Client(base_url=url or self.api_url, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=30,
                            trust_env=False)

    def destroy(self) -> None:
        self.net.destroy()
        shutil.rmtree(self.pg_dir, ignore_errors=True)
