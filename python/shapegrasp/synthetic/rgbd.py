"""Synthetic RGB-D tabletop frames with ground truth: the test bed of the depth pipeline.

A robot's RGB-D camera (issue 20) sees flat-topped objects on a table from 0.7-0.9 m, often
obliquely. This module renders such frames with everything a depth segmenter, the occlusion
order and a metric grasp can be scored against: each object's visible and amodal masks, its
top-down footprint in metres, its height and what it rests on, and who is in front of whom.

Scene. A Kinect-class pinhole camera (fx = fy = 525 px at 640 x 480) at `camera_height` above
the table, tilted by `tilt_degrees` from looking straight down (rotation about the camera's x
axis, so the table's far side is at the top of the image). Objects are right prisms: a
footprint polygon in the table frame (:class:`shapegrasp.camera.TableFrame`) extruded from
its base height (0 on the table, or the top of the object it rests on) up by its height.
Optionally a floor and a wall lie beyond the table's edge.

Rendering. Each pixel's depth is where its ray meets the nearest surface: the table plane,
the room, or a prism's top face or a side wall facing the camera; which face a ray meets is
found by scan conversion of the faces' projections (pixel centres inside the projected
polygon), the depth by intersecting the ray with that face's plane. Colour is a procedural
texture (wood, gingham or stone table; stripes, blotches and printed-looking text labels on
objects) under Lambertian shading from a directional light, with the shadows the prisms
cast (a shadow map along the light's direction).

Depth, as a structured-light sensor measures it:

* noise σ_z = k z² with k drawn from [1.5, 3] mm/m² (Khoshelham & Elberink 2012 fit
  k ≈ 1.4 mm/m² for the Kinect v1 at 1-5 m; we allow up to twice that);
* quantised to 1 mm (the 16-bit millimetre PNG of ROS drivers);
* no measurement (NaN) in the IR projector's shadow (the projector sits
  :data:`PROJECTOR_BASELINE` to the camera's side, so a band beside each depth edge is
  unseen), at some pixels along depth edges (the correlation window straddles the edge), at
  grazing angles, beyond :data:`MAX_RANGE`, and in a few random holes.

The pixel frame and the camera frame are those of DESIGN.md (x right, y down; camera z
forward); footprints are (N, 2) table-frame metres with positive signed area.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from PIL import Image

from .._files import atomic_write
from .._validate import (
    as_contour,
    as_path,
    as_sequence,
    check_bool,
    check_positive_int,
    check_real,
    check_rng,
)
from ..camera import Camera, TableFrame, as_camera
from ..errors import InputTypeError, InvalidInputError, MissingFileError
from ._rgbd_render import (
    KINECT_FOCAL,
    MAX_RANGE,
    NOISE_COEFFICIENT,
    PROJECTOR_BASELINE,
    _environment,
    _frame,
    _grow,
    _inside,
    _kinect,
    _on_plane,
    _overlaps,
    _unit_shape,
    check_view,
    drawn_footprint,
    render,
)

__all__ = [
    "Prism",
    "RGBDObject",
    "RGBDScene",
    "make_rgbd_scene",
    "render_rgbd_scene",
    "load_rgbd_scene",
    "RGBD_FORMAT",
    "RGBD_VERSION",
    "KINECT_FOCAL",
    "NOISE_COEFFICIENT",
    "MAX_RANGE",
    "PROJECTOR_BASELINE",
]

#: ``format`` field of ``truth.json``.
RGBD_FORMAT = "shapegrasp-rgbd-scene"
#: Version of the folder format.
RGBD_VERSION = 1
_FILES = ("rgb.png", "depth.png", "camera.json", "truth.json", "masks.npz")


def _frozen(a: ArrayLike, dtype: Any = None) -> NDArray[Any]:
    out = np.array(a, dtype=dtype)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class Prism:
    """An object to render: a footprint extruded upwards, on the table or on another prism.

    Parameters
    ----------
    footprint : (N, 2) array_like
        Outline in the table frame, metres (either orientation; stored with positive area).
    height : float
        The prism's own height, metres (> 0).
    on : int, optional
        Index of the prism (earlier in the list) whose top face this one rests on.
    name : str
        Class name reported in the ground truth.
    """

    footprint: NDArray[np.float64]
    height: float
    on: int | None = None
    name: str = "object"

    def __post_init__(self) -> None:
        fp = as_contour(self.footprint, name="footprint")
        object.__setattr__(self, "footprint", _frozen(fp))
        object.__setattr__(
            self, "height", check_real(self.height, "height", minimum=0.0, strict_min=True)
        )
        if self.on is not None:
            object.__setattr__(self, "on", check_positive_int(self.on, "on", minimum=0))
        if not isinstance(self.name, str):
            raise InputTypeError(f"name must be a str, got {type(self.name).__name__}")


@dataclass(frozen=True, eq=False)
class RGBDObject:
    """Ground truth of one rendered object (arrays read-only).

    Attributes
    ----------
    id : int
        Position in :attr:`RGBDScene.objects`; ``labels`` holds ``id + 1``.
    name : str
        Class name.
    footprint : (N, 2) ndarray of float64
        Top-down outline in the table frame, metres, positive area.
    height, base : float
        Own height and base height above the table, metres (base 0 on the table, else the top
        of :attr:`support`).
    support : int or None
        Id of the object it rests on.
    visible, amodal : (H, W) ndarray of bool
        Pixels where the object is seen, and its whole image region as if it were alone.
    occluded_by : tuple of int
        Ids of the objects seen in front of it at some pixel of its amodal mask.
    colour : (3,) ndarray of float64
        Main colour of its texture, RGB in [0, 1].
    """

    id: int
    name: str
    footprint: NDArray[np.float64]
    height: float
    base: float
    support: int | None
    visible: NDArray[np.bool_]
    amodal: NDArray[np.bool_]
    occluded_by: tuple[int, ...]
    colour: NDArray[np.float64]

    @property
    def top(self) -> float:
        """Height of the top face above the table, metres."""
        return self.base + self.height


@dataclass(frozen=True, eq=False)
class RGBDScene:
    """One synthetic RGB-D frame and its ground truth (arrays read-only).

    Attributes
    ----------
    rgb : (H, W, 3) ndarray of uint8
    depth : (H, W) ndarray of float32
        Measured depth along the optical axis, metres, 1 mm steps; NaN = no measurement.
    camera : Camera
    table : TableFrame
        The table top's plane (z = 0 of the table frame).
    objects : tuple of RGBDObject
    depth_order : tuple of (int, int)
        ``(front, back)`` for every pair whose amodal masks overlap: `front`'s surface is the
        nearer one at most of the shared pixels.
    light : (3,) ndarray of float64
        Unit direction towards the light, table frame.
    depth_noise : float
        k of σ_z = k z² (metres⁻¹).
    table_extent : (4,) ndarray of float64
        ``(x_min, x_max, y_min, y_max)`` of the table top, table frame, metres (infinite
        without a room).
    """

    rgb: NDArray[np.uint8]
    depth: NDArray[np.float32]
    camera: Camera
    table: TableFrame
    objects: tuple[RGBDObject, ...]
    depth_order: tuple[tuple[int, int], ...]
    light: NDArray[np.float64]
    depth_noise: float
    table_extent: NDArray[np.float64]

    @property
    def labels(self) -> NDArray[np.int32]:
        """(H, W) label image: ``id + 1`` where an object is seen, 0 elsewhere."""
        out = np.zeros(self.depth.shape, dtype=np.int32)
        for o in self.objects:
            out[o.visible] = o.id + 1
        return out

    @property
    def table_mask(self) -> NDArray[np.bool_]:
        """(H, W) pixels that show the table top (inside its extent, no object in front)."""
        h, w = self.depth.shape
        rays = self.camera.backproject(np.ones((h, w))).reshape(-1, 3)
        n, o = self.table.normal, self.table.origin
        xy = self.table.to_table(rays * ((o @ n) / (rays @ n))[:, None])[:, :2]
        x0, x1, y0, y1 = self.table_extent
        on = (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)
        return on.reshape(h, w) & (self.labels == 0)

    @property
    def tilt_degrees(self) -> float:
        """Degrees between the optical axis and the table's downward normal."""
        return self.table.tilt_degrees

    def save(self, folder: Any, *, overwrite: bool = False) -> Path:
        """Write the frame and its truth to `folder` (created if needed).

        Files: ``rgb.png``, ``depth.png`` (uint16 mm, 0 = none), ``camera.json``,
        ``truth.json`` and ``masks.npz`` (``visible``, ``amodal``: (N, H, W) bool).

        Returns
        -------
        folder : pathlib.Path
        """
        out = as_path(folder, "folder")
        h, w = self.depth.shape
        mm = np.where(np.isnan(self.depth), 0, np.round(self.depth.astype(np.float64) * 1000))
        cam = {**self.camera.to_dict(), "width": w, "height": h}
        truth = {
            "format": RGBD_FORMAT,
            "version": RGBD_VERSION,
            "table": {"origin": self.table.origin.tolist(), "normal": self.table.normal.tolist()},
            "table_extent": [v if math.isfinite(v) else None for v in self.table_extent.tolist()],
            "light": self.light.tolist(),
            "depth_noise": self.depth_noise,
            "depth_order": [list(p) for p in self.depth_order],
            "objects": [
                {
                    "id": o.id,
                    "name": o.name,
                    "footprint": o.footprint.tolist(),
                    "height": o.height,
                    "base": o.base,
                    "support": o.support,
                    "occluded_by": list(o.occluded_by),
                    "colour": o.colour.tolist(),
                }
                for o in self.objects
            ],
        }
        stack = np.zeros((0, h, w), dtype=bool)
        masks = {
            "visible": np.array([o.visible for o in self.objects]) if self.objects else stack,
            "amodal": np.array([o.amodal for o in self.objects]) if self.objects else stack,
        }

        def png(arr: NDArray[Any]) -> Any:
            return lambda p: Image.fromarray(arr).save(p, format="PNG")

        def text(obj: Any) -> Any:
            return lambda p: Path(p).write_text(json.dumps(obj, indent=1) + "\n", "utf-8")

        def npz(p: str) -> None:
            with open(p, "wb") as f:
                np.savez_compressed(f, visible=masks["visible"], amodal=masks["amodal"])

        writers = [png(self.rgb), png(mm.astype(np.uint16)), text(cam), text(truth), npz]
        for name, write in zip(_FILES, writers, strict=True):
            atomic_write(out / name, write, overwrite=overwrite)
        return out


def load_rgbd_scene(folder: Any) -> RGBDScene:
    """Read a folder written by :meth:`RGBDScene.save`.

    Raises
    ------
    MissingFileError
        The folder or one of its files is missing.
    InvalidInputError
        A file is not of this format or does not match the others.
    """
    root = as_path(folder, "folder")
    for name in _FILES:
        if not (root / name).is_file():
            raise MissingFileError(f"folder {root} has no {name} (not an RGB-D scene folder)")
    try:
        truth = json.loads((root / "truth.json").read_text("utf-8"))
        camera = as_camera(
            json.loads((root / "camera.json").read_text("utf-8")), name="camera.json"
        )
        rgb = np.asarray(Image.open(root / "rgb.png").convert("RGB"))
        mm = np.asarray(Image.open(root / "depth.png")).astype(np.float64)
        with np.load(root / "masks.npz") as z:
            visible, amodal = z["visible"].astype(bool), z["amodal"].astype(bool)
    except (OSError, ValueError, KeyError) as exc:
        raise InvalidInputError(f"folder {root}: unreadable RGB-D scene file ({exc})") from None
    if not isinstance(truth, dict) or truth.get("format") != RGBD_FORMAT:
        raise InvalidInputError(f"{root / 'truth.json'} is not a {RGBD_FORMAT} file")
    if truth.get("version") != RGBD_VERSION:
        raise InvalidInputError(f"{root / 'truth.json'}: unknown version {truth.get('version')!r}")
    n = len(truth["objects"])
    if (
        mm.shape != rgb.shape[:2]
        or visible.shape != (n, *mm.shape)
        or amodal.shape != visible.shape
    ):
        raise InvalidInputError(f"folder {root}: image, depth and mask sizes do not match")
    camera.check_image(mm.shape, "depth.png")
    table = TableFrame.from_plane(truth["table"]["origin"], truth["table"]["normal"])
    objects = tuple(
        RGBDObject(
            id=int(o["id"]),
            name=str(o["name"]),
            footprint=_frozen(o["footprint"], np.float64),
            height=float(o["height"]),
            base=float(o["base"]),
            support=None if o["support"] is None else int(o["support"]),
            visible=_frozen(visible[k]),
            amodal=_frozen(amodal[k]),
            occluded_by=tuple(int(i) for i in o["occluded_by"]),
            colour=_frozen(o["colour"], np.float64),
        )
        for k, o in enumerate(truth["objects"])
    )
    depth = np.where(mm == 0, np.nan, mm / 1000.0).astype(np.float32)
    return RGBDScene(
        rgb=_frozen(rgb),
        depth=_frozen(depth),
        camera=camera,
        table=table,
        objects=objects,
        depth_order=tuple((int(a), int(b)) for a, b in truth["depth_order"]),
        light=_frozen(truth["light"], np.float64),
        depth_noise=float(truth["depth_noise"]),
        table_extent=_frozen(
            [
                (-1) ** (k + 1) * np.inf if v is None else v
                for k, v in enumerate(truth["table_extent"])
            ],
            np.float64,
        ),
    )


# --------------------------------------------------------------------------------------
# scenes: the camera, the table and the objects' layout
# --------------------------------------------------------------------------------------


def _check_prisms(prisms: Any) -> list[Prism]:
    items = as_sequence(prisms, "prisms")
    for k, p in enumerate(items):
        if not isinstance(p, Prism):
            raise InputTypeError(f"prisms[{k}] must be a Prism, got {type(p).__name__}")
        if p.on is not None and p.on >= k:
            raise InvalidInputError(
                f"prisms[{k}].on = {p.on}: a prism rests on an earlier one (index < {k})"
            )
    return items


def _check_range(value: Any, name: str, lo: float, hi: float) -> tuple[float, float]:
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
        value = (value, value)
    pair = as_sequence(value, name)
    if len(pair) != 2:
        raise InvalidInputError(f"{name} must be a number or a (min, max) pair, got {value!r}")
    a = check_real(pair[0], name, minimum=lo, maximum=hi)
    b = check_real(pair[1], name, minimum=lo, maximum=hi)
    if a > b or b <= 0:
        raise InvalidInputError(
            f"{name} must be (min, max) with 0 < max and min <= max, got {value!r}"
        )
    return a, b


def _check_size(size: Any) -> tuple[int, int]:
    pair = as_sequence(size, "size")
    if len(pair) != 2:
        raise InvalidInputError(f"size must be (height, width) in pixels, got {size!r}")
    h = check_positive_int(pair[0], "size", minimum=32, maximum=4096)
    w = check_positive_int(pair[1], "size", minimum=32, maximum=4096)
    return h, w


def _scene(
    prisms: Sequence[Prism],
    camera: Camera,
    table: TableFrame,
    gen: np.random.Generator,
    env: dict[str, Any],
) -> RGBDScene:
    """Render and wrap the ground truth."""
    depth_noise, extent, light = env["depth_noise"], env["extent"], env["light"]
    out = render(
        [p.footprint for p in prisms],
        [p.height for p in prisms],
        [p.on for p in prisms],
        camera,
        table,
        gen,
        **env,
    )
    objects = tuple(
        RGBDObject(
            id=k,
            name=p.name,
            footprint=drawn_footprint(p.footprint),  # as drawn (a long one resampled)
            height=float(p.height),
            base=float(out["base"][k]),
            support=p.on,
            visible=_frozen(out["visible"][k]),
            amodal=_frozen(out["amodal"][k]),
            occluded_by=out["occluded_by"][k],
            colour=_frozen(out["colours"][k]),
        )
        for k, p in enumerate(prisms)
    )
    return RGBDScene(
        rgb=_frozen(out["rgb"]),
        depth=_frozen(out["depth"]),
        camera=camera,
        table=table,
        objects=objects,
        depth_order=out["depth_order"],
        light=_frozen(light),
        depth_noise=float(depth_noise),
        table_extent=_frozen(extent),
    )


def _camera_and_table(
    camera: Any, size: Any, tilt_degrees: Any, camera_height: Any, gen: np.random.Generator
) -> tuple[Camera, TableFrame]:
    shape = _check_size(size)
    if camera is None:
        cam = _kinect(shape)
    else:
        cam = as_camera(camera)
        cam.check_image(shape, "size")
        cam = Camera(cam.fx, cam.fy, cam.cx, cam.cy, width=shape[1], height=shape[0])
    if tilt_degrees is None:
        tilt_degrees = gen.uniform(0.0, 45.0)
    if camera_height is None:
        camera_height = gen.uniform(0.7, 0.9)
    tilt = check_real(tilt_degrees, "tilt_degrees", minimum=0.0, maximum=60.0)
    height = check_real(camera_height, "camera_height", minimum=0.3, maximum=3.0)
    return cam, _frame(tilt, height)


def render_rgbd_scene(
    prisms: Sequence[Prism],
    *,
    tilt_degrees: float = 0.0,
    camera_height: float = 0.8,
    rng: Any = None,
    size: tuple[int, int] = (480, 640),
    camera: Any = None,
    depth_noise: float | None = None,
    room: bool = True,
) -> RGBDScene:
    """Render given prisms at given places: the known-answer counterpart of make_rgbd_scene.

    Parameters
    ----------
    prisms : sequence of Prism
        Footprints in the table frame (metres); the table frame's origin is where the optical
        axis meets the table, x along the image's x axis, y away from the camera.
    tilt_degrees, camera_height : float
        Camera pose: degrees from looking straight down (0 to 60), metres above the table.
    rng : numpy.random.Generator or int or None
        Textures, light and sensor noise.
    size : (int, int)
        (height, width) in pixels.
    camera : Camera or mapping, optional
        Intrinsics; default a Kinect-class camera (fx = fy = 525 px at 640 px wide).
    depth_noise : float, optional
        k of σ_z = k z² (metres⁻¹); default drawn from :data:`NOISE_COEFFICIENT`; 0 leaves
        only the 1 mm quantisation.
    room : bool
        A bounded table with a floor and a wall beyond its edge; False: an endless table.

    Returns
    -------
    RGBDScene
    """
    items = _check_prisms(prisms)
    gen = np.random.default_rng(check_rng(rng))
    cam, table = _camera_and_table(camera, size, tilt_degrees, camera_height, gen)
    noise = (
        None
        if depth_noise is None
        else check_real(depth_noise, "depth_noise", minimum=0.0, maximum=0.05)
    )
    env = _environment(cam, table, gen, noise, check_bool(room, "room"))
    return _scene(items, cam, table, gen, env)


def make_rgbd_scene(
    silhouettes: Sequence[Any] | None = None,
    *,
    n_objects: int | None = None,
    classes: Sequence[str] | None = None,
    tilt_degrees: float | None = None,
    camera_height: float | None = None,
    rng: Any = None,
    size: tuple[int, int] = (480, 640),
    camera: Any = None,
    object_size: Any = (0.05, 0.20),
    object_height: Any = (0.03, 0.15),
    stack_probability: float = 0.25,
    gap: float = 0.003,
    depth_noise: float | None = None,
    room: bool = True,
) -> RGBDScene:
    """A random tabletop RGB-D frame with its ground truth.

    Objects are prisms extruded from top-down silhouettes, placed without collisions on the
    part of the table the camera sees; about half are put next to an earlier one (touching
    or close, so they overlap in oblique views) and with `stack_probability` an object rests
    on a free top face, its centroid over it and at least 30 % of its footprint on it.

    Parameters
    ----------
    silhouettes : sequence, optional
        Top-down outlines: (N, 2) contours or (H, W) boolean masks in the image convention
        (x right, y down; any scale: each is resized). Object k uses ``silhouettes[k % len]``.
        Default: toy silhouettes of random classes (``shapegrasp.synthetic.toys``).
    n_objects : int, optional
        How many objects to place (default ``len(silhouettes)``, or 8); fewer when the table
        has no room left after repeated tries (each try shrinks the object a little).
    classes : sequence of str, optional
        Class name of each silhouette (default the toy class, or "object").
    tilt_degrees : float, optional
        Degrees from looking straight down, 0 to 60 (default drawn from [0, 45]).
    camera_height : float, optional
        Metres above the table, 0.3 to 3 (default drawn from [0.7, 0.9]).
    rng : numpy.random.Generator or int or None
        The only source of randomness: the same seed gives the same frame.
    size : (int, int)
        (height, width) in pixels (default 480 x 640).
    camera : Camera or mapping, optional
        Intrinsics (default Kinect-class: fx = fy = 525 px scaled to the width).
    object_size, object_height : float or (float, float)
        Range of each object's largest extent and of its height, metres.
    stack_probability : float
        Chance that an object is put on another one.
    gap : float
        Least clearance (metres) kept between footprints side by side; 0 lets objects touch
        (the hard case of a depth segmenter: no depth jump between them).
    depth_noise : float, optional
        k of σ_z = k z² (metres⁻¹), default drawn from :data:`NOISE_COEFFICIENT`.
    room : bool
        A bounded table with a floor and a wall beyond it; False: an endless table.

    Returns
    -------
    RGBDScene

    Examples
    --------
    >>> from shapegrasp.synthetic.rgbd import make_rgbd_scene
    >>> scene = make_rgbd_scene(n_objects=3, rng=1, size=(120, 160))
    >>> scene.rgb.shape, scene.depth.dtype, len(scene.objects)
    ((120, 160, 3), dtype('float32'), 3)
    """
    gen = np.random.default_rng(check_rng(rng))
    if silhouettes is not None:
        shapes_in = as_sequence(silhouettes, "silhouettes")
        if not shapes_in:
            raise InvalidInputError("silhouettes is empty; pass None for toy silhouettes")
        shapes = [_unit_shape(s, k) for k, s in enumerate(shapes_in)]
    n = check_positive_int(
        n_objects if n_objects is not None else (len(shapes) if silhouettes is not None else 8),
        "n_objects",
        minimum=0,
        maximum=64,
    )
    names: list[str] | None = None
    if classes is not None:
        names = [str(c) for c in as_sequence(classes, "classes")]
        want = len(shapes) if silhouettes is not None else n
        if len(names) != want:
            raise InvalidInputError(f"classes has {len(names)} names for {want} silhouettes")
    size_range = _check_range(object_size, "object_size", 0.005, 1.0)
    height_range = _check_range(object_height, "object_height", 0.001, 0.5)
    p_stack = check_real(stack_probability, "stack_probability", minimum=0.0, maximum=1.0)
    gap = check_real(gap, "gap", minimum=0.0, maximum=0.5)
    noise = (
        None
        if depth_noise is None
        else check_real(depth_noise, "depth_noise", minimum=0.0, maximum=0.05)
    )
    room = check_bool(room, "room")
    cam, table = _camera_and_table(camera, size, tilt_degrees, camera_height, gen)
    check_view(cam, table)  # (the placement region was empty: a bare ValueError)
    env = _environment(cam, table, gen, noise, room)
    w, h = cam.width or 0, cam.height or 0
    m = 0.04 * min(w, h)
    corners = _on_plane(cam, table, [[m, m], [w - m, m], [w - m, h - m], [m, h - m]])
    on_table = env["extent"] + (0.02, -0.02, 0.02, -0.02)
    lo = np.maximum(corners.min(axis=0), np.maximum((-0.55, -0.55), on_table[[0, 2]]))
    hi = np.minimum(corners.max(axis=0), np.minimum((0.55, 0.45), on_table[[1, 3]]))

    def in_view(fp: NDArray[np.float64], top: float) -> bool:
        if not _inside(fp, corners).all() or np.any((fp < lo) | (fp > hi)):
            return False
        uv = cam.project(table.to_camera(np.column_stack([fp, np.full(len(fp), top)])))
        return bool(np.all((uv >= m / 2) & (uv <= (w - m / 2, h - m / 2))))

    placed: list[Prism] = []
    for k in range(n):
        if silhouettes is None:
            from .toys import TOY_CLASSES, toy_mask

            cls = str(TOY_CLASSES[int(gen.integers(len(TOY_CLASSES)))])
            shape = _unit_shape(toy_mask(cls, gen), k)
            name = names[k] if names is not None else cls
        else:
            shape = shapes[k % len(shapes)]
            name = names[k % len(names)] if names is not None else "object"
        extent = gen.uniform(*size_range)
        height = gen.uniform(*height_range)
        free = [j for j, p in enumerate(placed) if p.on is None and all(q.on != j for q in placed)]
        support = int(gen.choice(free)) if free and gen.random() < p_stack else None
        for attempt in range(100):
            scale = extent * 0.9 ** (attempt // 20)
            a = gen.uniform(0, 2 * math.pi)
            rot = np.array([[math.cos(a), math.sin(a)], [-math.sin(a), math.cos(a)]])
            if support is not None:
                under = placed[support].footprint
                r = float(np.ptp(under, axis=0).max())
                scale = min(scale, r)
                centre = under.mean(axis=0) + gen.uniform(-0.25, 0.25, size=2) * r
            elif placed and gen.random() < 0.5:
                other = placed[int(gen.integers(len(placed)))].footprint
                b = gen.uniform(0, 2 * math.pi)
                dist = (np.ptp(other, axis=0).max() + scale) / 2 * gen.uniform(0.7, 1.1)
                centre = other.mean(axis=0) + dist * np.array([math.cos(b), math.sin(b)])
            else:
                centre = gen.uniform(lo, hi)
            fp = shape @ rot * scale + centre
            top = height + (0.0 if support is None else placed[support].height)
            if not in_view(fp, top):
                continue
            others = [p.footprint for j, p in enumerate(placed) if j != support]
            if any(_overlaps(_grow(fp, gap) if gap else fp, q) for q in others):
                continue
            if support is not None:
                probe = gen.uniform(fp.min(axis=0), fp.max(axis=0), size=(300, 2))
                probe = probe[_inside(probe, fp)]
                if (
                    not _inside(fp.mean(axis=0)[None], under)[0]
                    or _inside(probe, under).mean() < 0.3
                ):
                    continue
            placed.append(Prism(fp, height, on=support, name=name))
            break
    return _scene(placed, cam, table, gen, env)
