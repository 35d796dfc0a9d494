"""The parallel-gripper model and finger collisions (shapegrasp.grasp.gripper).

Independent truth: the swept rectangles are rasterised with ``skimage.draw.polygon``
(:func:`shapegrasp.contour.polygon_mask`, pixels whose centres lie inside), which is a subset of
the pixels the collision test treats as touched; a neighbour pixel in it is a real collision.
"""

from __future__ import annotations

import numpy as np
import pytest

from shapegrasp.contour import contour_from_mask, polygon_mask
from shapegrasp.errors import InputTypeError, InvalidInputError
from shapegrasp.grasp import ParallelGripper, finger_collides, plan_grasps, swept_areas

SHAPE = (100, 160)
GRIPPER = ParallelGripper(finger_width=6.0, finger_depth=4.0, max_opening=30.0, clearance=3.0)


def target_mask():
    m = np.zeros(SHAPE, bool)
    m[40:60, 60:100] = True  # 40 wide, 20 tall: only the top-bottom pairs fit the gripper
    return m


def block(x0, x1, y0=30, y1=36):
    m = np.zeros(SHAPE, bool)
    m[y0:y1, x0:x1] = True
    return m


def touched(grasp, gripper):
    """Pixels with their centre inside either swept rectangle."""
    out = np.zeros(SHAPE, bool)
    for corners in swept_areas(grasp.contacts, gripper):
        out |= polygon_mask(corners, SHAPE)
    return out


CONTOUR = contour_from_mask(target_mask())


def test_swept_areas_geometry():
    contacts = np.array([[80.0, 39.5], [80.0, 59.5]])
    rects = swept_areas(contacts, GRIPPER)
    # finger 0 sweeps upwards (away from finger 1) by clearance + depth = 7, 6 wide
    np.testing.assert_allclose(rects[0][:, 1].min(), 39.5 - 7.0)
    np.testing.assert_allclose(rects[0][:, 1].max(), 39.5)
    np.testing.assert_allclose(np.ptp(rects[0][:, 0]), 6.0)
    np.testing.assert_allclose(rects[1][:, 1].max(), 59.5 + 7.0)


def test_gripper_limits_the_opening():
    for g in plan_grasps(CONTOUR, gripper=GRIPPER):
        assert g.width <= GRIPPER.max_grasp_width() + 1e-9  # 30 - 2 * 3 = 24
    assert ParallelGripper(6.0, 4.0, 30.0, 3.0).pre_grasp_opening(20.0) == 26.0


def test_a_finger_over_a_neighbour_rejects_the_grasp():
    free = plan_grasps(CONTOUR, gripper=GRIPPER, obstacles=np.zeros(SHAPE, bool), top=1)[0]
    neighbour = block(50, 110)  # above the whole top side, 3.5 px from it
    assert (touched(free, GRIPPER) & neighbour).any()  # independent: a real overlap
    assert finger_collides(free, GRIPPER, neighbour)
    # with the neighbour every top-bottom grasp collides, and no other one fits the gripper
    assert plan_grasps(CONTOUR, gripper=GRIPPER, obstacles=neighbour) == []
    # the same grasp without the neighbour is kept
    assert not finger_collides(free, GRIPPER, np.zeros(SHAPE, bool))


def test_the_planner_moves_the_fingers_past_a_partial_neighbour():
    neighbour = block(40, 78)  # covers the left half of the space above the target
    grasps = plan_grasps(CONTOUR, gripper=GRIPPER, obstacles=neighbour)
    assert grasps
    for g in grasps:
        assert not (touched(g, GRIPPER) & neighbour).any()
        assert not finger_collides(g, GRIPPER, neighbour)
        upper = g.contacts[np.argmin(g.contacts[:, 1])]  # the finger that sweeps upwards
        assert upper[0] >= 78 + 3.0 - 0.5  # beyond the block by half a finger


def test_label_image_with_the_object_excluded():
    labels = np.zeros(SHAPE, np.int32)
    labels[target_mask()] = 1
    labels[block(50, 110)] = 2
    assert plan_grasps(CONTOUR, gripper=GRIPPER, obstacles=labels, exclude=1) == []
    only_self = np.where(labels == 1, 1, 0)
    assert plan_grasps(CONTOUR, gripper=GRIPPER, obstacles=only_self, exclude=1)


def test_the_image_border_is_an_obstacle():
    m = np.zeros((40, 160), bool)
    m[2:22, 60:100] = True  # 2 px below the top border: the upper finger would leave the image
    contour = contour_from_mask(m)
    assert plan_grasps(contour, gripper=GRIPPER) != []
    assert plan_grasps(contour, gripper=GRIPPER, obstacles=np.zeros(m.shape, bool)) == []


def test_a_finger_larger_than_the_image_leaves_it_without_being_sampled():
    # a finger 10^9 px wide (a unit mistake) leaves any image; sampling its area every half
    # pixel asked for 30 GiB. The answer is the same as for a finger just past the border.
    free = plan_grasps(CONTOUR, gripper=GRIPPER, obstacles=np.zeros(SHAPE, bool), top=1)[0]
    empty = np.zeros(SHAPE, bool)
    for huge in (
        ParallelGripper(finger_width=1e9, finger_depth=4.0, max_opening=30.0),
        ParallelGripper(finger_width=6.0, finger_depth=1e9, max_opening=30.0),
    ):
        assert finger_collides(free, huge, empty)
        assert plan_grasps(CONTOUR, gripper=huge, obstacles=empty) == []
    # the corners decide exactly where the samples would: a finger whose swept area ends
    # at y = -0.5 (rounded to pixel row 0) fits, one that ends just beyond it does not (the
    # image is taller below, so that only the upper finger can leave it)
    tall = np.zeros((2 * SHAPE[0], SHAPE[1]), bool)
    top = free.contacts[np.argmin(free.contacts[:, 1]), 1]
    fits = top - GRIPPER.clearance + 0.5  # the depth that reaches y = -0.5
    for depth, leaves in ((fits, False), (fits + 1e-6, True)):
        g = ParallelGripper(6.0, depth, 30.0, 3.0)
        assert finger_collides(free, g, tall) is leaves
        ys = np.concatenate(swept_areas(free.contacts, g))[:, 1]
        assert bool(ys.min() < -0.5) is leaves and ys.max() < tall.shape[0] - 1  # its extent


def test_gripper_errors():
    with pytest.raises(InvalidInputError, match="finger_width"):
        ParallelGripper(0.0, 4.0, 30.0)
    with pytest.raises(InvalidInputError, match="clearance"):
        ParallelGripper(6.0, 4.0, 30.0, -1.0)
    with pytest.raises(InvalidInputError, match="clearance"):
        plan_grasps(CONTOUR, gripper=ParallelGripper(6.0, 4.0, 6.0, 3.0))
    with pytest.raises(InputTypeError, match="gripper"):
        plan_grasps(CONTOUR, gripper=(6.0, 4.0, 30.0))  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="obstacles need a gripper"):
        plan_grasps(CONTOUR, obstacles=np.zeros(SHAPE, bool))
    with pytest.raises(InvalidInputError, match="2-D"):
        plan_grasps(CONTOUR, gripper=GRIPPER, obstacles=np.zeros(10, bool))
    with pytest.raises(InputTypeError, match="obstacles"):
        finger_collides(np.array([[0.0, 0.0], [5.0, 0.0]]), GRIPPER, np.zeros(SHAPE, float))
    with pytest.raises(InvalidInputError, match="coincide"):
        finger_collides(np.zeros((2, 2)), GRIPPER, np.zeros(SHAPE, bool))
    with pytest.raises(InvalidInputError, match="exclude"):
        finger_collides(
            np.array([[0.0, 0.0], [5.0, 0.0]]), GRIPPER, np.zeros(SHAPE, bool), exclude=1
        )
