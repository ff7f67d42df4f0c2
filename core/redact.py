"""Secrets out of what is logged or shown: tokens in URLs."""

from __future__ import annotations

import logging
import re

REDACTED = "[redacted]"
TOKEN_IN_URL = re.compile(r"(?i)([?&][\w-]*token=)[^&#\s]*")


def url(text: str) -> str:
    """``text`` with the value of every ``...token=`` query parameter replaced."""
    return TOKEN_IN_URL.sub(rf"\g<1>{REDACTED}", text)


class UrlTokens(logging.Filter):
    """Redacts token query parameters from the request lines of an access log (uvicorn's)."""

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.args, tuple):
            record.args = tuple(url(a) if isinstance(a, str) else a for a in record.args)
        elif isinstance(record.msg, str):
            record.msg = url(record.msg)
        return True
