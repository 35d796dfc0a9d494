import numpy as np
import pytest

from conftest import similarity
from shapegrasp import errors
from shapegrasp.complete import (
    as_segments,
    complete,
    order_segments,
    sample_completions,
)
from shapegrasp.contour import resample, signed_area
from shapegrasp.library import ShapeLibrary
from shapegrasp.model import ShapeModel


@pytest.fixture(scope="module")
def toy_library():
    from shapegrasp.datasets import load_toys

    contours, labels = load_toys()
    return ShapeLibrary(model="paper", rng=0).fit(contours, labels), contours, labels


def _hide(contour, start, frac, n=240):
    r = np.roll(resample(contour, n), -start, axis=0)
    k = int(round(n * (1 - frac)))
    return r, [r[:k]], r[k:]


def _err(hidden_true, completed):
    from shapegrasp.evaluate import _polyline_distance

    return _polyline_distance(hidden_true, completed).mean()


def test_nothing_hidden_returns_the_input(toy_library):
    lib, contours, labels = toy_library
    model = lib.models_["mug"]
    c = contours[labels.index("mug")]
    comp = complete([c], model, hidden_fraction=0.0)
    assert not comp.hidden.any()
    np.testing.assert_allclose(comp.contour, resample(c, model.n_points))


def test_model_sample_partly_hidden_is_recovered(toy_library):
    lib, _, _ = toy_library
    model = lib.models_["bottle"]
    shape = model.sample(1, rng=3, residual=False)[0] + 200.0
    true, segs, hidden_true = _hide(shape, 17, 0.3)
    comp = complete(segs, model)
    size = np.sqrt(abs(signed_area(true)))
    assert _err(hidden_true, comp.contour) / size < 0.03
    assert comp.hidden_fraction == pytest.approx(0.3, abs=0.1)
    # observed points are kept where they were observed
    seen = comp.contour[~comp.hidden]
    from shapegrasp.evaluate import _polyline_distance

    assert _polyline_distance(seen, true).max() < 1e-6 * size + 0.5


def test_invariant_to_moving_rotating_scaling(toy_library):
    lib, contours, labels = toy_library
    model = lib.models_["hammer"]
    c = contours[labels.index("hammer") + 1]
    _, segs, _ = _hide(c, 40, 0.25)
    base = complete(segs, model)
    for scale, angle, shift in [(2.0, 0.0, (0, 0)), (1.0, 1.2, (0, 0)), (0.5, -2.0, (300, -80))]:
        moved = [similarity(s, scale, angle, shift) for s in segs]
        comp = complete(moved, model)
        expect = similarity(base.contour, scale, angle, shift)
        size = np.sqrt(abs(signed_area(expect)))
        assert np.abs(comp.contour - expect).max() / size < 1e-6
        assert comp.log_likelihood == pytest.approx(base.log_likelihood, rel=1e-6, abs=1e-6)
        assert comp.scale == pytest.approx(base.scale * scale, rel=1e-6)


def test_library_completion_classifies_and_sorts(toy_library):
    lib, contours, labels = toy_library
    c = contours[labels.index("wrench") + 2]
    _, segs, _ = _hide(c, 10, 0.3)
    comps = lib.complete(segs, top=3)
    assert len(comps) == 3 and comps[0].label == "wrench"
    post = [x.posterior for x in comps]
    assert post == sorted(post, reverse=True)
    proba = lib.predict_proba([segs])
    assert proba.shape == (1, len(lib.classes_))
    assert lib.classes_[int(np.argmax(proba[0]))] == "wrench"
    assert proba.sum() == pytest.approx(1.0)


def test_two_segments_any_given_order(toy_library):
    lib, contours, labels = toy_library
    model = lib.models_["compass"]
    r = resample(contours[labels.index("compass")], 240)
    segs = [r[0:90], r[120:210]]  # two visible arcs, two hidden gaps
    fwd = complete(segs, model)
    rev = complete(segs[::-1], model)
    assert fwd.log_likelihood == pytest.approx(rev.log_likelihood, rel=1e-6)
    assert order_segments(segs) == [(0, 1)]


def test_conditional_samples_keep_observed_points(toy_library):
    lib, contours, labels = toy_library
    model = lib.models_["teddy"]
    _, segs, _ = _hide(contours[labels.index("teddy")], 5, 0.35)
    comp = complete(segs, model)
    s = sample_completions(comp, model, 50, rng=1)
    assert s.shape == (50, model.n_points, 2)
    np.testing.assert_allclose(
        s[:, ~comp.hidden], np.broadcast_to(comp.contour[~comp.hidden], s[:, ~comp.hidden].shape)
    )
    spread = s[:, comp.hidden].std(axis=0).mean()
    assert spread > 0
    # the samples scatter around the completion (the posterior mean)
    assert np.abs(s[:, comp.hidden].mean(axis=0) - comp.contour[comp.hidden]).mean() < spread
    np.testing.assert_array_equal(s, sample_completions(comp, model, 50, rng=1))
    # k x n points are bounded (k = 10^9 asked for 1.6 TB); a bad rng is named
    with pytest.raises(errors.InvalidInputError, match="k must be <="):
        sample_completions(comp, model, 10**9)
    with pytest.raises(errors.InputTypeError, match="rng must be"):
        sample_completions(comp, model, 5, rng="abc")


@pytest.mark.parametrize(
    "bad, match",
    [
        ([], "empty"),
        ([np.zeros((1, 2))], "at least 2"),
        ([np.array([[0, 0], [1, np.nan]])], "NaN"),
        ([np.array([[0, 0], [10, 10], [10, 0], [0, 10]])], "crosses itself"),
        ([np.array([[0, 0], [10, 10]]), np.array([[0, 10], [10, 0]])], "cross each other"),
        ("segments", "list"),
    ],
)
def test_bad_segments(bad, match):
    with pytest.raises(errors.InvalidContourError, match=match):
        as_segments(bad)


def test_unfitted_model():
    with pytest.raises(errors.NotFittedError):
        complete([np.array([[0.0, 0], [1, 0], [1, 1]])], ShapeModel())


def test_temperature_is_calibrated_and_saved(toy_library, tmp_path):
    lib, contours, labels = toy_library
    assert lib.temperature_ > 1.0  # the raw posteriors are overconfident
    lib.save(tmp_path / "lib.npz")
    back = ShapeLibrary.load(tmp_path / "lib.npz")
    assert back.temperature_ == lib.temperature_
    np.testing.assert_allclose(back.predict_proba(contours[:5]), lib.predict_proba(contours[:5]))
    # posteriors are exactly the tempered softmax of the class log-likelihoods (eq. 7-9)
    from scipy.special import softmax

    ll = lib.log_likelihoods(contours[:20])
    np.testing.assert_allclose(
        lib.predict_proba(contours[:20]), softmax(ll / lib.temperature_, axis=1), atol=1e-12
    )
    raw = ShapeLibrary(model="paper", temperature=1.0).fit(contours, labels)
    np.testing.assert_allclose(raw.predict_proba(contours[:20]), softmax(ll, axis=1), atol=1e-12)


def test_tune_chooses_on_training_data_and_records_it():
    from shapegrasp.datasets import load_toys

    contours, labels = load_toys(classes=["mug", "bottle", "fish"])
    lib = ShapeLibrary(correspondence="copap", tune={"skip_cost": [0.2, 0.5]}, max_iter=2)
    lib.fit(contours, labels)
    assert lib.extra_["tuned"]["skip_cost"] in (0.2, 0.5)
    assert len(lib.extra_["tuning"]) == 2
    assert lib.params["correspondence_options"]["skip_cost"] == lib.extra_["tuned"]["skip_cost"]
    with pytest.raises(errors.InvalidInputError, match="tunable"):
        ShapeLibrary(tune={"n_points": [50]})


def test_grasp_boundary_uses_dense_observed_points(toy_library):
    from shapegrasp.complete import grasp_boundary

    lib, contours, labels = toy_library
    model = lib.models_["mug"]
    true, segs, _ = _hide(contours[labels.index("mug")], 12, 0.3, n=600)
    comp = complete(segs, model)
    contour, observed = grasp_boundary(comp, segs)
    dense = segs[0]
    # every observed point is a point of the visible segment, every other a completed point
    d_obs = np.min(np.linalg.norm(contour[observed][:, None] - dense[None], axis=2), axis=1)
    assert d_obs.max() < 1e-9
    inferred = comp.contour[comp.hidden]
    d_hid = np.min(np.linalg.norm(contour[~observed][:, None] - inferred[None], axis=2), axis=1)
    assert d_hid.max() < 1e-9
    assert observed.sum() > 0.9 * len(dense)
    assert signed_area(contour) == pytest.approx(signed_area(comp.contour), rel=0.05)


def test_evidence_invariant_to_moving_rotating_scaling(toy_library):
    # the evidence of two classes for one observation differs by the same amount in any
    # frame, and the posteriors do not move at all
    lib, contours, labels = toy_library
    c = contours[labels.index("hammer") + 1]
    _, segs, _ = _hide(c, 40, 0.25)
    base = {x.label: x for x in lib.complete(segs, prefilter=3)}
    moved = [similarity(s, 3.0, 0.7, (120, -40)) for s in segs]
    other = {x.label: x for x in lib.complete(moved, prefilter=3)}
    assert set(base) == set(other)
    a, b = sorted(base)[:2]
    assert other[a].evidence - other[b].evidence == pytest.approx(
        base[a].evidence - base[b].evidence, rel=1e-6, abs=1e-6
    )
    for k in base:
        assert other[k].posterior == pytest.approx(base[k].posterior, abs=1e-9)


def test_posteriors_are_tempered_softmax_of_evidence(toy_library, tmp_path):
    from scipy.special import softmax

    lib, contours, labels = toy_library
    _, segs, _ = _hide(contours[labels.index("wrench") + 2], 10, 0.3)
    comps = lib.complete(segs, prefilter=4)
    ev = np.array([x.evidence for x in comps])
    np.testing.assert_allclose(
        [x.posterior for x in comps], softmax(ev / lib.partial_temperature_), atol=1e-12
    )
    # calibrated on held-out occlusions of the training data, saved with the library
    assert lib.partial_temperature_ > 0 and lib.partial_temperature_ != 1.0
    lib.save(tmp_path / "lib.npz")
    back = ShapeLibrary.load(tmp_path / "lib.npz")
    assert back.partial_temperature_ == lib.partial_temperature_


def test_batched_rigid_prefilter_equals_one_class_at_a_time(toy_library):
    from shapegrasp.complete import _PREFILTER_GAPS, _PREFILTER_H, _rigid_scores
    from shapegrasp.observation import _layout, _mirror, _offset_scores

    lib, contours, labels = toy_library
    _, segs, _ = _hide(contours[labels.index("mug") + 3], 5, 0.4)
    segs = as_segments(segs)
    names = list(lib.classes_)
    got = _rigid_scores(segs, lib, names)
    for k, name in enumerate(names):  # the straightforward per-class, per-mode loop
        model, best = lib.models_[name], np.inf
        for mode in model.modes_:
            n = len(mode.mean)
            for refl in [False, True] if model.allow_reflection else [False]:
                obs = _mirror(segs) if refl else segs
                for h in _PREFILTER_H:
                    for rule in _PREFILTER_GAPS:
                        y, o, _ = _layout(obs, n, h, rule)
                        r = _offset_scores(y, o.astype(float), mode.mean).min()
                        best = min(best, r / np.sum(np.abs(y[o] - y[o].mean()) ** 2))
        assert got[k] == pytest.approx(best, rel=1e-9)


def test_segment_crossings_do_not_depend_on_the_scale():
    # orientations are squares of coordinates: their products overflowed at 1e90 (with a
    # RuntimeWarning) and underflowed to 0 near 1e-150, where a crossing went unseen
    from shapegrasp.observation import _segments_cross

    rng = np.random.default_rng(4)
    p, q = rng.random((12, 2)), rng.random((9, 2))
    unit = _segments_cross(p, q)
    assert unit.any() and not unit.all()

    # the brute-force truth for one pair of edges: opposite sides both ways
    def side(u, v, w):
        return np.sign((v[0] - u[0]) * (w[1] - u[1]) - (v[1] - u[1]) * (w[0] - u[0]))

    i, j = np.argwhere(unit)[0]
    assert side(p[i], p[i + 1], q[j]) * side(p[i], p[i + 1], q[j + 1]) < 0
    with np.errstate(over="raise", invalid="raise"):
        for scale in (1e90, 1e-150):
            np.testing.assert_array_equal(_segments_cross(p * scale, q * scale), unit)


def test_layout_gap_rules():
    from shapegrasp.observation import _layout

    # three segments with bridges of 5, 10 and 15 units from their ends to the next one's
    # start: the 30 hidden slots go 5 : 10 : 15, or 10 each
    segs = [
        np.array([[0.0, 0.0], [10.0, 0.0]]),
        np.array([[15.0, 0.0], [25.0, 0.0]]),
        np.array([[35.0, 0.0], [9.0, 12.0]]),  # 15 from (0, 0)
    ]
    for rule, want in (("bridge", [5, 10, 15]), ("equal", [10, 10, 10])):
        y, obs, counts = _layout(segs, 100, 0.3, rule)
        assert obs.sum() == 70 and counts.sum() == 70 and obs[0]
        starts = np.concatenate([[0], np.flatnonzero(np.diff(obs.astype(int)) == 1) + 1])
        assert len(starts) == 3
        gaps = np.diff(np.concatenate([starts, [100]])) - counts
        assert gaps.tolist() == want, rule
        for seg, a, c in zip(segs, starts, counts, strict=True):  # ends where they were
            assert y[a] == complex(*seg[0]) and y[a + c - 1] == complex(*seg[-1])
    with pytest.raises(ValueError, match="gaps must be"):
        _layout(segs, 100, 0.3, "longest")


def test_equal_gap_start_completes_a_long_stretch_between_close_ends(toy_library, monkeypatch):
    """An occluder hides a quarter of the boundary whose two ends are closest together.

    The bridge rule gives that gap few hidden points (its bridge is short); the "equal"
    start of the fit does not. Against the true hidden contour of a noise-free model
    sample, fitting from both starts is never worse than from the bridge rule alone, and
    much better for some classes.
    """
    from shapegrasp import complete as C
    from shapegrasp.evaluate import _polyline_distance

    lib, _, _ = toy_library
    n, long, short = 240, 60, 12
    gains = []
    for name in lib.classes_:
        model = lib.models_[name]
        shape = resample(model.sample(1, rng=3, residual=False)[0] + 200.0, n)
        chord = np.hypot(*(np.roll(shape, -long, axis=0) - shape).T)
        r = np.roll(shape, -int(np.argmin(chord)), axis=0)  # hidden: r[:long] and a short gap
        j = long + (n - long - short) // 2
        segs = [r[long : j + 1], r[j + short :]]
        truth = np.vstack([r[: long + 1], r[j : j + short + 1]])
        size = np.sqrt(abs(signed_area(shape)))
        err = {}
        for rules in (("bridge",), ("bridge", "equal")):
            monkeypatch.setattr(C, "_FIT_GAPS", rules)
            comp = C.complete(segs, model)
            err[rules] = _polyline_distance(truth, comp.contour).mean() / size
        gains.append(err[("bridge",)] - err[("bridge", "equal")])
    assert min(gains) > -1e-9, gains
    assert sum(g > 0.02 for g in gains) >= 2, gains


def test_touching_segments_of_unequal_length_are_laid_out_as_given(toy_library):
    # two visible segments that meet (no hidden gap between them): each must keep its own
    # points; an even split between them would misplace the shorter one's points
    lib, _, _ = toy_library
    model = lib.models_["bottle"]
    shape = model.sample(1, rng=5, residual=False)[0]
    true, segs, _ = _hide(shape, 30, 0.3)
    arc = segs[0]
    cut = len(arc) // 5
    split = [arc[: cut + 1], arc[cut:]]
    one = complete(segs, model)
    two = complete(split, model)
    size = np.sqrt(abs(signed_area(true)))
    assert two.fit_rms / size < 0.01
    assert abs(two.evidence - one.evidence) < 0.05 * abs(one.evidence) + 5.0


def test_exemplar_model_completes_a_training_shape_from_its_own_exemplar():
    from shapegrasp.complete import MAX_COMPLETED_MODES, _modes_to_complete
    from shapegrasp.datasets import load_toys

    contours, labels = load_toys()
    train = [c for c, lab in zip(contours, labels, strict=True) if lab == "hammer"]
    plain = ShapeModel(rng=0).fit(train)
    kern = ShapeModel(rng=0, exemplars=True).fit(train)
    assert len(kern.modes_) > MAX_COMPLETED_MODES
    errs = {}
    for k in (0, 3):
        true, segs, hidden_true = _hide(train[k], 30 + 11 * k, 0.3)
        chosen = _modes_to_complete(as_segments(segs), kern)
        assert len(chosen) == MAX_COMPLETED_MODES
        comp = complete(segs, kern)
        assert comp.mode in chosen
        size = np.sqrt(abs(signed_area(true)))
        errs[k] = (
            _err(hidden_true, comp.contour) / size,
            _err(hidden_true, complete(segs, plain).contour) / size,
        )
        # its own exemplar explains the shape: the completion is close to the truth, and
        # at least as close as the class-mean Gaussian's
        assert errs[k][0] < 0.02
        assert errs[k][0] <= errs[k][1] + 1e-3
    # still equivariant under a similarity of the observation (the same exemplar wins)
    _, segs, _ = _hide(train[1], 5, 0.25)
    base = complete(segs, kern)
    moved = complete([similarity(s, 1.7, 0.9, (40, -25)) for s in segs], kern)
    expect = similarity(base.contour, 1.7, 0.9, (40, -25))
    assert np.abs(moved.contour - expect).max() / np.sqrt(abs(signed_area(expect))) < 1e-6
    assert moved.mode == base.mode
