import numpy as np
import pytest
from scipy import ndimage as ndi

from conftest import ellipse, star
from shapegrasp import errors
from shapegrasp.contour import (
    arc_length,
    as_mask,
    close_cuts,
    contour_from_mask,
    contours_from_labels,
    contours_from_mask,
    orient,
    resample,
    resample_polyline,
    signed_area,
)


def disc_mask(h=60, w=80, cx=40, cy=30, r=20):
    yy, xx = np.mgrid[:h, :w]
    return (xx - cx) ** 2 + (yy - cy) ** 2 <= r * r


def test_rectangle_mask_contour_geometry():
    mask = np.zeros((40, 60), bool)
    mask[10:30, 5:45] = True  # rows 10..29, cols 5..44
    c = contour_from_mask(mask)
    # sub-pixel boundary at the 0.5 level lies half a pixel outside the pixel centres
    assert c[:, 0].min() == pytest.approx(4.5)
    assert c[:, 0].max() == pytest.approx(44.5)
    assert c[:, 1].min() == pytest.approx(9.5)
    assert c[:, 1].max() == pytest.approx(29.5)
    assert signed_area(c) > 0
    # marching squares cuts the corners: area 40*20 minus 4 half-pixel triangles
    assert signed_area(c) == pytest.approx(40 * 20 - 4 * 0.125, abs=1e-9)


def test_disc_contour_is_round_and_centered():
    c = contour_from_mask(disc_mask())
    r = np.hypot(c[:, 0] - 40, c[:, 1] - 30)
    assert np.all(np.abs(r - 20.5) < 1.0)
    # the digitised boundary zig-zags around the circle: a few percent longer, never shorter
    assert 2 * np.pi * 20 < arc_length(c) < 1.06 * 2 * np.pi * 20.5


def test_smoothing_takes_out_the_staircase_of_a_coarse_disc():
    """A disc of radius 6.3 px: the blurred trace lies nearer the true circle, same size."""
    yy, xx = np.mgrid[:24, :24]
    r0, c0 = 6.3, np.array([11.7, 12.2])
    mask = (xx - c0[0]) ** 2 + (yy - c0[1]) ** 2 <= r0**2
    errs = {}
    for smooth in (0.0, 1.0):
        c = contour_from_mask(mask, smooth=smooth)
        r = np.hypot(*(c - c0).T)
        errs[smooth] = float(np.sqrt(np.mean((r - np.mean(r)) ** 2)))
        assert abs(np.mean(r) - r0) < 0.5  # a Gaussian blur moves a curved edge little
        assert signed_area(c) > 0
    assert errs[1.0] < 0.7 * errs[0.0], errs  # 0.24 -> 0.14 px


def test_smoothing_a_part_too_thin_falls_back_to_the_pixel_trace():
    mask = np.zeros((9, 30), bool)
    mask[4, 3:27] = True  # one pixel wide: no 0.5 level once blurred by sigma 1
    np.testing.assert_array_equal(contour_from_mask(mask, smooth=1.0), contour_from_mask(mask))
    with pytest.raises(errors.InvalidInputError):
        contour_from_mask(mask, smooth=-1.0)


def test_largest_component_kept_and_holes_ignored():
    mask = disc_mask()
    mask[28:33, 38:43] = False  # a hole
    mask[2:4, 2:4] = True  # a speck
    c = contour_from_mask(mask)
    assert np.hypot(c[:, 0] - 40, c[:, 1] - 30).min() > 19
    assert len(contours_from_mask(mask)) == 2
    assert len(contours_from_mask(mask, min_area=10)) == 1


def test_shape_touching_border_gives_closed_curve():
    mask = np.zeros((20, 20), bool)
    mask[:, :10] = True
    c = contour_from_mask(mask)
    assert c[:, 0].min() == pytest.approx(-0.5)
    assert c[:, 1].min() == pytest.approx(-0.5) and c[:, 1].max() == pytest.approx(19.5)


def test_diagonal_pixels_are_one_component():
    mask = np.eye(6, dtype=bool)
    c = contour_from_mask(mask)
    assert np.ptp(c[:, 0]) > 5  # spans the whole diagonal, not one pixel


def test_one_pixel_mask_gives_small_diamond():
    mask = np.zeros((5, 5), bool)
    mask[2, 2] = True
    c = contour_from_mask(mask)
    assert signed_area(c) == pytest.approx(0.5)


def test_empty_mask_and_bad_masks_raise():
    with pytest.raises(errors.InvalidImageError, match="no foreground"):
        contour_from_mask(np.zeros((5, 5), bool))
    with pytest.raises(errors.InvalidImageError, match="2-D"):
        contour_from_mask(np.zeros((5, 5, 3), bool))
    with pytest.raises(errors.InputTypeError):
        contour_from_mask("mask.png")
    with pytest.raises(errors.InvalidImageError, match="max_pixels"):
        as_mask(np.zeros((100, 100), bool), max_pixels=1000)
    with pytest.raises(errors.InvalidImageError, match="NaN"):
        as_mask(np.full((4, 4), np.nan))


def test_all_true_mask_is_the_image_frame():
    c = contour_from_mask(np.ones((8, 12), bool))
    assert np.ptp(c[:, 0]) == pytest.approx(12) and np.ptp(c[:, 1]) == pytest.approx(8)


def test_contours_from_labels():
    lab = np.zeros((40, 40), np.int32)
    lab[5:15, 5:15] = 3
    lab[20:35, 10:30] = 7
    cs = contours_from_labels(lab)
    assert list(cs) == [3, 7]
    assert signed_area(cs[7]) > signed_area(cs[3]) > 0
    with pytest.raises(errors.InputTypeError):
        contours_from_labels(lab.astype(float))


def test_orient_accepts_both_orientations_and_opencv_arrays():
    s = star()
    cw = s[::-1]
    assert signed_area(orient(cw)) > 0
    np.testing.assert_allclose(orient(s), s)
    cv = np.round(s).astype(np.int32)[:, None, :]
    assert orient(cv).shape == (len(s), 2)


def test_orient_drops_repeated_and_closing_points():
    s = ellipse(20)
    dup = np.vstack([s[:5], s[4:5], s[5:], s[:1]])
    assert len(orient(dup)) == 20


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.array([[0, 0], [1, 1]]), "at least 3"),
        (np.array([[0, 0], [1, 1], [2, 2]]), "no area"),
        (np.array([[0, 0], [0, 0], [0, 0], [0, 0]]), "at least 3"),
        (np.array([[0, 0], [1, np.nan], [2, 0]]), "NaN"),
        (np.zeros((5, 3)), r"\(N, 2\)"),
    ],
)
def test_invalid_contours_raise(bad, match):
    with pytest.raises(errors.InvalidContourError, match=match):
        orient(bad)


def test_resample_even_arc_length_and_perimeter():
    s = ellipse(500)
    r = resample(s, 64)
    assert r.shape == (64, 2)
    seg = np.hypot(*np.diff(np.vstack([r, r[:1]]), axis=0).T)
    # chords of equal arcs on a smooth curve: nearly equal
    assert seg.std() / seg.mean() < 0.02
    np.testing.assert_allclose(r[0], s[0])


def test_resample_huge_coordinates_are_fine():
    s = ellipse(50) * 1e9 + 1e12
    r = resample(s, 40)
    assert np.all(np.isfinite(r))


def test_resample_polyline_keeps_ends():
    seg = np.array([[0.0, 0], [10, 0], [10, 10]])
    r = resample_polyline(seg, 5)
    np.testing.assert_allclose(r[[0, 2, -1]], [[0, 0], [10, 0], [10, 10]])


def slit_rectangle(width):
    """A 40 x 80 block with a vertical slit `width` px wide cut 30 px deep from the top."""
    mask = np.zeros((60, 100), bool)
    mask[10:50, 10:90] = True
    mask[10:40, 50 : 50 + width] = False
    return mask


@pytest.mark.parametrize("r", [1, 2, 3.5, 6])
def test_close_cuts_is_the_closing_by_a_digital_disc(r):
    # an independent oracle: scipy's dilation then erosion by the same disc, on a padded mask
    noise = ndi.gaussian_filter(np.random.default_rng(3).random((70, 90)), 3)
    mask = noise > np.quantile(noise, 0.55)
    pad = 10
    yy, xx = np.mgrid[-pad : pad + 1, -pad : pad + 1]
    disc = xx * xx + yy * yy <= r * r
    want = ndi.binary_erosion(ndi.binary_dilation(np.pad(mask, pad), disc), disc)
    want = ndi.binary_fill_holes(want)[pad:-pad, pad:-pad]
    got = close_cuts(mask, r, elongation=0)
    assert got.dtype == bool and got.shape == mask.shape
    assert np.array_equal(got, want)
    assert np.all(got[mask]) and got.sum() > mask.sum()  # a closing only adds
    assert np.array_equal(close_cuts(got, r, elongation=0), got)  # and is idempotent


def test_close_cuts_bridges_slits_narrower_than_the_width_and_keeps_wider_ones():
    mask = slit_rectangle(4)
    side = np.sqrt(mask.sum())
    full = signed_area(contour_from_mask(slit_rectangle(0)))
    perimeter = arc_length(contour_from_mask(slit_rectangle(0)))
    kept = contour_from_mask(mask)  # the slit is traced into: 2 x 30 px more boundary
    assert arc_length(kept) > perimeter + 55
    bridged = contour_from_mask(mask, cut_width=5 / side)
    # the disc dips into the slit's mouth by less than a pixel row: a notch of a few pixels
    assert full - 4 * 2 <= signed_area(bridged) <= full
    assert arc_length(bridged) == pytest.approx(perimeter, abs=3)
    # a width below the slit's leaves it open
    narrow = contour_from_mask(mask, cut_width=3 / side)
    assert signed_area(narrow) == pytest.approx(signed_area(kept), abs=1e-9)
    # a convex object is its own closing
    assert np.array_equal(close_cuts(disc_mask(), 15), disc_mask())
    plain = contour_from_mask(disc_mask())
    assert np.array_equal(contour_from_mask(disc_mask(), cut_width=0.3), plain)


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf"), "0.1", True, 1.5])
def test_cut_width_and_radius_are_checked(bad):
    with pytest.raises((errors.InvalidInputError, errors.InputTypeError)):
        contour_from_mask(disc_mask(), cut_width=bad)
    with pytest.raises((errors.InvalidInputError, errors.InputTypeError)):
        close_cuts(disc_mask(), bad if bad != 1.5 else 1e5)


def test_close_cuts_bridges_slits_not_the_narrow_ends_of_wedges():
    # a block with a V-shaped notch (a wedge 24 px wide at its mouth, 24 px deep) and a slit
    mask = np.zeros((70, 120), bool)
    mask[10:60, 10:110] = True
    yy, xx = np.mgrid[:70, :120]
    mask[(yy >= 10) & (np.abs(xx - 35) < (34 - yy) / 2)] = False
    mask[10:45, 80:84] = False
    closing = close_cuts(mask, 4, elongation=0)
    bridged = close_cuts(mask, 4)
    wedge = (xx < 60) & (yy >= 10) & ~mask
    slit = np.zeros_like(mask)
    slit[10:45, 80:84] = True
    # the closing fills both (but for a notch of a few pixels at the slit's mouth)
    assert closing[wedge].sum() > 10 and closing[slit].mean() > 0.95
    assert bridged[slit].mean() > 0.95 and not bridged[wedge].any()  # the slit only
    assert np.all(bridged[mask])


def test_fill_holes_is_scipys():
    # the labelling shortcut against scipy.ndimage.binary_fill_holes, on random masks with
    # holes, specks and foreground on the border
    from scipy import ndimage as ndi

    from shapegrasp.contour import _fill_holes

    rng = np.random.default_rng(0)
    for shape, p in (((1, 1), 0.5), ((7, 3), 0.5), ((40, 60), 0.35), ((64, 64), 0.6)):
        for _ in range(20):
            m = rng.random(shape) < p
            np.testing.assert_array_equal(_fill_holes(m), ndi.binary_fill_holes(m))
    assert _fill_holes(np.zeros((0, 5), bool)).shape == (0, 5)


@pytest.mark.parametrize("dtype", [bool, np.int64, np.uint8, np.float64])
def test_cyclic_runs_of_any_flag_dtype(dtype):
    from shapegrasp.contour import cyclic_runs

    flags = np.array([1, 0, 1, 1, 0, 1], dtype=dtype)
    # brute force: the runs of True read cyclically from the first False entry
    want = [[2, 3], [5, 0]]
    assert [r.tolist() for r in cyclic_runs(flags)] == want
    assert [r.tolist() for r in cyclic_runs(flags.tolist())] == want
    assert [r.tolist() for r in cyclic_runs(np.ones(3, dtype))] == [[0, 1, 2]]
    assert cyclic_runs(np.zeros(3, dtype)) == []


def test_cyclic_runs_refuses_two_dimensional_flags():
    from shapegrasp.contour import cyclic_runs

    with pytest.raises(errors.InvalidInputError, match="one-dimensional"):
        cyclic_runs(np.ones((2, 3), bool))
