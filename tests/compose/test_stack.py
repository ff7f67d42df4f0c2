"""The compose stack as a user runs it (issue 32), by `make test-compose`: a Docker daemon (started when
none answers, stopped after), base images (the real ones when they can be pulled, else local
stand-ins), the project's image built from the Dockerfile, `docker-compose up`, a study over HTTP and
its dataset, nothing listening in the worker's container while YADE runs, the default token refused in
production; then the same image on PostgreSQL (docker-compose.postgres.yml) with `--scale worker=2` and
a study across both workers; then everything removed.

`make test` skips it (it needs root, dockerd and several minutes): GRAINLAB_TEST_COMPOSE=1 runs it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import time
import uuid
from pathlib import Path

import httpx
import pytest
import xarray as xr

from tests.compose import images
from tests.stack import ROOT, free_port, wait_for

pytestmark = [pytest.mark.skipif(os.environ.get("GRAINLAB_TEST_COMPOSE") != "1",
                                 reason="the compose stack is run by `make test-compose`"),
              pytest.mark.timeout(3600)]
TOKEN = "compose-test-token"
SMALL = {"n_particles": 300, "axial_strain_max": 0.02}
TIMES: dict[str, float] = {}  # each phase's wall time, printed at the end


class Compose:
    """`docker-compose` (v1, or v2's `docker compose`) on this checkout's compose files, as one project."""

    def __init__(self, folder: Path, files: tuple[str, ...] = ("docker-compose.yml",)):
        self.project = f"grainlab-test-{uuid.uuid4().hex[:6]}"
        self.files = [arg for name in files for arg in ("-f", str(ROOT / name))]
        self.port = free_port()
        self.env = {**os.environ, "GRAINLAB_PORT": str(self.port), "GRAINLAB_API_TOKEN": TOKEN,
                    "DOCKER_BUILDKIT": "0", "COMPOSE_DOCKER_CLI_BUILD": "0"}
        self.env = {k: v for k, v in self.env.items()
                    if not k.startswith("GRAINLAB_") or k in ("GRAINLAB_PORT", "GRAINLAB_API_TOKEN")}
        self.log = folder / f"{self.project}.log"
        tool = shutil.which("docker-compose")
        self.argv = [tool] if tool else ["docker", "compose"]

    def command(self, *args: str) -> list[str]:
        """The tool's argv for ``args`` on this project and its files."""
        return [*self.argv, *self.files, "-p", self.project, *args]

    def __call__(self, *args: str, timeout: float = 1800) -> subprocess.CompletedProcess:
        with open(self.log, "a") as log:
            log.write(f"$ docker-compose {' '.join(args)}\n")
            log.flush()
            done = subprocess.run(self.command(*args),
                                  cwd=ROOT, env=self.env, stdout=log, stderr=subprocess.STDOUT, timeout=timeout)
        if done.returncode != 0:
            raise AssertionError(f"docker-compose {' '.join(args)} failed; its output ends:\n{self.tail()}")
        return done

    def container(self, service: str) -> str:
        """The id of the service's (first) container."""
        with open(self.log, "a") as log:
            done = subprocess.run(self.command("ps", "-q", service), cwd=ROOT,
                                  env=self.env, stdout=subprocess.PIPE, stderr=log, text=True, timeout=60, check=True)
        return done.stdout.split()[0]

    def tail(self, lines: int = 40) -> str:
        return "\n".join(self.log.read_text(errors="replace").splitlines()[-lines:])

    def client(self) -> httpx.Client:
        return httpx.Client(base_url=f"http://127.0.0.1:{self.port}", headers={"Authorization": f"Bearer {TOKEN}"},
                            timeout=30, trust_env=False)

    def health(self, workers: int) -> dict:
        def answered():
            try:
                with self.client() as c:
                    r = c.get("/api/health")
            except httpx.HTTPError:
                return None
            body = r.json() if r.status_code == 200 else {}
            return body if len(body.get("workers") or []) == workers else None
        return wait_for(answered, 300, f"the API healthy with {workers} worker(s)", step=2)


def _timed(name: str, started: float) -> None:
    TIMES[name] = round(time.monotonic() - started, 1)


@pytest.fixture(scope="module")
def compose(tmp_path_factory):
    folder = tmp_path_factory.mktemp("compose")
    daemon = images.Daemon(folder)
    started = time.monotonic()
    daemon.start()
    made: list[str] = []
    stack = Compose(folder)
    try:
        _timed("daemon", started)
        started = time.monotonic()
        made = images.base_images(folder)
        _timed("base images", started)
        started = time.monotonic()
        stack("build")
        _timed("build", started)
        started = time.monotonic()
        stack("up", "-d")
        stack.health(workers=1)
        _timed("up", started)
        yield stack
    finally:
        started = time.monotonic()
        try:
            stack("down", "-v", "--rmi", "all", "--remove-orphans", timeout=300)
        except (AssertionError, subprocess.TimeoutExpired) as exc:
            print(f"compose down: {exc}")
        images.remove(made)
        daemon.stop()
        _timed("down", started)
        print("compose test phases (s):", TIMES)


def _study(c: httpx.Client, name: str, grid: list[float]) -> dict:
    r = c.post("/api/studies", json={"name": name, "kind": "triaxial", "base": SMALL,
                                     "sweep": {"grid": {"beta_r": grid}}})
    assert r.status_code == 201, r.text
    return r.json()


def _finished(c: httpx.Client, study_id: int, timeout: float = 900) -> dict:
    return wait_for(lambda: (s := c.get(f"/api/studies/{study_id}").json())["state"] in
                    ("done", "failed", "cancelled") and s, timeout, f"study {study_id} finishing", step=2)


DOCKER_DNS = "0B00007F:"  # 127.0.0.11, where Docker's embedded DNS server listens in every container of a network


def _listening_sockets(container: str) -> list[str]:
    """The container's TCP sockets in the LISTEN state (st 0A), from its /proc/net (no ss in the image), but
    Docker's DNS server: local addresses as /proc shows them (hex, little-endian: 00000000:5208 is 0.0.0.0:21000)."""
    out = images.docker("exec", container, "cat", "/proc/net/tcp", "/proc/net/tcp6", check=True).stdout
    rows = [line.split() for line in out.splitlines() if len(line.split()) > 3]
    return [row[1] for row in rows if row[3] == "0A" and not row[1].startswith(DOCKER_DNS)]


def _running_child(container: str) -> bool:
    return "quiet_launch.py" in images.docker("top", container, "-eo", "pid,args").stdout


def test_a_study_runs_through_the_stack_and_its_dataset_downloads(compose, tmp_path):
    started = time.monotonic()
    worker = compose.container("worker")
    for container in (worker, compose.container("api")):  # the image's own user, not root
        assert images.docker("exec", container, "id", "-un", check=True).stdout.strip() == "grainlab"
    with compose.client() as c:
        study = _study(c, "compose", [0.0, 0.2])
        # YADE's XMLRPC server and Python prompt: nothing listens in the worker's container while a case runs
        wait_for(lambda: _running_child(worker), 600, "a YADE child in the worker container", step=0.2)
        time.sleep(2)  # the launcher would have opened its servers at start-up
        assert _running_child(worker) and _listening_sockets(worker) == []
        final = _finished(c, study["id"])
        assert final["state"] == "done", (final, compose.tail())
        path = tmp_path / "dataset.nc"
        r = c.get(f"/api/studies/{study['id']}/dataset.nc")
        assert r.status_code == 200 and r.content[:4] == b"\x89HDF", r.status_code
        path.write_bytes(r.content)
    with xr.open_dataset(path, engine="netcdf4") as ds:
        assert list(ds["beta_r"].values) == [0.0, 0.2]
        assert float(ds["peak_deviatoric_stress"].min()) > 0
    _timed("first study", started)


@pytest.fixture(scope="module")
def on_postgres(compose, tmp_path_factory):
    """A second project of the same image, with docker-compose.postgres.yml and two workers."""
    stack = Compose(tmp_path_factory.mktemp("compose-postgres"),
                    files=("docker-compose.yml", "docker-compose.postgres.yml"))
    started = time.monotonic()
    try:
        stack("up", "-d", "--scale", "worker=2")
        stack.health(workers=2)
        _timed("up on postgres", started)
        yield stack
    finally:
        try:  # the images go with the first project's down
            stack("down", "-v", "--remove-orphans", timeout=300)
        except (AssertionError, subprocess.TimeoutExpired) as exc:
            print(f"compose down: {exc}")


def test_two_workers_on_postgres_share_a_study(on_postgres):
    started = time.monotonic()
    with on_postgres.client() as c:
        study = _study(c, "compose-scaled", [0.05, 0.1, 0.15, 0.25, 0.3, 0.35])
        final = _finished(c, study["id"])
        assert final["state"] == "done", (final, on_postgres.tail())
        cases = c.get(f"/api/studies/{study['id']}/cases").json()["items"]
    hosts = {a["worker"].split(":")[0] for case in cases for a in case["attempts"] if a["outcome"] == "done"}
    assert len(hosts) == 2, hosts  # each worker container (its own host name) ran some
    # the records are in the postgres service's database
    count = images.docker("exec", on_postgres.container("postgres"), "psql", "-U", "grainlab", "-d", "grainlab", "-tAc",
                          f"SELECT count(*) FROM cases WHERE study_id = {study['id']}", check=True).stdout
    assert int(count) == len(cases) == 6, count
    _timed("scaled study", started)


def test_compose_stop_interrupts_a_case_at_a_checkpoint_and_start_resumes_it(compose):
    """`docker-compose stop worker` (SIGTERM to celery, PID 1, then SIGKILL after stop_grace_period): the
    running case writes a checkpoint and goes back to the queue, not counted as lost; `start` resumes it."""
    started = time.monotonic()
    with compose.client() as c:
        r = c.post("/api/studies", json={"name": "compose-stop", "kind": "triaxial",
                                         "base": {"n_particles": 600, "axial_strain_max": 0.3,
                                                  "shear_renewal_steps": 200}})
        assert r.status_code == 201, r.text
        study = r.json()
        case_id = study["cases"][0]["id"]

        def shearing():
            case = c.get(f"/api/cases/{case_id}").json()
            return case if case["state"] == "running" and (case.get("status") or {}).get("phase") == "shear" \
                and case["progress"] > 0.05 else None
        wait_for(shearing, 900, "the case shearing", step=1)
        t0 = time.monotonic()
        compose("stop", "worker", timeout=120)
        stopped_s = time.monotonic() - t0
        queued = c.get(f"/api/cases/{case_id}").json()
        assert queued["state"] == "queued" and [a["outcome"] for a in queued["attempts"]] == ["interrupted"], queued
        assert "at a checkpoint" in queued["attempts"][0]["reason"], queued
        compose("start", "worker", timeout=120)
        final = _finished(c, study["id"])
        assert final["state"] == "done", (final, compose.tail())
        first, second = c.get(f"/api/cases/{case_id}").json()["attempts"]
    assert (first["outcome"], second["outcome"]) == ("interrupted", "done")
    assert second["resumed_from"]["iteration"] == first["checkpoint"]["iteration"], (first, second)
    assert stopped_s < 25, f"the worker took {stopped_s:.1f} s to stop (the grace period is 25 s)"
    _timed("stop and resume", started)


def test_production_refuses_the_default_token(compose):
    done = subprocess.run(compose.command("run", "--rm", "--no-deps", "-e", "GRAINLAB_ENVIRONMENT=production",
                                          "-e", "GRAINLAB_API_TOKEN=dev-token", "api"),
                          cwd=ROOT, env=compose.env, capture_output=True, text=True, timeout=300)
    assert done.returncode != 0 and "GRAINLAB_API_TOKEN must be set in production" in done.stdout + done.stderr, done
