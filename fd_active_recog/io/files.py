"""Writing files so that a failed or interrupted write never destroys the previous file, and
reading back the manifest that this package's .npz files carry."""

from __future__ import annotations

import json
import os
import stat
import tempfile
from pathlib import Path

import numpy as np


def save_npz_atomically(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    """An .npz written to a temporary name beside the target, synced, then renamed over it."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        # mkstemp makes the file private (0600); these files are shared like any written with
        # open(): keep the old file's mode, else the umask's.
        os.chmod(tmp, stat.S_IMODE(target.stat().st_mode) if target.is_file() else 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read_npz_manifest(npz, path: Path, error: type[Exception], kind: str, format_name: str, format_version: int,
                      remedy: str) -> dict:
    """The JSON manifest of an open .npz written by this package, checked for presence, format
    name and version; anything else is an `error` naming the file as not a `kind`. Decoding
    errors (ValueError) are the caller's to report as corruption."""
    if "manifest" not in npz.files:
        raise error(f"{path} is not an fd_active_recog {kind} (no manifest)")
    raw = npz["manifest"]
    if raw.dtype != np.uint8 or raw.ndim != 1:
        raise error(f"{path} is not an fd_active_recog {kind} (unreadable manifest)")
    manifest = json.loads(raw.tobytes().decode())
    if not isinstance(manifest, dict) or manifest.get("format") != format_name:
        raise error(f"{path} is not an fd_active_recog {kind}")
    version = manifest.get("format_version")
    if type(version) is not int or version != format_version:
        raise error(f"{path} has {kind} format version {version!r}, this build reads version {format_version}: "
                    f"{remedy}")
    return manifest


def _umask() -> int:
    # Linux reports it without changing it; os.umask would, for a moment, for every thread.
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
