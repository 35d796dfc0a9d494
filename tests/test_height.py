"""The height-function local cost: Rust kernel vs a numpy reference, invariances, COPAP use."""

import json
from dataclasses import replace

import numpy as np
import pytest

from conftest import blob, similarity, star
from shapegrasp import _core, errors
from shapegrasp.cli import main
from shapegrasp.contour import as_contour, resample
from shapegrasp.correspond import (
    DEFAULT_HEIGHT_SKIP_COST,
    DEFAULT_PROCRUSTES_WEIGHT,
    RETRIEVAL_HEIGHT_OPTIONS,
    HeightOptions,
    PLSDOptions,
    copap,
    correspond,
    correspond_copap,
    correspond_many,
    height_cost,
    height_descriptors,
    local_options,
    mirror,
    pairwise_distances,
)
from shapegrasp.datasets import load_shapes
from shapegrasp.procrustes import procrustes_distance


def reference_heights(points, window, decay, normalize="local"):
    """Descriptors and weights straight from the definition, one point at a time."""
    p = np.asarray(points, dtype=float)
    n = len(p)
    centre = p.mean(axis=0)
    r = np.mean([np.hypot(*(q - centre)) for q in p])
    edges = HeightOptions(window=window, decay=decay).windows(n)
    desc = np.empty((n, len(edges) - 1))
    for i in range(n):
        t = p[(i + 1) % n] - p[i - 1]
        t = t / np.hypot(*t)
        normal = np.array([-t[1], t[0]])
        h = [np.dot(p[(i + j) % n] - p[i], normal) / r for j in range(1, n)]
        for w in range(len(edges) - 1):
            desc[i, w] = np.mean(h[edges[w] : edges[w + 1]])
    if normalize == "local":  # each window over its largest magnitude on the contour
        for w in range(len(edges) - 1):
            desc[:, w] /= max(abs(v) for v in desc[:, w])
    weights = []
    for w in range(len(edges) - 1):
        c = (edges[w] + 1 + edges[w + 1]) / 2  # mean of j over the window
        weights.append(np.exp(-min(c, n - c) / (n / 2) / decay))
    return desc, np.array(weights) / np.sum(weights)


def reference_cost(a, b, window=5, decay=0.1, normalize="local"):
    da, w = reference_heights(a, window, decay, normalize)
    db, _ = reference_heights(b, window, decay, normalize)
    return np.array([[np.sum(w * np.abs(x - y)) for y in db] for x in da])


@pytest.mark.parametrize(
    "window, decay, normalize",
    [(5, 0.1, "local"), (1, 0.3, "local"), (3, 1.0, "radius"), (7, 0.05, "radius")],
)
def test_rust_cost_equals_numpy_reference(window, decay, normalize):
    rng = np.random.default_rng(window)
    a = resample(blob(rng, 300), 41)
    b = resample(blob(rng, 300), 41)
    opt = HeightOptions(window, decay, normalize)
    got = height_cost(a, b, options=opt)
    want = reference_cost(a, b, window, decay, normalize)
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-13)
    desc, _ = reference_heights(a, window, decay, normalize)
    np.testing.assert_allclose(height_descriptors(a, opt), desc, atol=1e-12)


def test_local_normalisation_spans_unit_interval_per_window():
    """Each window reaches ±1 somewhere on the contour; radius units leave it wider."""
    a = resample(blob(np.random.default_rng(4), 300), 60)
    local = height_descriptors(a)
    np.testing.assert_allclose(np.max(np.abs(local), axis=0), 1.0, rtol=1e-12)
    radius = height_descriptors(a, HeightOptions(normalize="radius"))
    # the same descriptors up to one positive factor per window
    ratio = radius / local
    np.testing.assert_allclose(ratio, np.broadcast_to(ratio[0], ratio.shape), rtol=1e-9)
    assert np.max(np.abs(radius)) > 1.2  # far windows: heights of order the diameter
    with pytest.raises(errors.InvalidInputError, match="normalize"):
        HeightOptions(normalize="max")


def test_reference_is_not_trivially_satisfied():
    """The reference sees the difference between two shapes and between window sizes."""
    rng = np.random.default_rng(0)
    a, b = (resample(blob(rng, 300), 40) for _ in range(2))
    c = reference_cost(a, b)
    assert c.min() > 1e-3 and np.ptp(c) > 1e-2
    assert not np.allclose(height_cost(a, b, window=5), height_cost(a, b, window=2))


def test_core_kernel_is_the_weighted_l1_distance():
    rng = np.random.default_rng(1)
    a, b, w = rng.normal(size=(13, 7)), rng.normal(size=(17, 7)), rng.uniform(0, 1, 7)
    want = (w * np.abs(a[:, None, :] - b[None, :, :])).sum(axis=2)
    np.testing.assert_allclose(_core.height_cost(a, b, w), want, rtol=1e-12)
    assert np.array_equal(_core.height_cost(a, b, w), _core.height_cost(b, a, w).T)


@pytest.mark.parametrize("seed", range(3))
def test_cost_is_similarity_invariant(seed):
    rng = np.random.default_rng(seed)
    a = resample(blob(rng, 200), 60)
    b = resample(blob(rng, 200), 60)
    c = height_cost(a, b)
    moved = similarity(b, 3.7, 2.1, (-40.0, 1e3))
    np.testing.assert_allclose(height_cost(a, moved), c, atol=1e-10)
    np.testing.assert_allclose(height_cost(similarity(a, 0.01, -0.7, (5, 5)), b), c, atol=1e-10)
    assert not np.allclose(height_cost(a, a), c, atol=1e-3)  # it does depend on the shape


@pytest.mark.parametrize("shift", [1, 17, 59])
def test_start_point_shifts_the_matrix(shift):
    rng = np.random.default_rng(shift)
    a = resample(blob(rng, 200), 60)
    b = resample(blob(rng, 200), 60)
    c = height_cost(a, b)
    # row i of np.roll(x, -s) is point i + s of x
    np.testing.assert_allclose(height_cost(a, np.roll(b, -shift, 0)), np.roll(c, -shift, 1))
    np.testing.assert_allclose(height_cost(np.roll(a, -shift, 0), b), np.roll(c, -shift, 0))


def test_mirror_reverses_the_descriptors():
    rng = np.random.default_rng(4)
    p = resample(blob(rng, 200), 50)
    for window in (1, 4, 5, 7):
        opt = HeightOptions(window=window)
        d = height_descriptors(p, opt)
        dm = height_descriptors(mirror(p), opt)
        np.testing.assert_allclose(dm, d[::-1, ::-1], atol=1e-12)


@pytest.mark.parametrize("n", [3, 4, 10, 19, 99, 100, 101, *range(20, 60, 7)])
def test_windows_cover_every_height_symmetrically(n):
    for window in (1, 2, 3, 4, 5, 8, 10, 1000):
        edges = HeightOptions(window=window).windows(n)
        assert edges[0] == 0 and edges[-1] == n - 1
        assert np.all(np.diff(edges) >= 1)
        assert np.array_equal(edges, (n - 1) - edges[::-1])
        w = HeightOptions(window=window).weights(n)
        assert len(w) == len(edges) - 1 and w.sum() == pytest.approx(1.0)
        assert np.allclose(w, w[::-1])


def test_self_match_is_identity_with_zero_cost():
    p = resample(star(200), 80)
    c = correspond(p, p, cost="height", n_points=None)
    assert np.array_equal(c.assignment, np.arange(80))
    assert c.cost == pytest.approx(0.0, abs=1e-12)
    assert np.allclose(np.diag(height_cost(p, p)), 0.0)


def test_moved_and_restarted_copy_is_found():
    rng = np.random.default_rng(7)
    p = resample(blob(rng, 300), 80)
    q = similarity(np.roll(p, -23, axis=0), 2.5, 0.9, (100, -50))  # q[j] = p[j + 23]
    c = correspond(p, q, cost="height", n_points=None, allow_reflection=True)
    assert not c.reflected
    assert np.array_equal(c.assignment, (np.arange(80) - 23) % 80)
    assert c.cost < 1e-9
    m = correspond(p, mirror(q), cost="height", n_points=None, allow_reflection=True)
    assert m.reflected and m.cost < 1e-9


def test_height_correspondence_survives_a_deformation():
    """A bent copy is matched point to point almost everywhere."""
    t = np.linspace(0, 2 * np.pi, 2000, endpoint=False)
    base = np.column_stack([40 * np.cos(t) + 4 * np.cos(2 * t), 15 * np.sin(t) + 6 * np.cos(2 * t)])
    bent = base + np.column_stack([np.zeros_like(t), 0.004 * (base[:, 0] - 10) ** 2])
    p, q = resample(base, 100), resample(bent, 100)
    # the truth: p_i is base[k] for some k, whose image bent[k] is nearest to q[truth_i]
    k = np.argmin(np.linalg.norm(p[:, None] - base[None], axis=2), axis=1)
    truth = np.argmin(np.linalg.norm(bent[k][:, None] - q[None], axis=2), axis=1)
    c = correspond(p, q, cost="height", n_points=None)
    ok = c.assignment >= 0
    err = (c.assignment - truth + 50) % 100 - 50
    assert c.matched_fraction > 0.95
    assert np.all(np.abs(err[ok]) <= 1)
    # the identity (the rigid match) is off by more somewhere
    assert np.max(np.abs((truth - np.arange(100) + 50) % 100 - 50)) >= 2


def test_batch_equals_single_pairs():
    rng = np.random.default_rng(3)
    shapes = [blob(rng, 150) for _ in range(4)]
    opt = HeightOptions(window=3, decay=0.2)
    batch = correspond_many(
        shapes, n_points=40, cost="height", options=opt, skip_cost=0.15, allow_reflection=True
    )
    for (i, j), a, cost, refl in zip(
        batch.pairs, batch.assignment, batch.cost, batch.reflected, strict=True
    ):
        single = correspond_copap(
            shapes[i],
            shapes[j],
            n_points=40,
            cost="height",
            options=opt,
            skip_cost=0.15,
            allow_reflection=True,
        )
        assert cost == pytest.approx(single.cost, abs=1e-12)
        assert refl == single.reflected
        assert np.array_equal(a, single.assignment)


def test_pairwise_distances_with_height_cost():
    rng = np.random.default_rng(5)
    shapes = [blob(rng, 150) for _ in range(3)] + [similarity(star(150), 2, 1, (3, 3))]
    d = pairwise_distances(shapes, cost="height", n_points=40)
    assert np.allclose(d, d.T) and np.all(np.diag(d) == 0) and np.all(d[~np.eye(4, dtype=bool)] > 0)
    # the default distance is the mean COPAP objective per point on the retrieval
    # descriptors, plus 0.05 times the Procrustes distance of the matched points and the
    # skipped fraction, of the contours resampled once (not twice: resampling resampled
    # points moves them along their chords)
    opt = RETRIEVAL_HEIGHT_OPTIONS
    assert opt.normalize == "local+point" and DEFAULT_PROCRUSTES_WEIGHT == 0.05
    pts = [resample(as_contour(s), 40) for s in shapes]
    lam = DEFAULT_HEIGHT_SKIP_COST
    objective = np.zeros((4, 4))
    for i, j in [(0, 1), (2, 3)]:
        fits = [
            (copap(height_cost(pts[i], t, options=opt), skip_cost=lam, solver="all_cuts"), t)
            for t in (pts[j], mirror(pts[j]))
        ]
        best, t = min(fits, key=lambda f: f[0].cost)
        objective[i, j] = best.cost / 40
        kept = best.assignment >= 0
        shape = procrustes_distance(pts[i][kept], t[best.assignment[kept]])
        want = best.cost / 40 + 0.05 * (shape + lam * (1 - kept.mean()))
        assert d[i, j] == pytest.approx(want, rel=1e-12)
    do = pairwise_distances(shapes, cost="height", n_points=40, distance="objective")
    assert do[0, 1] == pytest.approx(objective[0, 1], rel=1e-12)
    assert do[2, 3] == pytest.approx(objective[2, 3], rel=1e-12)
    d0 = pairwise_distances(shapes, cost="height", n_points=40, procrustes_weight=0.0)
    np.testing.assert_allclose(d0, do, rtol=1e-12)
    dp = pairwise_distances(shapes, cost="height", n_points=40, distance="procrustes")
    assert dp.shape == (4, 4) and not np.allclose(dp, d)
    # fields not given come from the retrieval options; the correspondence default differs
    dl = pairwise_distances(shapes, cost="height", n_points=40, normalize="local", window=3)
    assert not np.allclose(dl, d)
    np.testing.assert_allclose(
        pairwise_distances(shapes, cost="height", n_points=40, options=replace(opt)), d
    )
    with pytest.raises(errors.InvalidInputError, match="procrustes_weight needs"):
        pairwise_distances(shapes, cost="height", distance="objective", procrustes_weight=1.0)
    with pytest.raises(errors.InvalidInputError, match="distance must be one of"):
        pairwise_distances(shapes, cost="height", distance="sum")
    # PLSD stays the default cost
    assert not np.allclose(pairwise_distances(shapes, n_points=40), d)


def test_cost_and_options_validation():
    p = resample(star(100), 40)
    with pytest.raises(errors.InvalidInputError, match="cost must be one of"):
        correspond(p, p, cost="sc")
    with pytest.raises(errors.InputTypeError, match="HeightOptions"):
        correspond(p, p, cost="height", options=PLSDOptions())
    with pytest.raises(errors.InputTypeError, match="PLSDOptions"):
        correspond_many([p, p], options=HeightOptions())
    with pytest.raises(errors.InputTypeError, match="global_weight"):
        correspond_many([p, p], cost="height", global_weight=1.0)
    with pytest.raises(errors.InvalidInputError, match="not both"):
        height_cost(p, p, options=HeightOptions(), window=3)
    with pytest.raises(errors.InvalidInputError, match="skip_cost"):
        correspond(p, p, cost="height", skip_cost=-1.0)
    with pytest.raises(errors.InvalidInputError, match="distance"):
        pairwise_distances([p, p], cost="height", distance="cosine")
    assert isinstance(local_options("height", window=3), HeightOptions)


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"window": 0}, errors.InvalidInputError, "window"),
        ({"window": 2.5}, errors.InputTypeError, "window"),
        ({"window": True}, errors.InputTypeError, "window"),
        ({"window": 10**9}, errors.InvalidInputError, "window"),
        ({"decay": 0.0}, errors.InvalidInputError, "decay"),
        ({"decay": -1.0}, errors.InvalidInputError, "decay"),
        ({"decay": float("nan")}, errors.InvalidInputError, "decay"),
        ({"decay": "big"}, errors.InputTypeError, "decay"),
    ],
)
def test_bad_options_are_clear_errors(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        HeightOptions(**kwargs)


@pytest.mark.parametrize(
    "bad, exc",
    [
        (None, errors.InputTypeError),
        ("points", errors.InputTypeError),
        (np.zeros((5, 3)), errors.InvalidContourError),
        ([[0, 0], [1, 1]], errors.InvalidContourError),
        ([[0, 0], [1, 0], [np.nan, 1]], errors.InvalidContourError),
        ([[0, 0], [1, 1], [2, 2], [3, 3]], errors.InvalidContourError),  # no area
        (np.ones((40, 2), dtype=complex), errors.InputTypeError),
    ],
)
def test_bad_contours_are_clear_errors(bad, exc):
    good = resample(star(100), 40)
    with pytest.raises(exc):
        height_cost(bad, good)
    with pytest.raises(exc):
        height_cost(good, bad)


def test_unequal_lengths_and_bad_native_input():
    a, b = resample(star(100), 40), resample(star(100), 41)
    with pytest.raises(errors.InvalidContourError, match="same number of points"):
        height_cost(a, b)
    with pytest.raises(errors.InvalidInputError, match="equal length"):
        correspond(a, b, cost="height", n_points=None)
    assert correspond(a, b, cost="height").assignment.shape == (100,)  # resampled: fine
    # the core rejects what the Python layer would never send, as a shapegrasp input error
    with pytest.raises(errors.InvalidInputError, match="weight"):
        _core.height_cost(np.zeros((3, 2)), np.zeros((3, 2)), np.array([1.0, -1.0]))
    with pytest.raises(errors.InvalidInputError, match="not finite"):
        _core.height_cost(np.full((3, 2), np.inf), np.zeros((3, 2)), np.ones(2))
    with pytest.raises(errors.InvalidInputError, match="width"):
        _core.height_cost(np.zeros((3, 2)), np.zeros((3, 3)), np.ones(2))
    pairs = np.array([[0, 5]], dtype=np.int64)
    with pytest.raises(errors.InvalidInputError, match="refers past"):
        _core.height_correspond_many([np.zeros((3, 2))], pairs, np.ones(2), 0.1)


def test_cli_retrieve_with_height_cost(shapes_dir, capsys, tmp_path):
    out = tmp_path / "d.npy"
    argv = ["retrieve", str(shapes_dir), "--cost", "height", "--points", "32", "--json"]
    assert main([*argv, "--window", "3", "--out", str(out)]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["cost"] == "height" and res["window"] == 3
    assert res["decay"] == HeightOptions().decay and res["normalize"] == "local+point"
    assert res["skip_cost"] == DEFAULT_HEIGHT_SKIP_COST and res["threads"] >= 1
    assert res["procrustes_weight"] == DEFAULT_PROCRUSTES_WEIGHT
    assert res["nn1"] == 1.0  # discs and boxes
    d = np.load(out)
    assert d.shape == (6, 6) and np.allclose(d, d.T)
    # the file holds pairwise_distances at the options the JSON reports
    contours, _ = load_shapes(shapes_dir)
    np.testing.assert_allclose(
        d, pairwise_distances(contours, cost="height", n_points=32, window=3)
    )
    flags = ["--normalize", "local", "--procrustes-weight", "0", "--out", str(out), "--force"]
    assert main([*argv, *flags]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["normalize"] == "local" and res["procrustes_weight"] == 0
    want = pairwise_distances(
        contours, cost="height", n_points=32, distance="objective", normalize="local"
    )
    np.testing.assert_allclose(np.load(out), want)
    # height is the default; a PLSD-only option, or the rigid method, means PLSD
    assert main(["retrieve", str(shapes_dir), "--points", "32", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["cost"] == "height"
    gw = ["--global-weight", "0.5"]
    assert main(["retrieve", str(shapes_dir), "--points", "32", "--json", *gw]) == 0
    assert json.loads(capsys.readouterr().out)["cost"] == "plsd"


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--cost", "height", "--global-weight", "1"], "global-weight"),
        (["--cost", "plsd", "--window", "3"], "--cost height"),
        (["--cost", "plsd", "--procrustes-weight", "1"], "--cost height"),
        (["--cost", "height", "--procrustes-weight", "-1"], "procrustes_weight"),
        (["--cost", "height", "--normalize", "max"], "invalid choice"),
        (["--method", "shift", "--cost", "height"], "--method copap"),
        (["--cost", "height", "--window", "0"], "window"),
        (["--cost", "height", "--decay", "-1"], "decay"),
        (["--cost", "shape-context"], "invalid choice"),
    ],
)
def test_cli_retrieve_bad_height_options(shapes_dir, capsys, extra, match):
    assert main(["retrieve", str(shapes_dir), "--points", "16", "--quiet", *extra]) == 2
    err = capsys.readouterr().err
    assert match in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_height_cost_runs_on_dask(dask_client):
    rng = np.random.default_rng(8)
    shapes = [blob(rng, 120) for _ in range(5)]
    opts = {"cost": "height", "n_points": 32, "allow_reflection": True}
    remote = correspond_many(shapes, client=dask_client, **opts)
    local = correspond_many(shapes, **opts)
    assert np.array_equal(remote.assignment, local.assignment)
    assert np.array_equal(remote.cost, local.cost)
    assert np.array_equal(remote.reflected, local.reflected)


def test_native_descriptor_errors_are_input_errors_naming_the_cost():
    with pytest.raises(errors.InvalidInputError, match="PLSD or height"):
        _core.height_cost(np.full((3, 2), np.inf), np.zeros((3, 2)), np.ones(2))
