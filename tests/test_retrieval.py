import numpy as np
import pytest

from conftest import ellipse, similarity, star
from shapegrasp import errors
from shapegrasp.correspond import pairwise_distances
from shapegrasp.evaluate import retrieval_scores


def test_scores_on_a_hand_made_matrix():
    # 2 classes x 2: a0 a1 b0 b1 on a line at 0, 1, 10, 12
    x = np.array([0.0, 1.0, 10.0, 12.0])
    d = np.abs(x[:, None] - x[None, :])
    s = retrieval_scores(d, ["a", "a", "b", "b"], top=2)
    assert s["bullseye"] == 1.0 and s["nn1"] == 1.0
    assert s["top_k_hits"][:3] == [4, 0, 0]
    # swap one label: b1 is nearest to b0 but now labelled a
    s = retrieval_scores(d, ["a", "a", "b", "a"], top=2)
    assert s["nn1"] == pytest.approx(2 / 4)


def test_query_ranks_first_even_with_exact_duplicates():
    d = np.zeros((3, 3))  # three identical shapes
    s = retrieval_scores(d, ["a", "b", "b"], top=1)
    assert s["bullseye"] == pytest.approx(3 / 5)  # each query finds only itself in top 1


def test_errors():
    with pytest.raises(errors.InvalidInputError):
        retrieval_scores(np.zeros((2, 3)), ["a", "b"])
    with pytest.raises(errors.InvalidInputError):
        retrieval_scores(np.full((2, 2), np.nan), ["a", "b"])


@pytest.mark.parametrize("method", ["copap", "shift"])
def test_pairwise_distances_symmetric_invariant_and_separating(method, rng):
    protos = [star(arms=5), ellipse(), star(arms=3)]
    contours, labels = [], []
    for k, p in enumerate(protos):
        for _ in range(4):
            c = p * (1 + 0.02 * rng.standard_normal(p.shape))
            c = np.roll(c, rng.integers(100), axis=0)
            contours.append(similarity(c, rng.uniform(0.5, 2), rng.uniform(-3, 3), (9, 9)))
            labels.append(str(k))
    d = pairwise_distances(contours, method=method)
    np.testing.assert_allclose(d, d.T)
    assert np.all(np.diag(d) == 0) and np.all(d >= 0)
    s = retrieval_scores(d, labels, top=4)
    assert s["bullseye"] == 1.0
    # the distance does not depend on where the shapes are, how big, or how turned
    moved = [similarity(c, 3.0, 0.4, (-50, 20)) for c in contours]
    np.testing.assert_allclose(pairwise_distances(moved, method=method), d, atol=1e-6)


def test_mpeg7_retrieval_subset(mpeg7_dir):
    from shapegrasp.datasets import load_shapes

    contours, labels = load_shapes(mpeg7_dir, classes=["apple", "bell", "Bone", "fork", "hammer"])
    s = retrieval_scores(pairwise_distances(contours), labels)
    assert s["bullseye"] > 0.85 and s["nn1"] > 0.9
