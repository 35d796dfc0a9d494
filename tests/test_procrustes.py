import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import blob, similarity, star
from shapegrasp import errors
from shapegrasp.procrustes import (
    from_tangent,
    full_procrustes_distance,
    preshape,
    procrustes_align,
    procrustes_distance,
    procrustes_mean,
    procrustes_rotation,
    similarity_fit,
    to_tangent,
)

transforms = st.tuples(
    st.floats(0.05, 50), st.floats(-np.pi, np.pi), st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)
)


@settings(max_examples=60, deadline=None)
@given(transforms, st.integers(0, 2**31 - 1))
def test_preshape_invariant_to_similarity(tr, seed):
    scale, angle, dx, dy = tr
    a = blob(np.random.default_rng(seed))
    b = similarity(a, scale, angle, (dx, dy))
    # invariant to translation and scale exactly; rotation multiplies by a unit complex
    za, zb = preshape(a), preshape(b)
    ratio = zb / za
    np.testing.assert_allclose(np.abs(ratio), 1.0, atol=1e-6)
    np.testing.assert_allclose(ratio, ratio[0], atol=1e-6)
    assert procrustes_distance(a, b) == pytest.approx(0.0, abs=1e-6)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(0, 99))
def test_distance_invariant_to_start_point_when_both_shift(seed, k):
    rng = np.random.default_rng(seed)
    a, b = blob(rng), blob(rng)
    d = procrustes_distance(a, b)
    assert procrustes_distance(np.roll(a, k, 0), np.roll(b, k, 0)) == pytest.approx(d, abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_distance_symmetric_zero_on_self_bounded(seed):
    rng = np.random.default_rng(seed)
    a, b = blob(rng), blob(rng)
    dab, dba = procrustes_distance(a, b), procrustes_distance(b, a)
    assert dab == pytest.approx(dba, abs=1e-12)
    assert procrustes_distance(a, a) == pytest.approx(0.0, abs=1e-7)
    assert 0.0 <= dab <= np.pi / 2
    assert full_procrustes_distance(a, b) == pytest.approx(np.sin(dab), abs=1e-9)


@pytest.mark.parametrize("eps", [1e-6, 1e-8, 1e-10])
def test_small_distances_are_resolved(eps):
    # Two pre-shapes eps apart along a tangent direction are eps apart on the sphere (to
    # second order): the known answer. arccos |<a, b>| loses it below 1.5e-8 (identical
    # shapes were 2e-8 apart, shapes 1e-7 apart 0).
    rng = np.random.default_rng(5)
    a = preshape(blob(rng))
    v = rng.standard_normal(a.shape) + 1j * rng.standard_normal(a.shape)
    v -= v.mean()  # keep the centre
    v -= np.vdot(a, v) * a  # orthogonal to a, so also to its rotations' direction i a
    v *= eps / np.linalg.norm(v)
    b = (a + v) / np.linalg.norm(a + v)
    assert procrustes_distance(a, b) == pytest.approx(eps, rel=1e-4)
    assert full_procrustes_distance(a, b) == pytest.approx(eps, rel=1e-4)
    assert procrustes_distance(a, a) < 1e-14
    assert procrustes_distance(a, 3 * np.exp(0.7j) * a + 2) < 1e-14


def test_distance_of_orthogonal_preshapes_is_half_pi():
    n = 8
    k = np.arange(n)
    a = np.exp(2j * np.pi * k / n)  # circle: frequency 1
    b = np.exp(4j * np.pi * k / n)  # frequency 2: orthogonal to every rotation of a
    assert procrustes_distance(a, b) == pytest.approx(np.pi / 2)


def test_alignment_recovers_rotation_and_similarity_fit():
    a = star()
    b = similarity(a, 2.5, 0.7, (10, -4))
    aligned = procrustes_align(a, b)
    np.testing.assert_allclose(aligned, preshape(b), atol=1e-9)
    scale, angle, t = similarity_fit(a, b)
    assert scale == pytest.approx(2.5)
    # similarity() maps (x, y) to (x cos - y sin, x sin + y cos): rotation by +angle
    assert angle == pytest.approx(0.7)
    assert t == pytest.approx(complex(10, -4))
    assert procrustes_rotation(a, b) == pytest.approx(0.7)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1), st.lists(transforms, min_size=2, max_size=6))
def test_mean_of_similar_copies_is_the_shape(seed, trs):
    a = blob(np.random.default_rng(seed))
    copies = np.stack([similarity(a, s, r, (x, y)) for s, r, x, y in trs])
    mu = procrustes_mean(copies)
    assert procrustes_distance(mu, a) == pytest.approx(0.0, abs=1e-6)
    assert np.linalg.norm(mu) == pytest.approx(1.0)
    assert abs(mu.sum()) < 1e-9


def test_mean_minimises_sum_of_squared_full_distances(rng):
    shapes = np.stack([blob(rng) for _ in range(6)])
    mu = procrustes_mean(shapes)
    cost = np.sum(full_procrustes_distance(shapes, mu) ** 2)
    for _ in range(20):  # random perturbations never do better
        other = preshape(mu + 0.05 * (rng.standard_normal(100) + 1j * rng.standard_normal(100)))
        assert np.sum(full_procrustes_distance(shapes, other) ** 2) >= cost - 1e-12


def test_tangent_roundtrip_and_norm(rng):
    shapes = np.stack([blob(rng) for _ in range(5)])
    mu = procrustes_mean(shapes)
    v = to_tangent(shapes, mu)
    assert v.shape == (5, 200)
    np.testing.assert_allclose(
        np.linalg.norm(v, axis=1), full_procrustes_distance(shapes, mu), atol=1e-9
    )
    back = from_tangent(v, mu)
    np.testing.assert_allclose(procrustes_distance(back, shapes), 0.0, atol=1e-6)
    # orthogonal to the mean, to its rotation, and to translation
    z = v[:, :100] + 1j * v[:, 100:]
    np.testing.assert_allclose(z @ np.conj(mu), 0.0, atol=1e-12)
    np.testing.assert_allclose(z.sum(axis=1), 0.0, atol=1e-12)


def test_errors():
    with pytest.raises(errors.InvalidContourError, match="all points equal"):
        preshape(np.ones((10, 2)))
    with pytest.raises(errors.InvalidContourError, match="NaN"):
        preshape(np.array([[0, 0], [1, np.inf], [0, 1.0]]))
    with pytest.raises(errors.InvalidInputError, match="same number of points"):
        procrustes_distance(star(10), star(12))
    with pytest.raises(errors.InputTypeError):
        preshape(np.array([["a", "b"]] * 3))
