"""The faster grasp search returns what the planner returned before (issue 23).

Two kinds of truth: golden outputs recorded with the planner of commit e7f0159, before the
search was sped up (``tests/oracles/grasp_golden.py`` defines the problems and how they were
recorded), and brute-force or independent computations of each rewritten piece: the cone test
against the arctangent it replaces, the run extents against a loop over every cell, and
Ferrari-Canny epsilon against the facets of scipy's convex hull.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from oracles.grasp_golden import GOLDEN, cases, summary
from shapegrasp.grasp.planner import _pair_geometry, _within_cone
from shapegrasp.grasp.quality import _epsilon
from shapegrasp.grasp.regions import _extents

GOLDEN_VALUES = json.loads(GOLDEN.read_text())


def test_golden_problems_are_the_recorded_ones():
    assert [name for name, _ in cases()] == list(GOLDEN_VALUES)
    # the set exercises grasps of every kind, including a neighbour rejecting the best ones
    assert sum(map(len, GOLDEN_VALUES.values())) > 100
    assert GOLDEN_VALUES["toy12-gripper-nominal"] != GOLDEN_VALUES["toy12-nominal"][:2]


@pytest.mark.parametrize("name, plan", list(cases()), ids=[name for name, _ in cases()])
def test_planner_returns_the_recorded_grasps(name, plan):
    grasps = plan()
    for g in grasps:  # regions are contiguous cyclic runs (what the summary records)
        n = len(g.contour)
        for run in (*g.indices, *(g.nominal_indices or ()), *(g.robust_indices or ())):
            assert np.array_equal(run, (run[:1] + np.arange(len(run))) % n)
    got, want = summary(grasps), GOLDEN_VALUES[name]
    assert len(got) == len(want)
    for a, b in zip(got, want, strict=True):
        for key in ("indices", "nominal_indices", "robust_indices"):
            assert a[key] == b[key], key
        for key in ("contacts", "quality", "epsilon", "margin"):
            np.testing.assert_allclose(a[key], b[key], rtol=1e-9, atol=1e-12, err_msg=key)


def test_cone_test_equals_the_arctangent():
    rng = np.random.default_rng(3)
    n = 120
    pts = rng.normal(size=(n, 2)) * 50.0
    pts[5] = pts[4]  # a zero-length chord
    nrm = rng.normal(size=(n, 2))
    nrm /= np.hypot(nrm[:, 0], nrm[:, 1])[:, None]
    nrm[7] = np.nan  # a degenerate normal
    dx, dy, _ = _pair_geometry(pts)
    cross = np.abs(nrm[:, None, 0] * dy - nrm[:, None, 1] * dx)
    dot = nrm[:, None, 0] * dx + nrm[:, None, 1] * dy
    ang = np.arctan2(cross, dot)
    b = rng.uniform(0.0, 1.2, n)
    b[:6] = [-0.3, -1e-10, 0.0, np.pi, 4.0, np.nan]  # outside [0, pi), and NaN
    # cells exactly on the cone's edge, and within a few rounding errors of it
    b[10] = ang[10, 11]
    b[12] = np.nextafter(ang[12, 13], 0.0)
    b[14] = np.nextafter(ang[14, 15], 4.0)
    b[16] = ang[16, 17] + 1e-13
    with np.errstate(invalid="ignore"):
        want = ang <= b[:, None]
    got = _within_cone(cross, dot, b)
    assert np.array_equal(got, want)
    assert got[10, 11] and not got[12, 13] and got[14, 15] and got[16, 17]


def test_antipodal_pairs_on_the_cone_edge():
    # a square sampled on its sides: pairs across it lie exactly on a zero-width cone's axis,
    # pairs at an angle exactly on the edge of a cone of that half-angle
    s = np.linspace(0.0, 4.0, 40, endpoint=False)
    x = np.interp(s, [0, 1, 2, 3, 4], [0, 1, 1, 0, 0])
    y = np.interp(s, [0, 1, 2, 3, 4], [0, 0, 1, 1, 0])
    pts = np.c_[x, y]
    nrm = np.repeat([[0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [1.0, 0.0]], 10, axis=0)
    dx, dy, _ = _pair_geometry(pts)
    cross = np.abs(nrm[:, None, 0] * dy - nrm[:, None, 1] * dx)
    dot = nrm[:, None, 0] * dx + nrm[:, None, 1] * dy
    ang = np.arctan2(cross, dot)
    for b in (np.zeros(40), np.full(40, np.arctan(0.5)), np.full(40, np.pi / 4)):
        assert np.array_equal(_within_cone(cross, dot, b), ang <= b[:, None])


def _extents_by_loop(F):
    n = len(F)
    L = np.full((n, n), -1)
    R = np.full((n, n), -1)
    for a in range(n):
        for b in range(n):
            if not F[a, b]:
                continue
            k = 0
            while F[a, (b - k - 1) % n] and k < n - 1:
                k += 1
            L[a, b] = k
            k = 0
            while F[a, (b + k + 1) % n] and k < n - 1:
                k += 1
            R[a, b] = k
    return L, R


@pytest.mark.parametrize("n, density", [(7, 0.8), (40, 0.6), (61, 0.95)])
def test_run_extents_by_brute_force(n, density):
    rng = np.random.default_rng(n)
    F = rng.random((n, n)) < density
    F &= F.T
    np.fill_diagonal(F, False)
    G, LR, Rrot = _extents(F)
    L, R = _extents_by_loop(F)
    on = F
    assert np.array_equal(LR[0][on], L[on]) and np.array_equal(LR[1][on], R[on])
    ar = np.arange(n)
    assert np.array_equal(G, F[ar[:, None], (ar[:, None] + ar[None, :]) % n])
    assert np.array_equal(Rrot, LR[1][ar[:, None], (ar[:, None] + ar[None, :]) % n])


def _epsilon_by_hull(p, n, mu, centre, lam):
    a = np.arctan(mu)
    w = []
    for k in range(2):
        t = np.array([-n[k, 1], n[k, 0]])
        for sign in (1.0, -1.0):
            f = np.cos(a) * n[k] + sign * np.sin(a) * t
            r = p[k] - centre
            w.append([f[0], f[1], (r[0] * f[1] - r[1] * f[0]) / lam])
    hull = ConvexHull(np.array(w))
    return max(0.0, float(np.min(-hull.equations[:, 3])))  # unit outward normals


def test_epsilon_equals_the_convex_hull_distance():
    rng = np.random.default_rng(11)
    m = 60
    p = rng.normal(size=(m, 2, 2)) * 20.0
    n = -(p - p.mean(axis=1, keepdims=True))  # roughly opposed, inward
    n += rng.normal(size=n.shape) * 2.0  # some not force-closed at all
    n /= np.hypot(n[..., 0], n[..., 1])[..., None]
    centre, lam = np.array([1.0, -2.0]), 17.0
    got = _epsilon(p, n, 0.5, centre, lam)
    want = [_epsilon_by_hull(p[k], n[k], 0.5, centre, lam) for k in range(m)]
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12)
    assert 0 < np.count_nonzero(got) < m
