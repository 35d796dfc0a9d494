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
        "bone" if False else "Bone",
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
