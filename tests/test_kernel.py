"""The exemplar kernel density (issue 22): known answers, a Monte Carlo integral, invariances."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import ellipse, similarity, star
from shapegrasp import ShapeLibrary, ShapeModel, errors
from shapegrasp._validate import as_contour
from shapegrasp.contour import resample
from shapegrasp.correspond import pairwise_distances
from shapegrasp.kernel import (
    ExemplarSet,
    exemplar_distances,
    kernel_log_density,
    screen_margin,
    select_bandwidth,
)
from shapegrasp.procrustes import from_tangent, preshape, tangent_dimension, to_points


def _tangent_basis(mu: np.ndarray) -> np.ndarray:
    """Orthonormal basis (2n - 4, 2n) of the tangent space at pre-shape mu."""
    n = len(mu)
    fixed = [
        np.concatenate([np.ones(n), np.zeros(n)]),  # translation x
        np.concatenate([np.zeros(n), np.ones(n)]),  # translation y
        np.concatenate([mu.real, mu.imag]),  # scale
        np.concatenate([-mu.imag, mu.real]),  # rotation
    ]
    q, _ = np.linalg.qr(np.column_stack(fixed), mode="complete")
    return q[:, 4:].T


def test_the_rigid_kernel_density_integrates_to_its_weight():
    # two far-apart exemplars, bandwidth small: the kernel at one of them is a Gaussian in
    # its tangent space and carries weight 1/2; importance sampling from a wider Gaussian
    n, h = 8, 0.02
    a, b = ellipse(n, 40, 10), star(n, arms=3, depth=0.5)
    model = ShapeModel(n_points=n, density="kernel", kernel_distance="procrustes", bandwidth=h).fit(
        [a, b]
    )
    mu = model.modes_[0].mean
    basis = _tangent_basis(mu)
    d = tangent_dimension(n)
    assert basis.shape == (d, 2 * n)
    rng = np.random.default_rng(0)
    s = 1.25 * h
    coef = rng.standard_normal((20000, d)) * s
    z = from_tangent(coef @ basis, mu)
    log_q = -0.5 * np.sum(coef**2, axis=1) / s**2 - 0.5 * d * np.log(2 * np.pi * s**2)
    log_p = model._score_resampled(to_points(z))
    integral = float(np.mean(np.exp(log_p - log_q)))
    assert integral == pytest.approx(0.5, rel=0.03)


def test_kernel_distances_are_the_retrieval_distances(toys):
    contours, _ = toys
    raw = [as_contour(c) for c in contours[:7]]
    pts = np.stack([resample(c, 100) for c in raw])
    ex = ExemplarSet.from_classes([preshape(pts[1:4]), preshape(pts[4:])])
    d = exemplar_distances(pts[:1], ex, distance="height", neighbours=10)
    truth = pairwise_distances(raw, method="copap", cost="height")[0]
    np.testing.assert_allclose(np.sort(d[0, 0]), np.sort(truth[1:4]), rtol=1e-9)
    np.testing.assert_allclose(np.sort(d[0, 1]), np.sort(truth[4:]), rtol=1e-9)
    # the rigid kernel distance is sin of the rigid Procrustes distance
    rigid = exemplar_distances(pts[:1], ex, distance="procrustes", neighbours=10)
    truth = pairwise_distances(raw, method="shift", allow_reflection=True)[0]
    np.testing.assert_allclose(np.sort(rigid[0, 0]), np.sort(np.sin(truth[1:4])), atol=1e-9)


@pytest.fixture(scope="module")
def toys_exact(toys):
    """Half the toys (6 a class) resampled, and their exact all-pairs retrieval distances."""
    contours, labels = toys
    keep = [i for c in sorted(set(labels)) for i in np.flatnonzero(np.asarray(labels) == c)[:6]]
    raw = [as_contour(contours[i]) for i in keep]
    pts = np.stack([resample(c, 100) for c in raw])
    owner = np.repeat(np.arange(len(keep) // 6), 6)
    return pts, owner, pairwise_distances(raw, method="copap", cost="height")


def _class_minima(d: np.ndarray, owner: np.ndarray) -> np.ndarray:
    """(k, K) nearest distance of each row to each class's columns (+inf on the diagonal)."""
    return np.stack([d[:, owner == c].min(axis=1) for c in np.unique(owner)], axis=1)


def test_near_ties_are_scored_with_the_distance_itself(toys_exact):
    # one exemplar a class by the 32-point screen: where it is not the class's nearest by
    # the distance, the contending classes (scored minimum within the margin of the best)
    # get every exemplar scored, and their nearest is then the exact one of all the pairs
    pts, owner, truth = toys_exact
    queries = np.flatnonzero(np.arange(len(owner)) % 6 == 0)
    rest = np.setdiff1d(np.arange(len(owner)), queries)
    ex = ExemplarSet.from_classes([preshape(pts[rest[owner[rest] == c]]) for c in range(8)])
    exact = _class_minima(truth[np.ix_(queries, rest)], owner[rest])
    screened = exemplar_distances(pts[queries], ex, neighbours=1)[..., 0]
    missed = screened > exact * (1 + 1e-6)
    assert missed.any()  # the screen under-ranks some class: the test has something to fix
    everything = exemplar_distances(pts[queries], ex, neighbours=1, margin=1e6)[..., 0]
    np.testing.assert_allclose(everything, exact, rtol=1e-6)
    # a margin that makes about half the queries ambiguous: only those are scored in full
    ratio = np.sort(screened, axis=1)
    margin = float(np.median(ratio[:, 1] / ratio[:, 0] - 1))
    part = exemplar_distances(pts[queries], ex, neighbours=1, margin=margin)[..., 0]
    best = screened.min(axis=1, keepdims=True)
    contend = screened <= (1 + margin) * best
    contend &= contend.sum(axis=1, keepdims=True) >= 2
    assert 0 < contend.any(axis=1).sum() < len(queries) and (missed & contend).any()
    np.testing.assert_allclose(part, np.where(contend, exact, screened), rtol=1e-6)


def test_the_screen_margin_covers_the_shortfalls_of_held_out_shapes(toys_exact):
    # the margin is the quantile of (screened - exact) / best over the near classes of the
    # held-out shapes, the exact minima from the all-pairs matrix. The classes are random
    # sets of toys here, so that a class's nearest exemplar is often not the screen's first
    pts, owner, truth = toys_exact
    n = len(owner)
    perm = np.random.default_rng(1).permutation(n)
    pts, truth = pts[perm], truth[np.ix_(perm, perm)]
    ex = ExemplarSet.from_classes([preshape(pts[owner == c]) for c in range(8)])
    eye = np.eye(n, dtype=bool)
    exact = _class_minima(np.where(eye, np.inf, truth), owner)
    screened = exemplar_distances(pts, ex, neighbours=1, exclude=eye)[..., 0]
    best = screened.min(axis=1, keepdims=True)
    shortfall = ((screened - exact) / best).ravel()
    for level in (0.9, 0.99):
        _, margin = screen_margin(pts, ex, neighbours=1, exclude=eye, level=level)
        assert margin == pytest.approx(max(np.quantile(shortfall, level), 0.0), rel=1e-6)
    # covering every shortfall, the nearest class of each held-out shape is the exact one,
    # where the screen alone gets some wrong
    assert np.any(np.argmin(screened, axis=1) != np.argmin(exact, axis=1))
    d, margin = screen_margin(pts, ex, neighbours=1, exclude=eye, level=1.0)
    assert margin > 0
    assert np.array_equal(np.argmin(d.min(axis=-1), axis=1), np.argmin(exact, axis=1))
    # the rigid distance's screen is the distance: nothing to learn
    assert screen_margin(pts, ex, distance="procrustes", neighbours=1, exclude=eye)[1] == 0.0


def test_a_small_bandwidth_is_the_nearest_neighbour_rule(toys):
    contours, labels = toys
    train = list(range(0, len(labels), 2))
    test = list(range(1, len(labels), 2))
    lib = ShapeLibrary(bandwidth=1e-4, neighbours=100, unknown=None, partial_temperature=1.0).fit(
        [contours[i] for i in train], [labels[i] for i in train]
    )
    pred = lib.predict([contours[i] for i in test])
    d = pairwise_distances(contours, method="copap", cost="height")
    nearest = [labels[train[int(np.argmin(d[i, train]))]] for i in test]
    assert list(pred) == nearest


def test_samples_of_a_class_are_classified_as_it(toys_library):
    for c in toys_library.classes_:
        samples = toys_library.models_[c].sample(5, rng=1)
        proba = toys_library.predict_proba(list(samples))
        assert list(toys_library.classes_[np.argmax(proba, axis=1)]) == [c] * 5


def test_classification_is_invariant_to_similarity_and_start_point(toys, toys_library):
    contours, labels = toys
    held = [as_contour(contours[i]) for i in range(2, len(labels), 12)]
    ll = toys_library.log_likelihoods(held)
    moved = [similarity(np.roll(c, 17, axis=0), 2.5, 0.8, (300.0, -40.0)) for c in held]
    ll_moved = toys_library.log_likelihoods(moved)
    assert list(toys_library.predict(held)) == list(toys_library.predict(moved))
    # the resampling starts elsewhere on the contour: the scores move only a little
    assert np.all(np.argmax(ll, 1) == np.argmax(ll_moved, 1))
    # a mirror image is allowed: it gets its shape's class
    mirrored = [c * np.array([-1.0, 1.0]) for c in held]
    assert list(toys_library.predict(mirrored)) == list(toys_library.predict(held))


def test_the_library_shares_one_bandwidth_chosen_on_held_out_shapes(toys_library):
    bandwidths = {m.bandwidth_ for m in toys_library.models_.values()}
    assert len(bandwidths) == 1
    (h,) = bandwidths
    table = toys_library.extra_["bandwidth_selection"]
    # the narrowest within one held-out shape of the most accurate
    n = len(toys_library.classes_) * 2
    top = max(round(r["accuracy"] * n) for r in table)
    ok = [r for r in table if round(r["accuracy"] * n) >= top - 1]
    best = min(ok, key=lambda r: r["bandwidth"])
    assert best["bandwidth"] == h == toys_library.extra_["bandwidth"]
    assert toys_library.temperature_ > 0


def test_select_bandwidth_finds_the_calibrated_width():
    # one exemplar a class; 8 of 10 queries lie at 1 from their class and 2 from the other,
    # 2 the other way round. Every bandwidth ranks them the same (80 %): the narrowest is
    # kept, and the temperature makes the effective width h·sqrt(T) the calibrated one:
    # p log s(t) + (1 - p) log s(-t), t = (2² - 1²) / (2 h² T), is largest where s(t) = 0.8
    counts = np.array([1, 1])
    d = np.array([[[1.0], [2.0]]] * 8 + [[[2.0], [1.0]]] * 2)
    truth = np.zeros(10, dtype=np.intp)
    h, t, table = select_bandwidth(d, truth, counts)
    assert h == min(r["bandwidth"] for r in table)
    assert h * np.sqrt(t) == pytest.approx(np.sqrt(3.0 / (2.0 * np.log(4.0))), rel=1e-3)
    # a bandwidth that ranks better by two shapes wins over a narrower one: queries at 1.0
    # and 1.05 from their class's two exemplars, 0.95 and 3.0 from the other's, are right
    # only when the kernel is wide; one such query alone is not evidence enough
    counts = np.array([2, 2])
    one = np.array([[[1.0, 1.05], [0.95, 3.0]]])
    h_one, _, table = select_bandwidth(one, np.zeros(1, dtype=np.intp), counts)
    assert table[0]["accuracy"] == 0.0 and max(r["accuracy"] for r in table) == 1.0
    assert h_one == table[0]["bandwidth"]
    two = np.concatenate([one, one])
    h, _, _ = select_bandwidth(two, np.zeros(2, dtype=np.intp), counts)
    ll = kernel_log_density(two, counts, h, 10)
    assert np.all(np.argmax(ll, axis=1) == 0)


def test_kernel_library_round_trips_through_a_file(toys, toys_library, tmp_path):
    contours, _ = toys
    path = tmp_path / "kernel.npz"
    toys_library.save(path)
    back = ShapeLibrary.load(path)
    assert back.model == "kernel"
    margins = {m.screen_margin_ for m in toys_library.models_.values()}
    assert margins == {toys_library.extra_["screen_margin"]}
    assert {m.screen_margin_ for m in back.models_.values()} == margins
    some = contours[::9]
    np.testing.assert_allclose(back.log_likelihoods(some), toys_library.log_likelihoods(some))


def test_named_models_and_their_errors():
    assert ShapeLibrary().params["density"] == "kernel"
    assert ShapeLibrary(model="paper").params["density"] == "gaussian"
    assert ShapeLibrary(model="paper", allow_reflection=True).params["allow_reflection"]
    with pytest.raises(errors.InvalidInputError, match="model must be one of"):
        ShapeLibrary(model="svm")
    with pytest.raises(errors.InvalidInputError, match="n_modes"):
        ShapeLibrary(n_modes=2)  # a mixture is the paper's Gaussian: model="paper"
    with pytest.raises(errors.InvalidInputError, match="bandwidth"):
        ShapeLibrary(bandwidth=0.0)
    lib = ShapeLibrary(model="paper")
    lib.set_params(model="kernel")
    assert lib.params["density"] == "kernel"  # the old name's parameters do not stick


def test_kernel_arguments_are_checked(toys):
    contours, _ = toys
    pts = np.stack([resample(as_contour(c), 40) for c in contours[:4]])
    ex = ExemplarSet.from_classes([preshape(pts[:2]), preshape(pts[2:])])
    d = exemplar_distances(pts[:1], ex, distance="procrustes")
    # a zero bandwidth was -inf / NaN with a RuntimeWarning, a negative one taken as its size
    for h in (0.0, -1.0, float("nan")):
        with pytest.raises(errors.InvalidInputError, match="bandwidth"):
            kernel_log_density(d, ex.counts, h, 40)
    assert np.all(np.isfinite(kernel_log_density(d, ex.counts, 0.1, 40)))
    with pytest.raises(errors.InvalidInputError, match="margin"):
        exemplar_distances(pts[:1], ex, margin=float("nan"))
    with pytest.raises(errors.InvalidInputError, match="distance must be one of"):
        exemplar_distances(pts[:1], ex, distance="euclid")
    with pytest.raises(errors.InvalidInputError, match=r"\(k, 40, 2\)"):
        exemplar_distances(pts[0], ex)  # one observation without its batch axis
    with pytest.raises(errors.InvalidInputError, match=r"\(k, 40, 2\)"):
        exemplar_distances(pts[:, :30], ex)  # not resampled to the exemplars' points
    # a list is taken as an array, as everywhere else
    np.testing.assert_array_equal(
        exemplar_distances(pts[:1].tolist(), ex, distance="procrustes"), d
    )


def test_duplicate_exemplars_do_not_set_the_bandwidth():
    # Identical training shapes lie 1.5e-8 apart by the kernel distance's arccos, not 0;
    # taken as the plug-in bandwidth that made h = 1e-15 and every other shape -1e24.
    c = ellipse(200, 60.0, 30.0)
    model = ShapeModel(density="kernel").fit([c, c, c])
    ll = model.score_samples([c, c * [1.0, 1.01]])  # (h is chosen at the first score)
    assert model.bandwidth_ > 1e-3
    assert np.all(np.isfinite(ll)) and abs(ll[0] - ll[1]) < 1.0
    # with distinct shapes beside the copies, h is their median nearest distance
    shapes = [c, c, c * [1.0, 1.05], c * [1.0, 1.1]]
    model = ShapeModel(density="kernel").fit(shapes)
    model.score_samples([c])
    assert 1e-3 < model.bandwidth_ < 0.1


def test_posteriors_at_a_tiny_temperature_are_the_argmax(toys):
    # softmax(ll / T) with T = 1e-308 overflowed to inf - inf = NaN; taken off the maximum
    # first it is the one-hot of the most likely class, its limit
    contours, labels = toys
    keep = [i for i, c in enumerate(labels) if c in ("banana", "mug", "fish")][::2]
    train = [contours[i] for i in keep]
    names = [labels[i] for i in keep]
    test = [contours[i] for i in range(len(labels)) if labels[i] in ("banana", "mug", "fish")]
    lib = ShapeLibrary(n_points=32, temperature=1.0, unknown=None).fit(train, names)
    cold = ShapeLibrary(n_points=32, temperature=1e-308, unknown=None).fit(train, names)
    p, q = lib.predict_proba(test[:6]), cold.predict_proba(test[:6])
    assert np.all(np.isfinite(q))
    np.testing.assert_array_equal(q, np.eye(3)[np.argmax(p, axis=1)])
