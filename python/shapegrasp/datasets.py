"""Labelled silhouette collections: reading folders of images, and the bundled toy set.

``load_shapes`` reads a folder of binary silhouettes named like MPEG-7 CE-Shape-1
(``<class>-<k>.<ext>``, numbers padded or not) or laid out one sub-folder per class, and
returns one closed contour per image with its class label. Collections draw the object
white on black or black on white (and some GIFs invert their palette), so the polarity is
detected: the background is the value that covers most of the image border. The largest
8-connected component is kept (MPEG-7 has specks in 28 files), holes are ignored, and the
image is padded before tracing (517 MPEG-7 shapes touch the border).

The bundled ``toys`` set (:func:`load_toys`) is made by shapegrasp's own generator
(:mod:`shapegrasp.synthetic.toys`), so it can ship with the package.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._files import not_an_image_hint
from ._progress import progress_bar
from ._validate import as_array, as_path
from ._warn import filtered
from .contour import MAX_PIXELS, contour_from_mask
from .errors import InvalidImageError, InvalidInputError, MissingFileError
from .synthetic import Scene, load_scene, make_scene, make_scenes, segment_observation

__all__ = [
    "IMAGE_SUFFIXES",
    "read_image",
    "read_mask",
    "mask_from_image",
    "load_shapes",
    "load_toys",
    "toys_path",
    "parse_name",
    "Scene",
    "make_scene",
    "make_scenes",
    "load_scene",
    "segment_observation",
]

IMAGE_SUFFIXES = (".png", ".gif", ".bmp", ".pgm", ".ppm", ".pbm", ".tif", ".tiff", ".jpg", ".jpeg")
_NAME = re.compile(r"^(?P<label>.+?)[-_ ]0*(?P<index>\d+)$")


#: stems that cameras and phones give their pictures (IMG_0001, DSC01234, PXL_20240101_...,
#: DCIM, GOPR0001, Screenshot 12): a "class" parsed from them is not a class
_CAMERA_NAME = re.compile(
    r"^(img|dsc|dscn|dscf|dcim|pxl|gopr|gp|mvimg|vid|photo|image|screenshot|scan|frame|p)$",
    re.IGNORECASE,
)


def parse_name(stem: str) -> tuple[str, int] | None:
    """Split an MPEG-7 style file stem ``<class>-<k>`` into (class, k); None if no match."""
    m = _NAME.match(stem)
    if m is None:
        return None
    return m.group("label"), int(m.group("index"))


def read_image(path: Any, *, max_pixels: int = MAX_PIXELS) -> NDArray[Any]:
    """Read an image file into an array: (H, W) for grey/palette images, (H, W, 3) for colour.

    Palette images (e.g. GIF) are converted through their palette; only the first frame of
    an animation is read; an alpha channel is dropped.

    Raises
    ------
    InvalidImageError
        If the file is not a readable image, is truncated, or has more than `max_pixels`.
    """
    from PIL import Image, UnidentifiedImageError

    p = as_path(path, "path")
    if not p.is_file():
        raise MissingFileError(f"no image file at {p}")
    try:
        # we enforce our own limit from the header below, before decoding; PIL warns about
        # corrupt metadata (e.g. TIFF tags) and goes on: refuse the file
        with filtered(("ignore", Image.DecompressionBombWarning), ("error", UserWarning)):
            im = Image.open(p)
            with im:
                w, h = im.size
                if w * h > max_pixels:
                    raise InvalidImageError(
                        f"{p}: {w}x{h} = {w * h} pixels is more than max_pixels={max_pixels}; "
                        "downsample it first or raise max_pixels"
                    )
                if im.mode in ("1", "L", "P", "I", "I;16", "F", "LA", "PA"):
                    grey = im.convert("L") if im.mode in ("1", "P", "LA", "PA") else im
                    arr = np.asarray(grey)
                    if arr.dtype not in (np.uint8, np.bool_):
                        arr = arr.astype(np.float64)
                else:
                    arr = np.asarray(im.convert("RGB"))
    except InvalidImageError:
        raise
    except Image.DecompressionBombError as exc:
        raise InvalidImageError(f"{p}: refused as too large ({exc})") from None
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError, UserWarning) as exc:
        hint = not_an_image_hint(p)
        raise InvalidImageError(f"{p}: not a readable image ({exc}){hint}") from None
    return arr


def mask_from_image(image: Any, *, max_pixels: int = MAX_PIXELS) -> NDArray[np.bool_]:
    """Binary object mask of a silhouette image, polarity detected from the border.

    Parameters
    ----------
    image : (H, W) or (H, W, 3) array_like
        Silhouette image; colour is converted to grey.
    max_pixels : int
        Refuse images with more pixels than this (memory bound).

    Returns
    -------
    mask : (H, W) ndarray of bool
        True on the object (the side not covering most of the image border).
    """
    arr = as_array(image, "image", what="an (H, W) or (H, W, 3) image array")
    if arr.ndim >= 2 and arr.shape[0] * arr.shape[1] > max_pixels:
        raise InvalidImageError(
            f"image has {arr.shape[0] * arr.shape[1]} pixels, more than max_pixels={max_pixels}; "
            "downsample it first or raise max_pixels"
        )
    if arr.ndim == 3 and arr.shape[2] in (3, 4):
        arr = arr[..., :3].astype(np.float64).mean(axis=2)
    if arr.ndim != 2 or min(arr.shape) < 1:
        raise InvalidImageError(f"image must be (H, W) or (H, W, 3), got shape {arr.shape}")
    a = arr.astype(np.float64)
    if not np.all(np.isfinite(a)):
        raise InvalidImageError("image contains NaN or infinite values")
    lo, hi = float(a.min()), float(a.max())
    if lo == hi:
        raise InvalidImageError("image is uniform: no silhouette in it")
    fg = a > (lo + hi) / 2.0
    border = np.concatenate([fg[0], fg[-1], fg[:, 0], fg[:, -1]])
    if border.mean() > 0.5:  # the border is mostly "bright": the object is dark
        fg = ~fg
    return fg


def read_mask(path: Any, *, max_pixels: int = MAX_PIXELS) -> NDArray[np.bool_]:
    """Read a silhouette image file as a bool mask (see :func:`mask_from_image`)."""
    image = read_image(path, max_pixels=max_pixels)
    try:
        return mask_from_image(image, max_pixels=max_pixels)
    except InvalidImageError as exc:  # say which file
        raise InvalidImageError(f"{path}: {exc}") from None


def _visible(f: Path) -> bool:
    """Not a hidden file or folder (".x.png", macOS's "._x.png" resource forks, ".git")."""
    return not f.name.startswith(".")


def _files(folder: Path) -> Iterable[tuple[Path, str, int]]:
    subdirs = sorted(d for d in folder.iterdir() if d.is_dir() and _visible(d))
    if subdirs:
        for d in subdirs:
            imgs = sorted(
                f
                for f in d.iterdir()
                if f.is_file() and _visible(f) and f.suffix.lower() in IMAGE_SUFFIXES
            )
            for k, f in enumerate(imgs):
                parsed = parse_name(f.stem)
                yield f, d.name, parsed[1] if parsed else k
    for f in sorted(folder.iterdir()):
        if f.is_file() and _visible(f) and f.suffix.lower() in IMAGE_SUFFIXES:
            parsed = parse_name(f.stem)
            if parsed is not None:
                yield f, parsed[0], parsed[1]


def load_shapes(
    folder: Any,
    *,
    classes: Iterable[str] | None = None,
    limit_per_class: int | None = None,
    progress: bool = False,
    cut_width: float = 0.0,
    max_pixels: int = MAX_PIXELS,
) -> tuple[list[NDArray[np.float64]], list[str]]:
    """Read a folder of labelled silhouettes into contours and labels.

    Parameters
    ----------
    folder : str or os.PathLike
        Either images named ``<class>-<k>.<ext>`` (MPEG-7 style; ``-01`` and ``-1`` both
        parse as k = 1) or one sub-folder per class. Files that are not images (README,
        PROVENANCE.md, ...) and hidden files and folders (a name starting with ".", such
        as macOS's "._banana-1.png") are skipped.
    classes : iterable of str, optional
        Keep only these classes.
    limit_per_class : int, optional
        Keep the first k images of each class (ordered by number).
    progress : bool
        Show a progress bar on stderr.
    cut_width : float
        Bridge slits narrower than this fraction of the square root of each object's area
        before tracing (see :func:`~shapegrasp.contour.contour_from_mask`; 0: none).
    max_pixels : int
        Refuse images larger than this.

    Returns
    -------
    contours : list of (N_i, 2) ndarray of float64
        Outer contour of the largest component of each image, in pixel coordinates.
    labels : list of str
        Class of each contour; ordered by class then number.

    Raises
    ------
    InvalidInputError
        If the folder holds no labelled image.
    """
    root = as_path(folder, "folder")
    if not root.is_dir():
        raise MissingFileError(f"no folder at {root}")
    wanted = None if classes is None else set(classes)
    entries = sorted(
        (label, idx, f) for f, label, idx in _files(root) if wanted is None or label in wanted
    )
    if limit_per_class is not None:
        kept: list[Any] = []
        count: dict[str, int] = {}
        for e in entries:
            count[e[0]] = count.get(e[0], 0) + 1
            if count[e[0]] <= limit_per_class:
                kept.append(e)
        entries = kept
    if not entries:
        raise InvalidInputError(
            f"{root} holds no labelled silhouette images (<class>-<k>.png or class folders)"
        )
    camera = sorted({e[0] for e in entries if _CAMERA_NAME.match(e[0])})
    if camera:
        example = next(e[2].name for e in entries if e[0] == camera[0])
        raise InvalidInputError(
            f"{root}: files like {example} are named as a camera names its pictures, so "
            f"{', '.join(map(repr, camera))} would become a class; name the files "
            "<class>-<k>.png or put each class in its own folder"
        )
    contours, labels = [], []
    with progress_bar(progress, total=len(entries), desc="read", unit="image") as bar:
        for label, _, f in entries:
            try:
                contours.append(
                    contour_from_mask(read_mask(f, max_pixels=max_pixels), cut_width=cut_width)
                )
            except InvalidImageError as exc:
                msg = str(exc)
                raise InvalidImageError(msg if str(f) in msg else f"{f}: {msg}") from None
            labels.append(label)
            bar.update(1)
    return contours, labels


def toys_path() -> Path:
    """Folder of the bundled toy silhouettes (8 classes × 12, made by shapegrasp itself)."""
    return Path(__file__).resolve().parent / "data" / "toys"


def load_toys(**kwargs: Any) -> tuple[list[NDArray[np.float64]], list[str]]:
    """Contours and labels of the bundled toy set; keyword arguments as :func:`load_shapes`."""
    return load_shapes(toys_path(), **kwargs)
