"""Occluded observations with ground truth: the scenes of the occlusion benchmark.

Shape completion (paper §V) starts from an observation of *part* of an object's contour, and
the experiments of §VII classify and grasp toys that other toys partly cover. This module
makes such observations synthetically, with the truth known, so that completion,
classification and grasp planning can be scored on the same scenes by any tool.

A :class:`Scene` is one target silhouette placed in a square image under a random similarity
transform and partly covered by occluders: other silhouettes of the collection or simple
shapes (discs, rectangles, ellipses). The occluders lie in front of the target, so the
*visible segments* of the target are the parts of its true boundary that are not inside any
occluder, i.e. the parts that border the background. :func:`make_scene` places the
occluders on the target's boundary and sizes them by bisection until the hidden part of the
boundary is the requested fraction (within a tolerance), never hiding the whole object.
:func:`make_scenes` builds a whole benchmark from a labelled collection and can save it.

Conventions
-----------
All coordinates are in the scene's pixel frame of the package convention (DESIGN.md):
(x, y) with x to the right (column) and y down (row), pixel centres at integer coordinates.
Contours are closed float64 (N, 2) arrays, first point not repeated, positive shoelace area.

The label image is in depth order: 0 is the background, 1 the visible pixels of the target,
which lies behind everything, and ``k + 2`` the pixels of ``occluders[k]``; occluders are
painted in list order, so a later one lies in front of an earlier one. (A future scene with
several objects of interest keeps this order: label = 1 + position from the back.)

Files
-----
:meth:`Scene.save` writes a folder with ``labels.png`` (8-bit greyscale PNG, 16-bit when
there are more than 255 labels; the pixel value is the label) and ``truth.json`` (UTF-8 JSON
of :meth:`Scene.to_dict` without the label image; format ``"shapegrasp-scene"``, version 1).
Both are written atomically. :func:`load_scene` reads and checks them.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.path import Path as _MplPath
from numpy.typing import NDArray
from scipy import ndimage as ndi

from ._files import atomic_write
from ._validate import as_contour, check_positive_int, check_real
from .contour import cumulative_arc_length, resample, signed_area
from .errors import InputTypeError, InvalidImageError, InvalidInputError

__all__ = [
    "Scene",
    "make_scene",
    "make_scenes",
    "load_scene",
    "segment_observation",
    "SCENE_FORMAT",
    "SCENE_VERSION",
    "MAX_HIDDEN_FRACTION",
    "MIN_VISIBLE_AREA",
]

#: ``format`` field of ``truth.json`` and ``index.json``.
SCENE_FORMAT = "shapegrasp-scene"
#: Version of the scene file format.
SCENE_VERSION = 1
#: Largest hidden boundary fraction of a scene (at least 25 % of the boundary stays visible).
MAX_HIDDEN_FRACTION = 0.75
#: Smallest visible fraction of the target's area (in pixels of the label image).
MIN_VISIBLE_AREA = 0.20

_MIN_TARGET_POINTS = 200
_MAX_TARGET_POINTS = 1600
_SIMPLE_SHAPES = ("disc", "rectangle", "ellipse")
_LABELS_FILE = "labels.png"
_TRUTH_FILE = "truth.json"
_INDEX_FILE = "index.json"
_TRANSFORM_KEYS = ("scale", "angle", "tx", "ty")


# ------------------------------------------------------------------------------------------
# the Scene record
# ------------------------------------------------------------------------------------------


def _points(value: Any, name: str, *, min_points: int) -> NDArray[np.float64]:
    """A finite float64 (k, 2) array with at least `min_points` rows, or InvalidInputError."""
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} is not an array of (x, y) points: {exc}") from None
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < min_points:
        raise InvalidInputError(
            f"{name} must have shape (k, 2) with k >= {min_points}, got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} contains NaN or infinite coordinates")
    return arr


def _frozen(arr: NDArray[Any]) -> NDArray[Any]:
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Scene:
    """One occluded observation of a target silhouette, with its ground truth.

    Arrays are stored read-only; :func:`segment_observation` returns writable copies.
    Two scenes compare equal when all fields are equal (arrays element-wise).

    Attributes
    ----------
    labels : (H, W) ndarray of int32
        Label image in depth order: 0 background, 1 the target's visible pixels,
        ``k + 2`` the pixels of ``occluders[k]`` (all occluders lie in front of the target,
        later ones in front of earlier ones).
    target : (N, 2) ndarray of float64
        The target's full true contour in scene pixels, canonical, N >= 200 points evenly
        spaced by arc length, starting at the image of the input contour's first point.
    visible : (N,) ndarray of bool
        True where the target contour point is not inside any occluder.
    segments : list of (k, 2) ndarray of float64
        The maximal runs of visible points, each an open polyline of k >= 2 points in the
        contour's orientation, ordered by their first point's index in `target` (a run
        through the contour's start is one segment). With nothing hidden, the single
        segment is the whole contour itself (closed, first point not repeated).
    hidden_fraction : float
        Measured hidden boundary length / perimeter, in [0, 1]: each contour edge counts
        with the mean of its two end points' hidden flags.
    occluders : list of (M, 2) ndarray of float64
        The occluders' contours in scene pixels, canonical, in painting (depth) order.
    transform : dict
        ``scale``, ``angle`` (radians), ``tx``, ``ty`` (pixels): the input contour p maps to
        the scene as ``scale * R(angle) @ p + (tx, ty)``, R = [[cos, -sin], [sin, cos]]
        acting on (x, y) column vectors.
    label : str
        Class name of the target, or "".
    seed : int
        Seed of the generator that made the scene: :func:`make_scene` with ``rng=seed``
        and the same inputs reproduces it.
    occluder_labels : list of str
        What each occluder is: "disc", "rectangle", "ellipse", or the class name (or
        "silhouette") of another shape. Empty or one entry per occluder.
    requested_fraction : float or None
        The hidden fraction that was asked for, if known.
    """

    labels: NDArray[np.int32]
    target: NDArray[np.float64]
    visible: NDArray[np.bool_]
    segments: list[NDArray[np.float64]]
    hidden_fraction: float
    occluders: list[NDArray[np.float64]]
    transform: dict[str, float]
    label: str = ""
    seed: int = 0
    occluder_labels: list[str] = field(default_factory=list)
    requested_fraction: float | None = None

    def __post_init__(self) -> None:
        """Convert and check every field (InvalidInputError / InputTypeError on bad values)."""
        put = object.__setattr__
        labels = np.asarray(self.labels)
        if labels.ndim != 2 or min(labels.shape) < 1:
            raise InvalidInputError(f"labels must be a 2-D (H, W) image, got shape {labels.shape}")
        if not (np.issubdtype(labels.dtype, np.integer) or labels.dtype == np.bool_):
            if not np.issubdtype(labels.dtype, np.floating) or not np.all(
                np.isfinite(labels) & (labels == np.round(labels))
            ):
                raise InvalidInputError(f"labels must be integers, got dtype {labels.dtype}")
        target = _points(self.target, "target", min_points=3)
        visible = np.asarray(self.visible)
        if visible.dtype != np.bool_:
            if not np.all(np.isin(visible, (0, 1))):
                raise InvalidInputError("visible must be booleans")
            visible = visible.astype(bool)
        if visible.shape != (len(target),):
            raise InvalidInputError(
                f"visible must have shape ({len(target)},) like target, got {visible.shape}"
            )
        if isinstance(self.segments, np.ndarray) or not isinstance(self.segments, Sequence):
            raise InputTypeError("segments must be a list of (k, 2) arrays")
        segments = [
            _frozen(_points(s, f"segments[{i}]", min_points=2)) for i, s in enumerate(self.segments)
        ]
        n_seg_points = sum(len(s) for s in segments)
        if n_seg_points != int(visible.sum()):
            raise InvalidInputError(
                f"segments hold {n_seg_points} points but {int(visible.sum())} target points "
                "are visible"
            )
        if isinstance(self.occluders, np.ndarray) or not isinstance(self.occluders, Sequence):
            raise InputTypeError("occluders must be a list of (M, 2) arrays")
        occluders = [
            _frozen(_points(o, f"occluders[{i}]", min_points=3))
            for i, o in enumerate(self.occluders)
        ]
        lab64 = labels.astype(np.int64)
        if lab64.size and (lab64.min() < 0 or lab64.max() > 1 + len(occluders)):
            raise InvalidInputError(
                f"labels must lie in [0, {1 + len(occluders)}] for {len(occluders)} occluders, "
                f"got [{lab64.min()}, {lab64.max()}]"
            )
        hidden = check_real(self.hidden_fraction, "hidden_fraction", minimum=0.0, maximum=1.0)
        if not isinstance(self.transform, dict):
            raise InputTypeError("transform must be a dict with keys scale, angle, tx, ty")
        missing = [k for k in _TRANSFORM_KEYS if k not in self.transform]
        if missing:
            raise InvalidInputError(f"transform lacks {', '.join(missing)}")
        transform = {k: check_real(self.transform[k], f"transform[{k!r}]") for k in _TRANSFORM_KEYS}
        if transform["scale"] <= 0:
            raise InvalidInputError(f"transform scale must be > 0, got {transform['scale']}")
        if not isinstance(self.label, str):
            raise InputTypeError(f"label must be a str, got {type(self.label).__name__}")
        seed = check_positive_int(self.seed, "seed", minimum=0)
        occ_labels = list(self.occluder_labels)
        if not all(isinstance(s, str) for s in occ_labels):
            raise InputTypeError("occluder_labels must be strings")
        if occ_labels and len(occ_labels) != len(occluders):
            raise InvalidInputError(
                f"occluder_labels has {len(occ_labels)} entries for {len(occluders)} occluders"
            )
        req = self.requested_fraction
        if req is not None:
            req = check_real(req, "requested_fraction", minimum=0.0, maximum=1.0)
        put(self, "labels", _frozen(lab64.astype(np.int32)))
        put(self, "target", _frozen(target))
        put(self, "visible", _frozen(visible.copy()))
        put(self, "segments", segments)
        put(self, "occluders", occluders)
        put(self, "hidden_fraction", hidden)
        put(self, "transform", transform)
        put(self, "seed", seed)
        put(self, "occluder_labels", occ_labels)
        put(self, "requested_fraction", req)

    @property
    def size(self) -> tuple[int, int]:
        """(H, W) of the label image, in pixels."""
        return (int(self.labels.shape[0]), int(self.labels.shape[1]))

    def __eq__(self, other: object) -> bool:
        """Field-wise equality, arrays compared element-wise (exactly)."""
        if not isinstance(other, Scene):
            return NotImplemented
        same_lists = all(
            len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
            for a, b in ((self.segments, other.segments), (self.occluders, other.occluders))
        )
        return (
            same_lists
            and np.array_equal(self.labels, other.labels)
            and np.array_equal(self.target, other.target)
            and np.array_equal(self.visible, other.visible)
            and self.hidden_fraction == other.hidden_fraction
            and self.transform == other.transform
            and self.label == other.label
            and self.seed == other.seed
            and self.occluder_labels == other.occluder_labels
            and self.requested_fraction == other.requested_fraction
        )

    __hash__ = None  # type: ignore[assignment]  # mutable-looking record of arrays

    def to_dict(self, *, include_labels: bool = True) -> dict[str, Any]:
        """A JSON-friendly dict of the scene (arrays as nested lists, exact float values).

        Parameters
        ----------
        include_labels : bool
            Include the label image as nested lists (``truth.json`` leaves it out).

        Returns
        -------
        data : dict
            Keys ``format``, ``version``, ``size`` ([H, W]), ``labels`` (if included),
            ``target``, ``visible``, ``segments``, ``hidden_fraction``, ``occluders``,
            ``occluder_labels``, ``transform``, ``label``, ``seed``, ``requested_fraction``.
        """
        data: dict[str, Any] = {
            "format": SCENE_FORMAT,
            "version": SCENE_VERSION,
            "size": list(self.size),
        }
        if include_labels:
            data["labels"] = self.labels.tolist()
        data.update(
            target=self.target.tolist(),
            visible=self.visible.tolist(),
            segments=[s.tolist() for s in self.segments],
            hidden_fraction=self.hidden_fraction,
            occluders=[o.tolist() for o in self.occluders],
            occluder_labels=list(self.occluder_labels),
            transform=dict(self.transform),
            label=self.label,
            seed=self.seed,
            requested_fraction=self.requested_fraction,
        )
        return data

    @classmethod
    def from_dict(cls, data: Any) -> Scene:
        """Rebuild a scene from :meth:`to_dict` output, checking every field.

        Raises
        ------
        InvalidInputError
            Wrong format or version, a missing key, or a value of the wrong shape or range.
        """
        if not isinstance(data, dict):
            raise InvalidInputError(f"scene data must be a dict, got {type(data).__name__}")
        fmt = data.get("format", SCENE_FORMAT)
        if fmt != SCENE_FORMAT:
            raise InvalidInputError(f"not a shapegrasp scene: format is {fmt!r}")
        version = data.get("version", SCENE_VERSION)
        if version != SCENE_VERSION:
            raise InvalidInputError(
                f"scene format version {version!r} is not supported (expected {SCENE_VERSION})"
            )
        required = (
            "labels",
            "target",
            "visible",
            "segments",
            "hidden_fraction",
            "occluders",
            "transform",
        )
        missing = [k for k in required if k not in data]
        if missing:
            raise InvalidInputError(f"scene data lacks {', '.join(missing)}")
        labels = np.asarray(data["labels"])
        size = data.get("size")
        if size is not None and list(np.shape(labels)) != list(size):
            raise InvalidInputError(
                f"labels have shape {list(np.shape(labels))} but size says {size}"
            )
        for key in ("segments", "occluders", "occluder_labels"):
            if key in data and not isinstance(data[key], list):
                raise InvalidInputError(f"{key} must be a list")
        return cls(
            labels=labels,
            target=data["target"],
            visible=np.asarray(data["visible"]),
            segments=data["segments"],
            hidden_fraction=data["hidden_fraction"],
            occluders=data["occluders"],
            transform=data["transform"],
            label=data.get("label", ""),
            seed=data.get("seed", 0),
            occluder_labels=data.get("occluder_labels", []),
            requested_fraction=data.get("requested_fraction"),
        )

    def save(self, folder: Any, *, overwrite: bool = False) -> Path:
        """Write ``labels.png`` and ``truth.json`` into `folder` (created if needed).

        Parameters
        ----------
        folder : str or os.PathLike
            Destination folder.
        overwrite : bool
            Replace existing files; otherwise an existing file raises FileExistsError.

        Returns
        -------
        folder : pathlib.Path
        """
        from PIL import Image

        dest = Path(folder)
        bits16 = int(self.labels.max()) > 255
        img = self.labels.astype(np.uint16 if bits16 else np.uint8)

        def write_png(tmp: str) -> None:
            Image.fromarray(img).save(tmp, format="PNG")

        text = json.dumps(
            self.to_dict(include_labels=False), allow_nan=False, separators=(",", ":")
        )

        def write_json(tmp: str) -> None:
            Path(tmp).write_text(text + "\n", encoding="utf-8")

        atomic_write(dest / _LABELS_FILE, write_png, overwrite=overwrite, suffix=".png")
        atomic_write(dest / _TRUTH_FILE, write_json, overwrite=overwrite, suffix=".json")
        return dest


def load_scene(folder: Any) -> Scene:
    """Read a scene written by :meth:`Scene.save`.

    Parameters
    ----------
    folder : str or os.PathLike
        Folder holding ``labels.png`` and ``truth.json``.

    Returns
    -------
    scene : Scene

    Raises
    ------
    InvalidInputError
        The folder or ``truth.json`` is missing, not JSON, not a scene file, or inconsistent.
    InvalidImageError
        ``labels.png`` is missing, unreadable, or disagrees with ``truth.json``.
    """
    from PIL import Image, UnidentifiedImageError

    root = Path(folder)
    if not root.is_dir():
        raise InvalidInputError(f"no scene folder at {root}")
    truth_path = root / _TRUTH_FILE
    labels_path = root / _LABELS_FILE
    if not truth_path.is_file():
        raise InvalidInputError(f"{truth_path}: missing (not a saved scene folder?)")
    if not labels_path.is_file():
        raise InvalidImageError(f"{labels_path}: missing (the label image of the scene)")
    try:
        data = json.loads(truth_path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InvalidInputError(f"{truth_path}: not valid JSON (truncated?): {exc}") from None
    if not isinstance(data, dict) or data.get("format") != SCENE_FORMAT:
        raise InvalidInputError(f"{truth_path}: not a shapegrasp scene file")
    if "labels" in data:
        raise InvalidInputError(f"{truth_path}: unexpected 'labels' (they belong in labels.png)")
    try:
        with Image.open(labels_path) as im:
            im.load()
            if im.mode not in ("L", "I;16", "I"):
                raise InvalidImageError(
                    f"{labels_path}: expected an 8- or 16-bit greyscale label image, "
                    f"got mode {im.mode}"
                )
            labels = np.asarray(im).astype(np.int32)
    except InvalidImageError:
        raise
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        raise InvalidImageError(f"{labels_path}: not a readable PNG ({exc})") from None
    size = data.get("size")
    if not isinstance(size, list) or list(labels.shape) != size:
        raise InvalidImageError(
            f"{labels_path}: image shape {list(labels.shape)} does not match size {size} "
            f"in {_TRUTH_FILE}"
        )
    data["labels"] = labels
    try:
        return Scene.from_dict(data)
    except (InvalidInputError, InputTypeError) as exc:
        cls = InvalidInputError if isinstance(exc, InputTypeError) else type(exc)
        raise cls(f"{root}: {exc}") from None


def segment_observation(scene: Scene) -> list[NDArray[np.float64]]:
    """The visible segments of a scene's target, as writable copies.

    Parameters
    ----------
    scene : Scene

    Returns
    -------
    segments : list of (k, 2) ndarray of float64
        Open polylines in scene pixels, in order around the object (see :class:`Scene`).
    """
    if not isinstance(scene, Scene):
        raise InputTypeError(f"scene must be a Scene, got {type(scene).__name__}")
    return [np.array(s, dtype=np.float64) for s in scene.segments]


# ------------------------------------------------------------------------------------------
# geometry helpers
# ------------------------------------------------------------------------------------------


def _rotation(angle: float) -> NDArray[np.float64]:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def _inside(polygon: NDArray[np.float64], pts: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Which of `pts` lie inside the closed `polygon` (bounding-box prefilter)."""
    lo = polygon.min(axis=0)
    hi = polygon.max(axis=0)
    cand = np.all((pts >= lo) & (pts <= hi), axis=1)
    out = np.zeros(len(pts), dtype=bool)
    if cand.any():
        out[cand] = _MplPath(polygon).contains_points(pts[cand])
    return out


def _edge_weights(contour: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per-point share of the perimeter: half of each adjacent edge, normalised to sum 1."""
    edges = np.diff(cumulative_arc_length(contour))
    w = 0.5 * (edges + np.roll(edges, 1))
    return w / w.sum()


def _runs(visible: NDArray[np.bool_]) -> list[NDArray[np.intp]]:
    """Index arrays of the maximal cyclic runs of True, ordered by first index."""
    n = len(visible)
    if visible.all():
        return [np.arange(n)]
    if not visible.any():
        return []
    h0 = int(np.flatnonzero(~visible)[0])
    order = (np.arange(n) + h0) % n  # starts at a hidden point: no run wraps in this order
    v = visible[order].astype(np.int8)
    d = np.diff(np.concatenate([[0], v, [0]]))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1)
    runs = [order[a:b] for a, b in zip(starts, ends, strict=True)]
    runs.sort(key=lambda r: int(r[0]))
    return runs


def _fill(polygon: NDArray[np.float64], shape: tuple[int, int]) -> NDArray[np.bool_]:
    """Pixels of an (H, W) image whose centres lie inside `polygon` (x = column, y = row).

    The same pixels as :func:`skimage.draw.polygon` up to ties on the boundary, by an
    even-odd scanline fill that costs O(H W + crossings) instead of O(pixels x vertices)
    (a 800-vertex polygon: ~0.3 ms instead of ~25 ms). Edges cover rows y0 <= r < y1 and a
    span covers columns left <= c < right, so no pixel is counted twice.
    """
    h, w = shape
    x0, y0 = polygon[:, 0], polygon[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    r_lo = np.clip(np.ceil(np.minimum(y0, y1)), 0, h).astype(np.intp)
    r_hi = np.clip(np.ceil(np.maximum(y0, y1)), 0, h).astype(np.intp)
    count = np.maximum(r_hi - r_lo, 0)
    total = int(count.sum())
    mask = np.zeros(shape, dtype=bool)
    if total == 0:
        return mask
    edge = np.repeat(np.arange(len(polygon)), count)
    first = np.repeat(np.cumsum(count) - count, count)
    rows = r_lo[edge] + (np.arange(total) - first)
    t = (rows - y0[edge]) / (y1[edge] - y0[edge])
    xs = x0[edge] + t * (x1[edge] - x0[edge])
    order = np.lexsort((xs, rows))
    rows, xs = rows[order], xs[order]
    row = rows[0::2]
    left = np.clip(np.ceil(xs[0::2]), 0, w).astype(np.intp)
    right = np.clip(np.ceil(xs[1::2]), 0, w).astype(np.intp)
    n = h * (w + 1)
    acc = np.bincount(row * (w + 1) + left, minlength=n) - np.bincount(
        row * (w + 1) + right, minlength=n
    )
    mask[:] = np.cumsum(acc.reshape(h, w + 1), axis=1)[:, :w] > 0
    return mask


def _simple_shape(kind: str, rng: np.random.Generator) -> NDArray[np.float64]:
    """A disc, rectangle or ellipse of unit equivalent radius centred at the origin."""
    if kind == "disc":
        t = np.linspace(0.0, 2.0 * np.pi, 96, endpoint=False)
        return np.column_stack([np.cos(t), np.sin(t)])
    if kind == "ellipse":
        ratio = rng.uniform(0.35, 0.8)
        a = 1.0 / math.sqrt(ratio)
        t = np.linspace(0.0, 2.0 * np.pi, 96, endpoint=False)
        return np.column_stack([a * np.cos(t), a * ratio * np.sin(t)])
    ratio = rng.uniform(0.25, 1.0)
    w = math.sqrt(math.pi / ratio)
    h = w * ratio
    k = 12
    u = np.arange(k) / k
    corners = np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2.0
    sides = [corners[i] + np.outer(u, corners[(i + 1) % 4] - corners[i]) for i in range(4)]
    return np.vstack(sides)


def _normalise_silhouette(contour: NDArray[np.float64]) -> NDArray[np.float64]:
    """Shift a silhouette so its deepest interior point is the origin, scale to unit radius.

    The deepest point (largest distance to the boundary, found on a small raster) is the
    anchor the occluder is grown about (a vertex mean can lie outside, e.g. for a banana).
    """
    pts = contour - contour.mean(axis=0)
    pts = pts / math.sqrt(abs(signed_area(pts)) / math.pi)
    lo = pts.min(axis=0)
    span = float((pts.max(axis=0) - lo).max())
    res = 63.0 / span
    grid = (pts - lo) * res + 2.0
    mask = _fill(grid, (68, 68))
    if mask.any():
        dist = ndi.distance_transform_edt(mask)
        r, c = np.unravel_index(int(np.argmax(dist)), dist.shape)
        anchor = (np.array([c, r], dtype=np.float64) - 2.0) / res + lo
    else:
        anchor = np.zeros(2)
    return pts - anchor


# ------------------------------------------------------------------------------------------
# making scenes
# ------------------------------------------------------------------------------------------


def _as_generator(rng: Any) -> tuple[np.random.Generator, int]:
    """The scene generator and its seed from an int seed, a Generator, or None."""
    if rng is None:
        seed = int(np.random.default_rng().integers(2**32))
    elif isinstance(rng, np.random.Generator):
        seed = int(rng.integers(2**32))
    elif isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        seed = int(rng)
        if seed < 0:
            raise InvalidInputError(f"rng seed must be >= 0, got {seed}")
    else:
        raise InputTypeError(
            f"rng must be an int seed, a numpy Generator or None, got {type(rng).__name__}"
        )
    return np.random.default_rng(seed), seed


def _occluder_list(occluders: Any, name: str = "occluders") -> list[NDArray[np.float64]]:
    if isinstance(occluders, np.ndarray) and occluders.ndim == 2:
        raise InputTypeError(f"{name} must be a sequence of (M, 2) contours, not one array")
    if isinstance(occluders, (str, bytes)) or not isinstance(occluders, (Sequence, np.ndarray)):
        raise InputTypeError(f"{name} must be a sequence of (M, 2) contours")
    return [as_contour(o, name=f"{name}[{i}]") for i, o in enumerate(occluders)]


class _Trial:
    """One random placement of occluders on the target, grown together by a scale factor."""

    def __init__(
        self,
        target: NDArray[np.float64],
        shapes: list[NDArray[np.float64]],
        rng: np.random.Generator,
    ) -> None:
        n = len(target)
        self.target = target
        first = int(rng.integers(n))
        idx = [first]
        if len(shapes) > 1:
            idx.append((first + int(rng.uniform(0.3, 0.7) * n)) % n)
        self.parts = []
        for k, (shape, i) in enumerate(zip(shapes, idx, strict=True)):
            p = target[i]
            tangent = target[(i + 1) % n] - target[i - 1]
            normal = np.array([tangent[1], -tangent[0]]) / max(np.hypot(*tangent), 1e-12)
            local = shape @ _rotation(rng.uniform(0.0, 2.0 * np.pi)).T
            rel = 1.0 if k == 0 else rng.uniform(0.75, 1.25)
            offset = rng.uniform(-0.3, 0.6)  # along the outward normal, in occluder radii
            self.parts.append((p, normal * offset, local, rel))

    def polygons(self, s: float) -> list[NDArray[np.float64]]:
        return [p + rel * s * (shift + local) for p, shift, local, rel in self.parts]

    def hidden(self, s: float) -> tuple[NDArray[np.bool_], list[NDArray[np.bool_]]]:
        each = [_inside(poly, self.target) for poly in self.polygons(s)]
        return np.logical_or.reduce(each), each


def _bisect(
    trial: _Trial, weights: NDArray[np.float64], goal: float, tol: float, s_hi: float
) -> float | None:
    """Scale at which the hidden fraction is within `tol` of `goal` (> 0), or None."""

    def frac(s: float) -> float:
        return float(weights[trial.hidden(s)[0]].sum())

    if frac(s_hi) < goal - tol:
        return None
    lo, hi = 0.0, s_hi
    best: tuple[float, float] | None = None
    for _ in range(48):
        mid = 0.5 * (lo + hi)
        h = frac(mid)
        if h > 0.0 and abs(h - goal) <= tol:
            if best is None or abs(h - goal) < best[1]:
                best = (mid, abs(h - goal))
            if abs(h - goal) <= 0.2 * tol:
                break
        if h < goal:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-9 * s_hi:
            break
    return None if best is None else best[0]


def make_scene(
    target: Any,
    occluders: Sequence[Any] = (),
    *,
    hidden_fraction: float = 0.3,
    rng: Any = None,
    label: str = "",
    size: int = 256,
    tolerance: float = 0.05,
    max_tries: int = 50,
    occluder_labels: Sequence[str] | None = None,
) -> Scene:
    """Place a target silhouette in a scene and occlude a requested fraction of its boundary.

    The target is rotated by a random angle in [0, 2π), scaled so its larger extent is a
    random 40–60 % of `size`, and placed at random with a margin of 5 % of `size` to the
    image border. Then, up to `max_tries` times: one occluder (two, at boundary points about
    half the perimeter apart, for requests >= 0.4; either for requests in [0.2, 0.4)) is put
    on random boundary points of the target, offset a little along the outward normal, and
    grown by bisection on its scale until the measured hidden fraction is within `tolerance`
    of the request. A placement is accepted when, in addition, at least 25 % of the boundary
    and 20 % of the target's pixels stay visible, every occluder hides part of the boundary,
    and every visible run has at least two points.

    Parameters
    ----------
    target : (N, 2) array_like
        Closed contour of the target, any scale and position, either orientation.
    occluders : sequence of (M, 2) array_like
        Silhouettes to occlude with (chosen at random per occluder, with random rotation).
        If empty, simple shapes are used: discs, rectangles and ellipses.
    hidden_fraction : float
        Requested hidden boundary length / perimeter, in [0, 0.75]. 0 gives a scene without
        occluders whose single segment is the whole contour.
    rng : int, numpy.random.Generator or None
        Seed (>= 0) or generator; an int always gives the identical scene. A generator (or
        None: fresh entropy) is used to draw the scene's seed, stored in ``Scene.seed``.
    label : str
        Class name of the target, stored in the scene.
    size : int
        Width and height of the square scene, in pixels (>= 32).
    tolerance : float
        Largest accepted |measured - requested| hidden fraction, in (0, 0.5].
    max_tries : int
        Number of random occluder placements before giving up (>= 1).
    occluder_labels : sequence of str, optional
        Names of `occluders` (e.g. their class names), stored in the scene.

    Returns
    -------
    scene : Scene
        The target contour has max(200, min(4 N, 1600)) points evenly spaced by arc length.

    Raises
    ------
    InvalidInputError
        A bad argument, or no acceptable placement in `max_tries` tries.
    InputTypeError
        An argument of the wrong type.
    InvalidContourError
        A malformed contour.
    """
    contour = as_contour(target, name="target")
    occ_in = _occluder_list(occluders)
    fraction = check_real(
        hidden_fraction, "hidden_fraction", minimum=0.0, maximum=MAX_HIDDEN_FRACTION
    )
    size = check_positive_int(size, "size", minimum=32)
    tol = check_real(tolerance, "tolerance", minimum=0.0, maximum=0.5, strict_min=True)
    max_tries = check_positive_int(max_tries, "max_tries")
    if not isinstance(label, str):
        raise InputTypeError(f"label must be a str, got {type(label).__name__}")
    if occluder_labels is None:
        names_in = ["silhouette"] * len(occ_in)
    else:
        names_in = list(occluder_labels)
        if len(names_in) != len(occ_in) or not all(isinstance(s, str) for s in names_in):
            raise InvalidInputError(
                f"occluder_labels must be {len(occ_in)} strings, one per occluder"
            )
    gen, seed = _as_generator(rng)

    # the similarity transform and the dense target
    angle = float(gen.uniform(0.0, 2.0 * np.pi))
    rot = _rotation(angle)
    rotated = contour @ rot.T
    extent = float(np.ptp(rotated, axis=0).max())
    scale = float(gen.uniform(0.4, 0.6)) * size / extent
    rotated *= scale
    lo = rotated.min(axis=0)
    span = rotated.max(axis=0) - lo
    margin = 0.05 * size
    room = np.maximum((size - 1.0 - 2.0 * margin) - span, 0.0)
    shift = margin + gen.uniform(0.0, 1.0, size=2) * room - lo
    placed = rotated + shift
    n_dense = max(_MIN_TARGET_POINTS, min(4 * len(contour), _MAX_TARGET_POINTS))
    dense = resample(placed, n_dense)
    transform = {"scale": scale, "angle": angle, "tx": float(shift[0]), "ty": float(shift[1])}
    shape = (size, size)
    target_mask = _fill(dense, shape)
    target_pixels = int(np.count_nonzero(target_mask))

    def finish(
        occ: list[NDArray[np.float64]], names: list[str], visible: NDArray[np.bool_]
    ) -> Scene:
        labels = np.zeros(shape, dtype=np.int32)
        labels[target_mask] = 1
        for k, poly in enumerate(occ):
            labels[_fill(poly, shape)] = k + 2
        if visible.all():
            segments = [dense.copy()]
        else:
            segments = [dense[r] for r in _runs(visible)]
        return Scene(
            labels=labels,
            target=dense,
            visible=visible,
            segments=segments,
            hidden_fraction=float(weights[~visible].sum()),
            occluders=occ,
            transform=transform,
            label=label,
            seed=seed,
            occluder_labels=names,
            requested_fraction=fraction,
        )

    weights = _edge_weights(dense)
    if fraction == 0.0:
        return finish([], [], np.ones(n_dense, dtype=bool))

    silhouettes = [_normalise_silhouette(o) for o in occ_in]
    s_hi = 2.0 * float(np.hypot(*span))
    reasons: dict[str, int] = {}  # why each placement was rejected, for the error message
    for _ in range(max_tries):
        if fraction >= 0.4:
            count = 2
        elif fraction >= 0.2:
            count = 1 + int(gen.integers(2))
        else:
            count = 1
        shapes, names = [], []
        for _k in range(count):
            if silhouettes:
                j = int(gen.integers(len(silhouettes)))
                shapes.append(silhouettes[j])
                names.append(names_in[j])
            else:
                kind = _SIMPLE_SHAPES[int(gen.integers(len(_SIMPLE_SHAPES)))]
                shapes.append(_simple_shape(kind, gen))
                names.append(kind)
        trial = _Trial(dense, shapes, gen)
        s = _bisect(trial, weights, fraction, tol, s_hi)
        if s is None:
            reasons["hidden fraction not reached"] = (
                reasons.get("hidden fraction not reached", 0) + 1
            )
            continue
        hidden, each = trial.hidden(s)
        visible = ~hidden
        h = float(weights[hidden].sum())
        why: str | None = None
        if h > MAX_HIDDEN_FRACTION:
            why = "less than 25% of the boundary visible"
        elif not all(e.any() for e in each):
            why = "an occluder misses the boundary"
        elif any(len(r) < 2 for r in _runs(visible)):
            why = "a visible run of a single point"
        if why is None:
            scene = finish(trial.polygons(s), names, visible)
            if np.count_nonzero(scene.labels == 1) >= MIN_VISIBLE_AREA * target_pixels:
                return scene
            why = "less than 20% of the area visible"
        reasons[why] = reasons.get(why, 0) + 1
    detail = ", ".join(f"{k}: {v}" for k, v in sorted(reasons.items()))
    raise InvalidInputError(
        f"could not hide {fraction:.3f} ± {tol:.3f} of the target's boundary while keeping "
        f">= 25% of the boundary and >= 20% of the area visible, in {max_tries} placements "
        f"({detail}); request a smaller hidden_fraction, a larger tolerance or more max_tries"
    )


def make_scenes(
    contours: Sequence[Any],
    labels: Sequence[str],
    *,
    hidden_fractions: Sequence[float] = (0.1, 0.2, 0.3, 0.45, 0.6),
    per_shape: int = 1,
    rng: Any = 0,
    folder: Any = None,
    size: int = 256,
    tolerance: float = 0.05,
    overwrite: bool = False,
) -> list[Scene]:
    """Build an occlusion benchmark: scenes of every shape at every hidden fraction.

    For each contour (in order), each fraction (in order) and each of `per_shape`
    repetitions, one scene is made by :func:`make_scene` with its own seed drawn from `rng`.
    With probability 1/2 (and when the collection has other classes) its occluders are drawn
    from up to three random shapes of the collection with a *different* label; otherwise
    simple shapes are used. If the silhouette occluders cannot meet the request, the scene
    is remade with simple shapes from the same seed.

    Parameters
    ----------
    contours : sequence of (N, 2) array_like
        The labelled silhouettes.
    labels : sequence of str
        Class name of each contour.
    hidden_fractions : sequence of float
        Requested hidden fractions, each in [0, 0.75].
    per_shape : int
        Scenes per (shape, fraction) pair.
    rng : int or numpy.random.Generator
        Seed or generator; the same seed gives the same benchmark.
    folder : str or os.PathLike, optional
        If given, scene k is saved into ``folder/<k:04d>/`` and ``folder/index.json`` lists
        the scenes (folder, shape index, label, requested and measured fraction, seed).
    size : int
        Scene size in pixels.
    tolerance : float
        Hidden fraction tolerance, as in :func:`make_scene`.
    overwrite : bool
        Replace existing scene files in `folder`.

    Returns
    -------
    scenes : list of Scene
        In the order described above.

    Raises
    ------
    InvalidInputError
        Bad arguments, or a scene that cannot be made even with simple occluders.
    """
    if isinstance(contours, np.ndarray) and contours.ndim == 2:
        raise InputTypeError("contours must be a sequence of (N, 2) contours, not one array")
    shapes = _occluder_list(contours, "contours")
    if not shapes:
        raise InvalidInputError("contours is empty")
    if isinstance(labels, str) or not isinstance(labels, (Sequence, np.ndarray)):
        raise InputTypeError("labels must be a sequence of str")
    names = [str(x) if isinstance(x, np.str_) else x for x in labels]
    if len(names) != len(shapes) or not all(isinstance(x, str) for x in names):
        raise InvalidInputError(f"labels must be {len(shapes)} strings, one per contour")
    if isinstance(hidden_fractions, (str, bytes)) or not isinstance(
        hidden_fractions, (Sequence, np.ndarray)
    ):
        raise InputTypeError("hidden_fractions must be a sequence of numbers")
    fractions = [
        check_real(f, f"hidden_fractions[{i}]", minimum=0.0, maximum=MAX_HIDDEN_FRACTION)
        for i, f in enumerate(hidden_fractions)
    ]
    if not fractions:
        raise InvalidInputError("hidden_fractions is empty")
    per_shape = check_positive_int(per_shape, "per_shape")
    if isinstance(rng, np.random.Generator):
        master = rng
    elif isinstance(rng, (int, np.integer)) and not isinstance(rng, bool) and rng >= 0:
        master = np.random.default_rng(int(rng))
    else:
        raise InputTypeError(f"rng must be an int seed >= 0 or a numpy Generator, got {rng!r}")
    root = None if folder is None else Path(folder)

    scenes: list[Scene] = []
    entries: list[dict[str, Any]] = []
    for i, (contour, name) in enumerate(zip(shapes, names, strict=True)):
        others = [j for j, other in enumerate(names) if other != name]
        for f in fractions:
            for _ in range(per_shape):
                seed = int(master.integers(2**32))
                use_silhouettes = bool(master.random() < 0.5) and bool(others) and f > 0
                occ: list[NDArray[np.float64]] = []
                occ_names: list[str] = []
                if use_silhouettes:
                    pick = master.choice(len(others), size=min(3, len(others)), replace=False)
                    occ = [shapes[others[int(k)]] for k in pick]
                    occ_names = [names[others[int(k)]] for k in pick]
                for attempt in (occ, []) if occ else ([],):
                    try:
                        scene = make_scene(
                            contour,
                            attempt,
                            hidden_fraction=f,
                            rng=seed,
                            label=name,
                            size=size,
                            tolerance=tolerance,
                            occluder_labels=occ_names if attempt else None,
                        )
                        break
                    except InvalidInputError as exc:
                        if attempt:  # silhouettes failed: remake with simple shapes
                            continue
                        raise InvalidInputError(
                            f"scene for contour {i} ({name!r}) at hidden fraction {f} could "
                            f"not be made even with simple occluders: {exc}"
                        ) from None
                k = len(scenes)
                scenes.append(scene)
                entries.append(
                    {
                        "index": k,
                        "folder": f"{k:04d}",
                        "shape": i,
                        "label": name,
                        "requested_fraction": f,
                        "hidden_fraction": scene.hidden_fraction,
                        "seed": scene.seed,
                        "occluder_labels": list(scene.occluder_labels),
                    }
                )
                if root is not None:
                    scene.save(root / f"{k:04d}", overwrite=overwrite)
    if root is not None:
        index = {
            "format": SCENE_FORMAT + "-index",
            "version": SCENE_VERSION,
            "size": size,
            "tolerance": tolerance,
            "hidden_fractions": fractions,
            "per_shape": per_shape,
            "rng": int(rng) if not isinstance(rng, np.random.Generator) else None,
            "scenes": entries,
        }
        text = json.dumps(index, indent=1, allow_nan=False)
        atomic_write(
            root / _INDEX_FILE,
            lambda tmp: Path(tmp).write_text(text + "\n", encoding="utf-8"),
            overwrite=overwrite,
            suffix=".json",
        )
    return scenes
