"""The ``bvhlab`` command line: one module per command, each with ``register(sub)`` and ``run(args)``."""

from __future__ import annotations

import argparse
import sys

import bvhlab
from bvhlab.cli import bench, build, compare, data, demo, render, robustness, trace, viz

COMMANDS = (build, trace, demo, bench, render, viz, compare, robustness, data)


def parser() -> argparse.ArgumentParser:
    top = argparse.ArgumentParser(prog="bvhlab", description=__doc__)
    top.add_argument("--version", action="version", version=f"bvhlab {bvhlab.__version__}")
    sub = top.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.register(sub)
    return top


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except ValueError as err:
        print(f"bvhlab: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
