import numpy as np
import pytest

from conftest import blob, ellipse, similarity, star
from shapegrasp import errors
from shapegrasp.library import ShapeLibrary
from shapegrasp.model import ShapeModel
from shapegrasp.procrustes import procrustes_distance


def noisy_copies(base, rng, k=12, noise=0.02):
    out = []
    for _ in range(k):
        c = base * (1 + noise * rng.standard_normal(base.shape))
        c = np.roll(c, rng.integers(len(c)), axis=0)  # arbitrary start point
        out.append(
            similarity(c, rng.uniform(0.5, 2), rng.uniform(-np.pi, np.pi), rng.normal(0, 50, 2))
        )
    return out


def test_mean_of_shifted_rotated_copies_recovers_the_shape(rng):
    from shapegrasp.contour import resample

    base = resample(star(4000), 100)  # evenly spaced: a cyclic shift maps points onto points
    model = ShapeModel().fit(noisy_copies(base, rng, noise=0.0))
    # the mean takes the first training shape's start point: compare up to a cyclic shift
    mean = model.modes_[0].mean
    d = min(procrustes_distance(np.roll(mean, k), base) for k in range(len(mean)))
    assert d == pytest.approx(0.0, abs=2e-3)


def test_likelihood_prefers_the_own_class(rng):
    a, b = star(arms=5), star(arms=4)
    ma = ShapeModel().fit(noisy_copies(a, rng))
    mb = ShapeModel().fit(noisy_copies(b, rng))
    test_a = noisy_copies(a, rng, k=5)
    assert np.all(ma.score_samples(test_a) > mb.score_samples(test_a))


def test_ppca_density_is_normalised_in_low_dimension(rng):
    # n = 8 points: a 12-dimensional tangent space, small enough to integrate by Monte Carlo
    model = ShapeModel(n_points=8, n_components=2).fit([blob(rng, n=8, amp=0.4) for _ in range(30)])
    mode = model.modes_[0]
    d = 12
    # importance sampling from a Gaussian 1.3x wider than the model in every direction,
    # whose density is written here independently: weights are bounded, the estimate tight
    k, s = 200_000, 1.3
    u = mode.components
    coef = rng.standard_normal((k, len(mode.variances))) * np.sqrt(s * mode.variances)
    from shapegrasp.model import _project_tangent

    noise = _project_tangent(rng.standard_normal((k, 16)), mode.mean)
    noise -= (noise @ u.T) @ u
    e = coef @ u + np.sqrt(s * mode.residual) * noise
    var_q = np.concatenate(
        [s * mode.variances, np.full(d - len(mode.variances), s * mode.residual)]
    )
    proj = e @ u.T
    rest = np.sum(e * e, axis=1) - np.sum(proj * proj, axis=1)
    log_q = -0.5 * (
        np.sum(proj**2 / var_q[: len(proj[0])], axis=1)
        + rest / (s * mode.residual)
        + np.sum(np.log(2 * np.pi * var_q))
    )
    w = np.exp(mode.log_density(e) - log_q)
    assert w.mean() == pytest.approx(1.0, abs=0.02)


def test_samples_and_modes_look_like_the_class(rng):
    base = ellipse()
    model = ShapeModel().fit(noisy_copies(base, rng, noise=0.03))
    samples = model.sample(20, rng=1)
    assert samples.shape == (20, 100, 2)
    d = procrustes_distance(samples, model.modes_[0].mean)
    assert np.all(d < 0.3)
    np.testing.assert_allclose(model.sample(3, rng=7), model.sample(3, rng=7))
    assert procrustes_distance(model.mode(0, 0.0), model.modes_[0].mean) == pytest.approx(
        0, abs=1e-9
    )
    assert procrustes_distance(model.mode(0, 2.0), model.mode(0, -2.0)) > 0


def test_mixture_separates_three_poses(rng):
    # three distinct poses span a plane of shape space: one Gaussian with one principal
    # component cannot cover it, a mixture of three can
    poses = [star(arms=5), star(arms=3, depth=0.2), ellipse()]
    train = [c for p in poses for c in noisy_copies(p, rng, k=10)]
    one = ShapeModel(n_modes=1, n_components=1).fit(train)
    three = ShapeModel(n_modes=3, n_components=1, rng=0).fit(train)
    assert len(three.modes_) == 3
    assert sum(m.weight for m in three.modes_) == pytest.approx(1.0)
    test = [c for p in poses for c in noisy_copies(p, rng, k=4)]
    assert three.score_samples(test).mean() > one.score_samples(test).mean() + 10


def test_library_fit_predict_and_proba(rng):
    shapes = {"star5": star(arms=5), "star3": star(arms=3), "ellipse": ellipse()}
    contours, labels = [], []
    for name, s in shapes.items():
        cs = noisy_copies(s, rng, k=8)
        contours += cs
        labels += [name] * len(cs)
    lib = ShapeLibrary().fit(contours, labels)
    assert lib.classes_.tolist() == sorted(shapes)
    test = [noisy_copies(s, rng, k=1)[0] for s in shapes.values()]
    assert lib.predict(test).tolist() == list(shapes)
    p = lib.predict_proba(test)
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    assert lib.score(test, list(shapes)) == 1.0


def test_reflection_option_matches_mirror_images(rng):
    # an asymmetric shape and its mirror image
    base = blob(np.random.default_rng(3), amp=0.6)
    mirrored = base * np.array([-1, 1])
    lib = ShapeLibrary(allow_reflection=True).fit(
        noisy_copies(base, rng) + noisy_copies(star(arms=4), rng),
        ["blob"] * 12 + ["star"] * 12,
    )
    assert lib.predict([mirrored]).tolist() == ["blob"]


def test_errors():
    with pytest.raises(errors.NotFittedError):
        ShapeModel().log_likelihood(star())
    with pytest.raises(errors.NotFittedError):
        ShapeLibrary().predict([star()])
    with pytest.raises(errors.InvalidInputError, match="at least 2"):
        ShapeModel().fit([star()])
    with pytest.raises(errors.InvalidInputError, match="labels"):
        ShapeLibrary().fit([star(), star()], ["a"])
    with pytest.raises(errors.InvalidInputError, match="correspondence"):
        ShapeModel(correspondence="magic")
    with pytest.raises(errors.InvalidInputError):
        ShapeLibrary(n_points=2)
    with pytest.raises(errors.InvalidContourError, match=r"contours\[1\]"):
        ShapeModel().fit([star(), np.full((5, 2), np.nan)])


def test_exemplar_modes_are_the_class_gaussian_on_each_training_shape(rng):
    from shapegrasp.contour import resample
    from shapegrasp.procrustes import preshape

    train = noisy_copies(star(arms=5), rng, k=8, noise=0.03)
    plain = ShapeModel().fit(train)
    kern = ShapeModel(exemplars=True).fit(train)
    assert len(kern.modes_) == len(train)
    assert sum(m.weight for m in kern.modes_) == pytest.approx(1.0)
    cm = kern.class_mode_
    np.testing.assert_allclose(kern.mean_shape, plain.mean_shape)
    for mode, c in zip(kern.modes_, train, strict=True):
        assert mode.components is cm.components and mode.variances is cm.variances
        assert mode.residual == cm.residual
        # each mean is its training shape, in the class mean's point order (a cyclic shift)
        own = preshape(resample(c, 100))
        assert min(procrustes_distance(np.roll(mode.mean, k), own) for k in range(100)) < 1e-9
    # a training shape is far more likely under the kernel mixture than under one Gaussian
    assert np.all(kern.score_samples(train) > plain.score_samples(train))


def test_exemplars_need_one_mode():
    with pytest.raises(errors.InvalidInputError, match="n_modes must be 1"):
        ShapeModel(exemplars=True, n_modes=2)


def test_copap_models_on_the_height_cost(rng):
    # the class means are learnt with COPAP on height functions; a similarity of a shape
    # does not change its likelihood
    shapes = {"star5": star(arms=5), "star3": star(arms=3, depth=0.3), "ellipse": ellipse()}
    contours, labels = [], []
    for name, s in shapes.items():
        cs = noisy_copies(s, rng, k=6)
        contours += cs
        labels += [name] * len(cs)
    opts = {"cost": "height", "window": 5}
    lib = ShapeLibrary(
        correspondence="copap", correspondence_options=opts, temperature=1.0, max_iter=3
    ).fit(contours, labels)
    test = [noisy_copies(s, rng, k=1)[0] for s in shapes.values()]
    assert lib.predict(test).tolist() == list(shapes)
    model = lib.models_["star5"]
    c = contours[0]
    moved = similarity(c, 2.0, 0.8, (30, -5))
    assert model.log_likelihood(moved) == pytest.approx(model.log_likelihood(c), abs=1e-6)
    with pytest.raises(errors.InputTypeError, match="unknown HeightOptions fields"):
        ShapeModel(correspondence="copap", correspondence_options={"cost": "height", "scales": 3})
    with pytest.raises(errors.InvalidInputError, match="cost must be one of"):
        ShapeModel(correspondence="copap", correspondence_options={"cost": "sift"})


# -- scikit-learn manners (#24) ------------------------------------------------------------
def test_library_parameters_round_trip_and_show_in_repr():
    lib = ShapeLibrary(n_components=2, temperature=2.0, exemplars=True)
    params = lib.get_params()
    assert params["n_components"] == 2 and params["temperature"] == 2.0
    assert params["exemplars"] is True
    again = ShapeLibrary(**params)
    assert again.get_params() == params
    assert repr(lib) == "ShapeLibrary(temperature=2.0, n_components=2, exemplars=True)"
    assert lib.set_params(n_components=4) is lib
    assert lib.get_params()["n_components"] == 4
    with pytest.raises(errors.InvalidInputError):
        lib.set_params(n_components=-1)
    assert lib.get_params()["n_components"] == 4  # a refused change leaves the library as it was


def test_sklearn_clone_if_available():
    base = pytest.importorskip("sklearn.base", reason="scikit-learn is not a dependency")
    lib = ShapeLibrary(n_components=2, tune={"skip_cost": [0.2, 0.3]})
    assert base.clone(lib).get_params() == lib.get_params()


def test_mistyped_keyword_names_the_library():
    with pytest.raises(TypeError, match=r"ShapeLibrary got unexpected keyword.*'n_component'"):
        ShapeLibrary(n_component=3)


def test_components_beyond_the_tangent_space_are_refused():
    with pytest.raises(errors.InvalidInputError, match="tangent space of 100-point shapes has 196"):
        ShapeModel(n_components=500)
    assert ShapeModel(n_points=20, n_components=35).n_components == 35


def test_predict_returns_an_array_and_one_contour_is_explained(rng):
    contours = noisy_copies(star(arms=5), rng, k=4) + noisy_copies(ellipse(), rng, k=4)
    labels = ["star"] * 4 + ["ellipse"] * 4
    lib = ShapeLibrary(temperature=1.0, partial_temperature=1.0).fit(contours, labels)
    assert isinstance(lib.classes_, np.ndarray) and lib.classes_.dtype.kind == "U"
    one = contours[0]
    pred = lib.predict([one])
    assert isinstance(pred, np.ndarray) and pred.shape == (1,)
    with pytest.raises(errors.InvalidInputError, match=r"wrap it in a list"):
        lib.predict_proba(one)
