"""Pinhole cameras and the support plane's frame: pixels and depth to metres and back.

Geometry layer. The paper's models are 2-D outlines in the image; a robot's RGB-D camera
also measures depth, and a tabletop robot's gripper closes over the table. This module holds
the two frames DESIGN.md names (Conventions):

* the **camera frame** (REP 103's optical frame): metres, x right, y down, z forward;
* the **table frame**: metres on the support plane, z up along its normal, so an object's
  points projected onto the plane give a top-down outline that does not depend on the view.

A :class:`Camera` maps pixels plus depth to camera-frame points (:meth:`Camera.backproject`)
and back (:meth:`Camera.project`); a :class:`TableFrame` maps camera-frame points to table
coordinates and back. Arrays are float64; pixel coordinates are (x, y) = (column, row) of the
pixel's centre.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import InputTypeError, InvalidInputError

__all__ = ["Camera", "TableFrame", "as_camera", "MAX_FIELD_OF_VIEW"]

#: Widest field of view (degrees, across the image along either axis) a camera given here
#: may have: wider than any depth camera's pinhole mode (Kinect v1 57°, RealSense D4xx up
#: to 87°, Azure Kinect up to 120°), below the pinhole model's 180°. Focal lengths in
#: millimetres or metres instead of pixels give 170° and more.
MAX_FIELD_OF_VIEW = 160.0


def _positive(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputTypeError(f"camera {name} must be a number, got {type(value).__name__}")
    v = float(value)
    if not math.isfinite(v) or v <= 0:
        raise InvalidInputError(f"camera {name} must be positive and finite, got {value!r}")
    return v


def _finite(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputTypeError(f"camera {name} must be a number, got {type(value).__name__}")
    v = float(value)
    if not math.isfinite(v):
        raise InvalidInputError(f"camera {name} must be finite, got {value!r}")
    return v


@dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics (pixels): focal lengths and principal point, no distortion.

    Parameters
    ----------
    fx, fy : float
        Focal lengths in pixels (> 0).
    cx, cy : float
        Principal point in pixels (x = column, y = row).
    width, height : int, optional
        Image size in pixels, checked against the images when given.

    Examples
    --------
    >>> from shapegrasp.camera import Camera
    >>> cam = Camera(fx=525.0, fy=525.0, cx=319.5, cy=239.5)
    >>> cam.project(cam.backproject_points([[319.5, 239.5]], [0.8]))
    array([[319.5, 239.5]])
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int | None = None
    height: int | None = None

    def __post_init__(self) -> None:
        for name in ("fx", "fy"):
            object.__setattr__(self, name, _positive(getattr(self, name), name))
        for name in ("cx", "cy"):
            object.__setattr__(self, name, _finite(getattr(self, name), name))
        for name in ("width", "height"):
            v = getattr(self, name)
            if v is not None:
                # (640.0, as JSON writers give it, is 640)
                whole = isinstance(v, (float, np.floating)) and float(v).is_integer()
                integer = isinstance(v, (int, np.integer)) and not isinstance(v, bool)
                if not (integer or whole) or v <= 0:
                    raise InvalidInputError(f"camera {name} must be a positive integer, got {v!r}")
                object.__setattr__(self, name, int(v))

    @property
    def K(self) -> NDArray[np.float64]:  # noqa: N802  (the usual name of the matrix)
        """The 3 × 3 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def check_image(self, shape: tuple[int, ...], name: str = "image") -> None:
        """Raise InvalidInputError when an image of `shape` (H, W, ...) is not this camera's.

        Not its size (when the camera has one), or a field of view across it wider than
        :data:`MAX_FIELD_OF_VIEW` (focal lengths not in pixels).
        """
        h, w = int(shape[0]), int(shape[1])
        if (self.width is not None and self.width != w) or (
            self.height is not None and self.height != h
        ):
            raise InvalidInputError(
                f"{name} is {w}x{h} pixels but the camera is {self.width}x{self.height}"
            )
        for c, n, axis in ((self.cx, w, "cx"), (self.cy, h, "cy")):
            if not -n <= c <= 2 * n:  # a crop moves it, but not a whole image away
                raise InvalidInputError(
                    f"camera {axis} = {c:g} lies more than the {name}'s size outside its "
                    f"{w}x{h} pixels: not this image's principal point (pixels, from the "
                    "top-left corner?)"
                )
        for f, c, n, axis in ((self.fx, self.cx, w, "fx"), (self.fy, self.cy, h, "fy")):
            fov = math.degrees(abs(math.atan((n - 1 - c) / f) - math.atan(-c / f)))
            if fov > MAX_FIELD_OF_VIEW:
                raise InvalidInputError(
                    f"camera {axis} = {f:g} gives the {w}x{h} {name} a field of view of "
                    f"{fov:.1f} degrees, more than any depth camera's ({MAX_FIELD_OF_VIEW:g}): "
                    "focal lengths are in pixels (not millimetres or metres)"
                )

    def backproject_points(self, pixels: ArrayLike, depth: ArrayLike) -> NDArray[np.float64]:
        """Camera-frame points of pixels at given depths.

        Parameters
        ----------
        pixels : (N, 2) array_like
            (x, y) pixel coordinates.
        depth : (N,) array_like
            Depth along the optical axis (z), metres.

        Returns
        -------
        points : (N, 3) ndarray of float64
            (x, y, z) in metres, camera frame.
        """
        uv = _rows(pixels, 2, "pixels")
        z = np.asarray(depth, dtype=np.float64).reshape(-1)
        if len(z) != len(uv):
            raise InvalidInputError(f"got {len(uv)} pixels but {len(z)} depths")
        x = (uv[:, 0] - self.cx) / self.fx * z
        y = (uv[:, 1] - self.cy) / self.fy * z
        return np.column_stack([x, y, z])

    def backproject(self, depth: ArrayLike) -> NDArray[np.float64]:
        """Camera-frame point of every pixel of a depth image.

        Parameters
        ----------
        depth : (H, W) array_like of float
            Metres; NaN where nothing was measured.

        Returns
        -------
        points : (H, W, 3) ndarray of float64
            NaN where the depth is NaN.
        """
        d = np.asarray(depth, dtype=np.float64)
        if d.ndim != 2:
            raise InvalidInputError(f"depth must be an (H, W) image, got shape {d.shape}")
        h, w = d.shape
        xs = (np.arange(w, dtype=np.float64) - self.cx) / self.fx
        ys = (np.arange(h, dtype=np.float64) - self.cy) / self.fy
        out = np.empty((h, w, 3))
        out[..., 0] = xs[None, :] * d
        out[..., 1] = ys[:, None] * d
        out[..., 2] = d
        return out

    def project(self, points: ArrayLike) -> NDArray[np.float64]:
        """Pixel coordinates of camera-frame points (in front of the camera, z > 0).

        Parameters
        ----------
        points : (N, 3) array_like
            Metres, camera frame.

        Returns
        -------
        pixels : (N, 2) ndarray of float64
            (x, y); NaN for points with z <= 0.
        """
        p = _rows(points, 3, "points")
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.where(p[:, 2] > 0, p[:, 2], np.nan)
            return np.column_stack(
                [p[:, 0] / z * self.fx + self.cx, p[:, 1] / z * self.fy + self.cy]
            )

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly intrinsics (the keys :func:`as_camera` reads)."""
        out: dict[str, Any] = {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy}
        if self.width is not None:
            out["width"] = self.width
        if self.height is not None:
            out["height"] = self.height
        return out


def as_camera(camera: Any, *, name: str = "camera") -> Camera:
    """A :class:`Camera` from a Camera, a dict of ``fx, fy, cx, cy`` or a CameraInfo ``K``.

    Parameters
    ----------
    camera : Camera or mapping
        ``{"fx", "fy", "cx", "cy"}`` or ROS CameraInfo-style ``{"K": [9 numbers]}`` (row
        major; ``"k"`` also accepted), with optional ``"width"`` and ``"height"``.
    name : str
        The argument's name in error messages.

    Returns
    -------
    Camera

    Raises
    ------
    InvalidInputError
        A key is missing or a value is not positive / finite.
    InputTypeError
        `camera` is neither a Camera nor a mapping.
    """
    if isinstance(camera, Camera):
        return camera
    if not isinstance(camera, Mapping):
        raise InputTypeError(
            f"{name} must be a Camera or a dict with fx, fy, cx, cy (or K), "
            f"got {type(camera).__name__}"
        )
    size = {k: camera[k] for k in ("width", "height") if camera.get(k) is not None}
    if all(k in camera for k in ("fx", "fy", "cx", "cy")):
        return Camera(camera["fx"], camera["fy"], camera["cx"], camera["cy"], **size)
    key = "K" if "K" in camera else ("k" if "k" in camera else None)
    if key is None:
        raise InvalidInputError(
            f"{name} needs the keys fx, fy, cx, cy, or a CameraInfo-style K (9 numbers); "
            f"got keys {sorted(map(str, camera))}"
        )
    try:
        k = np.asarray(camera[key], dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name}[{key!r}] must be 9 numbers") from None
    if k.shape != (9,):
        raise InvalidInputError(f"{name}[{key!r}] must be 9 numbers, got {k.size}")
    if k[1] != 0 or k[3] != 0 or k[6] != 0 or k[7] != 0 or k[8] != 1:
        raise InvalidInputError(f"{name}[{key!r}] is not a pinhole intrinsic matrix (no skew)")
    return Camera(float(k[0]), float(k[4]), float(k[2]), float(k[5]), **size)


@dataclass(frozen=True)
class TableFrame:
    """The support plane's frame, in camera coordinates.

    Parameters
    ----------
    origin : (3,) array_like
        A point of the plane (metres, camera frame): the table frame's origin.
    normal : (3,) array_like
        The plane's normal, pointing up from the table towards the camera (normalised here).
    x_axis : (3,) array_like, optional
        A direction in the plane for the table's x axis (projected onto the plane); default:
        the camera's x axis projected onto the plane (so "right" in the image stays right).

    Attributes
    ----------
    rotation : (3, 3) ndarray of float64
        Rows are the table's x, y, z axes in camera coordinates: ``table = R (p - origin)``.
        Right-handed; z is the normal.
    """

    origin: NDArray[np.float64]
    normal: NDArray[np.float64]
    rotation: NDArray[np.float64]

    @classmethod
    def from_plane(
        cls, origin: ArrayLike, normal: ArrayLike, x_axis: ArrayLike | None = None
    ) -> TableFrame:
        """The frame of the plane through `origin` with `normal` (see the class docstring)."""
        o, n, ax = (
            np.asarray(v, dtype=np.float64).reshape(-1)
            for v in (origin, normal, (1.0, 0.0, 0.0) if x_axis is None else x_axis)
        )
        if o.shape != (3,) or n.shape != (3,) or ax.shape != (3,):
            raise InvalidInputError(
                f"origin, normal and x_axis must each be 3 numbers, got shapes {o.shape}, "
                f"{n.shape}, {ax.shape}"
            )
        if not np.all(np.isfinite(np.concatenate([o, n, ax]))) or np.linalg.norm(n) == 0:
            raise InvalidInputError("the plane needs a finite origin, normal and x_axis")
        n = n / np.linalg.norm(n)
        if np.dot(n, -o) < 0:  # the normal points from the plane towards the camera
            n = -n
        ex = ax - np.dot(ax, n) * n
        if np.linalg.norm(ex) < 1e-9:  # looking along x: the camera's x or y instead
            ex = max(np.eye(3)[:2] - np.outer(np.eye(3)[:2] @ n, n), key=np.linalg.norm)
        ex /= np.linalg.norm(ex)
        ey = np.cross(n, ex)
        rot = np.stack([ex, ey, n])
        for a in (o, n, rot):
            a.setflags(write=False)
        return cls(o, n, rot)

    def to_table(self, points: ArrayLike) -> NDArray[np.float64]:
        """Table coordinates (N, 3) of camera-frame points (N, 3); z is the height above it."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        return (p - self.origin) @ self.rotation.T

    def to_camera(self, points: ArrayLike) -> NDArray[np.float64]:
        """Camera-frame points (N, 3) of table coordinates (N, 3), or (N, 2) at height 0."""
        p = np.asarray(points, dtype=np.float64)
        if p.ndim == 2 and p.shape[1] == 2:
            p = np.column_stack([p, np.zeros(len(p))])
        return p.reshape(-1, 3) @ self.rotation + self.origin

    def height(self, points: ArrayLike) -> NDArray[np.float64]:
        """Signed height (metres) of camera-frame points above the plane, (...) for (..., 3)."""
        p = np.asarray(points, dtype=np.float64)
        return (p - self.origin) @ self.normal

    @property
    def tilt_degrees(self) -> float:
        """Degrees between the optical axis and the plane's downward normal (0: top-down)."""
        return float(np.degrees(np.arccos(np.clip(-self.normal[2], -1.0, 1.0))))


def _rows(values: ArrayLike, k: int, name: str) -> NDArray[np.float64]:
    """`values` (..., k) as (N, k) float64; another last axis is refused, naming it.

    (It was a bare reshape error, or, for a flat list of 3 k numbers, silently k points.)
    """
    a = np.asarray(values, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] != k:
        raise InvalidInputError(f"{name} must be (N, {k}) rows, got shape {a.shape}")
    return a.reshape(-1, k)
