"""A worker pointed at a database or a broker that does not answer says which address it tried, and
tries again (docs/cluster.md, "The database host cut off"): nothing listens on the port it is given."""

from __future__ import annotations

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
