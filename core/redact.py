"""Secrets out of what is logged or shown: tokens in URLs, configured tokens, YADE's prompt cookie, paths."""

from __future__ import annotations

import logging
import re

from .config import ROOT, Settings

REDACTED = "[redacted]"
TOKEN_IN_URL = re.compile(r"(?i)([?&][\w-]*token=)[^&#\s]*")
YADE_COOKIE = re.compile(r"auth cookie `[^'\s]*'")


def url(text: str) -> str:
    """``text`` with the value of every ``...token=`` query parameter replaced."""
    return TOKEN_IN_URL.sub(rf"\g<1>{REDACTED}", text)


def log_text(text: str, *, settings: Settings) -> str:
    """A YADE log as readers may see it: no tokens, no prompt cookie, paths relative to the data
    directory (and the service's own files relative to its checkout)."""
    for secret in (settings.api_token, settings.read_token):
        if secret:
            text = text.replace(secret, REDACTED)
    text = YADE_COOKIE.sub(f"auth cookie `{REDACTED}'", text)
    for root in sorted({str(settings.data_dir.resolve()), str(settings.data_dir), str(ROOT)}, key=len,
                       reverse=True):  # the longest first: the data directory may lie inside the checkout
        text = re.sub(re.escape(root) + r"(?![\w.-])", ".", text.replace(root + "/", ""))
    return text


class UrlTokens(logging.Filter):
    """Redacts token query parameters from the request lines of an access log (uvicorn's)."""

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.args, tuple):
            record.args = tuple(url(a) if isinstance(a, str) else a for a in record.args)
        elif isinstance(record.msg, str):
            record.msg = url(record.msg)
        return True
