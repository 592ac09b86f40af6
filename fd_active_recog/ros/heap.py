"""Keeping a long-running node's resident memory flat: glibc malloc settings and trimming.

Measured on the recognizer (docs/ros.md#memory): its Python heap stays flat from episode to
episode, but glibc's allocator does not give back what an episode freed. Camera images and depth
images (0.9-1.2 MB at 640x480) arrive faster than they are freed; once one such buffer has been
returned to the system, glibc raises its mmap threshold above that size, and from then on the
buffers are cut from the arenas, which fragment and only grow. Fixing the threshold keeps frames
in mappings of their own, which go back to the system when freed; smaller buffers (masks,
renders) stay in the arenas, where a verified view's thousand renders cost no page faults, and
`trim_heap` hands the arenas' free pages back between episodes.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import time

M_MMAP_THRESHOLD = -3  # glibc <malloc.h>
FRAME_MMAP_THRESHOLD = 512 * 1024  # below a 640x480 frame (900 kB), above a 640x480 mask (300 kB)


def _glibc():
    # libc.so.6 first: find_library runs ldconfig in a subprocess.
    for name in ("libc.so.6", ctypes.util.find_library("c")):
        try:
            libc = ctypes.CDLL(name) if name else None
        except OSError:
            continue
        # glibc only: musl and macOS have neither call, and their allocators behave otherwise.
        if libc is not None and hasattr(libc, "malloc_trim") and hasattr(libc, "mallopt"):
            libc.malloc_trim.argtypes = [ctypes.c_size_t]
            libc.mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
            return libc
    return None


_LIBC = _glibc()


def bound_heap_growth(mmap_threshold: int = FRAME_MMAP_THRESHOLD) -> bool:
    """Fix glibc's mmap threshold (`mallopt(M_MMAP_THRESHOLD)`, which also stops its dynamic
    growth); True when set, False where the C library is not glibc."""
    return _LIBC is not None and bool(_LIBC.mallopt(M_MMAP_THRESHOLD, int(mmap_threshold)))


def trim_heap() -> float | None:
    """Return the free pages of every malloc arena to the system (glibc `malloc_trim(0)`); the
    milliseconds it took, None where the C library is not glibc."""
    if _LIBC is None:
        return None
    t0 = time.perf_counter()
    _LIBC.malloc_trim(0)
    return (time.perf_counter() - t0) * 1e3
