"""Writing files safely: atomically (never a half-written file), with the user's umask.

Base layer: every module that writes a file (model files, pictures, JSON, scene folders)
goes through :func:`atomic_write`.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

from .errors import InputTypeError, InvalidInputError, MissingFileError

__all__ = ["atomic_write"]


def _umask() -> int:
    """The process's umask: read from ``/proc/self/status`` where Linux says it.

    Elsewhere by setting it and putting it back, which another thread creating a file in
    between would see (a service's 0600 files were made 0644).
    """
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write(
    path: Any, write: Any, *, overwrite: bool = False, suffix: str = "", parents: bool = True
) -> Path:
    """Call ``write(tmp_path)`` and rename the result onto `path` atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Destination.
    write : callable
        Writes the file to the temporary path it is given.
    overwrite : bool
        Replace an existing file; otherwise an existing `path` raises FileExistsError.
    suffix : str
        Suffix of the temporary file (some writers append an extension otherwise).
    parents : bool
        Create missing folders above `path`. Files a user names (``-o``, ``--plot``,
        ``--out``) pass False: a mistyped path should not silently make a tree of folders.

    Returns
    -------
    path : pathlib.Path
    """
    if not isinstance(path, (str, os.PathLike)):
        raise InputTypeError(
            f"path must be a file path (str or os.PathLike), got {type(path).__name__}"
        )
    dest = Path(path)
    if dest.is_symlink():  # the file it names is written, not the link replaced by a file
        dest = Path(os.path.realpath(dest))
    if dest.is_dir():
        raise InvalidInputError(f"{dest} is a folder; give a file name")
    if dest.exists() and not dest.is_file():  # a device (/dev/null, as root), pipe or socket
        raise InvalidInputError(f"{dest} is not a regular file (a device, pipe or socket)")
    exists = f"{dest} exists; pass overwrite=True (CLI: --force) to replace it"
    if dest.exists() and not overwrite:
        raise FileExistsError(exists)
    if parents:
        dest.parent.mkdir(parents=True, exist_ok=True)
    elif not dest.parent.is_dir():
        raise MissingFileError(f"cannot write {dest}: the folder {dest.parent} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=suffix + ".tmp", dir=dest.parent)
    os.close(fd)
    try:
        write(tmp)
        # mkstemp makes the file 0600; a file we write is the user's, readable as the umask says
        os.chmod(tmp, 0o666 & ~_umask())
        if overwrite:
            os.replace(tmp, dest)
        else:
            _link_new(tmp, dest, exists)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return dest


def _link_new(tmp: str, dest: Path, exists: str) -> None:
    """Move `tmp` to `dest` only if nothing is there yet, atomically.

    A hard link fails if `dest` exists, so two processes saving to one new path cannot both
    win (checking first and renaming after let the later one replace the first's file).
    Where hard links are not supported, the check and a rename.
    """
    try:
        os.link(tmp, dest)
    except FileExistsError:
        raise FileExistsError(exists) from None
    except OSError:  # no hard links on this file system
        if dest.exists():
            raise FileExistsError(exists) from None
        os.replace(tmp, dest)
        return
    os.unlink(tmp)


def not_an_image_hint(path: Any) -> str:
    """What a file that is no image is instead: a hint for the reader's error, or "".

    A zip archive is a ``.npz`` (a library or arrays), given in an image's place.
    """
    try:
        with open(path, "rb") as fh:
            magic = fh.read(4)
    except OSError:
        return ""
    if magic.startswith(b"PK"):
        return "; it is a .npz archive (a shapegrasp library?): did you swap the arguments?"
    return ""


def read_json(path: Path, what: str) -> Any:
    """The JSON value in the file at `path` (UTF-8).

    Raises InvalidInputError ``"{what}: not valid JSON (...)"`` for text that is not JSON,
    not UTF-8, or nested too deeply for the parser.
    """
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise InvalidInputError(f"{what}: not valid JSON ({exc})") from None
