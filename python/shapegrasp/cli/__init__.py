"""The ``shapegrasp`` command: parses arguments, calls the public API, prints.

Every command takes ``--json`` (one JSON document on stdout) and, where a picture helps,
``--plot FILE``. Errors in the input are one line on stderr and exit status 2; an internal
error is exit status 1 with a pointer to ``--debug`` for the traceback.
"""

from __future__ import annotations

import sys
import traceback
import warnings
from collections.abc import Sequence

from ..errors import ShapeGraspError
from ._common import UsageError, check_outputs
from .parser import build_parser
from .scene import cmd_complete, cmd_grasp, cmd_scene
from .shapes import (
    cmd_calibrate,
    cmd_classify,
    cmd_demo,
    cmd_evaluate,
    cmd_retrieve,
    cmd_train,
)

__all__ = ["main", "build_parser", "UsageError"]

COMMANDS = {
    "demo": cmd_demo,
    "train": cmd_train,
    "calibrate": cmd_calibrate,
    "classify": cmd_classify,
    "evaluate": cmd_evaluate,
    "retrieve": cmd_retrieve,
    "complete": cmd_complete,
    "grasp": cmd_grasp,
    "scene": cmd_scene,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 ok, 2 bad input, 1 internal error)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse prints its own one-line usage error
        return int(exc.code or 0) if exc.code in (0, None) else 2
    if not args.command:
        parser.print_help(sys.stderr)
        return 2
    try:
        check_outputs(args)  # before any work: an output that cannot be written is refused
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", UserWarning)
            status = COMMANDS[args.command](args)
        for w in caught:  # one line each, like the errors
            print(f"shapegrasp {args.command}: warning: {w.message}", file=sys.stderr)
        return status
    except (ShapeGraspError, OSError) as exc:  # bad input, or a file that cannot be used
        print(f"shapegrasp {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"shapegrasp {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # an internal error: say so, and how to see more
        if args.debug:
            traceback.print_exc()
        print(
            f"shapegrasp {args.command}: internal error: {type(exc).__name__}: {exc} "
            "(run with --debug for the traceback, and please report it)",
            file=sys.stderr,
        )
        return 1
