"""Robust independent contact regions (shapegrasp.grasp.boundary) against known answers.

Independent truth: a 210 x 40 rectangle whose exact normals are known everywhere, sampled by a
100-point planning polygon (spacing 5, vertices 2.5 + 5 k from the start, so no vertex lies on
a corner) and a dense boundary every 0.25.
"""

from __future__ import annotations

import numpy as np
import pytest

from shapegrasp.errors import InputTypeError, InvalidInputError
from shapegrasp.grasp import (
    default_margin,
    force_closure_probability,
    is_force_closure,
    plan_grasps,
)
from shapegrasp.grasp.boundary import cell_normals

W, H = 210.0, 40.0
PER = 2 * (W + H)
SPACING = PER / 100


def along(s):
    s = np.mod(s, PER)
    knots = [0, W, W + H, 2 * W + H, PER]
    return np.c_[np.interp(s, knots, [0, W, W, 0, 0]), np.interp(s, knots, [0, 0, H, H, 0])]


def exact_normal(p):
    """Inward normal of the rectangle's side through p (p not at a corner)."""
    x, y = p
    if abs(y) < 1e-9:
        return np.array([0.0, 1.0])
    if abs(y - H) < 1e-9:
        return np.array([0.0, -1.0])
    if abs(x) < 1e-9:
        return np.array([1.0, 0.0])
    return np.array([-1.0, 0.0])


def distance_to_corner(p):
    c = np.array([[0, 0], [W, 0], [W, H], [0, H]], float)
    return float(np.min(np.hypot(*(c - p).T)))


PTS = along(2.5 + SPACING * np.arange(100))
DENSE = along(0.25 * np.arange(int(PER / 0.25)))


def test_default_margin_derivation():
    # sqrt(2) sigma / h + 2 pi / n with h = max(spacing / 2, 8 sigma), written out for a
    # coarse polygon (spacing 10, sigma 0.5: h = 5) and a dense one (spacing 1: h = 4)
    margin, noise_angle = default_margin(10.0, 0.5, 100)
    assert noise_angle == pytest.approx(np.sqrt(2) * 0.5 / 5.0)
    assert margin == pytest.approx(np.sqrt(2) * 0.5 / 5.0 + 2 * np.pi / 100)
    margin, noise_angle = default_margin(1.0, 0.5, 1000)
    assert noise_angle == pytest.approx(np.sqrt(2) * 0.5 / 4.0)
    assert margin == pytest.approx(np.sqrt(2) * 0.5 / 4.0 + 2 * np.pi / 1000)


def test_cell_turning_is_zero_on_straight_sides_and_large_at_corners():
    nrm, turn = cell_normals(PTS, DENSE, 2.5)
    for p, n, t in zip(PTS, nrm, turn, strict=True):
        d = distance_to_corner(p)
        if d >= SPACING:  # cell (+-2.5) and chord (+-2.5) stay on one side
            assert t == pytest.approx(0.0, abs=1e-9)
            np.testing.assert_allclose(n, exact_normal(p), atol=1e-9)
        else:  # the cell reaches the corner: the normal turns by 90 degrees within it
            assert t > np.radians(40)


def test_rectangle_regions_stop_short_of_the_corners():
    # across the short sides (40 long, 210 apart) every pair is force-closed for mu = 0.5, so
    # only the corners limit the regions; the corner zone is the cell's half (2.5) plus the
    # normal chord's half (4 = 8 sigma): the vertices 2.5 from a corner are cut, those 7.5
    # away kept
    best = plan_grasps(PTS, boundary=DENSE, robust=True, friction=0.5, top=1)[0]
    assert best.robust
    for region in best.regions:
        assert {round(p[0], 6) for p in region} in ({0.0}, {W})
        d = [distance_to_corner(p) for p in region]
        assert min(d) == pytest.approx(7.5)
        assert len(region) == 6  # 7.5, 12.5, ..., 32.5
    # independent check: every placement in the regions and every normal within the noise
    # angle of the exact one is force-closed (straight cells: the turning part is unused)
    spacing = np.hypot(*(np.roll(PTS, -1, axis=0) - PTS).T).mean()  # corners cut: < 5
    assert best.margin == pytest.approx(default_margin(spacing, 0.5, 100)[0])
    m = default_margin(spacing, 0.5, 100)[1]
    for a in np.linspace(0, 1, 7):
        for b in np.linspace(0, 1, 7):
            p = np.array(
                [
                    (1 - a) * best.regions[0][0] + a * best.regions[0][-1],
                    (1 - b) * best.regions[1][0] + b * best.regions[1][-1],
                ]
            )
            for t0 in (-m, m):
                for t1 in (-m, m):
                    n = np.array([_rot(exact_normal(p[0]), t0), _rot(exact_normal(p[1]), t1)])
                    assert is_force_closure(p, n, 0.5)


def _rot(v, t):
    c, s = np.cos(t), np.sin(t)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


@pytest.mark.parametrize("margin", [0.0, 0.1, 0.2])
def test_long_side_regions_shrink_by_the_margin(margin):
    # across the long sides (40 apart) a pair is force-closed with every normal within the
    # margin iff |x1 - x2| <= 40 tan(atan(0.5) - margin); two equal regions over the same x
    # interval of that length are the largest, so the region spans the largest multiple of
    # the spacing that fits
    best = plan_grasps(
        PTS, boundary=DENSE, robust=True, friction=0.5, top=1, max_width=50.0, margin=margin
    )[0]
    span = H * np.tan(np.arctan(0.5) - margin)
    expected = SPACING * np.floor(span / SPACING + 1e-9)
    for region in best.regions:
        assert set(np.round(region[:, 1], 6)) <= {0.0, H}
        assert np.ptp(region[:, 0]) == pytest.approx(expected)
    assert best.margin == margin


def test_every_grasp_reports_both_regions():
    nominal = plan_grasps(PTS, friction=0.5, top=2, max_width=50.0, boundary=DENSE)
    robust = plan_grasps(PTS, friction=0.5, top=2, max_width=50.0, boundary=DENSE, robust=True)
    for g in nominal:
        assert not g.robust
        for k in range(2):
            np.testing.assert_array_equal(g.nominal_indices[k], g.indices[k])
            # the robust region lies inside the nominal one
            assert set(g.robust_indices[k]) <= set(g.indices[k])
    for g in robust:
        assert g.robust
        for k in range(2):
            np.testing.assert_array_equal(g.robust_indices[k], g.indices[k])
            assert set(g.indices[k]) <= set(g.nominal_indices[k])
            np.testing.assert_array_equal(g.robust_regions[k], PTS[g.indices[k]])


def test_robust_without_a_boundary_uses_the_upsampled_polygon():
    # the polygon upsampled is the rectangle itself: same regions as with the dense boundary
    a = plan_grasps(PTS, robust=True, top=1)[0]
    b = plan_grasps(PTS, robust=True, boundary=DENSE, top=1)[0]
    for k in range(2):
        np.testing.assert_array_equal(a.indices[k], b.indices[k])


def test_robust_argument_errors():
    with pytest.raises(InputTypeError, match="robust"):
        plan_grasps(PTS, robust="yes")
    with pytest.raises(InvalidInputError, match="margin"):
        plan_grasps(PTS, robust=True, margin=-0.1)
    with pytest.raises(InvalidInputError, match="noise"):
        plan_grasps(PTS, robust=True, noise=-1.0)
    with pytest.raises(ValueError, match="boundary"):
        plan_grasps(PTS, robust=True, boundary=np.zeros((2, 2)))


def test_placements_per_region_are_bounded():
    from shapegrasp.grasp import force_closure_probability, grasp_robustness
    from shapegrasp.grasp.robustness import MAX_PLACEMENTS

    t = np.linspace(0, 2 * np.pi, 300, endpoint=False)
    c = np.c_[60 * np.cos(t), 30 * np.sin(t)]
    gs = plan_grasps(c, top=2)
    # 10^5 placements a region asked for 149 GiB (grasp_robustness) and 596 GiB
    for f in (grasp_robustness, force_closure_probability):
        with pytest.raises(InvalidInputError, match=f"points must be <= {MAX_PLACEMENTS}"):
            f(gs, [c], points=100_000)
    # at the bound, in blocks of bounded memory: an ellipse and its scaled copy keep every grasp
    np.testing.assert_array_equal(grasp_robustness(gs, [c, 1.05 * c], points=MAX_PLACEMENTS), 1.0)
    np.testing.assert_array_equal(
        grasp_robustness(gs, [c, 1.05 * c], points=9),
        grasp_robustness(gs, [c, 1.05 * c], points=9, friction=gs[0].friction),
    )


def star(scale: float) -> np.ndarray:
    """A 10-pointed star (radii 1 and 0.3) times `scale`, 300 points."""
    from shapegrasp.contour import resample

    k = np.arange(20)
    r = np.where(k % 2 == 0, 1.0, 0.3)
    return resample(np.c_[r * np.cos(k * np.pi / 10), r * np.sin(k * np.pi / 10)] * scale, 300)


def test_noise_in_other_units_than_the_contour_is_refused():
    # the default noise (0.5, meant as pixels) on a star in metres (perimeter about 9):
    # its normals would be averaged over a chord of 8 m, and every placement of the
    # "robust" regions it gave was outside the friction cones (0 of 841)
    s = star(1.0)
    with pytest.raises(InvalidInputError, match="noise = 0.5 .*contour's units"):
        plan_grasps(s, robust=True)
    g = plan_grasps(s, top=1)[0]  # nominal grasps need no noise; no robust regions then
    assert g.margin == 0.0 and all(len(r) == 0 for r in g.robust_indices)
    with pytest.raises(InvalidInputError, match="noise"):
        force_closure_probability([g], [s])
    # the same star in pixels, or with the noise in its own units: robust regions whose
    # every placement is force-closed at the exact polygon's normals
    for contour, noise in ((star(100.0), 0.5), (s, 0.005)):
        r = plan_grasps(contour, robust=True, noise=noise, top=1)[0]
        a, b = r.robust_indices
        assert len(a) and len(b)
        edges = np.roll(contour, -1, axis=0) - np.roll(contour, 1, axis=0)
        inward = np.c_[-edges[:, 1], edges[:, 0]]  # counter-clockwise star: left is inside
        p = np.stack(np.broadcast_arrays(contour[a][:, None], contour[b][None, :]), axis=2)
        n = np.stack(np.broadcast_arrays(inward[a][:, None], inward[b][None, :]), axis=2)
        assert is_force_closure(p.reshape(-1, 2, 2), n.reshape(-1, 2, 2), r.friction).all()


def test_cells_do_not_depend_on_rounding():
    # upsample puts a dense point on every cell's bound; whether it counted was decided by
    # rounding, so a 1e-12 perturbation moved a cell's turning by 0.06 rad
    from shapegrasp.contour import resample
    from shapegrasp.datasets import load_toys
    from shapegrasp.grasp.boundary import upsample

    contours, _ = load_toys()
    rng = np.random.default_rng(0)
    for k in range(0, len(contours), 8):
        c = resample(np.asarray(contours[k], dtype=np.float64), 150)
        t0 = cell_normals(c, upsample(c), 4.0)[1]
        for _ in range(3):
            cc = c + 1e-12 * rng.standard_normal(c.shape)
            t1 = cell_normals(cc, upsample(cc), 4.0)[1]
            assert np.abs(t1 - t0).max() < 1e-6
