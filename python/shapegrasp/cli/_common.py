"""What every command shares: usage errors, output, progress, reading a library."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ShapeGraspError

__all__ = ["UsageError"]


class UsageError(ShapeGraspError, ValueError):
    """A command-line usage error (exit status 2)."""


def _whole(text: str, minimum: int, why: str) -> int:
    """`text` as a whole number >= `minimum`, or an argparse error saying `why`."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"{why}, got {value}")
    return value


def _count(text: str) -> int:
    """An argparse type: a whole number >= 1."""
    return _whole(text, 1, "must be at least 1")


def _positive(text: str) -> float:
    """An argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}{'es' if word.endswith('s') else 's'}"


def _library_params(args: argparse.Namespace) -> dict[str, Any]:
    """The ShapeLibrary parameters of the shape-model options (only those given)."""
    named = [m for m in (args.model, "paper" if args.paper else None) if m is not None]
    if args.exemplars:
        named.append("exemplars")
    if len(set(named)) > 1:
        raise UsageError(f"choose one model: {' and '.join(sorted(set(named)))} were both given")
    model = named[0] if named else "kernel"
    if args.modes not in (None, 1) and model != "paper":
        raise UsageError(f"--modes {args.modes} is a mixture of Gaussians: add --model paper")
    params: dict[str, Any] = {
        "model": model,
        "n_points": args.points,
        "n_components": args.components,
    }
    optional = {
        "n_modes": args.modes,
        "correspondence": args.correspondence,
        "allow_reflection": args.reflection,
    }
    params |= {k: v for k, v in optional.items() if v is not None}
    return params | _correspondence_options(args)


def _correspondence_options(args: argparse.Namespace) -> dict[str, Any]:
    if args.cost is None:
        return {}
    if args.correspondence != "copap":
        raise UsageError("--cost is an option of --correspondence copap")
    return {"correspondence_options": {"cost": args.cost}}


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("shapegrasp")
    except PackageNotFoundError:  # run from a source tree that is not installed
        return "(not installed)"


def _load_library(path: str, usage: str) -> Any:
    """The library at `path`, or a usage error that says what the file looks like instead."""
    from ..library import ShapeLibrary

    p = Path(path)
    if p.is_file():
        with open(p, "rb") as fh:
            magic = fh.read(8)
        if not magic.startswith(b"PK"):  # .npz model files are zip archives
            image = magic[:4] in (b"\x89PNG", b"GIF8") or magic[:2] == b"\xff\xd8"
            hint = f"; it is an image: did you swap the arguments? usage: {usage}" if image else ""
            raise UsageError(f"{path} is not a shapegrasp library (.npz model file){hint}")
    return ShapeLibrary.load(p)


def _emit(args: argparse.Namespace, payload: dict[str, Any], text: str) -> None:
    if getattr(args, "json", False):
        print(json.dumps(payload, default=_json_default))
    else:
        print(text)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _progress(args: argparse.Namespace) -> bool:
    """Report long steps unless --quiet: a bar on a terminal, a line per step otherwise."""
    return not getattr(args, "quiet", False)


def _gripper(args: argparse.Namespace) -> Any:
    """The ParallelGripper of --max-opening/--finger-width/--finger-depth, or None."""
    from ..grasp import ParallelGripper

    given = [args.max_opening, args.finger_width, args.finger_depth]
    if all(v is None for v in given):
        if args.clearance != 0.0:  # it was ignored, even NaN or -1
            raise UsageError("--clearance is the gripper's: give it with the three gripper sizes")
        return None
    if any(v is None for v in given):
        raise UsageError("the gripper needs --max-opening, --finger-width and --finger-depth")
    return ParallelGripper(
        finger_width=args.finger_width,
        finger_depth=args.finger_depth,
        max_opening=args.max_opening,
        clearance=args.clearance,
    )


#: The options that name a file a command writes, with how a message names each.
OUTPUT_OPTIONS = {"output": "-o", "out": "--out", "plot": "--plot", "labels_out": "--labels-out"}


def check_outputs(args: argparse.Namespace) -> None:
    """Refuse every output file before the work, not after it (exit 2).

    An output may not be a folder, lie in a folder that does not exist, be named twice, or
    (without ``--force``) exist already, an input of the command included; a picture needs
    a suffix matplotlib writes. (``demo --out`` is a folder of its own files.)
    """
    if args.command == "demo":
        return
    outputs: dict[Path, tuple[str, str]] = {}  # resolved path -> (option, path as given)
    for key, flag in OUTPUT_OPTIONS.items():
        value = getattr(args, key, None)
        if not value:
            continue
        path = Path(value)
        if path.is_dir():
            raise UsageError(f"{flag} {path} is a folder; give a file name")
        if path.exists() and not path.is_file():  # even with --force (-o /dev/null as root)
            raise UsageError(f"{flag} {path} is not a regular file (a device, pipe or socket)")
        if not path.parent.is_dir():
            raise UsageError(f"{flag} {path}: the folder {path.parent} does not exist")
        if key == "plot":
            _check_picture_suffix(path)
        if key == "labels_out" and path.suffix.lower() != ".png":
            raise UsageError(f"{flag} {path}: the labels are written as a 16-bit PNG; name it .png")
        where = path.resolve()
        if where in outputs:
            raise UsageError(f"{outputs[where][0]} and {flag} name the same file {path}")
        outputs[where] = (flag, str(value))
    if getattr(args, "force", False):  # asked for (calibrate LIB ... -o LIB: in place)
        return
    for key, value in vars(args).items():  # the inputs: every other path given
        for item in value if isinstance(value, list) else [value]:
            if key in OUTPUT_OPTIONS or not isinstance(item, str) or not Path(item).is_file():
                continue
            if Path(item).resolve() in outputs:
                flag = outputs[Path(item).resolve()][0]
                raise UsageError(
                    f"{flag} {item} is an input of this command; write elsewhere (or pass "
                    "--force to replace it)"
                )
    for where, (flag, given) in outputs.items():
        if where.exists():
            raise UsageError(f"{flag} {given} exists; pass --force to overwrite it")


def _check_picture_suffix(path: Path) -> None:
    """A picture's suffix must be one matplotlib writes (none: PNG)."""
    if not path.suffix:
        return
    from matplotlib.figure import Figure

    kinds = Figure().canvas.get_supported_filetypes()
    if path.suffix[1:].lower() not in kinds:
        raise UsageError(
            f"--plot {path}: matplotlib cannot write {path.suffix} pictures; "
            f"use one of {', '.join('.' + k for k in sorted(kinds))}"
        )
