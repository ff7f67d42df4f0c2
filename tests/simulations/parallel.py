"""Running a physics test module's YADE children two at a time.

Each child is single-threaded (``yade -j 1``) and deterministic, so running two at once on
a two-core machine changes no result, only the wall time. Runs that need a specimen or
layer wait for the run that makes it (``after=``), and then go before every run queued
without one: a layer's cases finish soon after it, so the test that reads them does not
wait for the layers queued behind it.
"""

from __future__ import annotations

import heapq
import itertools
import os
import threading
from concurrent.futures import Future
from typing import Any, Callable

PARALLEL = max(1, min(2, os.cpu_count() or 1))
FIRST, LATER = 0, 1   # the queue's two ranks: runs whose input is ready, then fresh runs


class Jobs:
    """A queue of YADE runs, PARALLEL at a time; submit returns a Future (.result() waits)."""

    def __init__(self, workers: int = PARALLEL):
        self.heap: list = []
        self.order = itertools.count()
        self.ready = threading.Condition()
        self.closed = False
        self.threads = [threading.Thread(target=self._work, daemon=True) for _ in range(workers)]
        for t in self.threads:
            t.start()

    def _put(self, rank: int, fn: Callable[..., Any], args: tuple, out: Future) -> None:
        with self.ready:
            if self.closed:
                out.cancel()
                return
            heapq.heappush(self.heap, (rank, next(self.order), fn, args, out))
            self.ready.notify()

    def _work(self) -> None:
        while True:
            with self.ready:
                while not self.heap and not self.closed:
                    self.ready.wait()
                if self.closed:
                    return
                _, _, fn, args, out = heapq.heappop(self.heap)
            if not out.set_running_or_notify_cancel():
                continue
            try:
                out.set_result(fn(*args))
            except BaseException as exc:   # the test that reads the future re-raises it
                out.set_exception(exc)

    def submit(self, fn: Callable[..., Any], *args: Any, after: Future | None = None) -> Future:
        """fn(*args), queued now, or once `after` has succeeded (its failure fails this one too)."""
        out: Future = Future()
        if after is None:
            self._put(LATER, fn, args, out)
            return out

        def start(prev: Future) -> None:
            if prev.cancelled():
                out.cancel()
            elif prev.exception() is not None:
                out.set_exception(prev.exception())
            else:
                self._put(FIRST, fn, args, out)

        after.add_done_callback(start)
        return out

    def close(self) -> None:
        """Cancel what has not started and wait for what runs."""
        with self.ready:
            self.closed = True
            for *_, out in self.heap:
                out.cancel()
            self.heap.clear()
            self.ready.notify_all()
        for t in self.threads:
            t.join()
