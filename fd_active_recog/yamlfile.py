"""Reading YAML files with errors that name the file and what it should have been."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from .errors import FdError


def read_yaml(path: str | Path, error: type[FdError], what: str) -> Any:
    """Parsed YAML document; a missing or malformed file raises `error` naming `what`."""
    p = Path(path)
    if not p.is_file():
        raise error(f"{what} not found: {p}")
    try:
        return yaml.safe_load(p.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise error(f"{what} {p} is not valid YAML: {exc}") from None
