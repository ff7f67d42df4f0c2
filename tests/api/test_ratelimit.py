"""The rate limits over two real API processes sharing one Redis, and without a Redis that answers."""

from __future__ import annotations

import asyncio
import logging
import time
import uuid

import httpx
import pytest

from api.ratelimit import TIMEOUT_S, SharedLimits, per_minute
from tests.stack import TOKEN, Stack, free_port

SPEC = {"name": "limit", "kind": "triaxial", "base": {"n_particles": 300}}


@pytest.fixture(scope="module")
def pair(tmp_path_factory, redis_url):
    """Two API processes of one deployment (one queue, one database), each on its own port:
    6 submissions a minute per token, 3 failed authentications a minute per address."""
    root = tmp_path_factory.mktemp("ratelimit")
    queue, database = f"test-{uuid.uuid4().hex[:10]}", f"sqlite:///{root / 'grainlab.sqlite'}"
    env = {"GRAINLAB_RATE_LIMIT_PER_MIN": "6", "GRAINLAB_AUTH_FAILURES_PER_MIN": "3"}
    stacks = []
    try:
        for name in ("a", "b"):  # one after the other: the first creates the database's schema
            stacks.append(Stack(data_dir=root / name, database_url=database, queue=queue,
                                extra_env=env).start_api_alone())
        yield stacks
    finally:
        for s in stacks:
            s.stop_all()
        from tests.conftest import _drop_queue

        _drop_queue(queue)


def _from(address: str) -> httpx.Client:
    """A client whose connections leave from ``address`` (any 127.x.y.z reaches a loopback server)."""
    return httpx.Client(transport=httpx.HTTPTransport(local_address=address), timeout=30)


def test_two_api_processes_share_one_submission_limit(pair):
    a, b = pair
    codes: dict[str, list[int]] = {"a": [], "b": []}
    with _from("127.0.0.1") as c:
        for i in range(6):  # alternately: counted per process, each would let its 6 in, 12 in all
            for name, stack in (("a", a), ("b", b)):
                r = c.post(f"{stack.url}/api/studies", json={**SPEC, "name": f"shared {i}"},
                           headers={"Authorization": f"Bearer {TOKEN}"})
                codes[name].append(r.status_code)
                if r.status_code == 429:
                    limited = r
    assert codes["a"].count(201) + codes["b"].count(201) == 6, codes
    assert codes["a"][3:] == [429] * 3 and codes["b"][3:] == [429] * 3, codes
    assert 1 <= int(limited.headers["retry-after"]) <= 60 and "at most 6 a minute per token" in limited.json()["detail"]


def test_failed_authentications_count_across_processes(pair):
    a, b = pair
    with _from("127.0.0.3") as c:
        wrong = {"Authorization": "Bearer guess"}
        codes = [c.post(f"{s.url}/api/studies/1/cancel", headers=wrong).status_code for s in (a, b, a)]
        assert codes == [401, 401, 401]
        # the fourth guess, at either process, is refused unread; so is the right token
        for stack in (b, a):
            refused = c.get(f"{stack.url}/api/studies", headers={"Authorization": f"Bearer {TOKEN}"})
            assert refused.status_code == 429 and "at most 3 a minute" in refused.json()["detail"]
            assert 1 <= int(refused.headers["retry-after"]) <= 60
    with _from("127.0.0.4") as c:  # another address has its own window
        assert c.get(f"{a.url}/api/studies", headers={"Authorization": f"Bearer {TOKEN}"}).status_code == 200


def test_without_redis_each_process_counts_alone(caplog):
    """Redis refusing connections: the limit holds, counted in this process, and no request waits long."""
    limits = SharedLimits(f"redis://127.0.0.1:{free_port()}/0", f"test-{uuid.uuid4().hex[:10]}")
    item = per_minute(3)

    async def burst() -> list[tuple[int, float]]:
        out = []
        for _ in range(4):
            started = time.monotonic()
            out.append((await limits.hit(item, "someone"), time.monotonic() - started))
        return out

    with caplog.at_level(logging.WARNING, logger="grainlab.api"):
        answers = asyncio.run(burst())
    assert [wait > 0 for wait, _ in answers] == [False, False, False, True]
    assert 1 <= answers[-1][0] <= 60
    assert all(took < 2 * TIMEOUT_S for _, took in answers), answers
    assert sum("Redis does not answer" in r.getMessage() for r in caplog.records) == 1  # once, not per request


def test_a_rate_a_minute_is_one_window():
    assert (per_minute(30).amount, per_minute(30).get_expiry()) == (30, 60)
    assert (per_minute(0.5).amount, per_minute(0.5).get_expiry()) == (1, 120)
    assert (per_minute(2.5).amount, per_minute(2.5).get_expiry()) == (2, 48)
    assert per_minute(0) is None
