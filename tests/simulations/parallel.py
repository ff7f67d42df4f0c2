"""Running a physics test module's YADE children two at a time.

Each child is single-threaded (``yade -j 1``) and deterministic, so running two at once on
a two-core machine changes no result, only the wall time. Runs that need a specimen or
layer wait for the run that makes it (``after=``).
"""

from __future__ import annotations

import os
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, Callable

PARALLEL = max(1, min(2, os.cpu_count() or 1))


def _copy(src: Future, dst: Future) -> None:
    if src.cancelled():
        dst.cancel()
    elif src.exception() is not None:
        dst.set_exception(src.exception())
    else:
        dst.set_result(src.result())


class Jobs:
    """A queue of YADE runs, PARALLEL at a time; submit returns a Future (.result() waits)."""

    def __init__(self, workers: int = PARALLEL):
        self.pool = ThreadPoolExecutor(max_workers=workers)

    def submit(self, fn: Callable[..., Any], *args: Any, after: Future | None = None) -> Future:
        """fn(*args), queued now, or once `after` has succeeded (its failure fails this one too)."""
        if after is None:
            return self.pool.submit(fn, *args)
        out: Future = Future()

        def start(prev: Future) -> None:
            if prev.cancelled() or prev.exception() is not None:
                _copy(prev, out)
                return
            try:
                self.pool.submit(fn, *args).add_done_callback(lambda f: _copy(f, out))
            except RuntimeError:   # the pool was shut down meanwhile (the module ended)
                out.cancel()

        after.add_done_callback(start)
        return out

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)
