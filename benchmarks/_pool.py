"""The fuzzers' harness: spawned worker processes, one case at a time each, a per-case timeout.

A worker is ``target(conn, *args)``: it sends ``"ready"`` once set up, then answers every index
it receives with ``(outcome, detail)`` until it receives ``None``. Workers are spawned, not
forked: a fork of a process with threads (a pytest worker that ran a dask cluster, numba's
compiler) can deadlock in the child on a lock held at the fork.
"""

from __future__ import annotations

import multiprocessing as mp
import time
from collections.abc import Callable, Sequence

READY_TIMEOUT_S = 1800.0
"""Longest a worker may take to get ready (it compiles every kernel on an empty cache)."""


class Slot:
    """One worker process and the case it is running (``index``, None when idle)."""

    def __init__(self, target: Callable, args: Sequence[object]) -> None:
        self.target, self.args = target, tuple(args)
        self.start()

    def start(self) -> None:
        ctx = mp.get_context("spawn")
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=self.target, args=(child, *self.args), daemon=True)
        self.proc.start()
        if not self.conn.poll(READY_TIMEOUT_S) or self.conn.recv() != "ready":
            raise RuntimeError("fuzz worker did not start")
        self.index: int | None = None
        self.t0 = 0.0

    def submit(self, index: int) -> None:
        self.index, self.t0 = index, time.monotonic()
        self.conn.send(index)

    def restart(self) -> None:
        self.proc.kill()
        self.proc.join()
        self.start()

    def close(self) -> None:
        try:
            self.conn.send(None)
            self.proc.join(timeout=5)
        except (OSError, ValueError):
            pass
        if self.proc.is_alive():
            self.proc.kill()


def run_cases(
    slots: Sequence[Slot],
    indices: Sequence[int],
    timeout: float,
    record: Callable[[int, str, str], None],
) -> None:
    """Run every case of ``indices`` on the workers; ``record(index, outcome, detail)`` for
    each answer, ``"traceback"`` for a worker that died (it is restarted), ``"hang"`` for
    one that did not answer within ``timeout`` s (it is killed and restarted)."""
    todo = list(indices)
    todo.reverse()
    while todo or any(s.index is not None for s in slots):
        for s in slots:
            if s.index is None and todo:
                s.submit(todo.pop())
        for s in slots:
            index = s.index
            if index is None:
                continue
            if s.conn.poll(0.01):
                try:
                    outcome, detail = s.conn.recv()
                except EOFError:  # the worker died (a crash in compiled code)
                    outcome, detail = "traceback", f"worker died (exit {s.proc.exitcode})"
                    s.proc.join()
                    s.start()
                s.index = None
                record(index, outcome, detail)
            elif not s.proc.is_alive():
                record(index, "traceback", f"worker died (exit {s.proc.exitcode})")
                s.start()
            elif time.monotonic() - s.t0 > timeout:
                record(index, "hang", f"no answer within {timeout:g} s")
                s.restart()
