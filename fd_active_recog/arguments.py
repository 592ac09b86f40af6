"""Command-line argument types, the one-line usage-error parser and the bag recorder's options,
shared by `fd-active-recog` and the `bag_recorder` executable (which has no other command line)."""

from __future__ import annotations

import argparse
import sys

from .config import non_negative, positive


class OneLineParser(argparse.ArgumentParser):
    """Usage errors in the package's error format: one line on stderr, exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        """Print `fd-active-recog: error: ...` and exit 2."""
        where = self.prog.removeprefix("fd-active-recog").strip()
        print(f"fd-active-recog: error: {where + ': ' if where else ''}{message} (see --help)", file=sys.stderr)
        sys.exit(2)


def _number(kind: type, valid, what: str):
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
        if not valid(value):
            raise argparse.ArgumentTypeError(f"must be {what}, got {text}")
        return value

    return parse


positive_int = _number(int, positive, "a positive integer")
nonnegative_int = _number(int, non_negative, "an integer >= 0")
positive_float = _number(float, positive, "a positive finite number")
nonnegative_float = _number(float, non_negative, "a finite number >= 0")


RECORD_HELP = "record camera topics and recognizer outputs as raw CDR"


def add_record_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of `bag record` (and of the `bag_recorder` executable)."""
    p.add_argument("--out", help="bag folder to create (default: fd_bag_<time>)")
    p.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap")
    p.add_argument("--topics", nargs="+", help="TOPIC or TOPIC:pkg/msg/Type (default: camera topics and outputs)")
    p.add_argument("--segment-seconds", type=positive_float, default=1.0,
                   help="close a storage file this often, so a crash loses at most this much")
    p.add_argument("--duration", type=positive_float, help="stop after this many seconds (default: until Ctrl-C)")
    p.add_argument("--reliable", action="store_true",
                   help="reliable QoS on every topic (no drops; matches reliable publishers only)")
    return p
