"""Where the package's files are: bundled config (checkout, ament share or Python prefix) and the cache."""

from __future__ import annotations

import os
import sys
from pathlib import Path

PACKAGE = "fd_active_recog"
# The checkout (or source tree) that holds this package; its config/ wins over any install's.
SOURCE_ROOT = Path(__file__).resolve().parent.parent


def installed_file(folder: str, name: str) -> Path:
    """A bundled data file `folder/name` (config/, sim/): the checkout's, else the share folder of the
    install that holds this package (ament index, i.e. a colcon or ROS install), else the Python
    prefix's. Where none has it, the path it would have in the last of these."""
    local = SOURCE_ROOT / folder / name
    if local.is_file():
        return local
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory(PACKAGE)))
    except (ImportError, LookupError, OSError, ValueError):
        pass
    # A colcon install lays out <prefix>/lib/pythonX.Y/site-packages/fd_active_recog next to
    # <prefix>/share/fd_active_recog, with or without the ament index on the environment.
    for parent in Path(__file__).resolve().parents:
        candidates.append(parent / "share" / PACKAGE)
    candidates.append(Path(sys.prefix) / "share" / PACKAGE)
    for share in candidates:
        if (share / folder / name).is_file():
            return share / folder / name
    return candidates[-1] / folder / name


def installed_config(name: str) -> Path:
    """A bundled config file (config/NAME), found as `installed_file` finds it."""
    return installed_file("config", name)


def default_config_path() -> Path:
    """The bundled default objects (config/objects.yaml)."""
    return installed_config("objects.yaml")


def cache_dir() -> Path:
    """Where generated databases and demo outputs live (never inside the repository)."""
    base = os.environ.get("FD_ACTIVE_RECOG_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), PACKAGE
    )
    return Path(base)
