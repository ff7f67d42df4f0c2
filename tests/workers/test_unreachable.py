"""A worker pointed at a database or a broker that does not answer says which address it tried, and
tries again (docs/cluster.md, "The database host cut off"): nothing listens on the port it is given."""

from __future__ import annotations

import contextlib
import socket
import threading

from tests.stack import Stack, free_port, pg_schema_url, wait_for


def _log(stack: Stack, name: str) -> str:
    return (stack.data_dir / f"{name}.log").read_text(errors="replace")


def test_a_worker_without_its_database_names_the_address_and_tries_again(tmp_path, redis_url):
    port = free_port()
    url = pg_schema_url().replace("127.0.0.1:5432", f"127.0.0.1:{port}")
    stack = Stack(data_dir=tmp_path / "stack", database_url=url, extra_env={"GRAINLAB_HEARTBEAT_S": "1"})
    stack.data_dir.mkdir(parents=True)
    try:
        stack.start_worker()
        tried = f'connection to server at "127.0.0.1", port {port} failed'
        # its sweeps, every other beat, each try the database again
        wait_for(lambda: _log(stack, "worker").count(tried) >= 3, 60, "three tries logged with the address")
    finally:
        stack.stop_all()


def test_a_worker_without_its_broker_names_the_address_and_tries_again(tmp_path):
    port = free_port()
    stack = Stack(data_dir=tmp_path / "stack", redis_url=f"redis://127.0.0.1:{port}/0")
    stack.data_dir.mkdir(parents=True)
    try:
        stack.start_worker()
        wait_for(lambda: f"Cannot connect to redis://:**@127.0.0.1:{port}/0" in _log(stack, "worker")
                 and "Trying again in" in _log(stack, "worker"), 60, "the broker's address and a retry logged")
    finally:
        stack.stop_all()


class CuttableLink:
    """A TCP relay on 127.0.0.1 in front of the suite's PostgreSQL, that the test can cut (every
    connection closed, new ones refused, as while a database restarts) and mend."""

    def __init__(self, upstream: tuple[str, int]):
        self.upstream, self.port = upstream, free_port()
        self._conns: list[socket.socket] = []
        self._lock = threading.Lock()
        self._listener: socket.socket | None = None
        self.mend()

    def mend(self) -> None:
        listener = socket.socket()
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        listener.bind(("127.0.0.1", self.port))
        listener.listen(64)
        self._listener = listener
        threading.Thread(target=self._accept, args=(listener,), daemon=True).start()

    def cut(self) -> None:
        with self._lock:
            listener, self._listener = self._listener, None
            conns, self._conns = self._conns, []
        for s in (listener, *conns):
            if s is not None:
                with contextlib.suppress(OSError):
                    s.shutdown(socket.SHUT_RDWR)
                s.close()

    def _accept(self, listener: socket.socket) -> None:
        while True:
            try:
                client, _ = listener.accept()
                server = socket.create_connection(self.upstream, timeout=5)
            except OSError:
                return  # cut
            with self._lock:
                self._conns += [client, server]
            for a, b in ((client, server), (server, client)):
                threading.Thread(target=self._pump, args=(a, b), daemon=True).start()

    @staticmethod
    def _pump(src: socket.socket, dst: socket.socket) -> None:
        try:
            while data := src.recv(65536):
                dst.sendall(data)
        except OSError:
            pass
        for s in (src, dst):
            with contextlib.suppress(OSError):
                s.shutdown(socket.SHUT_RDWR)


def test_a_worker_that_runs_out_of_patience_leaves_the_case_to_a_sweep(tmp_path, redis_url):
    """Past GRAINLAB_DB_PATIENCE_S with the database still unreachable, the worker gives up storing a
    finished case: the attempt stays running, the result file no row would name goes, and once the
    database is back a sweep takes the attempt for lost and the case runs again, to the end."""
    direct = pg_schema_url()
    link = CuttableLink(("127.0.0.1", 5432))
    relayed = direct.replace("127.0.0.1:5432", f"127.0.0.1:{link.port}")
    stack = Stack(data_dir=tmp_path / "stack", database_url=direct).start_api_alone()
    try:
        stack.start_worker(GRAINLAB_DATABASE_URL=relayed, GRAINLAB_DB_PATIENCE_S="3")
        with stack.client() as c:
            r = c.post("/api/studies", json={"name": "patience", "kind": "triaxial",
                                             "base": {"n_particles": 300, "axial_strain_max": 0.03}})
            assert r.status_code == 201, r.text
            study_id, case_id = r.json()["id"], r.json()["cases"][0]["id"]

            def running():
                attempts = c.get(f"/api/cases/{case_id}").json()["attempts"]
                return attempts and attempts[-1]["outcome"] == "running"

            wait_for(running, 240, "the case running", step=0.2)
            link.cut()
            try:  # the child runs on and ends; storing its result is tried for 3 s, then given up
                wait_for(lambda: "gave up storing case" in _log(stack, "worker"), 240, "the worker giving up")
            finally:
                link.mend()
            final = stack.wait_study(study_id, timeout=300)
            case = c.get(f"/api/cases/{case_id}").json()
    finally:
        stack.stop_all()
        link.cut()
    assert final["state"] == "done", case
    assert [a["outcome"] for a in case["attempts"]] == ["lost", "done"], case["attempts"]
    assert "GRAINLAB_DB_PATIENCE_S" in _log(stack, "worker")
    # only the stored attempt's result is there: the given-up one's file went with it
    folder = stack.data_dir / "results" / f"case-{case_id:08d}"
    assert sorted(p.name for p in folder.glob("*.nc")) == [f"attempt-{case['attempts'][1]['number']:03d}.nc"]
