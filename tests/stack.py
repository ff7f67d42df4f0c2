"""The suite's stack helpers: devkit's throwaway stack and its PostgreSQL schemas."""

from __future__ import annotations

from devkit.stack import PG_URL, REDIS_URL, ROOT, TOKEN, Stack, free_port, pg_schema_url, stack_env, wait_for

__all__ = ["PG_URL", "pg_schema_url", "REDIS_URL", "ROOT", "TOKEN", "Stack", "free_port", "stack_env", "wait_for"]
