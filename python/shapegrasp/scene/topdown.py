"""Grasps of a top-down parallel gripper, planned in the table frame (RGB-D frames).

Scene stage (issue 20, item 5). With depth, a camera and the support plane, an object is
completed on its top-down outline in millimetres (:mod:`.table`); here its two-finger grasps
are planned on that outline -- the observed runs at full resolution, the completion's
inferred points in the hidden gaps (:func:`~shapegrasp.complete.grasp_boundary`) -- as a
gripper coming down from above closes on the object's sides. The friction cones, the
regions and the opening are then those of the object itself, whatever the camera's tilt (in
an oblique image an object's outline is foreshortened and mixes its top face with its side
walls). Each grasp is reported three ways: in millimetres for the decision's force-closure
probability, in the image (the contour, regions and contacts mapped on the plane of the top
face, where the object's ``contour`` is drawn) and in metres
(:class:`~shapegrasp.scene.metric.MetricGrasp`: contacts at half the object's height, in the
table and camera frames).

Units: table frame millimetres in, pixels and metres out.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage as ndi

from ..complete import grasp_boundary
from ..grasp import Grasp, plan_grasps
from .metric import MetricGrasp, closing_height
from .table import _TABLE_UNIT, TableFit

__all__: list[str] = []

#: cell (mm) of the raster on which the other objects are obstacles to the fingers: finer
#: than a finger (centimetres) and than the pixel footprint the points come from
#: (about 1.5 mm at 0.8 m on a Kinect-class camera)
_OBSTACLE_CELL = 1.0


def plan_on_table(
    fit: TableFit,
    *,
    friction: float,
    max_width: float | None,
    robust: bool,
    gripper: Any = None,
    obstacles: NDArray[np.float64] | None = None,
    footprint: float = 0.0,
) -> tuple[list[Grasp], NDArray[np.float64], NDArray[np.bool_]]:
    """Grasps on an object's completed top-down outline, in millimetres.

    Parameters
    ----------
    fit : TableFit
        The object's table-frame completion.
    friction : float
        Coulomb friction coefficient of the fingers.
    max_width : float or None
        Largest opening, millimetres.
    robust : bool
        As for :func:`~shapegrasp.grasp.plan_grasps`.
    gripper : ParallelGripper, optional
        In millimetres. With `obstacles`, grasps whose fingers' swept areas meet another
        object are dropped.
    obstacles : (K, 2) ndarray of float64, optional
        The other objects' measured points projected onto the table, millimetres.
    footprint : float
        Spacing (mm) of those points on the table: each is an obstacle over that width.

    Returns
    -------
    grasps : list of Grasp
        Best first, contours and contacts in table millimetres.
    boundary : (M, 2) ndarray of float64
        The boundary they were planned on (mm).
    observed : (M,) ndarray of bool
        Its observed points.
    """
    best = fit.best
    if fit.runs:
        boundary, seen = grasp_boundary(best, fit.runs)
    elif not best.hidden.any():
        # wholly observed: the measured outline itself, at full resolution
        boundary = np.asarray(fit.outline, dtype=np.float64) * _TABLE_UNIT
        seen = np.ones(len(boundary), dtype=bool)
    else:
        boundary, seen = best.contour.copy(), ~best.hidden
    if gripper is None or obstacles is None:
        grasps = plan_grasps(
            boundary, observed=seen, friction=friction, max_width=max_width, robust=robust
        )
        return grasps, boundary, seen
    # the other objects on a raster around this one, wide enough that the fingers at their
    # widest never leave it (the planner counts leaving the raster as a collision)
    reach = gripper.max_opening + 2.0 * gripper.clearance + gripper.finger_depth
    reach += gripper.finger_width + 2.0 * _OBSTACLE_CELL
    origin = boundary.min(axis=0) - reach
    size = np.ceil((boundary.max(axis=0) + reach - origin) / _OBSTACLE_CELL).astype(int) + 1
    grid = np.zeros((int(size[1]), int(size[0])), dtype=bool)
    ij = np.floor((obstacles - origin) / _OBSTACLE_CELL).astype(np.intp)
    inside = (ij[:, 0] >= 0) & (ij[:, 0] < size[0]) & (ij[:, 1] >= 0) & (ij[:, 1] < size[1])
    grid[ij[inside, 1], ij[inside, 0]] = True
    grow = int(math.ceil(0.5 * footprint / _OBSTACLE_CELL))
    if grow > 0 and grid.any():
        grid = ndi.binary_dilation(grid, iterations=grow)
    local = (boundary - origin) / _OBSTACLE_CELL
    grasps = plan_grasps(
        local,
        observed=seen,
        friction=friction,
        max_width=None if max_width is None else max_width / _OBSTACLE_CELL,
        robust=robust,
        gripper=gripper.scaled(1.0 / _OBSTACLE_CELL),
        obstacles=grid,
    )
    return [_moved(g, origin, _OBSTACLE_CELL) for g in grasps], boundary, seen


def _moved(g: Grasp, origin: NDArray[np.float64], cell: float) -> Grasp:
    """A grasp planned on raster coordinates, back in millimetres."""

    def f(p: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray(p, dtype=np.float64) * cell + origin

    return replace(
        g, contacts=f(g.contacts), regions=(f(g.regions[0]), f(g.regions[1])), contour=f(g.contour)
    )


def grasp_in_image(g: Grasp, height: float, cam: Any, frame: Any) -> Grasp:
    """A table-frame grasp (mm) drawn in the image, on the plane at `height` metres.

    The contour, regions and contacts are projected point for point (the indices stay
    valid); the normals are the images of the table-frame normals at the contacts. The
    quality and ε are those of the table-frame grasp: the physical ones.
    """

    def px(p: NDArray[np.float64]) -> NDArray[np.float64]:
        xy = np.asarray(p, dtype=np.float64).reshape(-1, 2) / _TABLE_UNIT
        xyz = np.column_stack([xy, np.full(len(xy), height)])
        return np.asarray(cam.project(frame.to_camera(xyz)), dtype=np.float64)

    contacts = px(g.contacts)
    ahead = px(g.contacts + g.normals)  # a millimetre inwards
    normals = ahead - contacts
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    return replace(
        g,
        contacts=contacts,
        normals=normals,
        regions=(px(g.regions[0]), px(g.regions[1])),
        contour=px(g.contour),
    )


def metric_on_table(g: Grasp, height: float, frame: Any, base: float = 0.0) -> MetricGrasp:
    """The metric form of a table-frame grasp (mm), metres.

    The contacts are half-way up the object's side (:func:`~.metric.closing_height` of its
    top `height` and the `base` it stands at).
    """
    xy = np.asarray(g.contacts, dtype=np.float64) / _TABLE_UNIT
    table_xyz = np.column_stack([xy, np.full(2, closing_height(height, base))])
    opening = float(np.linalg.norm(xy[0] - xy[1]))
    return MetricGrasp(frame.to_camera(table_xyz), table_xyz, opening, float(height))


def table_grasps(
    fit: TableFit,
    group: tuple[int, ...],
    tabler: Any,
    gripper: Any,
    friction: float,
    max_width: float | None,
    robust: bool,
    base: float = 0.0,
) -> tuple[list[Grasp], dict[str, Any], tuple[Any, ...]]:
    """An object's grasps planned in the table frame, for :func:`~.analyze.analyze_scene`.

    Parameters
    ----------
    fit : TableFit
        The object's table-frame completion.
    group : tuple of int
        Its segment labels.
    tabler : TableFitter
        The frame's (labels, depth, camera, table frame).
    gripper : ParallelGripper or None
        In metres.
    friction : float
    max_width : float or None
        Largest opening in pixels, converted at the object's median depth.
    robust : bool
    base : float
        Height (metres) of the top the object rests on; 0 on the table.

    Returns
    -------
    grasps : list of Grasp
        In the image (pixels, on the plane of the top face).
    metric : dict
        The object's metric fields (``contour_table``, ``contour_table_completed``,
        ``height``, ``grasps`` as metric dicts, ``closest_class_table``).
    planned : tuple
        ``(boundary, observed, gripper, completion, grasps)`` in millimetres: what the
        decision samples.
    """
    labels, depth, cam, frame = tabler.labels, tabler.depth, tabler.cam, tabler.frame
    own = np.isin(labels, np.asarray(group))
    z = depth[own & np.isfinite(depth)]
    f = float(np.sqrt(cam.fx * cam.fy))
    z_med = float(np.median(z)) if len(z) else 1.0
    width_mm = None if max_width is None else max_width * z_med / f * _TABLE_UNIT
    grip_mm = None if gripper is None else gripper.scaled(_TABLE_UNIT)
    obstacles = None
    footprint = 0.0
    if grip_mm is not None:
        from .metric import object_points

        pts, _, _ = object_points((labels > 0) & ~own, depth, cam, frame)
        obstacles = pts[:, :2] * _TABLE_UNIT
        # a pixel's footprint on the table: z / f, stretched by the obliquity of the view
        slant = max(math.cos(math.radians(frame.tilt_degrees)), 0.5)
        footprint = z_med / f * _TABLE_UNIT / slant
    grasps_mm, boundary, seen = plan_on_table(
        fit,
        friction=friction,
        max_width=width_mm,
        robust=robust,
        gripper=grip_mm,
        obstacles=obstacles,
        footprint=footprint,
    )
    grasps = [grasp_in_image(g, fit.height, cam, frame) for g in grasps_mm]
    metric = {
        "contour_table": fit.outline.tolist(),
        "contour_table_completed": (np.asarray(fit.best.contour) / _TABLE_UNIT).tolist(),
        "closest_class_table": fit.best.label,
        "height": fit.height,
        "grasps": [metric_on_table(g, fit.height, frame, base).to_dict() for g in grasps_mm],
    }
    return grasps, metric, (boundary, seen, grip_mm, fit.best, grasps_mm)
