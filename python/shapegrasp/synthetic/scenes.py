"""Occluded observations with ground truth: the record and files of the occlusion benchmark.

Shape completion (paper §V) starts from an observation of *part* of an object's contour, and
the experiments of §VII classify and grasp toys that other toys partly cover. A
:class:`Scene` is one target silhouette in a square image, partly covered by occluders, with
the truth known, so that completion, classification and grasp planning can be scored on the
same scenes by any tool (:func:`~shapegrasp.synthetic.make_scene` makes them). The
occluders lie in front of the target, so the *visible segments* of the target are the parts
of its true boundary that are not inside any occluder, i.e. the parts that border the
background.

Conventions
-----------
All coordinates are in the scene's pixel frame of the package convention (DESIGN.md):
(x, y) with x to the right (column) and y down (row), pixel centres at integer coordinates.
Contours are closed float64 (N, 2) arrays, first point not repeated, positive shoelace area.

The objects follow the depth convention of :mod:`shapegrasp.synthetic`, listed bottom to
top: object 0 is the target (at the bottom), object ``k + 1`` is ``occluders[k]`` (a later
occluder lies on an earlier one), the label image holds ``i + 1`` of the top-most object at
each pixel (0 the background: 1 the target's visible pixels, ``k + 2`` those of
``occluders[k]``) and :attr:`Scene.depth` ranks them from the top (0 = top-most).

Files
-----
:meth:`Scene.save` writes a folder with ``labels.png`` (8-bit greyscale PNG, 16-bit when
there are more than 255 labels; the pixel value is the label) and ``truth.json`` (UTF-8 JSON
of :meth:`Scene.to_dict` without the label image; format ``"shapegrasp-scene"``, version 1).
Both are written atomically. :func:`load_scene` reads and checks them.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._files import atomic_write
from .._validate import check_positive_int, check_real
from ..errors import InputTypeError, InvalidImageError, InvalidInputError
from .palette import PALETTE, colour_cycle
from .pile import Pile
from .render import fill_polygon

__all__ = [
    "Scene",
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
        Seed of the generator that made the scene: :func:`~shapegrasp.synthetic.make_scene`
        with ``rng=seed`` and the same inputs reproduces it.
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
    def depth(self) -> list[int]:
        """Depth rank from the top of the target and each occluder: ``[n - 1, ..., 0]``.

        Object 0 is the target, object ``k + 1`` is ``occluders[k]``; 0 = top-most.
        """
        n = 1 + len(self.occluders)
        return [n - 1 - i for i in range(n)]

    @property
    def size(self) -> tuple[int, int]:
        """(H, W) of the label image, in pixels."""
        return (int(self.labels.shape[0]), int(self.labels.shape[1]))

    def as_pile(self) -> Pile:
        """The scene as a :class:`~shapegrasp.synthetic.Pile`: the target, then the occluders.

        Each object's mask is its full polygon filled as the scene was painted
        (:func:`~shapegrasp.synthetic.render.fill_polygon`), with ``"outline"`` that polygon,
        ``depth`` as :attr:`depth` and a colour of :data:`~shapegrasp.synthetic.PALETTE`, so
        ``scene.as_pile().labels`` equals :attr:`labels` and the pile can be rendered.

        Returns
        -------
        Pile
            ``target`` set to :attr:`label`; object labels :attr:`label` and
            :attr:`occluder_labels` (or "").
        """
        polygons = [self.target, *self.occluders]
        names = [self.label, *(self.occluder_labels or [""] * len(self.occluders))]
        colours = colour_cycle(len(polygons), PALETTE)
        objects = [
            {
                "label": names[i],
                "mask": fill_polygon(poly, self.size),
                "colour": colours[i],
                "depth": d,
                "outline": poly,
            }
            for i, (poly, d) in enumerate(zip(polygons, self.depth, strict=True))
        ]
        return Pile(objects, self.size, self.label or None)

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
