"""The compiler of the kernels: numba's ``njit`` with an on-disk cache where numba runs, the
same functions as plain Python + NumPy everywhere else (one source).

The backend is decided once, when this module is imported (:func:`backend`):

- ``"numba"``: numba imports and its JIT is on. Kernels are compiled, on first use or ahead
  of time (:func:`mecanum.precompile.precompile`), into an on-disk cache;
- ``"python"``: numba is not installed (no wheels: 32-bit ARM such as the roboRIO, a Python
  newer than numba supports), fails to import, ``NUMBA_DISABLE_JIT=1``, or
  ``MECANUM_BACKEND=python``. The decorators below then return the function unchanged and
  the kernels run as Python on NumPy arrays: the same arithmetic in the same order.

numba keys a cached function on its own source file only, so a kernel that inlines a kernel
from another module would keep stale machine code after that module changes. The cache
therefore lives in a directory named after a hash of the *kernel modules* (under
``$XDG_CACHE_HOME/mecanum`` or ``~/.cache/mecanum``; see :func:`kernel_sources`): a change
to any of them compiles afresh, a change elsewhere (a figure, the CLI) keeps the cache.
Set ``NUMBA_CACHE_DIR`` to choose the place yourself (then you own its invalidation);
``MECANUM_BACKEND=numba`` makes a missing numba an error instead of a fall-back.
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

from .errors import MecanumError

_KERNEL_MARK = re.compile(
    rb"^\s*(from\s+\.+\s+import\s+_jit|from\s+\.+_jit\s+import|from\s+numba|import\s+numba)", re.M
)
_COMPILE_TIME_MODULES = ("layout.py",)
"""Modules without kernels whose values the kernels read at compile time (named layouts)."""

BACKENDS = ("numba", "python")


def _load_numba():
    """(numba module or None, why not as a short phrase)."""
    want = os.environ.get("MECANUM_BACKEND", "").strip().lower()
    if want and want not in BACKENDS:
        raise MecanumError(f"MECANUM_BACKEND: expected 'numba' or 'python', got {want!r}")
    if want == "python":
        return None, "MECANUM_BACKEND=python"
    try:
        import numba
        import numba.extending
    except Exception as exc:  # ImportError, or a numba built for another numpy
        if want == "numba":
            raise MecanumError(
                f"MECANUM_BACKEND: numba was asked for but does not import ({exc})"
            ) from exc
        return None, "numba not installed" if isinstance(exc, ImportError) else "numba failed"
    if numba.config.DISABLE_JIT:
        return None, "NUMBA_DISABLE_JIT=1"
    return numba, ""


_numba, _WHY_PYTHON = _load_numba()

COMPILED = _numba is not None
"""True when the kernels are compiled by numba, False when they run as Python."""


def backend() -> str:
    """``"numba"`` (compiled kernels) or ``"python"`` (the same kernels as Python + NumPy)."""
    return "numba" if COMPILED else "python"


def backend_description() -> str:
    """One line: the backend, numba's version or why it is not used."""
    if COMPILED:
        return f"numba {_numba.__version__}"
    return f"python ({_WHY_PYTHON})"


def kernel_sources(root: Path | None = None) -> list[Path]:
    """The source files whose contents reach compiled code: every module that uses the
    compiler (imports this module or numba) and the layouts the kernels read as constants."""
    root = Path(__file__).resolve().parent if root is None else Path(root)
    return [
        p
        for p in sorted(root.rglob("*.py"))
        if p.name in _COMPILE_TIME_MODULES or _KERNEL_MARK.search(p.read_bytes())
    ]


def source_hash(root: Path | None = None) -> str:
    """Hash of numba's version and the kernel sources under ``root`` (the package)."""
    root = Path(__file__).resolve().parent if root is None else Path(root)
    h = hashlib.sha256((_numba.__version__ if COMPILED else "python").encode())
    for p in kernel_sources(root):
        h.update(p.relative_to(root).as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path | None:
    """Where the compiled kernels are cached (None on the Python backend)."""
    if not COMPILED:
        return None
    return Path(_numba.config.CACHE_DIR)


def _configure_cache() -> None:
    if not COMPILED or os.environ.get("NUMBA_CACHE_DIR"):
        return
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "mecanum"
    _numba.config.CACHE_DIR = str(base / f"numba-{source_hash()}")


_configure_cache()


def njit(func=None, *, inline: bool = True, nogil: bool = False, nrt: bool = True):
    """Compile ``func`` in nopython mode with the on-disk cache (on the Python backend:
    ``func`` itself).

    Kernels are inlined into their compiled callers at numba IR level by default, so the whole
    tick becomes one function; ``inline=False`` for the rare, large ones (a fix update, the
    whole loop). ``nogil=True`` releases the GIL while the function runs, so
    threads run loops in parallel (the batch runner). ``nrt=False`` compiles without numba's
    reference counting: for a function that allocates nothing, whose callees are inlined,
    this removes the atomic reference-count traffic on every state array access, which
    otherwise costs more than the arithmetic of a tick (the simulation loop).
    """
    if not COMPILED:
        return (lambda f: f) if func is None else func
    opts = {"cache": True, "error_model": "numpy"}
    if inline:
        opts["inline"] = "always"
    if nogil:
        opts["nogil"] = True
    if not nrt:
        opts["_nrt"] = False
    if func is None:
        return _numba.njit(**opts)
    return _numba.njit(**opts)(func)


def overload(target):
    """numba's ``overload`` of the Python function ``target`` (which dispatches by the
    record's type in Python): on the Python backend a decorator that registers nothing,
    since ``target`` itself runs."""
    if COMPILED:
        return _numba.extending.overload(target)
    return lambda impl: impl


def is_array_type(t) -> bool:
    """Whether the numba type ``t`` (seen by an overload) is an array."""
    return COMPILED and isinstance(t, _numba.types.Array)


def _copied(value):
    """``value`` with every array in it (inside tuples and named tuples too) copied."""
    if hasattr(value, "copy") and hasattr(value, "dtype"):
        return value.copy()
    if isinstance(value, tuple):
        items = [_copied(v) for v in value]
        return type(value)(*items) if hasattr(value, "_fields") else tuple(items)
    return value


def compile_for(func, args: tuple) -> bool:
    """Compile (or load from the cache) the specialisation of the compiled ``func`` for
    arguments like ``args``, then call it once on copies of them (the state passed is
    not touched): the dispatcher's first call types a structured array in Python, which
    took milliseconds, so the caller's first real call would be slow. Returns True when it
    had to be compiled (it was not cached), False when it was loaded, already there, or on
    the Python backend (where nothing is called)."""
    if not COMPILED:
        return False
    sig = tuple(_numba.typeof(a) for a in args)
    before = sum(func.stats.cache_misses.values())
    if sig not in func.overloads:
        func.compile(sig)
    func(*_copied(args))
    return sum(func.stats.cache_misses.values()) > before


def warm(what: str, calls, stream=None) -> float:
    """Compile every ``(func, args)`` of ``calls`` (:func:`compile_for`); when any had to be
    compiled, say so on ``stream`` (default stderr) in one line with the time it took.
    Returns the seconds spent."""
    import sys
    import time

    t0 = time.perf_counter()
    fresh = [compile_for(f, a) for f, a in calls]
    dt = time.perf_counter() - t0
    if any(fresh):
        print(
            f"mecanum: compiled {what} in {dt:.1f} s (once per installation; "
            f"'mecanum precompile' does it ahead of time)",
            file=sys.stderr if stream is None else stream,
            flush=True,
        )
    return dt


def cache_is_warm() -> bool:
    """Whether the kernels of this installation are already compiled and cached (or run
    as Python): False means the next simulation compiles them first (~15-25 s, once)."""
    if not COMPILED:
        return True
    cache = Path(_numba.config.CACHE_DIR or "")
    if not str(_numba.config.CACHE_DIR or "") or not cache.is_dir():
        return False
    return any(cache.rglob("*.nbi"))
