"""The suite's stack helpers: devkit's throwaway stack, and the suite's PostgreSQL."""

from __future__ import annotations

import os

from devkit.stack import REDIS_URL, ROOT, TOKEN, Stack, free_port, stack_env, wait_for

PG_URL = os.environ.get("GRAINLAB_TEST_PG_URL", "postgresql+psycopg://postgres@127.0.0.1:5432/test")

__all__ = ["PG_URL", "REDIS_URL", "ROOT", "TOKEN", "Stack", "free_port", "stack_env", "wait_for"]
