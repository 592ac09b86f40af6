"""Reading YAML files and parameter blocks, with errors that name the file or key and what it should be."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .errors import ConfigError, FdError


def yaml_error_line(exc: yaml.YAMLError) -> str:
    """pyyaml's several-line message as one line: the problem and where it is."""
    problem = getattr(exc, "problem", None)
    mark = getattr(exc, "problem_mark", None)
    if problem and mark is not None:
        return f"{problem} at line {mark.line + 1}, column {mark.column + 1}"
    return " ".join(str(exc).split())


def read_yaml(path: str | Path, error: type[FdError], what: str) -> Any:
    """First non-empty YAML document of a file; a missing or malformed file raises `error`.

    More documents may follow: `ros2 topic echo` ends each message with `---`.
    """
    p = Path(path)
    if not p.is_file():
        raise error(f"{what} not found: {p}")
    try:
        docs = [d for d in yaml.safe_load_all(p.read_text()) if d is not None]
    except yaml.YAMLError as exc:
        raise error(f"{what} {p} is not valid YAML: {yaml_error_line(exc)}") from None
    except UnicodeDecodeError:
        raise error(f"{what} {p} is not a text file") from None
    return docs[0] if docs else None


def read_param_block(path: str | Path, block: str) -> Any:
    """The `block:` mapping of a parameter YAML file (or the whole file when it has no such key)."""
    doc = read_yaml(path, ConfigError, "parameter file") or {}
    if not isinstance(doc, dict):
        raise ConfigError(f"parameter file {path} must hold a mapping")
    return doc.get(block, doc)


def params_from_mapping(cls: type, doc: Any, where: str, **nested: Callable[[Any], Any]) -> Any:
    """A parameter dataclass from a parsed mapping, every value checked against its default's type.

    `nested` parses the fields that are themselves parameter blocks. Unknown keys, values of the
    wrong type and NaN are a ConfigError naming `where` and the key.
    """
    if doc is None:
        doc = {}
    if not isinstance(doc, dict):
        raise ConfigError(f"{where} must be a mapping of parameters, got {type(doc).__name__}")
    known = {f.name: f for f in dataclasses.fields(cls) if f.init}
    values = {}
    for key, value in doc.items():
        if key not in known:
            raise ConfigError(f"unknown {where} parameter {key!r} (known: {', '.join(sorted(known))})")
        if key in nested:
            values[key] = nested[key](value)
            continue
        f = known[key]
        default = f.default if f.default is not dataclasses.MISSING else (
            f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
        values[key] = checked_value(value, default, f"{where}.{key}")
    try:
        return cls(**values)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from None


def checked_value(value: Any, default: Any, name: str) -> Any:
    """`value` converted to the type of `default` (int -> float allowed); ConfigError naming `name`."""
    def wrong(kind: str) -> ConfigError:
        return ConfigError(f"{name} must be {kind}, got {value!r}")

    if default is None:
        return value
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise wrong("true or false")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int | float) or not float(value).is_integer():
            raise wrong("a whole number")
        return int(value)
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, int | float) or math.isnan(value):
            raise wrong("a number")
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise wrong("a string")
        return value
    if isinstance(default, list | tuple):
        if not isinstance(value, list | tuple):
            raise wrong("a list")
        return value
    return value


# Range rules for checked values (node parameters, command-line numbers).
def finite_vector(n: int) -> Callable[[Any], bool]:
    """A rule: `n` finite numbers (booleans are not numbers here)."""
    def valid(v) -> bool:
        if not isinstance(v, list | tuple) or len(v) != n or any(isinstance(x, bool) for x in v):
            return False
        try:
            return bool(np.isfinite(np.asarray(v, dtype=float)).all())
        except (TypeError, ValueError):
            return False

    return valid


def nonzero_vector(v) -> bool:
    """A rule: three finite numbers, not all zero (a direction)."""
    return finite_vector(3)(v) and bool(np.linalg.norm(np.asarray(v, dtype=float)) > 0)


def positive(v) -> bool:
    """A rule: a finite number > 0."""
    return math.isfinite(v) and v > 0


def non_negative(v) -> bool:
    """A rule: a finite number >= 0."""
    return math.isfinite(v) and v >= 0
