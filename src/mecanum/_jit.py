"""The compiler of the simulation core: numba's ``njit`` with an on-disk cache.

numba keys a cached function on its own source file only, so a kernel that inlines a kernel
from another module would keep stale machine code after that module changes. The cache
therefore lives in a directory named after a hash of the *kernel modules* (under
``$XDG_CACHE_HOME/mecanum`` or ``~/.cache/mecanum``; see :func:`kernel_sources`): a change
to any of them compiles afresh, a change elsewhere (a figure, the CLI) keeps the cache, and
an unchanged package loads in well under a second. Set ``NUMBA_CACHE_DIR``
to choose the place yourself (then you own its invalidation); ``NUMBA_DISABLE_JIT=1`` runs
the kernels as plain Python (slow, for debugging).
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

import numba

_KERNEL_MARK = re.compile(
    rb"^\s*(from\s+\.+\s+import\s+_jit|from\s+\.+_jit\s+import|from\s+numba|import\s+numba)", re.M
)
_COMPILE_TIME_MODULES = ("layout.py",)
"""Modules without kernels whose values the kernels read at compile time (named layouts)."""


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
    h = hashlib.sha256(numba.__version__.encode())
    for p in kernel_sources(root):
        h.update(p.relative_to(root).as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def _configure_cache() -> None:
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "mecanum"
    numba.config.CACHE_DIR = str(base / f"numba-{source_hash()}")


_configure_cache()


def njit(func=None, *, inline: bool = True, nogil: bool = False, nrt: bool = True):
    """Compile ``func`` in nopython mode with the on-disk cache.

    Kernels are inlined into their compiled callers at numba IR level by default, so the whole
    tick becomes one function; ``inline=False`` for the rare, large ones (a fix update, the
    whole loop). ``nogil=True`` releases the GIL while the function runs, so
    threads run loops in parallel (the batch runner). ``nrt=False`` compiles without numba's
    reference counting: for a function that allocates nothing, whose callees are inlined,
    this removes the atomic reference-count traffic on every state array access, which
    otherwise costs more than the arithmetic of a tick (the simulation loop).
    """
    opts = {"cache": True, "error_model": "numpy"}
    if inline:
        opts["inline"] = "always"
    if nogil:
        opts["nogil"] = True
    if not nrt:
        opts["_nrt"] = False
    if func is None:
        return numba.njit(**opts)
    return numba.njit(**opts)(func)


def cache_is_warm() -> bool:
    """Whether the kernels of this installation are already compiled and cached (or the JIT
    is off): False means the next simulation compiles them first (~15-25 s, once)."""
    if numba.config.DISABLE_JIT:
        return True
    cache = Path(numba.config.CACHE_DIR or "")
    if not str(numba.config.CACHE_DIR or "") or not cache.is_dir():
        return False
    return any(cache.rglob("*.nbi"))
