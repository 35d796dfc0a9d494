"""Ferrari-Canny ε and the force-closure probability, against hand computations."""

from __future__ import annotations

import numpy as np
import pytest

from shapegrasp.errors import InvalidInputError
from shapegrasp.grasp import ferrari_canny, grasp_robustness, plan_grasps
from shapegrasp.grasp.quality import _centroid_and_radius


def test_epsilon_of_two_antipodal_contacts_by_hand():
    # Contacts (-1, 0) and (1, 0) on the unit circle, inward normals (1, 0) and (-1, 0),
    # mu = 0.5, torque about the origin divided by radius 1. With c = cos(atan 0.5) = 2/sqrt5
    # and s = sin(atan 0.5) = 1/sqrt5, the edge forces c n +- s t (t = n turned by +90 deg)
    # give the wrenches (fx, fy, tau):
    #   contact 1, t = (0, 1):  (c,  s, -s), (c, -s,  s)
    #   contact 2, t = (0, -1): (-c, -s, -s), (-c, s,  s)
    # The hull is a tetrahedron symmetric about the origin. The face through the first three
    # has normal (w2 - w1) x (w3 - w1) = (0, -2s, 2s) x (-2c, -2s, 0) = (4s^2, -4sc, -4sc),
    # of length 4s sqrt(s^2 + 2c^2) = 4s * 3/sqrt5, and w1 . normal = 4 s^2 c, so the distance
    # of the face from the origin is s c / sqrt(s^2 + 2 c^2) = (2/5) / (3/sqrt5) = 2 sqrt5 / 15.
    eps = ferrari_canny([[-1.0, 0.0], [1.0, 0.0]], [[1.0, 0.0], [-1.0, 0.0]], 0.5)
    assert eps == pytest.approx(2 * np.sqrt(5) / 15, rel=1e-12)


def test_epsilon_scales_with_the_torque_radius():
    # Radius 2 halves every torque: the wrenches become (c, +-s, -+s/2), (-c, -+s, -+s/2);
    # epsilon is the smallest distance of the tetrahedron's four face planes from the origin,
    # computed here with numpy's cross product, independently of the package.
    p = np.array([[-1.0, 0.0], [1.0, 0.0]])
    n = np.array([[1.0, 0.0], [-1.0, 0.0]])
    c, s = 2 / np.sqrt(5), 1 / np.sqrt(5)
    w = np.array([[c, s, -s / 2], [c, -s, s / 2], [-c, -s, -s / 2], [-c, s, s / 2]])
    dists = []
    for omit in range(4):
        a, b, d = (w[k] for k in range(4) if k != omit)
        normal = np.cross(b - a, d - a)
        dists.append(abs(normal @ a) / np.linalg.norm(normal))
    assert ferrari_canny(p, n, 0.5, radius=2.0) == pytest.approx(min(dists), rel=1e-12)


def test_epsilon_is_zero_without_force_closure_and_batches():
    p = np.array([[[0.0, 0.0], [1.0, 0.0]], [[-1.0, 0.0], [1.0, 0.0]]])
    n = np.array([[[0.0, 1.0], [0.0, 1.0]], [[1.0, 0.0], [-1.0, 0.0]]])  # first: parallel
    eps = ferrari_canny(p, n, 0.5)
    assert eps.shape == (2,)
    assert eps[0] == 0.0 and eps[1] == pytest.approx(2 * np.sqrt(5) / 15)


def test_grasp_epsilon_uses_the_centroid_and_rms_radius():
    t = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    disc = np.c_[30 * np.cos(t), 30 * np.sin(t)] + 50.0
    g = plan_grasps(disc, top=1)[0]
    centre, lam = _centroid_and_radius(disc)
    assert g.epsilon == pytest.approx(
        ferrari_canny(g.contacts, g.normals, 0.5, centre=centre, radius=lam), rel=1e-12
    )


@pytest.mark.parametrize("offset", [1e6, 1e8, 1e12])
def test_epsilon_does_not_change_when_the_contour_is_moved_far_away(offset):
    # epsilon is a property of the shape and the contacts: a translation leaves it as it is.
    # The centroid's cross products, taken in absolute coordinates, cancelled 1e8 px away.
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    c = np.c_[60 * np.cos(t), 30 * np.sin(t) + 5 * np.cos(3 * t)]
    near = plan_grasps(c, top=3)
    far = plan_grasps(c + offset, top=3)
    assert [g.epsilon for g in far] == pytest.approx([g.epsilon for g in near], rel=1e-4)
    centre, lam = _centroid_and_radius(c + offset)
    centre0, lam0 = _centroid_and_radius(c)
    assert centre - offset == pytest.approx(centre0, abs=1e-3)
    assert lam == pytest.approx(lam0, rel=1e-6)


def test_epsilon_errors():
    with pytest.raises(InvalidInputError, match="radius"):
        ferrari_canny(np.eye(2), np.eye(2), 0.5, radius=0.0)
    with pytest.raises(InvalidInputError, match="centre"):
        ferrari_canny(np.eye(2), np.eye(2), 0.5, centre=(1.0, 2.0, 3.0))
    with pytest.raises(InvalidInputError, match="shape"):
        ferrari_canny(np.eye(2), np.ones((3, 2, 2)), 0.5)


def rectangle(w, h, n):
    s = np.linspace(0, 2 * (w + h), n, endpoint=False)
    knots = [0, w, w + h, 2 * w + h, 2 * (w + h)]
    return np.c_[np.interp(s, knots, [0, w, w, 0, 0]), np.interp(s, knots, [0, 0, h, h, 0])]


def test_probability_over_region_placements():
    # a grasp across a 40 x 10 rectangle's long sides, tested on the rectangle itself (holds
    # everywhere: probability 1) and on a copy sheared so that the long sides tilt by 20
    # degrees against each other (less than the 26.6 degree cone): the middle contacts still
    # hold, but placements at the regions' ends leave the friction cone
    c = rectangle(40.0, 10.0, 200)
    g = plan_grasps(c, max_width=12.0, top=1)[0]
    assert grasp_robustness([g], [c], points=5)[0] == 1.0
    mid = g.contacts.mean(axis=0)
    bent = c.copy()
    top_side = bent[:, 1] > 5
    bent[top_side, 1] += np.tan(np.radians(20)) * (bent[top_side, 0] - mid[0])  # tilt the top
    assert grasp_robustness([g], [c, bent], points=1)[0] == 1.0  # contacts: both hold
    assert grasp_robustness([g], [c, bent], points=5)[0] == 0.5  # whole regions: one of two


def test_epsilon_is_zero_where_the_pair_is_not_force_closed():
    # outward normals (an expanding pair) have the same wrench hull as the squeezing twin:
    # epsilon was 0.298 for a pair is_force_closure refuses
    from shapegrasp.grasp import is_force_closure

    assert ferrari_canny([[-1, 0], [1, 0]], [[-1, 0], [1, 0]], 0.5) == 0.0
    assert ferrari_canny([[-1, 0], [1, 0]], [[1, 0], [-1, 0]], 0.5) > 0.29
    rng = np.random.default_rng(1)
    p, n = rng.normal(size=(2000, 2, 2)), rng.normal(size=(2000, 2, 2))
    eps = ferrari_canny(p, n, 0.5)
    closed = is_force_closure(p, n, 0.5)
    assert closed.any() and not closed.all()
    assert np.all(eps[~closed] == 0.0) and np.all(eps[closed] > 0.0)
