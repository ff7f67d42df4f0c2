"""The API in-process: a TestClient of a fresh app on the test's database (settings_env)."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient


@pytest.fixture
def client(settings_env):
    from api.main import create_app

    with TestClient(create_app()) as c:
        yield c
