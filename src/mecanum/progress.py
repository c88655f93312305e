"""What long work tells its user while it runs: message lines and progress bars on stderr.

A :class:`Reporter` is passed to the long commands (``reproduce``, ``compare``, ``sweep``,
``tune``) as their ``progress`` argument. It writes

- **lines** (:meth:`Reporter.say`): one message per line, e.g. "compiling kernels (first
  run only)";
- **bars** (:meth:`Reporter.bar`): ``label [#######.......] 7/15  12 s, ~9 s left``. On a
  terminal the bar redraws itself in place (carriage return); elsewhere (a log file, CI) it
  writes a plain line at most every :data:`PLAIN_EVERY_S` seconds and at the end, so a log
  does not fill with redraws.

``Reporter(quiet=True)`` (the command line's ``--quiet``) writes nothing. Library functions
also accept a plain callable ``progress(message)`` (the older interface) or ``None``;
:func:`as_reporter` turns either into a reporter, so they need not care which they got.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

from .errors import MecanumError

PLAIN_EVERY_S = 10.0
"""Minimum seconds between two plain (non-terminal) bar lines."""

WIDTH = 24
"""Characters of the bar between its brackets."""


def _seconds(s: float) -> str:
    if s < 90:
        return f"{s:.0f} s"
    if s < 5400:
        return f"{s / 60:.1f} min"
    return f"{s / 3600:.1f} h"


class Bar:
    """A progress bar over ``total`` steps; use as a context manager, call :meth:`step`."""

    def __init__(self, reporter: Reporter, total: int, label: str) -> None:
        self._r = reporter
        self.total = max(int(total), 0)
        self.label = label
        self.done = 0
        self._start = time.monotonic()
        self._last_plain = -float("inf")
        self._drawn = False

    def __enter__(self) -> Bar:
        self._draw(final=False)
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def step(self, n: int = 1, note: str = "") -> None:
        """``n`` more steps done; ``note`` (e.g. the row just finished) is shown after the bar."""
        self.done = min(self.done + int(n), self.total) if self.total else self.done + int(n)
        self._draw(final=False, note=note)

    def close(self) -> None:
        """The final state of the bar, on its own line."""
        if self._drawn is None:
            return
        self._draw(final=True)
        self._drawn = None  # type: ignore[assignment]

    def text(self, note: str = "") -> str:
        """The bar as one line of text (no carriage return)."""
        elapsed = time.monotonic() - self._start
        frac = self.done / self.total if self.total else 1.0
        filled = round(WIDTH * frac)
        eta = ""
        if 0 < self.done < self.total:
            eta = f", ~{_seconds(elapsed / self.done * (self.total - self.done))} left"
        line = (
            f"{self.label} [{'#' * filled}{'.' * (WIDTH - filled)}] {self.done}/{self.total}"
            f"  {_seconds(elapsed)}{eta}"
        )
        return f"{line}  {note}" if note else line

    def _draw(self, final: bool, note: str = "") -> None:
        r = self._r
        if r.quiet or self._drawn is None:
            return
        if r.interactive:
            r.stream.write("\r" + self.text(note).ljust(r.last_width))
            r.last_width = len(self.text(note))
            if final:
                r.stream.write("\n")
            r.stream.flush()
            self._drawn = True
            return
        now = time.monotonic()
        if final or now - self._last_plain >= PLAIN_EVERY_S:
            if final and self._drawn and self.done == self._plain_done:
                return  # the last plain line already said it
            r.stream.write(self.text(note) + "\n")
            r.stream.flush()
            self._last_plain = now
            self._plain_done = self.done
            self._drawn = True

    _plain_done = -1


class Reporter:
    """Lines and bars on ``stream`` (default: stderr); nothing at all when ``quiet``."""

    def __init__(self, stream: TextIO | None = None, quiet: bool = False) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.quiet = bool(quiet)
        isatty = getattr(self.stream, "isatty", None)
        self.interactive = bool(isatty()) if callable(isatty) else False
        self.last_width = 0

    def __call__(self, message: str) -> None:
        self.say(message)

    def say(self, message: str) -> None:
        """One message on its own line."""
        if self.quiet:
            return
        if self.interactive and self.last_width:
            self.stream.write("\n")
            self.last_width = 0
        self.stream.write(f"{message}\n")
        self.stream.flush()

    def bar(self, total: int, label: str) -> Bar:
        """A progress bar over ``total`` steps."""
        return Bar(self, total, label)


class _Lines(Reporter):
    """A reporter over a plain ``progress(message)`` callable: bars become occasional lines."""

    def __init__(self, fn: Callable[[str], None]) -> None:
        super().__init__(stream=_CallableStream(fn))


class _CallableStream:
    def __init__(self, fn: Callable[[str], None]) -> None:
        self._fn = fn

    def write(self, text: str) -> None:
        text = text.rstrip("\n")
        if text:
            self._fn(text)

    def flush(self) -> None:
        pass


def as_reporter(progress: Reporter | Callable[[str], None] | None) -> Reporter:
    """A :class:`Reporter` for any ``progress`` argument: a reporter, a callable, or None
    (quiet)."""
    if isinstance(progress, Reporter):
        return progress
    if progress is None:
        return Reporter(quiet=True)
    if not callable(progress):
        raise MecanumError(
            f"progress: expected a Reporter, a callable(str) or None, got {progress!r:.60}"
        )
    return _Lines(progress)


def compiling_notice(progress: Reporter | Callable[[str], None] | None) -> None:
    """Say "compiling kernels (first run only)" when the compiled kernels are not cached yet
    (the first run of an installation takes ~15-25 s longer, with no other output)."""
    from . import _jit

    if not _jit.cache_is_warm():
        as_reporter(progress).say(
            "compiling kernels (first run only; cached for the next runs, ~15-25 s)"
        )
