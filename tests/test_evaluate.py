import numpy as np
import pytest

from conftest import ellipse, star
from shapegrasp import errors
from shapegrasp.evaluate import cross_validate, stratified_folds


def test_stratified_folds_balanced_and_seeded():
    labels = ["a"] * 10 + ["b"] * 7
    f = stratified_folds(labels, 3, rng=1)
    for c in "ab":
        counts = np.bincount(f[np.array(labels) == c], minlength=3)
        assert counts.max() - counts.min() <= 1
    np.testing.assert_array_equal(f, stratified_folds(labels, 3, rng=1))
    with pytest.raises(errors.InvalidInputError, match="fewer than folds"):
        stratified_folds(["a"] * 2 + ["b"] * 5, 3)


def _data(rng, k=10):
    contours, labels = [], []
    for name, s in {"star": star(), "ellipse": ellipse(), "tri": star(arms=3)}.items():
        for _ in range(k):
            contours.append(
                np.roll(s * (1 + 0.03 * rng.standard_normal(s.shape)), rng.integers(100), 0)
            )
            labels.append(name)
    return contours, labels


def test_cross_validate_separable_classes(rng):
    contours, labels = _data(rng)
    r = cross_validate(contours, labels, folds=5)
    assert r.accuracy == 1.0 and r.detect_5pct == 1.0
    assert r.n == 30 and r.classes == 3 and set(r.per_class) == {"star", "ellipse", "tri"}
    assert np.trace(np.array(r.confusion)) == 30


def test_shuffled_labels_give_chance_accuracy(rng):
    # a leakage control: with labels unrelated to shape, held-out accuracy must be near chance
    contours, labels = _data(rng, k=20)
    perm = np.random.default_rng(0).permutation(labels).tolist()
    r = cross_validate(contours, perm, folds=5)
    assert r.accuracy < 0.55  # chance is 1/3; the 99.9% binomial bound for n = 60 is ~0.55


@pytest.mark.slow
def test_mpeg7_subset_accuracy(mpeg7_dir):
    from shapegrasp.datasets import load_shapes

    classes = [
        "apple",
        "Bone",
        "bottle",
        "fork",
        "hammer",
        "key",
        "spoon",
        "truck",
    ]
    contours, labels = load_shapes(mpeg7_dir, classes=classes)
    r = cross_validate(contours, labels, folds=5)
    assert r.accuracy > 0.9


def test_occlusion_benchmark_observations_add_up(rng):
    from shapegrasp.evaluate import occlusion_benchmark

    contours, labels = _data(rng, k=6)
    kw = dict(hidden_fractions=(0.2, 0.4), folds=3, per_class=2, rng=5, temperature=1.0)
    r = occlusion_benchmark(contours, labels, partial_temperature=1.0, **kw)
    obs = r["observations"]
    assert len(obs) == 3 * 2 * 2 and r["n"] == 6
    for o in obs:
        assert o["label"] == labels[o["index"]]
        assert (o["rank"] == 1) == (o["predicted"] == o["label"])
        assert 0.0 <= o["posterior"] <= 1.0 and (o["rank"] is not None or o["posterior"] == 0)
    for row in r["rows"]:
        mine = [o for o in obs if o["hidden_fraction"] == row["hidden_fraction"]]
        assert row["n"] == len(mine)
        assert row["accuracy"] == np.mean([o["predicted"] == o["label"] for o in mine])
        assert row["detect_5pct"] == np.mean([o["posterior"] > 0.05 for o in mine])
        errs = [o["completion_error"] for o in mine if o["completion_error"] is not None]
        assert row["completion_error_median"] == pytest.approx(np.median(errs))
    # stars, ellipses and triangles stay apart with a fifth of the boundary hidden
    assert r["rows"][0]["accuracy"] == 1.0
    again = occlusion_benchmark(contours, labels, partial_temperature=1.0, **kw)
    assert again["observations"] == obs
    # a fraction given twice is run once (it was run twice and pooled: one row of 2n)
    kw["hidden_fractions"] = (0.2, 0.4, 0.2)
    twice = occlusion_benchmark(contours, labels, partial_temperature=1.0, **kw)
    assert twice["observations"] == obs and twice["rows"] == r["rows"]


def test_bullseye_window_is_twice_each_class_size():
    from shapegrasp.evaluate import retrieval_scores

    # two classes of 2 and one of 3 on a line: every query's window is 2 x its class size
    x = np.array([0.0, 0.1, 5.0, 5.1, 10.0, 10.1, 10.2])
    labels = ["a", "a", "b", "b", "c", "c", "c"]
    d = np.abs(x[:, None] - x[None, :])
    assert retrieval_scores(d, labels)["bullseye"] == 1.0
    # a fixed window of 1 finds only the query itself: 7 of the 7 + ... same-class pairs
    assert retrieval_scores(d, labels, top=1)["bullseye"] == 7 / 17
    # the old fixed 40-shape window would count every same-class shape even when far away:
    far = d.copy()
    far[0, 1] = far[1, 0] = 100.0
    assert (
        retrieval_scores(far, labels)["bullseye"]
        < retrieval_scores(far, labels, top=40)["bullseye"]
    )
