"""The ``bvhlab`` command line: one module per command, each with ``register(sub)`` and ``run(args)``."""

from __future__ import annotations

import argparse
import logging
import sys

from bvhlab._version import __version__
from bvhlab.cli import bench, build, compare, data, demo, render, robustness, trace, viz

COMMANDS = (build, trace, demo, bench, render, viz, compare, robustness, data)

#: Exit status of a command that failed on its input or output (argparse's own is 2 too).
EXIT_ERROR = 2


def parser() -> argparse.ArgumentParser:
    top = argparse.ArgumentParser(prog="bvhlab", description=__doc__)
    top.add_argument("--version", action="version", version=f"bvhlab {__version__}")
    top.add_argument("-v", "--verbose", action="store_true", help="log the library's progress")
    sub = top.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.register(sub)
    return top


def main(argv: list[str] | None = None) -> int:
    """Run one command; a bad input or a failed write prints one ``bvhlab: error: ...`` line to
    stderr and returns :data:`EXIT_ERROR` (no traceback)."""
    args = parser().parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING, format="%(message)s"
    )
    try:
        return args.func(args)
    except (ValueError, OSError) as err:
        message = str(err) or type(err).__name__
        print(f"bvhlab: error: {message}", file=sys.stderr)
        return EXIT_ERROR


if __name__ == "__main__":
    sys.exit(main())
