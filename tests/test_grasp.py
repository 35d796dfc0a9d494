"""Tests of shapegrasp.grasp: two-finger grasp planning with independent contact regions.

Independent truth: every returned region pair is re-checked through ``is_force_closure`` with
normals that do NOT come from the planner: for polygons with straight edges, the exact inward
normal of the true edge each sample point lies on (both edges' normals at a vertex, where the
contact normal is ambiguous), and for the disc the exact radial normal.
"""

from __future__ import annotations

import dataclasses
import json
import re
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from shapegrasp.errors import (
    InputTypeError,
    InvalidContourError,
    InvalidInputError,
    ShapeGraspError,
)
from shapegrasp.grasp import (
    Grasp,
    grasp_robustness,
    is_force_closure,
    plan_grasps,
    rank_by_robustness,
)

# ------------------------------------------------------------------------------------------
# Shapes and independent truth
# ------------------------------------------------------------------------------------------


def _area(v):
    x, y = v[:, 0], v[:, 1]
    return 0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def canonical_vertices(vertices):
    v = np.asarray(vertices, dtype=float)
    return v if _area(v) > 0 else v[::-1].copy()


def densify(vertices, n):
    """Sample a polygon with about n points; every vertex is a sample, all samples on edges."""
    v = np.asarray(vertices, dtype=float)
    e = np.roll(v, -1, axis=0) - v
    lengths = np.hypot(e[:, 0], e[:, 1])
    counts = np.maximum(1, np.round(n * lengths / lengths.sum()).astype(int))
    pts = [v[k] + np.outer(np.arange(m) / m, e[k]) for k, m in enumerate(counts)]
    return np.vstack(pts)


def rectangle(w=4.0, h=1.0, n=200):
    return densify(canonical_vertices([[0, 0], [w, 0], [w, h], [0, h]]), n)


def disc(n=360, r=1.0):
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.c_[r * np.cos(th), r * np.sin(th)]


def triangle_vertices(apex_deg, length=10.0):
    c, s = length * np.cos(np.deg2rad(apex_deg / 2)), length * np.sin(np.deg2rad(apex_deg / 2))
    return canonical_vertices([[0, 0], [c, s], [c, -s]])


L_VERTICES = canonical_vertices([[0, 0], [3, 0], [3, 1], [1, 1], [1, 3], [0, 3]])
RECT_VERTICES = canonical_vertices([[0, 0], [4, 0], [4, 1], [0, 1]])


def blob(n=200, seed=0, scale=100.0):
    rng = np.random.default_rng(seed)
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    r = 1 + sum(rng.normal(0, 0.25 / k) * np.cos(k * th + rng.uniform(0, 6.3)) for k in range(2, 7))
    return scale * np.c_[r * np.cos(th), r * np.sin(th)]


def polygon_truth(vertices):
    """Return f(points) -> (k, 2, 2): for each point, the exact inward normals of the (one or
    two) true polygon edges it lies on (the same normal twice for an edge-interior point)."""
    v = canonical_vertices(vertices)
    a = v
    b = np.roll(v, -1, axis=0)
    t = b - a
    tl = np.hypot(t[:, 0], t[:, 1])
    nrm = np.c_[-t[:, 1], t[:, 0]] / tl[:, None]  # left normal = inward for positive area
    scale = np.ptp(v, axis=0).max()

    def f(pts):
        pts = np.atleast_2d(pts)
        rel = pts[:, None, :] - a[None, :, :]
        u = np.clip(np.sum(rel * t[None], axis=2) / tl**2, 0, 1)
        foot = a[None] + u[..., None] * t[None]
        dist = np.hypot(*(pts[:, None, :] - foot).transpose(2, 0, 1))
        on = dist < 1e-9 * scale
        out = np.empty((len(pts), 2, 2))
        for k in range(len(pts)):
            edges = np.flatnonzero(on[k])
            assert 1 <= len(edges) <= 2, f"point {pts[k]} is not on the polygon"
            out[k, 0] = nrm[edges[0]]
            out[k, 1] = nrm[edges[-1]]
        return out

    return f


def disc_truth(pts):
    pts = np.atleast_2d(pts)
    n = -pts / np.hypot(pts[:, 0], pts[:, 1])[:, None]
    return np.stack([n, n], axis=1)


def arc_lengths(contour, indices):
    """Polyline length of a contiguous run of contour points given by indices."""
    p = contour[indices]
    return float(np.sum(np.hypot(*np.diff(p, axis=0).T)))


def perimeter(contour):
    return float(np.sum(np.hypot(*(np.roll(contour, -1, axis=0) - contour).T)))


def verify_grasp(g, contour, truth, friction, *, max_width=None, observed=None, rng=None):
    """Check every invariant of a returned grasp against independent truth."""
    rng = np.random.default_rng(0) if rng is None else rng
    contour = np.asarray(contour, dtype=float)
    n = len(contour)
    assert isinstance(g, Grasp)
    assert g.contacts.shape == (2, 2) and g.normals.shape == (2, 2)
    assert g.contacts.dtype == np.float64
    np.testing.assert_allclose(np.hypot(g.normals[:, 0], g.normals[:, 1]), 1.0, atol=1e-12)
    assert 0.0 <= g.quality <= 0.5
    assert g.epsilon >= 0.0
    for k in range(2):
        idx = g.indices[k]
        assert idx.dtype == np.intp and idx.ndim == 1 and len(idx) >= 1
        np.testing.assert_array_equal(g.regions[k], contour[idx])
        # a contiguous run of the closed contour, increasing cyclic order
        assert np.all(np.diff(idx) % n == 1)
        # the recommended contact is one of the region's points
        assert np.any(np.all(g.regions[k] == g.contacts[k], axis=1))
        if observed is not None:
            assert np.all(observed[idx]), "a region contains hidden points"
    assert len(np.intersect1d(g.indices[0], g.indices[1])) == 0
    per = perimeter(contour)
    lengths = [arc_lengths(contour, g.indices[k]) for k in range(2)]
    assert g.quality == pytest.approx(min(lengths) / per, abs=1e-12)

    # Every placement pair (all if few, else 2000 random) is force-closed for every true normal.
    r1, r2 = g.regions
    if len(r1) * len(r2) <= 2000:
        a, b = np.meshgrid(np.arange(len(r1)), np.arange(len(r2)), indexing="ij")
        a, b = a.ravel(), b.ravel()
    else:
        a = rng.integers(0, len(r1), 2000)
        b = rng.integers(0, len(r2), 2000)
    pa, pb = r1[a], r2[b]
    na, nb = truth(pa), truth(pb)
    p = np.stack([pa, pb], axis=1)
    for s in range(2):
        for t in range(2):
            nn = np.stack([na[:, s], nb[:, t]], axis=1)
            ok = is_force_closure(p, nn, friction)
            assert ok.shape == (len(a),)
            assert ok.all(), f"{np.count_nonzero(~ok)} placements of a region pair are not FC"
    if max_width is not None:
        assert np.all(np.hypot(*(pa - pb).T) <= max_width * (1 + 1e-12))
    # the recommended contacts themselves
    assert is_force_closure(
        g.contacts, np.stack([truth(g.contacts[:1])[0, 0], truth(g.contacts[1:])[0, 0]]), friction
    )


def on_side(points, coord, value, tol=1e-9):
    return np.all(np.abs(np.atleast_2d(points)[:, coord] - value) < tol)


# ------------------------------------------------------------------------------------------
# Known answers
# ------------------------------------------------------------------------------------------


def test_a_contour_denser_than_the_planner_takes_is_refused_and_the_cli_thins_it(tmp_path, capsys):
    # every pair is scored: 10^5 points asked numpy for 75 GiB (a MemoryError)
    from PIL import Image

    from shapegrasp.cli import main
    from shapegrasp.contour import contour_from_mask, resample
    from shapegrasp.grasp.planner import MAX_GRASP_POINTS

    t = np.linspace(0.0, 2 * np.pi, 10 * MAX_GRASP_POINTS, endpoint=False)
    ellipse = np.column_stack([300 * np.cos(t), 100 * np.sin(t)])
    with pytest.raises(InvalidInputError, match=f"at most {MAX_GRASP_POINTS}; resample it"):
        plan_grasps(ellipse)
    assert plan_grasps(resample(ellipse, 400))  # as the message says
    # the CLI plans on one point in k of a mask's traced boundary, and says so
    yy, xx = np.mgrid[:900, :1700]
    mask = (xx - 850) ** 2 / 800**2 + (yy - 450) ** 2 / 400**2 < 1
    traced = len(contour_from_mask(mask))
    assert MAX_GRASP_POINTS < traced <= 2 * MAX_GRASP_POINTS
    Image.fromarray((mask * 255).astype(np.uint8)).save(tmp_path / "m.png")
    assert main(["grasp", str(tmp_path / "m.png"), "--top", "1"]) == 0
    out = capsys.readouterr().out
    assert f"of the {traced} boundary points, one in 2" in out
    # the grasp closes across the ellipse's short axis, as on the full boundary
    (x0, y0), (x1, y1) = json.loads(re.search(r"grasp 0: contacts (\[\[.*?\]\])", out)[1])
    assert abs(y1 - y0) > 750 and abs(x1 - x0) < 100


def test_rectangle_long_sides_with_gripper_limit():
    # With an opening of at most 1.2 only the across-the-long-sides grasps exist. Across the
    # band |x1 - x2| <= mu * h = 0.5, the largest independent regions are two facing
    # intervals of length 0.5 (quality 0.5 / 10); the central one has the largest epsilon.
    c = rectangle()
    grasps = plan_grasps(c, friction=0.5, max_width=1.2)
    assert len(grasps) == 5
    truth = polygon_truth(RECT_VERTICES)
    for g in grasps:
        verify_grasp(g, c, truth, 0.5, max_width=1.2)
    best = grasps[0]
    ys = sorted(best.contacts[:, 1])
    assert ys == pytest.approx([0.0, 1.0], abs=1e-12)
    assert best.contacts[:, 0] == pytest.approx([2.0, 2.0], abs=0.06)
    assert best.quality == pytest.approx(0.05, abs=1e-9)
    assert best.width == pytest.approx(1.0)
    top = best.regions[int(np.argmin(best.contacts[:, 1]))]
    bottom = best.regions[int(np.argmax(best.contacts[:, 1]))]
    assert on_side(top, 1, 0.0) and on_side(bottom, 1, 1.0)
    overlap = min(top[:, 0].max(), bottom[:, 0].max()) - max(top[:, 0].min(), bottom[:, 0].min())
    assert overlap >= 0.45  # regions face each other over (almost) their whole length
    # qualities are sorted, distinct grasps are returned
    q = np.array([g.quality for g in grasps])
    assert np.all(np.diff(q) <= 1e-9)  # best first (ties within rounding, broken by epsilon)
    eps = np.array([g.epsilon for g in grasps])
    assert np.all(np.diff(eps) <= 1e-12)
    centres = sorted(round(float(g.contacts[0, 0]), 6) for g in grasps)
    assert len(set(centres)) == 5


def test_rectangle_without_limit_prefers_end_to_end():
    # Nguyen's criterion (largest shorter region) prefers the grasp across the two short
    # ends (whole short sides are mutually force-closed: |dy| <= 1 <= mu * 4) over the
    # across-the-long-sides grasps (regions 0.5): this is the known answer of the criterion.
    c = rectangle()
    grasps = plan_grasps(c, friction=0.5)
    truth = polygon_truth(RECT_VERTICES)
    for g in grasps:
        verify_grasp(g, c, truth, 0.5)
    best = grasps[0]
    assert sorted(best.contacts[:, 0]) == pytest.approx([0.0, 4.0], abs=1e-12)
    assert 0.05 < best.quality <= 0.1
    long_side = [g for g in grasps if sorted(g.contacts[:, 1]) == pytest.approx([0.0, 1.0])]
    assert long_side, "the across-the-long-sides grasp should be among the top grasps"
    assert long_side[0].quality == pytest.approx(0.05, abs=1e-9)


def test_disc_antipodal():
    n = 360
    c = disc(n)
    mu = 0.5
    grasps = plan_grasps(c, friction=mu)
    assert grasps
    for g in grasps:
        verify_grasp(g, c, disc_truth, mu)
    best = grasps[0]
    p1, p2 = best.contacts
    # antipodal within one sample spacing
    ang = np.arctan2(abs(p1[0] * p2[1] - p1[1] * p2[0]), np.dot(p1, p2))
    assert ang == pytest.approx(np.pi, abs=2 * np.pi / n + 1e-9)
    # On a circle, regions R1, R2 of angular half-widths u, v are force-closed iff
    # u + v <= 2 atan(mu): the best quality is at most atan(mu) / pi.
    alpha = np.arctan(mu)
    assert 0.5 * alpha / np.pi <= best.quality <= alpha / np.pi
    assert best.epsilon > 0


def test_disc_any_antipodal_pair_is_force_closed():
    th = np.linspace(0, 2 * np.pi, 50, endpoint=False)
    p = np.stack([np.c_[np.cos(th), np.sin(th)], -np.c_[np.cos(th), np.sin(th)]], axis=1)
    n = -p
    assert is_force_closure(p, n, 0.0).all()
    assert is_force_closure(p, n, 0.3).all()


def test_thin_triangle():
    # Apex 10 deg: the long edges' normals are 10 deg from antipodal, more than 2 atan(0.05)
    # = 5.7 deg; base vs long edge: 85 deg. So no force-closure grasp for mu = 0.05.
    v = triangle_vertices(10.0)
    c = densify(v, 240)
    assert plan_grasps(c, friction=0.05) == []
    grasps = plan_grasps(c, friction=1.0)
    assert grasps
    truth = polygon_truth(v)
    for g in grasps:
        verify_grasp(g, c, truth, 1.0)


def test_l_shape():
    c = densify(L_VERTICES, 240)
    grasps = plan_grasps(c, friction=0.5, top=8)
    assert len(grasps) >= 3
    truth = polygon_truth(L_VERTICES)
    for g in grasps:
        verify_grasp(g, c, truth, 0.5)
    # no contact region touches the reflex corner (1, 1), whose normal is ill-defined
    for g in grasps:
        for r in g.regions:
            assert np.min(np.hypot(r[:, 0] - 1, r[:, 1] - 1)) > 1e-9


def test_pixel_noise_rotated_rectangle():
    # An 80 x 20 px rectangle rotated by 20 deg with coordinates rounded to whole pixels
    # (staircase boundary): the smoothed normals still find grasps across the long sides.
    th = np.deg2rad(20)
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    c = np.round(rectangle(80, 20, 400) @ rot.T + 100)
    grasps = plan_grasps(c, friction=0.5, max_width=30)
    assert grasps
    for g in grasps:
        assert 19 <= g.width <= 22
        d = (g.contacts[1] - g.contacts[0]) / g.width
        # squeezing direction close to the short axis of the rectangle
        assert abs(np.dot(d, rot @ [0, 1])) > np.cos(np.arctan(0.5))


# ------------------------------------------------------------------------------------------
# observed / max_width / finger_width
# ------------------------------------------------------------------------------------------


def test_hidden_points_are_never_used():
    c = blob()
    observed = np.ones(len(c), dtype=bool)
    observed[30:90] = False
    grasps = plan_grasps(c, observed=observed, top=10)
    assert grasps
    for g in grasps:
        for idx in g.indices:
            assert observed[idx].all()


def test_hidden_long_side_removes_long_side_grasp():
    c = rectangle()
    observed = ~(np.abs(c[:, 1] - 1.0) < 1e-12)  # the whole y = 1 side is hidden
    truth = polygon_truth(RECT_VERTICES)
    grasps = plan_grasps(c, observed=observed, friction=0.5, top=10)
    for g in grasps:
        verify_grasp(g, c, truth, 0.5, observed=observed)
        assert not (on_side(g.regions[0], 1, 1.0) or on_side(g.regions[1], 1, 1.0))
    assert plan_grasps(c, observed=observed, friction=0.5, max_width=1.2) == []
    # observed given as 0/1 integers
    grasps2 = plan_grasps(c, observed=observed.astype(int), friction=0.5, top=10)
    assert [g.quality for g in grasps2] == [g.quality for g in grasps]


def test_observed_with_reversed_contour():
    # A clockwise contour is reoriented internally; observed and indices refer to the caller's
    # points.
    c = blob()[::-1].copy()
    observed = np.ones(len(c), dtype=bool)
    observed[120:170] = False
    grasps = plan_grasps(c, observed=observed, top=10)
    assert grasps
    n = len(c)
    for g in grasps:
        for k in range(2):
            assert observed[g.indices[k]].all()
            np.testing.assert_array_equal(g.regions[k], c[g.indices[k]])
            assert np.all(np.diff(g.indices[k]) % n == 1)


def test_max_width():
    c = rectangle()
    assert plan_grasps(c, friction=0.5, max_width=0.5) == []
    grasps = plan_grasps(c, friction=0.5, max_width=1.2)
    assert grasps and all(g.width <= 1.2 for g in grasps)
    # the 4-wide end-to-end grasp is excluded below 4
    for g in plan_grasps(c, friction=0.5, max_width=3.9, top=10):
        assert not sorted(g.contacts[:, 0]) == pytest.approx([0.0, 4.0])


def test_finger_width_shrinks_regions():
    c = rectangle()
    per = perimeter(c)
    g0 = plan_grasps(c, friction=0.5, max_width=1.2)[0]
    g1 = plan_grasps(c, friction=0.5, max_width=1.2, finger_width=0.2)[0]
    verify_grasp(g1, c, polygon_truth(RECT_VERTICES), 0.5, max_width=1.2)
    assert g1.quality == pytest.approx(g0.quality - 0.2 / per, abs=1e-9)
    for k in range(2):
        assert set(g1.indices[k]) <= set(g0.indices[k])
        # the ends moved inwards by finger_width / 2 of arc length
        lost = len(g0.indices[k]) - len(g1.indices[k])
        assert lost == 4  # 0.1 at each end, point spacing 0.05
    # a finger wider than any region: nothing left
    assert plan_grasps(c, friction=0.5, max_width=1.2, finger_width=0.6) == []


# ------------------------------------------------------------------------------------------
# Invariance
# ------------------------------------------------------------------------------------------


def test_rigid_motion_and_scale_invariance():
    c = blob(seed=3)
    ref = plan_grasps(c, friction=0.6, top=5)
    assert ref
    th = np.deg2rad(37.0)
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    shift = np.array([250.0, -40.0])
    for scale in (1.0, 2.5):
        moved = scale * c @ rot.T + shift
        out = plan_grasps(moved, friction=0.6, top=5)
        assert [g.quality for g in out] == pytest.approx([g.quality for g in ref], abs=1e-9)
        assert [g.epsilon for g in out] == pytest.approx([g.epsilon for g in ref], abs=1e-9)
        for a, b in zip(ref, out, strict=True):
            np.testing.assert_allclose(b.contacts, scale * a.contacts @ rot.T + shift, atol=1e-8)
            np.testing.assert_allclose(b.normals, a.normals @ rot.T, atol=1e-9)
            for k in range(2):
                np.testing.assert_array_equal(a.indices[k], b.indices[k])


@pytest.mark.parametrize("robust", [False, True])
def test_ties_do_not_depend_on_rounding(robust):
    # On an evenly resampled contour an even region has two points equally near its middle,
    # and rounding, which a translation moves, chose the contact: the bottle's moved by a
    # point and its epsilon by 11 % when the contour was only translated. Whenever the
    # regions are the same, the contacts and epsilon must be too.
    from shapegrasp.contour import resample
    from shapegrasp.datasets import load_toys

    contours, _ = load_toys()
    th = np.deg2rad(37.0)
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    same = 0
    for k in range(0, len(contours), 4):
        c = resample(3.0 * np.asarray(contours[k], dtype=np.float64), 150)
        ref = plan_grasps(c, top=3, robust=robust)
        for moved, back in (
            (c + [1e4, -3e3], lambda q: q - [1e4, -3e3]),
            (c + [0.25, 0.5], lambda q: q - [0.25, 0.5]),
            (c @ rot.T, lambda q: q @ rot),
        ):
            for a, b in zip(ref, plan_grasps(moved, top=3, robust=robust), strict=True):
                if all(np.array_equal(x, y) for x, y in zip(a.indices, b.indices, strict=True)):
                    same += 1
                    np.testing.assert_allclose(back(b.contacts), a.contacts, atol=1e-6)
                    assert b.epsilon == pytest.approx(a.epsilon, abs=1e-9)
    assert same >= 150  # of 216 grasps: the regions themselves are checked above


def test_orientation_invariance():
    c = blob(seed=5)
    n = len(c)
    ref = plan_grasps(c, top=5)
    rev = plan_grasps(c[::-1], top=5)
    assert [g.quality for g in rev] == pytest.approx([g.quality for g in ref], abs=1e-12)
    for a, b in zip(ref, rev, strict=True):
        sa = {frozenset(i.tolist()) for i in a.indices}
        sb = {frozenset((n - 1 - i).tolist()) for i in b.indices}
        assert sa == sb


def test_opencv_shape_and_closing_point():
    c = rectangle()
    ref = plan_grasps(c, max_width=1.2)
    cv = plan_grasps(c[:, None, :], max_width=1.2)
    closed = plan_grasps(np.vstack([c, c[:1]]), max_width=1.2)
    for other in (cv, closed):
        assert [g.quality for g in other] == [g.quality for g in ref]
        for a, b in zip(ref, other, strict=True):
            np.testing.assert_array_equal(a.indices[0], b.indices[0])


# ------------------------------------------------------------------------------------------
# is_force_closure
# ------------------------------------------------------------------------------------------


def test_is_force_closure_known_cases():
    p = np.array([[1.0, 0.0], [-1.0, 0.0]])
    assert is_force_closure(p, -p, 0.5) is True
    assert is_force_closure(p, -p, 0.0) is True  # exact antipodal, frictionless
    # unnormalised normals are fine
    assert is_force_closure(p, -3 * p, 0.0) is True
    # normals at 90 degrees to each other
    assert is_force_closure(p, np.array([[-1.0, 0.0], [0.0, 1.0]]), 0.5) is False
    assert is_force_closure(p, np.array([[-1.0, 0.0], [0.0, 1.0]]), 1e6) is False  # 90 deg off
    n45 = np.array([[-1.0, 1.0], [1.0, 1.0]]) / np.sqrt(2)  # each 45 deg off the line
    assert is_force_closure(p, n45, 0.5) is False
    assert is_force_closure(p, n45, 1.0) is True  # boundary of the cone, within tolerance
    assert is_force_closure(p, n45, 0.999) is False
    # tilt one normal by 20 deg: needs mu >= tan(20 deg)
    t = np.deg2rad(20)
    n = np.array([[-np.cos(t), np.sin(t)], [1.0, 0.0]])
    assert is_force_closure(p, n, np.tan(t) * 1.001) is True
    assert is_force_closure(p, n, np.tan(t) * 0.999) is False
    assert is_force_closure(p, n, 0.0) is False
    # normals pointing outwards are not a pinch
    assert is_force_closure(p, p, 0.5) is False
    # coincident contacts
    assert is_force_closure(np.zeros((2, 2)), np.array([[1.0, 0], [-1.0, 0]]), 0.5) is False


def test_is_force_closure_batched():
    rng = np.random.default_rng(1)
    p = rng.normal(size=(4, 3, 2, 2))
    n = rng.normal(size=(4, 3, 2, 2))
    out = is_force_closure(p, n, 0.7)
    assert isinstance(out, np.ndarray) and out.dtype == bool and out.shape == (4, 3)
    for i in range(4):
        for j in range(3):
            assert out[i, j] == is_force_closure(p[i, j], n[i, j], 0.7)
    # independent oracle: angle test written with arccos
    d = p[..., 1, :] - p[..., 0, :]
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    nn = n / np.linalg.norm(n, axis=-1, keepdims=True)
    a0 = np.arccos(np.clip(np.sum(nn[..., 0, :] * d, -1), -1, 1))
    a1 = np.arccos(np.clip(-np.sum(nn[..., 1, :] * d, -1), -1, 1))
    np.testing.assert_array_equal(out, (a0 <= np.arctan(0.7)) & (a1 <= np.arctan(0.7)))
    # broadcasting a single normal pair over a batch of points
    out2 = is_force_closure(p, n[0, 0], 0.7)
    assert out2.shape == (4, 3)


def test_is_force_closure_errors():
    p = np.array([[1.0, 0.0], [-1.0, 0.0]])
    with pytest.raises(InvalidInputError, match="zero normal"):
        is_force_closure(p, np.array([[0.0, 0.0], [1.0, 0.0]]), 0.5)
    with pytest.raises(InvalidInputError, match="friction"):
        is_force_closure(p, -p, -0.1)
    with pytest.raises(InvalidInputError, match="friction"):
        is_force_closure(p, -p, float("nan"))
    with pytest.raises(InvalidInputError, match="p"):
        is_force_closure(np.zeros((3, 2)), -p, 0.5)
    with pytest.raises(InvalidInputError, match="NaN"):
        is_force_closure(np.array([[np.nan, 0.0], [1.0, 0.0]]), -p, 0.5)
    with pytest.raises(InvalidInputError, match="broadcastable"):
        is_force_closure(np.zeros((3, 2, 2)) + p, np.zeros((4, 2, 2)) - p, 0.5)
    with pytest.raises(InputTypeError):
        is_force_closure("ab", -p, 0.5)
    with pytest.raises(InputTypeError):
        is_force_closure(p, -p, "0.5")


# ------------------------------------------------------------------------------------------
# Errors of plan_grasps
# ------------------------------------------------------------------------------------------


def test_plan_grasps_errors():
    c = rectangle()
    bad = c.copy()
    bad[3, 0] = np.nan
    with pytest.raises(InvalidContourError, match="contour"):
        plan_grasps(bad)
    with pytest.raises(InvalidContourError, match="contour"):
        plan_grasps(np.zeros((10, 3)))
    with pytest.raises(InputTypeError, match="contour"):
        plan_grasps("not a contour")
    with pytest.raises(InvalidInputError, match="friction"):
        plan_grasps(c, friction=-0.5)
    with pytest.raises(InvalidInputError, match="observed"):
        plan_grasps(c, observed=np.ones(len(c) - 1, dtype=bool))
    with pytest.raises(InvalidInputError, match="observed"):
        plan_grasps(c, observed=np.full(len(c), 2))
    with pytest.raises(InputTypeError, match="observed"):
        plan_grasps(c, observed=np.array(["a"] * len(c)))
    with pytest.raises(InvalidInputError, match="max_width"):
        plan_grasps(c, max_width=0.0)
    with pytest.raises(InvalidInputError, match="finger_width"):
        plan_grasps(c, finger_width=-1.0)
    with pytest.raises(InvalidInputError, match="top"):
        plan_grasps(c, top=0)
    with pytest.raises(InputTypeError, match="top"):
        plan_grasps(c, top=2.5)
    # all error classes derive from ShapeGraspError (and ValueError / TypeError)
    with pytest.raises(ShapeGraspError):
        plan_grasps(c, friction=-1)
    with pytest.raises(ValueError):
        plan_grasps(c, friction=-1)


def test_frictionless_and_degenerate():
    # mu = 0 on a rectangle sampled so that top and bottom points face each other exactly:
    # single-point regions (quality 0), still equilibrium grasps; epsilon is 0.
    c = rectangle()
    grasps = plan_grasps(c, friction=0.0, max_width=1.2)
    for g in grasps:
        verify_grasp(g, c, polygon_truth(RECT_VERTICES), 0.0)
        assert g.quality == 0.0 and g.epsilon == 0.0
    # a contour too coarse to have usable points returns no grasp rather than failing
    assert plan_grasps([[0, 0], [1, 0], [1, 1], [0, 1]]) == []


# ------------------------------------------------------------------------------------------
# Epsilon quality
# ------------------------------------------------------------------------------------------


def test_epsilon_against_convex_hull():
    from scipy.spatial import ConvexHull

    mu = 0.5
    c = disc(360)
    g = plan_grasps(c, friction=mu)[0]
    # Regular polygon: centroid at the origin, RMS radius 1, exact normals are radial.
    alpha = np.arctan(mu)
    wrenches = []
    for p in g.contacts:
        n = -p / np.linalg.norm(p)
        t = np.array([-n[1], n[0]])
        for s in (1, -1):
            f = np.cos(alpha) * n + s * np.sin(alpha) * t
            wrenches.append([f[0], f[1], p[0] * f[1] - p[1] * f[0]])
    hull = ConvexHull(np.array(wrenches))
    eps = -hull.equations[:, 3].max()  # equations: normal . x + offset <= 0 inside
    assert eps > 0
    assert g.epsilon == pytest.approx(eps, rel=1e-6)


# ------------------------------------------------------------------------------------------
# Robustness
# ------------------------------------------------------------------------------------------


def test_grasp_robustness():
    c = rectangle()
    grasps = plan_grasps(c, friction=0.5, max_width=1.2)
    r = grasp_robustness(grasps, [c, c[::-1]])
    assert r.dtype == np.float64 and r.shape == (len(grasps),)
    np.testing.assert_array_equal(r, 1.0)
    # A notch in the y = 1 side around x = 2 (edges tilted 53 deg) under the best grasp only.
    notched = densify(
        canonical_vertices([[0, 0], [4, 0], [4, 1], [2.3, 1], [2.0, 0.6], [1.7, 1], [0, 1]]), 240
    )
    r = grasp_robustness(grasps, [c, notched])
    assert r[0] == 0.5
    assert np.all(r[1:] == 1.0)
    ranked = rank_by_robustness(grasps, [c, notched])
    assert ranked[-1] is grasps[0]
    assert ranked[:-1] == grasps[1:]  # stable
    assert rank_by_robustness(grasps, [c]) == grasps
    # a much stickier finger survives the notch
    # (the snapped contact's normal is ~66 deg off the squeezing line)
    assert grasp_robustness(grasps[:1], [notched], friction=2.0)[0] == 0.0
    assert grasp_robustness(grasps[:1], [notched], friction=5.0)[0] == 1.0
    # a 3-D array of equally sized samples is accepted
    stack = np.stack([c, c + 0.0])
    np.testing.assert_array_equal(grasp_robustness(grasps, stack), 1.0)
    assert grasp_robustness([], [c]).shape == (0,)


def test_grasp_robustness_errors():
    c = rectangle()
    grasps = plan_grasps(c, max_width=1.2)
    with pytest.raises(InvalidInputError, match="contours"):
        grasp_robustness(grasps, [])
    with pytest.raises(InvalidContourError, match=r"contours\[1\]"):
        grasp_robustness(grasps, [c, np.zeros((5, 3))])
    with pytest.raises(InputTypeError, match="grasps"):
        grasp_robustness(grasps[0], [c])
    with pytest.raises(InputTypeError, match="grasps"):
        grasp_robustness([1, 2], [c])
    with pytest.raises(InvalidInputError, match="friction"):
        grasp_robustness(grasps, [c], friction=-1.0)
    with pytest.raises(InputTypeError, match="contours"):
        grasp_robustness(grasps, 5)


# ------------------------------------------------------------------------------------------
# The Grasp object
# ------------------------------------------------------------------------------------------


def test_grasp_object_is_frozen_and_serialisable():
    g = plan_grasps(rectangle(), max_width=1.2)[0]
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.quality = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        g.contacts[0, 0] = 5.0
    d = g.to_dict()
    text = json.dumps(d)
    back = json.loads(text)
    assert set(back) == {
        "contacts",
        "normals",
        "regions",
        "indices",
        "quality",
        "epsilon",
        "friction",
        "width",
        "nominal_indices",
        "robust_indices",
        "margin",
        "robust",
    }
    np.testing.assert_allclose(back["contacts"], g.contacts)
    assert back["nominal_indices"] == back["indices"] and back["robust"] is False
    assert back["indices"][0] == g.indices[0].tolist()
    assert back["quality"] == g.quality
    assert "contour" not in repr(g)


def test_plot():
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    g = plan_grasps(rectangle(), max_width=1.2)[0]
    ax = g.plot()
    assert ax.figure is not None
    assert len(ax.lines) >= 5
    assert ax.yaxis_inverted()
    fig = Figure()
    ax2 = fig.add_subplot()
    assert g.plot(ax2) is ax2
    fig.savefig(__import__("io").BytesIO(), format="png")


# ------------------------------------------------------------------------------------------
# Property test and speed
# ------------------------------------------------------------------------------------------


@st.composite
def star_polygons(draw):
    k = draw(st.integers(4, 8))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    ang = np.sort(rng.uniform(0, 2 * np.pi, k))
    gaps = np.diff(np.r_[ang, ang[0] + 2 * np.pi])
    if gaps.min() < 0.3:
        ang = np.linspace(0, 2 * np.pi, k, endpoint=False) + rng.uniform(0, 1)
    rad = rng.uniform(0.5, 1.5, k)
    v = canonical_vertices(np.c_[rad * np.cos(ang), rad * np.sin(ang)] * 50)
    return v, rng


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(star_polygons(), st.floats(0.1, 1.5), st.booleans())
def test_random_polygons_regions_are_force_closed(poly, mu, hide):
    v, rng = poly
    c = densify(v, 200)
    # every edge must have enough samples for the normal estimate (>= 2 * window + 1)
    e = np.roll(v, -1, axis=0) - v
    lengths = np.hypot(e[:, 0], e[:, 1])
    if np.min(np.round(200 * lengths / lengths.sum())) < 5:
        return
    observed = None
    if hide:
        observed = np.ones(len(c), dtype=bool)
        s = int(rng.integers(0, len(c)))
        observed[(s + np.arange(len(c) // 4)) % len(c)] = False
    grasps = plan_grasps(c, friction=mu, observed=observed, top=4)
    truth = polygon_truth(v)
    for g in grasps:
        verify_grasp(g, c, truth, mu, observed=observed, rng=rng)


def test_speed():
    c = rectangle()
    b = blob()
    plan_grasps(c)
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        plan_grasps(c)
        plan_grasps(b)
        times.append(time.perf_counter() - t0)
    assert min(times) < 0.5  # both together; typically ~40 ms
