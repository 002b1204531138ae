"""`graspdemo` command line: one sub-command per module in graspdemo.commands."""

from __future__ import annotations

import argparse
import importlib
import sys

# Each module defines register(subparsers) and sets `func` on the parser it adds.
COMMAND_MODULES = (
    "graspdemo.commands.demo",
    "graspdemo.commands.ik",
    "graspdemo.commands.calibrate",
    "graspdemo.commands.paper",
    "graspdemo.commands.perception",
    "graspdemo.commands.dataset",
    "graspdemo.commands.run",
    "graspdemo.commands.throughput",
    "graspdemo.commands.soak",
    "graspdemo.commands.grasp_bench",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="graspdemo", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:  # bad input: one clear line, no traceback
        print(f"graspdemo {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
