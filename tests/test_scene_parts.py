"""Hanging parts joined to what holds them (`scene/parts.py`, step 4d of `segment_depth`).

Rendered with the ray caster of ``test_scene_depth.py``: the truth labels say which
pixels are which solid, so each case is checked against the geometry, and against the
segmentation with the step switched off (the cut it mends must be there first).
"""

from __future__ import annotations

import numpy as np
import pytest

from shapegrasp.camera import TableFrame
from shapegrasp.scene.depth import segment_depth
from shapegrasp.scene.parts import _beneath_bare, join_hanging
from shapegrasp.scene.plane import KINECT_V1
from test_scene_depth import CAM, match, render

#: a mug: a body (cylinder, r 4 cm, 10 cm tall) and a lug 3-7.5 cm up on its side facing
#: right, 3 cm out, 1.6 cm thick (a handle seen edge-on: nothing beneath it but table)
MUG = [("cyl", 0.0, 0.0, 0.04, 0.0, 0.10), ("box", 0.035, 0.065, -0.008, 0.008, 0.03, 0.075)]


def _union_label(labels, truth, ids):
    """The label covering most of the union of truth objects `ids`, and its IoU with it."""
    m = np.isin(truth, ids)
    vals, counts = np.unique(labels[m], return_counts=True)
    best = int(vals[np.argmax(counts)])
    got = labels == best
    return best, float((got & m).sum() / (got | m).sum())


#: the same body with a lug on its side facing the camera, 2.4 cm wide, 3.5 cm out
MUG_FRONT = [MUG[0], ("box", -0.012, 0.012, -0.07, -0.035, 0.03, 0.075)]


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize(("mug", "tilt"), [(MUG, 25.0), (MUG_FRONT, 30.0), (MUG_FRONT, 40.0)])
def test_a_handle_hanging_from_a_mug_is_part_of_it(seed, mug, tilt):
    # at these views the lug's junction with the body is cut (a crease, and a jump where it
    # stands in front); others see too little of the gap for a cut at this size
    depth, truth = render(mug, tilt=tilt, rng=np.random.default_rng(seed))
    apart = segment_depth(depth, CAM, parts=False)
    body, lug = match(apart.labels, truth, 1)[0], match(apart.labels, truth, 2)[0]
    assert body and lug and body != lug  # cut off first, or the test would test nothing
    seg = segment_depth(depth, CAM)
    assert seg.n_objects == 1 and seg.steps["parts"] == 1
    _, iou = _union_label(seg.labels, truth, [1, 2])
    assert iou > 0.85


def _two_apart(seg, truth):
    """Assert truth objects 1 and 2 are two segments (IoU > 0.8), no part joined; object 2's."""
    (a, iou_a), (b, iou_b) = match(seg.labels, truth, 1), match(seg.labels, truth, 2)
    assert a != b and min(iou_a, iou_b) > 0.8
    assert seg.steps["parts"] == 0
    return b


@pytest.mark.parametrize(
    "objs",
    [
        [
            ("box", -0.04, 0.04, -0.04, 0.04, 0.0, 0.06),
            ("box", -0.12, 0.03, -0.025, 0.025, 0.06, 0.10),
        ],
        [
            ("box", -0.03, 0.03, -0.03, 0.03, 0.0, 0.08),
            ("box", -0.11, 0.01, -0.05, 0.0, 0.08, 0.11),
        ],
    ],
)
def test_an_object_resting_across_another_stays_apart(rng, objs):
    # a plank on a block, 7-8 cm of it out over bare table: it hangs (the table is seen
    # beneath its lowest points), but what it touches meets it at its own bottom (the
    # block's top) and rises no higher beside it, so nothing holds it as a part
    depth, truth = render(objs, tilt=30.0, rng=rng)
    seg = segment_depth(depth, CAM)
    b = _two_apart(seg, truth)
    plank = seg.labels == b
    pts = CAM.backproject(depth)[plank]
    frame = seg.plane.frame
    above = (pts - frame.origin) @ frame.normal
    lowest = pts[above <= np.quantile(above, 0.1)]
    table = (seg.labels == 0) & np.isfinite(depth) & seg.plane.region
    assert _beneath_bare(lowest, table, CAM, frame.origin, frame.normal).mean() > 0.5


def test_an_object_standing_behind_another_stays_apart(rng):
    # its base hidden by the low box in front: the space beneath its lowest seen points is
    # not seen as bare table, so it does not hang
    objs = [
        ("box", -0.08, 0.08, -0.09, -0.03, 0.0, 0.05),
        ("box", -0.05, 0.05, -0.03, 0.03, 0.0, 0.15),
    ]
    depth, truth = render(objs, tilt=40.0, rng=rng)
    _two_apart(segment_depth(depth, CAM), truth)


def test_beneath_bare_is_the_column_under_a_point():
    # a flat table seen straight down: below a point 5 cm up lies its own pixel's table,
    # bare or not as the mask says
    h, w = 60, 80
    cam = type(CAM)(100.0, 100.0, (w - 1) / 2, (h - 1) / 2, width=w, height=h)
    up, origin = np.array([0.0, 0.0, -1.0]), np.array([0.0, 0.0, 1.0])
    pts = np.array([[0.0, 0.0, 0.95], [0.1, 0.0, 0.95]])
    table = np.ones((h, w), bool)
    assert _beneath_bare(pts, table, cam, origin, up).tolist() == [True, True]
    table[:, 44:] = False  # the second point's column (x = 0.1 m at 1 m: pixel 49.5)
    assert _beneath_bare(pts, table, cam, origin, up).tolist() == [True, False]


def test_join_hanging_leaves_a_lone_piece_and_empty_labels():
    depth = np.full((20, 30), 0.8)
    height = np.zeros_like(depth)
    pts = np.zeros((20, 30, 3))
    for labels in (np.zeros((20, 30), np.int32), np.pad(np.ones((4, 4), np.int32), 8)[:20, :30]):
        out, n = join_hanging(
            labels,
            depth,
            height,
            labels == 0,
            CAM,
            pts,
            TableFrame.from_plane(np.zeros(3), np.array([0.0, -1.0, 0.0])),
            KINECT_V1,
        )
        assert n == 0 and np.array_equal(out, labels) and out is not labels
