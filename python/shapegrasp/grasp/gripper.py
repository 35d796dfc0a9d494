"""A parallel-jaw gripper seen from above, and the collision test of its fingers.

Each finger is a rectangle in the image plane: ``finger_width`` across the closing axis and
``finger_depth`` along it (the thickness of the jaw). Before closing, the jaws stand at the
pre-grasp opening, ``clearance`` beyond each contact; closing sweeps each finger along the axis
from there to its contact. The swept area of finger k is therefore the rectangle

    p_k + a u_k + b v,   0 <= a <= clearance + finger_depth,   |b| <= finger_width / 2,

where ``u_k`` is the unit vector from the other contact to p_k (outwards) and ``v`` the axis'
perpendicular. A grasp is feasible when its opening plus twice the clearance fits in
``max_opening`` and neither swept area touches an obstacle pixel or leaves the image. The
object's own pixels are not obstacles (the caller leaves them out of the mask: the finger face
touches the object at its contact by construction).

Units: the gripper's lengths are in the contour's units. With image contours and masks these are
pixels; a caller working in metres passes metric contours and converts the gripper to pixels
with :meth:`ParallelGripper.scaled` before testing against a pixel mask.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import check_real
from ..errors import InputTypeError, InvalidInputError
from .result import Grasp

__all__ = ["ParallelGripper", "finger_collides", "swept_areas"]

#: Spacing (pixels) of the points that sample a swept area.
_STEP = 0.5


@dataclass(frozen=True)
class ParallelGripper:
    """Two parallel fingers closing along one axis (lengths in contour units).

    Attributes
    ----------
    finger_width : float
        Width of each finger across the closing axis (> 0).
    finger_depth : float
        Thickness of each finger along the closing axis (> 0).
    max_opening : float
        Largest distance between the two finger faces (> 0).
    clearance : float, default 0.0
        Distance of each finger face from its contact at the pre-grasp opening (>= 0); the
        pre-grasp opening is the grasp width plus twice this.

    Examples
    --------
    >>> g = ParallelGripper(finger_width=8.0, finger_depth=5.0, max_opening=80.0, clearance=4.0)
    >>> g.pre_grasp_opening(30.0)
    38.0
    >>> g.scaled(0.5).finger_width
    4.0
    """

    finger_width: float
    finger_depth: float
    max_opening: float
    clearance: float = 0.0

    def __post_init__(self) -> None:
        for name in ("finger_width", "finger_depth", "max_opening"):
            v = check_real(getattr(self, name), name, minimum=0.0, strict_min=True)
            object.__setattr__(self, name, v)
        object.__setattr__(self, "clearance", check_real(self.clearance, "clearance", minimum=0.0))

    def pre_grasp_opening(self, width: float) -> float:
        """Opening of the jaws before closing on a grasp of `width` (contour units)."""
        return float(width) + 2.0 * self.clearance

    def max_grasp_width(self) -> float:
        """Largest grasp width (distance between the contacts) the gripper can close on."""
        return self.max_opening - 2.0 * self.clearance

    def scaled(self, factor: float) -> ParallelGripper:
        """The same gripper with every length multiplied by `factor` (e.g. pixels per metre)."""
        f = check_real(factor, "factor", minimum=0.0, strict_min=True)
        return ParallelGripper(
            self.finger_width * f, self.finger_depth * f, self.max_opening * f, self.clearance * f
        )


def _as_gripper(gripper: Any) -> ParallelGripper:
    if not isinstance(gripper, ParallelGripper):
        raise InputTypeError(f"gripper must be a ParallelGripper, got {type(gripper).__name__}")
    return gripper


def obstacle_mask(obstacles: Any, exclude: Any = None) -> NDArray[np.bool_]:
    """Obstacle pixels (H, W) from a boolean mask or a label image.

    Parameters
    ----------
    obstacles : (H, W) array_like of bool or int
        A boolean mask (True = obstacle), or a label image whose non-zero pixels are obstacles.
    exclude : int or sequence of int, optional
        Labels that are not obstacles (e.g. the grasped object's own label); label images only.
    """
    if isinstance(obstacles, (str, bytes)) or obstacles is None:
        raise InputTypeError(
            f"obstacles must be an (H, W) boolean mask or label image, got "
            f"{type(obstacles).__name__}"
        )
    arr = np.asarray(obstacles)
    if arr.ndim != 2 or min(arr.shape) < 1:
        raise InvalidInputError(f"obstacles must be a 2-D (H, W) array, got shape {arr.shape}")
    if arr.dtype == np.bool_:
        if exclude is not None:
            raise InvalidInputError("exclude needs a label image, not a boolean obstacle mask")
        return arr
    if not np.issubdtype(arr.dtype, np.integer):
        raise InputTypeError(f"obstacles must be boolean or integer, got dtype {arr.dtype}")
    mask = arr != 0
    if exclude is not None:
        mask &= ~np.isin(arr, np.atleast_1d(np.asarray(exclude)))
    return mask


def swept_areas(contacts: ArrayLike, gripper: ParallelGripper) -> NDArray[np.float64]:
    """Corners of the two fingers' swept rectangles, (2, 4, 2), contour units.

    Row k is finger k's rectangle (see the module docstring), corners in order around it.
    """
    gripper = _as_gripper(gripper)
    c = np.asarray(contacts, dtype=np.float64).reshape(2, 2)
    axis = c[1] - c[0]
    length = float(np.hypot(*axis))
    if length == 0:
        raise InvalidInputError("the two contacts coincide: the closing axis is undefined")
    u = axis / length
    v = np.array([-u[1], u[0]])
    reach = gripper.clearance + gripper.finger_depth
    half = 0.5 * gripper.finger_width
    out = np.empty((2, 4, 2))
    for k, (p, outward) in enumerate(((c[0], -u), (c[1], u))):
        out[k] = [
            p - half * v,
            p + reach * outward - half * v,
            p + reach * outward + half * v,
            p + half * v,
        ]
    return out


def _rectangle_points(corners: NDArray[np.float64]) -> NDArray[np.float64]:
    """Points every :data:`_STEP` (or finer) over a rectangle given by its 4 corners."""
    a, b, _, d = corners
    la = float(np.hypot(*(b - a)))
    lb = float(np.hypot(*(d - a)))
    ta = np.linspace(0.0, 1.0, max(2, int(np.ceil(la / _STEP)) + 1))
    tb = np.linspace(0.0, 1.0, max(2, int(np.ceil(lb / _STEP)) + 1))
    return (a + ta[:, None, None] * (b - a) + tb[None, :, None] * (d - a)).reshape(-1, 2)


def _outside(q: NDArray[np.float64], h: int, w: int) -> bool:
    """Whether any point (x, y), rounded to its pixel, lies outside an (h, w) image."""
    x, y = np.rint(q[:, 0]), np.rint(q[:, 1])
    return bool(np.any((x < 0) | (y < 0) | (x > w - 1) | (y > h - 1)))


def _collides(
    contacts: NDArray[np.float64], gripper: ParallelGripper, mask: NDArray[np.bool_]
) -> bool:
    h, w = mask.shape
    for corners in swept_areas(contacts, gripper):
        # the samples' extremes are the four corners as _rectangle_points computes them
        # (a + ta (b - a) + tb (d - a) is monotone in ta and tb): a finger that leaves the
        # image is known before its area is sampled, however large it is
        a, b, _, d = corners
        extremes = np.array([a, a + (b - a), a + (d - a), a + (b - a) + (d - a)])
        if _outside(extremes, h, w):
            return True  # the finger leaves the image: what lies there is unknown
        q = np.rint(_rectangle_points(corners)).astype(np.intp)  # inside the image, all
        if np.any(mask[q[:, 1], q[:, 0]]):
            return True
    return False


def finger_collides(
    grasp: Grasp | ArrayLike,
    gripper: ParallelGripper,
    obstacles: Any,
    *,
    exclude: Any = None,
) -> bool:
    """Whether a finger of `gripper` would touch an obstacle while closing on `grasp`.

    True if either finger's swept area (module docstring) covers an obstacle pixel or reaches
    outside the image. (Whether the gripper opens wide enough is a separate test,
    ``grasp.width <= gripper.max_grasp_width()``, which :func:`plan_grasps` applies.) The swept
    area is sampled every half pixel and each sample is rounded to its pixel, so a finger
    touching an obstacle pixel's square collides.

    Parameters
    ----------
    grasp : Grasp or (2, 2) array_like
        The grasp, or its two contacts (x, y), pixel frame.
    gripper : ParallelGripper
        The gripper, lengths in pixels.
    obstacles : (H, W) array_like of bool or int
        Obstacle mask, or label image whose non-zero labels are obstacles: every other object of
        the scene, unknown objects included. Do not include the grasped object itself.
    exclude : int or sequence of int, optional
        Labels of a label image that are not obstacles (the grasped object's own).

    Returns
    -------
    bool

    Raises
    ------
    InputTypeError
        `gripper` is not a :class:`ParallelGripper`, or `obstacles` is not a 2-D array.
    InvalidInputError
        Coincident contacts or a malformed obstacle array.

    Examples
    --------
    >>> import numpy as np
    >>> g = ParallelGripper(finger_width=4.0, finger_depth=3.0, max_opening=40.0, clearance=2.0)
    >>> contacts = np.array([[20.0, 20.0], [30.0, 20.0]])  # closing along x
    >>> free = np.zeros((40, 60), bool)
    >>> finger_collides(contacts, g, free)
    False
    >>> free[20, 34] = True  # a pixel 4 px beyond the right contact: inside that finger's sweep
    >>> finger_collides(contacts, g, free)
    True
    """
    gripper = _as_gripper(gripper)
    contacts = grasp.contacts if isinstance(grasp, Grasp) else np.asarray(grasp, dtype=np.float64)
    if contacts.shape != (2, 2) or not np.all(np.isfinite(contacts)):
        raise InvalidInputError(
            f"contacts must be a finite (2, 2) array, got shape {contacts.shape}"
        )
    mask = obstacle_mask(obstacles, exclude)
    return _collides(contacts, gripper, mask)
