"""Process-level helpers for the entry points."""

from __future__ import annotations

import ctypes
import ctypes.util

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3


def tune_allocator(mmap_threshold: int = 32 << 20, trim_threshold: int = 1 << 30) -> bool:
    """Keeps glibc from returning large freed blocks to the OS after every env step.

    A batched step allocates a few MB of fresh tensors; with glibc's defaults, blocks above
    128 KiB are ``mmap``-ed and unmapped when freed, so every step pays page faults on fresh
    pages. Raising both thresholds lets the allocator reuse the memory. The entry points
    (train, evaluate, bench) call this; a library user may too. Returns False where glibc's
    ``mallopt`` is unavailable (nothing changes then).
    """
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    return bool(mallopt(_M_MMAP_THRESHOLD, mmap_threshold)) and bool(
        mallopt(_M_TRIM_THRESHOLD, trim_threshold)
    )
