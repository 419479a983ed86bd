"""The `stablegrasp` command: one sub-command per module in this folder.

Each sub-command module defines ``register(subparsers)``, which adds its parser and sets
``func=run`` on it. A :class:`~stablegrasp.errors.UserError` anywhere below becomes one line on stderr
and exit code 2; nothing a user can type produces a traceback.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import os
import sys
from typing import NoReturn

from stablegrasp import __version__
from stablegrasp.errors import UserError

# Modules in this folder, each adding one sub-command (or a group of them, like `real`).
COMMANDS = ("demo", "train", "evaluate", "benchmark", "bench", "scene", "record", "calibrate_entropy", "train_perception", "real")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # argparse's own errors: one line, exit 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="stablegrasp", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"stablegrasp {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"stablegrasp.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"stablegrasp.cli.{name}":
                continue  # a sub-command not built yet
            raise
        module.register(sub)
    _add_set_option(parser)
    return parser


def _add_set_option(parser: argparse.ArgumentParser) -> None:
    """``--set section.key=value`` (repeatable) on every sub-command that takes ``--objects``."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                _add_set_option(child)
    if any("--objects" in action.option_strings for action in parser._actions):
        parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                            help="change one setting of the object set, e.g. heightmap.resolution_m=0.003 (repeatable)")


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco: headless rendering
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch loads: see stablegrasp.policy
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        print(f"stablegrasp {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        if exc.errno != errno.ENAMETOOLONG:
            raise
        # Path.is_file() raises this on any path option; outputs are checked for it before work starts.
        name = str(exc.filename or "")
        print(f"stablegrasp {args.command}: error: file name too long ({len(name)} characters): {name[:40]}...",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
