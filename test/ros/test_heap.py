"""The recognizer's malloc settings: frames in mappings of their own, arenas trimmed."""

from __future__ import annotations

import ctypes
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from fd_active_recog.ros.heap import FRAME_MMAP_THRESHOLD, trim_heap

ROOT = Path(__file__).resolve().parents[2]

# One fresh interpreter per case: mallopt changes the process for good. A 640x480 frame is
# allocated and freed once (glibc then raises its dynamic mmap threshold above that size), and the
# next frame's buffer is looked for among the mapped blocks (mallinfo2's hblkhd).
PROBE = textwrap.dedent("""
    import ctypes, json, sys
    sys.path.insert(0, {root!r})
    import numpy as np
    from fd_active_recog.ros.heap import bound_heap_growth

    class MallInfo2(ctypes.Structure):
        _fields_ = [(n, ctypes.c_size_t) for n in
                    ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
                     "fordblks", "keepcost")]

    libc = ctypes.CDLL("libc.so.6")
    libc.mallinfo2.restype = MallInfo2
    bounded = bound_heap_growth() if sys.argv[1] == "bounded" else None
    frame = 640 * 480 * 3
    first = np.ones(frame, np.uint8)
    del first
    before = libc.mallinfo2().hblkhd
    second = np.ones(frame, np.uint8)
    mapped = libc.mallinfo2().hblkhd - before
    mask = np.ones(640 * 480, np.uint8)  # a mask: below the threshold, from the arena
    mask_mapped = libc.mallinfo2().hblkhd - before - mapped
    print(json.dumps({{"bounded": bounded, "frame_mapped": mapped >= frame, "mask_mapped": mask_mapped > 0}}))
""").format(root=str(ROOT))


def _probe(mode: str) -> dict:
    # The allocator's own environment settings would decide the default case: left out.
    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_") and k != "GLIBC_TUNABLES"}
    done = subprocess.run([sys.executable, "-c", PROBE, mode], capture_output=True, text=True, timeout=60, env=env)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def _has_mallinfo2() -> bool:
    try:
        return hasattr(ctypes.CDLL("libc.so.6"), "mallinfo2")  # glibc >= 2.33
    except OSError:
        return False


glibc_only = pytest.mark.skipif(not sys.platform.startswith("linux") or trim_heap() is None or not _has_mallinfo2(),
                                reason="glibc >= 2.33 only")


@glibc_only
def test_a_frame_freed_once_makes_later_frames_arena_memory_by_default():
    # The behaviour the setting exists for; if glibc stops doing this, the setting is moot.
    assert _probe("default")["frame_mapped"] is False


@glibc_only
def test_with_the_bound_frames_stay_mapped_and_masks_do_not():
    out = _probe("bounded")
    assert out == {"bounded": True, "frame_mapped": True, "mask_mapped": False}


def test_threshold_lies_between_a_mask_and_a_frame():
    assert 640 * 480 < FRAME_MMAP_THRESHOLD < 640 * 480 * 3


@glibc_only
def test_trim_reports_its_time():
    ms = trim_heap()
    assert ms is not None and ms >= 0.0
