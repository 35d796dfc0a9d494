"""Files of a camera frame: depth, intrinsics, object masks and label images.

Adapters layer. What a tabletop robot's RGB-D camera and its segmenter write, read into the
arrays of DESIGN.md's Conventions:

* :func:`read_depth`: a 16-bit PNG in sensor units (millimetres by default, 0 = no
  measurement) or an ``.npy`` of float metres (NaN = none) → (H, W) float64 metres, NaN = none;
* :func:`read_camera`: JSON intrinsics (``fx, fy, cx, cy`` or a CameraInfo ``K``) → Camera;
* :func:`read_masks`: an ``.npz``/``.npy`` (N, H, W) boolean stack (optional scores) or a
  COCO-style JSON of RLE or polygon segmentations → (N, H, W) bool masks and scores;
* :func:`read_label_image` / :func:`write_labels`: label images (palette PNGs by index, 8- and
  16-bit grey), and the 16-bit label PNG of ``--labels-out`` (pixel value = object id + 1,
  0 = no object);
* :func:`looks_like_labels` and :func:`read_scene_image`: whether an image is a label image,
  decided by its content, never by its channel count.

Every file comes from a stranger: nothing is unpickled, sizes are checked from headers before
data are read, and every bad file raises one :mod:`shapegrasp.errors` error naming the argument.
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._files import atomic_write, not_an_image_hint, read_json
from .._validate import as_path, check_real
from .._warn import filtered
from ..camera import Camera, as_camera
from ..contour import MAX_PIXELS
from ..errors import (
    InputTypeError,
    InvalidImageError,
    InvalidInputError,
    MissingFileError,
)
from ..scene.noise import DepthNoise
from ..scene.plane import _DEPTH_RANGE
from .coco import decode_rle, encode_rle, read_coco_masks

__all__ = [
    "read_depth",
    "read_camera",
    "read_depth_noise",
    "read_masks",
    "read_label_image",
    "read_scene_image",
    "write_labels",
    "looks_like_labels",
    "encode_rle",
    "decode_rle",
]


#: Most masks a file may hold: no segmenter reports thousands of objects in one frame, and
#: the bound keeps a file's declared (N, H, W) from allocating without limit.
MAX_MASKS = 4096

# looks_like_labels: see its docstring for where each comes from.
_MAX_LABELS = 4096
_MIN_FLAT = 0.5
_MAX_RAMPS = 0.05
_MAX_UNIT_STEPS = 0.9


def _existing(path: Any, name: str) -> Path:
    p = as_path(path, name)
    if not p.is_file():
        raise MissingFileError(f"{name}: no file at {p}")
    return p


def _check_shape(shape: Any, name: str = "shape") -> tuple[int, int]:
    try:
        h, w = (int(v) for v in tuple(shape)[:2])
    except (TypeError, ValueError):
        raise InputTypeError(
            f"{name} must be the image's shape (H, W) or (H, W, C), got {shape!r}"
        ) from None
    if h < 1 or w < 1 or len(tuple(shape)) not in (2, 3):
        raise InvalidInputError(f"{name} must be (H, W) or (H, W, C) with H, W >= 1, got {shape!r}")
    return h, w


def _same_size(what: str, got: tuple[int, ...], shape: tuple[int, int] | None) -> None:
    if shape is not None and tuple(got[-2:]) != shape:
        raise InvalidImageError(
            f"{what} is {got[-1]}x{got[-2]} pixels but the image is {shape[1]}x{shape[0]} "
            "(width x height): they must be the same frame"
        )


def _open_image(p: Path, name: str) -> Any:
    """The decoded PIL image at `p` (pixel count checked from the header first)."""
    from PIL import Image, UnidentifiedImageError

    try:
        with filtered(("ignore", Image.DecompressionBombWarning), ("error", UserWarning)):
            im = Image.open(p)
            try:
                w, h = im.size
                if w * h > MAX_PIXELS:
                    raise InvalidImageError(f"{name} {p}: {w}x{h} pixels is more than {MAX_PIXELS}")
                im.load()
            except BaseException:
                im.close()  # no handle left open on a truncated or refused file
                raise
            return im
    except InvalidImageError:
        raise
    except Image.DecompressionBombError as exc:
        raise InvalidImageError(f"{name} {p}: refused as too large ({exc})") from None
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError, UserWarning) as exc:
        hint = not_an_image_hint(p)
        raise InvalidImageError(f"{name} {p}: not a readable image ({exc}){hint}") from None


def _npy_header(fh: Any, what: str) -> tuple[tuple[int, ...], np.dtype[Any]]:
    """Shape and dtype declared by the ``.npy`` header at the start of stream `fh`."""
    fmt = np.lib.format
    version = fmt.read_magic(fh)
    if version == (1, 0):
        shape, _, dtype = fmt.read_array_header_1_0(fh)
    elif version == (2, 0):
        shape, _, dtype = fmt.read_array_header_2_0(fh)
    else:
        raise InvalidImageError(f"{what}: .npy format version {version} is not supported")
    if dtype.hasobject:
        raise InvalidImageError(
            f"{what}: holds Python objects (it would need pickle, refused); save plain arrays"
        )
    return tuple(int(d) for d in shape), dtype


def _load_npy(p: Path, name: str, key: str | None, check: Any) -> NDArray[Any] | None:
    """Array `key` of an ``.npz`` (or the ``.npy`` when key is None), declaration checked first.

    ``check(shape, dtype)`` sees the declaration before any data is read; None when the
    ``.npz`` has no member `key`.
    """
    what = f"{name} {p}" + (f"[{key!r}]" if key else "")
    try:
        if key is None:
            with open(p, "rb") as fh:
                check(*_npy_header(fh, what))
            return np.asarray(np.load(p, allow_pickle=False))
        with zipfile.ZipFile(p) as zf:
            member = f"{key}.npy"
            if member not in zf.namelist():
                return None
            with zf.open(member) as fh:
                check(*_npy_header(fh, what))
            with zf.open(member) as fh:
                return np.asarray(np.lib.format.read_array(fh, allow_pickle=False))
    except (InvalidImageError, InvalidInputError):
        raise
    except (ValueError, OSError, EOFError, RuntimeError, zipfile.BadZipFile) as exc:
        raise InvalidImageError(f"{what}: not a readable array file ({exc})") from None


def read_depth(path: Any, *, scale: float = 0.001, shape: Any = None) -> NDArray[np.float64]:
    """Read a depth image into metres.

    Parameters
    ----------
    path : str or os.PathLike
        A 16-bit PNG (or TIFF) in sensor units, 0 = no measurement; or an ``.npy`` of float
        metres, NaN (or 0, or inf) = no measurement (an integer ``.npy`` is read in sensor
        units like a PNG). A 32-bit float TIFF is read as metres.
    scale : float
        Metres per sensor unit of integer depth (default 0.001: millimetres, as most RGB-D
        drivers write; 0.0001 for 0.1 mm units).
    shape : tuple, optional
        The colour image's shape (H, W) or (H, W, C): the depth must have the same size.

    Returns
    -------
    depth : (H, W) ndarray of float64
        Metres along the optical axis; NaN where nothing was measured.

    Raises
    ------
    InvalidImageError
        An 8-bit or colour image (a visualisation of depth, not metric depth), pickled or
        non-numeric arrays, negative depths, no measurement at all, depths that cannot be in
        the units given (median outside 1 cm – 100 m), or another size than `shape`.
    MissingFileError
        No file at `path`.
    """
    p = _existing(path, "depth")
    scale = check_real(scale, "scale", minimum=0.0, strict_min=True)
    want = None if shape is None else _check_shape(shape)
    if p.suffix.lower() == ".npy":

        def check(sh: tuple[int, ...], dt: np.dtype[Any]) -> None:
            if len(sh) != 2 or dt.kind not in "fiu":
                raise InvalidImageError(
                    f"depth {p}: expected an (H, W) array of float metres, got {dt} {sh}"
                )
            if dt.kind in "iu" and dt.itemsize == 1:  # as an 8-bit PNG is refused
                raise InvalidImageError(
                    f"depth {p}: 8-bit integers ({dt}) hold 256 levels, a visualisation of "
                    "depth, not metric depth; give float metres or 16-bit sensor units"
                )
            if sh[0] * sh[1] > MAX_PIXELS:
                raise InvalidImageError(f"depth {p}: {sh} is more than {MAX_PIXELS} pixels")
            _same_size(f"depth {p}", sh, want)

        raw = _load_npy(p, "depth", None, check)
        assert raw is not None
        metric = raw.dtype.kind == "f"
    else:
        with _open_image(p, "depth") as im:
            mode = im.mode
            if mode in ("I;16", "I;16B", "I;16L", "I;16N", "I", "F"):
                raw = np.asarray(im)
            else:
                raise InvalidImageError(
                    f"depth {p}: a {'colour' if mode not in ('L', 'P', '1', 'LA') else '8-bit'} "
                    f"image (mode {mode}) looks like a visualisation of depth, not metric depth; "
                    "give a 16-bit PNG in sensor units (e.g. millimetres, with --depth-scale) "
                    "or an .npy of float metres"
                )
        metric = mode == "F"
        _same_size(f"depth {p}", raw.shape, want)
    d = raw.astype(np.float64)
    if np.any(d < 0):
        raise InvalidImageError(f"depth {p}: has negative values ({float(np.nanmin(d))})")
    none = ~np.isfinite(d) | (d == 0)
    if not metric:
        d *= scale
    d[none] = np.nan
    if none.all():
        raise InvalidImageError(
            f"depth {p}: no pixel has a measurement (all zero or NaN): not a depth image"
        )
    med = float(np.median(d[~none]))
    lo, hi = _DEPTH_RANGE
    if not lo <= med <= hi:
        unit = "metres per unit (--depth-scale)" if not metric else "metres (.npy is metres)"
        raise InvalidImageError(
            f"depth {p}: median depth {med:.4g} m is outside what an RGB-D camera measures "
            f"({lo}–{hi} m); check the units: scale={scale} {unit}"
        )
    return d


def read_camera(path: Any) -> Camera:
    """Read pinhole intrinsics from a JSON file.

    Parameters
    ----------
    path : str or os.PathLike
        JSON object with ``fx, fy, cx, cy`` (pixels), or a CameraInfo-style ``K`` (or ``k``:
        9 numbers, row major), or ROS camera_calibration's ``camera_matrix: {data: [...]}``;
        optional ``width`` and ``height`` (or ``image_width``, ``image_height``).

    Returns
    -------
    camera : Camera

    Raises
    ------
    InvalidInputError
        Not JSON, keys missing, values not positive / finite, or K not a pinhole matrix.
    InputTypeError
        The JSON is not an object, or a value is not a number.
    MissingFileError
        No file at `path`.
    """
    p = _existing(path, "camera")
    data = read_json(p, f"camera {p}")
    if isinstance(data, dict):
        cm = data.get("camera_matrix")
        if "K" not in data and "k" not in data and isinstance(cm, dict) and "data" in cm:
            data = dict(data, K=cm["data"])
        for ours, ros in (("width", "image_width"), ("height", "image_height")):
            if ours not in data and ros in data:
                data = dict(data, **{ours: data[ros]})
    try:
        return as_camera(data, name="camera")
    except (InvalidInputError, InputTypeError) as exc:
        raise type(exc)(f"camera {p}: {exc}") from None


def read_depth_noise(path: Any) -> DepthNoise:
    """Read a depth sensor's noise model from a JSON file.

    Parameters
    ----------
    path : str or os.PathLike
        JSON object of :class:`~shapegrasp.scene.noise.DepthNoise`'s fields (``random``
        metres per m², ``focal_ir`` pixels, ``baseline`` metres, ``subpixel`` steps per
        pixel, ``storage`` metres, ``window`` pixels); a field left out keeps the Kinect v1
        value. ``DepthNoise.to_dict()`` writes one.

    Returns
    -------
    noise : DepthNoise

    Raises
    ------
    InvalidInputError
        Not JSON, a key that is not a field, or a value out of range.
    InputTypeError
        The JSON is not an object, or a value is not a number.
    MissingFileError
        No file at `path`.
    """
    p = _existing(path, "depth noise")
    data = read_json(p, f"depth noise {p}")
    try:
        return DepthNoise.from_dict(data)
    except (InvalidInputError, InputTypeError) as exc:
        raise type(exc)(f"depth noise {p}: {exc}") from None


# --- masks --------------------------------------------------------------------------------


def _as_bool_masks(a: NDArray[Any], what: str) -> NDArray[np.bool_]:
    if a.dtype != np.bool_:
        if a.dtype.kind not in "iuf" or not np.isin(a, (0, 1)).all():
            raise InvalidImageError(
                f"{what}: masks must be boolean (or 0/1), got {a.dtype} with other values "
                "(a label image? read it as labels; soft masks: threshold them first)"
            )
        a = a.astype(bool)
    return a


def read_masks(
    path: Any, shape: Any, *, image_id: Any = None, file_name: str | None = None
) -> tuple[NDArray[np.bool_], NDArray[np.float64] | None]:
    """Read a segmenter's object masks for one frame.

    Parameters
    ----------
    path : str or os.PathLike
        ``.npz`` with an (N, H, W) boolean (or 0/1) array ``masks`` and optional ``scores``
        (N,); ``.npy`` of the (N, H, W) stack (an (H, W) mask is a stack of one); or COCO-style
        ``.json`` (a list of annotations, or a dict with ``"annotations"``) whose
        ``segmentation`` is an RLE (compressed string or uncompressed list ``counts``,
        column-major as COCO defines it) or polygons, with an optional ``score`` each.
    shape : tuple
        The colour image's shape (H, W) or (H, W, C): the masks must have its size.
    image_id : optional
        For a COCO file holding several images' annotations: the one to read.
    file_name : str, optional
        The frame's file name: without `image_id`, a COCO file of several images is read
        for the one whose ``images[].file_name`` has this base name.

    Returns
    -------
    masks : (N, H, W) ndarray of bool
        In the file's order (empty masks kept, so indices match the file).
    scores : (N,) ndarray of float64 or None
        The segmenter's scores, when the file has them.

    Raises
    ------
    InvalidImageError
        Masks of another size than `shape`, all masks empty, pickled or non-boolean arrays.
    InvalidInputError
        A COCO file without segmentations, malformed RLE or polygons, bad scores.
    MissingFileError
        No file at `path`.
    """
    p = _existing(path, "masks")
    want = _check_shape(shape)
    what = f"masks {p}"
    suffix = p.suffix.lower()
    scores: NDArray[np.float64] | None = None
    if suffix in (".npz", ".npy"):

        def check(sh: tuple[int, ...], dt: np.dtype[Any]) -> None:
            if len(sh) not in (2, 3) or dt.kind not in "biuf":
                raise InvalidImageError(
                    f"{what}: expected an (N, H, W) boolean stack, got {dt} {sh}"
                )
            if len(sh) == 3 and sh[0] > MAX_MASKS:
                raise InvalidImageError(f"{what}: {sh[0]} masks, more than {MAX_MASKS}")
            _same_size(what, sh, want)

        if suffix == ".npy":
            arr = _load_npy(p, "masks", None, check)
        else:
            arr = _load_npy(p, "masks", "masks", check)
            if arr is None:
                with zipfile.ZipFile(p) as zf:
                    held = sorted(n.removesuffix(".npy") for n in zf.namelist())
                raise InvalidImageError(
                    f"{what}: no array named 'masks' in the .npz (it holds "
                    + (", ".join(repr(n) for n in held) or "none")
                    + "; save the stack as np.savez(path, masks=stack))"
                )

            def check_scores(sh: tuple[int, ...], dt: np.dtype[Any]) -> None:
                if len(sh) != 1 or dt.kind not in "iuf":
                    raise InvalidInputError(
                        f"{what}: 'scores' must be (N,) numbers, got {dt} of shape {sh}"
                    )

            s = _load_npy(p, "masks", "scores", check_scores)
            scores = None if s is None else s.astype(np.float64)
        assert arr is not None
        masks = _as_bool_masks(arr[None] if arr.ndim == 2 else arr, what)
    elif suffix == ".json":
        masks, scores = read_coco_masks(
            p, want, image_id=image_id, max_masks=MAX_MASKS, file_name=file_name
        )
    else:
        raise InvalidInputError(
            f"{what}: expected an .npz or .npy mask stack or a COCO .json, got '{p.suffix}'"
        )
    if scores is not None and scores.shape != (len(masks),):
        raise InvalidInputError(
            f"{what}: scores must be one finite number per mask ({len(masks)}), "
            f"got shape {scores.shape}"
        )
    if scores is not None and not np.isfinite(scores).all():
        bad = np.flatnonzero(~np.isfinite(scores))
        raise InvalidInputError(
            f"{what}: scores must be finite; scores[{int(bad[0])}] is {scores[bad[0]]}"
            + (f" (and {len(bad) - 1} more)" if len(bad) > 1 else "")
        )
    if not masks.any():
        raise InvalidImageError(f"{what}: all {len(masks)} masks are empty")
    return masks, scores


# --- label images -------------------------------------------------------------------------


def _label_array(im: Any) -> NDArray[Any] | None:
    """A PIL image's pixels as label values, or None when it is colour (no single channel)."""
    mode = im.mode
    if mode in ("P", "PA"):  # the palette index is the label, never the colour it shows
        a = np.asarray(im)
        return a[..., 0] if a.ndim == 3 else a
    if mode in ("1", "L", "LA", "I;16", "I;16B", "I;16L", "I;16N", "I"):
        a = np.asarray(im)
        return a[..., 0] if a.ndim == 3 else a
    if mode in ("RGB", "RGBA"):
        a = np.asarray(im)[..., :3]
        if (a == a[..., :1]).all():  # grey stored as colour
            return a[..., 0]
    return None


def read_label_image(path: Any) -> NDArray[np.int32]:
    """Read a label image: one integer per pixel, 0 = no object.

    Parameters
    ----------
    path : str or os.PathLike
        A palette PNG (read by palette *index*, not by the grey level of its colours), an
        8- or 16-bit grey PNG (values as they are), or a colour PNG whose channels are equal.

    Returns
    -------
    labels : (H, W) ndarray of int32

    Raises
    ------
    InvalidImageError
        Unreadable, colour, float or negative-valued images.
    MissingFileError
        No file at `path`.
    """
    p = _existing(path, "labels")
    with _open_image(p, "labels") as im:
        a = _label_array(im)
        mode = im.mode
    if a is None:
        raise InvalidImageError(
            f"labels {p}: a colour image (mode {mode}), not a label image; save labels as an "
            "8/16-bit grey or palette PNG"
        )
    if a.dtype == np.bool_:
        a = a.astype(np.uint8)
    if a.size and int(a.min()) < 0:
        raise InvalidImageError(f"labels {p}: negative label values")
    return a.astype(np.int32)


def write_labels(path: Any, labels: Any, *, overwrite: bool = False) -> Path:
    """Write a label image as a 16-bit grey PNG (pixel value = object id + 1, 0 = no object).

    Parameters
    ----------
    path : str or os.PathLike
        Destination ``.png`` (written atomically, with the user's umask).
    labels : (H, W) array_like of int
        Pixel values as they are to be stored, 0 to 65535: 0 where there is no object, and
        ``id + 1`` on object ``id`` (DESIGN.md, Conventions). :func:`read_label_image` reads
        them back unchanged.
    overwrite : bool
        Replace an existing file (otherwise FileExistsError).

    Returns
    -------
    path : pathlib.Path
    """
    from PIL import Image

    dest = as_path(path, "path")
    a = np.asarray(labels)
    if a.ndim != 2 or min(a.shape, default=0) < 1:
        raise InvalidImageError(f"labels must be an (H, W) image, got shape {a.shape}")
    if a.dtype.kind not in "biu" and not (
        a.dtype.kind == "f" and np.all(np.isfinite(a)) and np.all(a == np.round(a))
    ):
        raise InvalidImageError(f"labels must be integers, got dtype {a.dtype}")
    if a.min() < 0 or a.max() > 65535:
        raise InvalidImageError(
            f"labels must lie in 0..65535 (a 16-bit PNG), got {a.min()}..{a.max()}"
        )
    img = Image.fromarray(a.astype(np.uint16))  # mode I;16

    def write(tmp: str) -> None:
        img.save(tmp, format="PNG")

    return atomic_write(dest, write, overwrite=overwrite, suffix=".png")


def looks_like_labels(image: Any) -> bool:
    """Whether an image's content is that of a label image (not a photograph or a gradient).

    A label image gives each object one integer on all its pixels: its values are few, they
    form large constant regions, and between two regions the value jumps in one pixel, with
    no pixel in between. A photograph (grey or colour) has sensor noise and soft edges; a
    depth image and any smooth gradient change in small steps. The rule, on an integer image
    with one channel (colour with unequal channels, or non-integer values, is not a label
    image):

    1. at most 4096 distinct values (a frame holds far fewer objects; a 16-bit depth image
       has thousands of levels);
    2. at least half of the pixels are *flat*: their 3 × 3 neighbourhood has one value. In a
       label image only pixels next to a boundary are not flat (15 objects 60 px across in a
       640 × 480 frame leave 97 % flat); noise makes most pixels of a photograph not flat;
    3. at most 5 % of the non-constant pixel triples along rows and columns are *ramps*, the
       middle value strictly between the outer two: at a label boundary values jump without a
       pixel in between, so a ramp needs a region one pixel thin with a label between its
       neighbours'; blurred edges and gradients are ramps;
    4. with three or more values, at most 90 % of the neighbouring pairs that differ differ
       by one level: a smooth gradient quantised into bands wider than 3 px passes 2 and 3
       but steps by single levels, while labels 0..K meet in arbitrary pairs.

    An image of one value is a label image only if that value is 0 (no object): one grey
    everywhere is a blank picture. Images smaller than 3 × 3 have no neighbourhoods and are
    judged by rule 1 alone. On the
    shared tabletop frames (grey versions of the photos) at most 1 % of the pixels are flat;
    the project's demo label image has 96 % flat pixels and 0.1 % ramps.

    Parameters
    ----------
    image : (H, W) or (H, W, C) array_like
        Pixel values (a palette image's indices, not its colours).

    Returns
    -------
    bool

    Examples
    --------
    >>> import numpy as np
    >>> labels = np.zeros((60, 80), int); labels[10:30, 10:40] = 1; labels[35:55, 20:70] = 2
    >>> looks_like_labels(labels)
    True
    >>> looks_like_labels(np.random.default_rng(0).integers(0, 256, (60, 80)))
    False
    >>> looks_like_labels(np.full((60, 80), 200)), looks_like_labels(np.zeros((60, 80), int))
    (False, True)
    """
    a = np.asarray(image)
    if a.ndim == 3:
        if a.shape[2] == 0 or not (a == a[..., :1]).all():
            return False
        a = a[..., 0]
    if a.ndim != 2 or a.dtype.kind not in "biuf":
        return False
    if a.dtype.kind == "f":
        if not (np.all(np.isfinite(a)) and np.all(a == np.round(a))):
            return False
    a = a.astype(np.int64)
    values = np.unique(a)
    if values.size > _MAX_LABELS:
        return False
    h, w = a.shape
    if values.size == 1:  # all background is an empty label image; one grey, a blank picture
        return bool(values[0] == 0)
    if h < 3 or w < 3:
        return True
    c = a[1:-1, 1:-1]
    flat = np.ones(c.shape, dtype=bool)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dy or dx:
                flat &= a[1 + dy : h - 1 + dy, 1 + dx : w - 1 + dx] == c
    if flat.mean() < _MIN_FLAT:
        return False
    ramps = changing = 0
    for left, mid, right in (
        (a[:, :-2], a[:, 1:-1], a[:, 2:]),
        (a[:-2], a[1:-1], a[2:]),
    ):
        changing += int(np.count_nonzero(left != right))
        ramps += int(
            np.count_nonzero(((left < mid) & (mid < right)) | ((left > mid) & (mid > right)))
        )
    if changing and ramps / changing > _MAX_RAMPS:
        return False
    if values.size >= 3:
        diffs = np.concatenate(
            [np.abs(np.diff(a, axis=1)).ravel(), np.abs(np.diff(a, axis=0)).ravel()]
        )
        diffs = diffs[diffs > 0]
        if diffs.size and np.mean(diffs == 1) > _MAX_UNIT_STEPS:
            return False
    return True


def read_scene_image(path: Any, *, kind: str = "auto") -> tuple[NDArray[Any], str]:
    """Read a scene's input image as a label image or as a picture, by content or as told.

    Parameters
    ----------
    path : str or os.PathLike
        An image file.
    kind : {"auto", "labels", "image"}
        ``"labels"`` reads it as :func:`read_label_image` does; ``"image"`` as a picture
        (:func:`shapegrasp.datasets.read_image`: (H, W) grey or (H, W, 3) colour);
        ``"auto"`` reads it as labels when :func:`looks_like_labels` says so of its single
        channel (a palette image's indices), else as a picture (CLI: ``--input``).

    Returns
    -------
    array : ndarray
        (H, W) int32 labels, or the picture.
    kind : str
        ``"labels"`` or ``"image"``: the reading used (to say it to the user).
    """
    from ..datasets import read_image

    if kind not in ("auto", "labels", "image"):
        raise InvalidInputError(f"kind must be 'auto', 'labels' or 'image', got {kind!r}")
    p = _existing(path, "image")
    if kind == "labels":
        return read_label_image(p), "labels"
    if kind == "auto":
        with _open_image(p, "image") as im:
            a = _label_array(im)
        if a is not None and looks_like_labels(a):
            return a.astype(np.int32), "labels"
    return read_image(p), "image"
