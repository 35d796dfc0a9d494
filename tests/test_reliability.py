"""Reliability (issue #8): bad input never crashes, corrupt files never load, nothing is lost.

Complements test_contour, test_io, test_datasets and test_cli (which hold the hand-written
cases of each bad-input class) with

* garbage of every kind (None, strings, nested/ragged lists, arrays of random shapes and
  dtypes with NaN/inf, huge numbers, generators, objects) fed to one argument at a time of
  every public entry point: the call either works or raises a ShapeGraspError;
* property tests over random contours: the invariances of each stage, and "nothing but a
  ShapeGraspError" for random (also self-intersecting, degenerate) polygons;
* random corruption of model and image files;
* atomic writes (an interrupted write keeps the old file and leaves no temporary behind);
* the command line (one stderr line, exit status 2 for bad input, 1 for internal errors).

Hypothesis runs derandomized (reproducible in CI) with small example counts: the whole
module takes well under a minute.
"""

from __future__ import annotations

import functools
import io as _io
import json
import math
import os
import struct
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from PIL import Image

from conftest import blob, ellipse, similarity, star
from shapegrasp import errors
from shapegrasp.cli import main
from shapegrasp.complete import complete
from shapegrasp.contour import (
    arc_length,
    as_mask,
    contour_from_mask,
    contours_from_labels,
    contours_from_mask,
    cumulative_arc_length,
    orient,
    resample,
    resample_polyline,
    signed_area,
)
from shapegrasp.correspond import copap, correspond, plsd_cost, plsd_descriptors
from shapegrasp.datasets import mask_from_image, read_image, read_mask
from shapegrasp.errors import ShapeGraspError
from shapegrasp.grasp import is_force_closure, plan_grasps
from shapegrasp.io import atomic_write, load_library, save_library
from shapegrasp.library import ShapeLibrary
from shapegrasp.model import ShapeModel
from shapegrasp.procrustes import (
    from_tangent,
    full_procrustes_distance,
    preshape,
    procrustes_align,
    procrustes_distance,
    procrustes_mean,
    procrustes_rotation,
    similarity_fit,
    tangent_dimension,
    to_complex,
    to_points,
    to_tangent,
)

_HEALTH = [
    HealthCheck.too_slow,
    HealthCheck.filter_too_much,
    HealthCheck.data_too_large,
    HealthCheck.function_scoped_fixture,
]


def fast(n: int) -> settings:
    """Reproducible, quick hypothesis settings with `n` examples."""
    return settings(
        max_examples=n,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=_HEALTH,
    )


def works_or_shapegrasp_error(fn, *args, **kwargs):
    """Call `fn`; a ShapeGraspError is an accepted answer, any other exception fails."""
    try:
        return fn(*args, **kwargs)
    except ShapeGraspError as exc:
        assert str(exc), "a ShapeGraspError must say what is wrong"
        return exc


# --------------------------------------------------------------------------------------------
# Shared inputs
# --------------------------------------------------------------------------------------------

GOOD = ellipse(40)
SEGMENT = GOOD[:22]
P2 = np.array([[0.0, 0.0], [1.0, 0.0]])
N2 = np.array([[1.0, 0.0], [-1.0, 0.0]])


def _training_set(seed: int = 7):
    rng = np.random.default_rng(seed)
    contours, labels = [], []
    for name, shape in (("ellipse", ellipse(60)), ("star", star(60))):
        for _ in range(4):
            contours.append(shape * (1 + 0.03 * rng.standard_normal(shape.shape)))
            labels.append(name)
    return contours, labels


@pytest.fixture(scope="module")
def fitted():
    contours, labels = _training_set()
    lib = ShapeLibrary(n_points=16).fit(contours, labels)
    return lib, lib.models_["ellipse"], contours, labels


# Garbage: anything a caller might pass by mistake.
_DTYPES = [
    "float64",
    "float32",
    "float16",
    "int8",
    "int64",
    "uint8",
    "uint64",
    "bool",
    "complex128",
    "U3",
    "M8[D]",
    "m8[s]",
]
_SHAPES = hnp.array_shapes(min_dims=0, max_dims=4, min_side=0, max_side=6)
_arrays = st.sampled_from(_DTYPES).flatmap(lambda dt: hnp.arrays(np.dtype(dt), _SHAPES))
# contour-like arrays: (k, 2) and (k, 1, 2) of any floats, the most likely mistakes
_point_arrays = st.one_of(
    hnp.arrays(np.float64, st.tuples(st.integers(0, 8), st.just(2))),
    hnp.arrays(np.float64, st.tuples(st.integers(0, 8), st.just(1), st.just(2))),
    hnp.arrays(np.int64, st.tuples(st.integers(0, 8), st.just(2))),
)
_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-20, 20),
    st.sampled_from([2**63, -(2**63) - 1, 10**30, 2**1100]),
    st.floats(),
    st.complex_numbers(),
    st.text(max_size=4),
    st.binary(max_size=4),
    st.builds(object),
)
_nested = st.recursive(
    st.one_of(st.integers(-3, 3), st.floats(), st.none(), st.text(max_size=2)),
    lambda inner: st.lists(inner, max_size=4) | st.tuples(inner, inner),
    max_leaves=12,
)
_odd = st.one_of(
    st.dictionaries(st.text(max_size=2), st.integers(), max_size=2),
    st.sets(st.integers(), max_size=3),
    st.builds(lambda: (i for i in range(3))),
    st.builds(lambda xs: np.array(xs, dtype=object), st.lists(st.integers(), max_size=4)),
    st.builds(lambda: np.broadcast_to(np.float64(1.0), (3, 2))),  # read-only view
)
garbage = st.one_of(_scalars, _nested, _arrays, _point_arrays, _odd)


def _model_with(key, value):
    return ShapeModel(**{key: value})


def _entries(lib, model):
    """(name, call with one argument replaced by garbage) for every public entry point."""
    return {
        # contour
        "as_mask": as_mask,
        "contour_from_mask": contour_from_mask,
        "contours_from_mask": contours_from_mask,
        "contours_from_labels": contours_from_labels,
        "contours_from_mask(min_area)": lambda g: contours_from_mask(np.eye(4), min_area=g),
        "orient": orient,
        "arc_length": arc_length,
        "signed_area": signed_area,
        "cumulative_arc_length": cumulative_arc_length,
        "resample": resample,
        "resample(n)": lambda g: resample(GOOD, g),
        "resample(start)": lambda g: resample(GOOD, 10, start=g),
        "resample_polyline": lambda g: resample_polyline(g, 5),
        "resample_polyline(n)": lambda g: resample_polyline(SEGMENT, g),
        # procrustes
        "to_complex": to_complex,
        "to_points": to_points,
        "preshape": preshape,
        "procrustes_distance(a)": lambda g: procrustes_distance(g, GOOD),
        "procrustes_distance(b)": lambda g: procrustes_distance(GOOD, g),
        "full_procrustes_distance": lambda g: full_procrustes_distance(g, GOOD),
        "procrustes_rotation": lambda g: procrustes_rotation(GOOD, g),
        "procrustes_align": lambda g: procrustes_align(g, GOOD),
        "similarity_fit(source)": lambda g: similarity_fit(g, GOOD),
        "similarity_fit(target)": lambda g: similarity_fit(GOOD, g),
        "procrustes_mean": procrustes_mean,
        "procrustes_mean(weights)": lambda g: procrustes_mean(np.stack([GOOD, GOOD]), g),
        "to_tangent(shapes)": lambda g: to_tangent(g, GOOD),
        "to_tangent(mean)": lambda g: to_tangent(GOOD, g),
        "from_tangent(v)": lambda g: from_tangent(g, GOOD),
        "from_tangent(mean)": lambda g: from_tangent(np.zeros(80), g),
        "tangent_dimension": tangent_dimension,
        # correspond
        "copap(cost)": lambda g: copap(g, skip_cost=0.3),
        "copap(skip_cost)": lambda g: copap(np.ones((3, 4)), skip_cost=g),
        "copap(solver)": lambda g: copap(np.ones((3, 4)), skip_cost=0.3, solver=g),
        "plsd_cost(source)": lambda g: plsd_cost(g, GOOD),
        "plsd_cost(target)": lambda g: plsd_cost(GOOD, g),
        "plsd_cost(scales)": lambda g: plsd_cost(GOOD, GOOD, scales=g),
        "plsd_cost(samples)": lambda g: plsd_cost(GOOD, GOOD, samples=g),
        "plsd_cost(global_weight)": lambda g: plsd_cost(GOOD, GOOD, global_weight=g),
        "plsd_cost(distance)": lambda g: plsd_cost(GOOD, GOOD, distance=g),
        "plsd_cost(options)": lambda g: plsd_cost(GOOD, GOOD, options=g),
        "plsd_descriptors": plsd_descriptors,
        "correspond(source)": lambda g: correspond(g, GOOD),
        "correspond(target)": lambda g: correspond(GOOD, g, method="shift"),
        "correspond(method)": lambda g: correspond(GOOD, GOOD, method=g),
        "correspond(n_points)": lambda g: correspond(GOOD, GOOD, n_points=g),
        "correspond(skip_cost)": lambda g: correspond(GOOD, GOOD, n_points=20, skip_cost=g),
        "correspond(allow_reflection)": lambda g: correspond(
            GOOD, GOOD, method="shift", allow_reflection=g
        ),
        # grasp
        "plan_grasps": plan_grasps,
        "plan_grasps(observed)": lambda g: plan_grasps(GOOD, observed=g),
        "plan_grasps(friction)": lambda g: plan_grasps(GOOD, friction=g),
        "plan_grasps(max_width)": lambda g: plan_grasps(GOOD, max_width=g),
        "plan_grasps(finger_width)": lambda g: plan_grasps(GOOD, finger_width=g),
        "plan_grasps(top)": lambda g: plan_grasps(GOOD, top=g),
        "plan_grasps(normal_window)": lambda g: plan_grasps(GOOD, normal_window=g),
        "is_force_closure(p)": lambda g: is_force_closure(g, N2, 0.5),
        "is_force_closure(n)": lambda g: is_force_closure(P2, g, 0.5),
        "is_force_closure(friction)": lambda g: is_force_closure(P2, N2, g),
        # datasets, io
        "mask_from_image": mask_from_image,
        "read_image": read_image,
        "read_mask": read_mask,
        "load_library": load_library,
        # model: constructor arguments (validated at construction), fit, predict
        **{
            f"ShapeModel({k})": functools.partial(_model_with, k)
            for k in (
                "n_points",
                "n_components",
                "n_modes",
                "correspondence",
                "allow_reflection",
                "min_variance",
                "max_iter",
                "tol",
                "rng",
                "exemplars",
            )
        },
        "ShapeModel(correspondence_options)": lambda g: ShapeModel(
            correspondence="copap", correspondence_options=g
        ),
        "ShapeModel(correspondence_options[skip_cost])": lambda g: ShapeModel(
            correspondence="copap", correspondence_options={"skip_cost": g}
        ),
        "ShapeModel(correspondence_options[cost])": lambda g: ShapeModel(
            correspondence="copap", correspondence_options={"cost": g}
        ),
        "ShapeModel(correspondence_options[window])": lambda g: ShapeModel(
            correspondence="copap", correspondence_options={"cost": "height", "window": g}
        ),
        "ShapeLibrary(n_points)": lambda g: ShapeLibrary(n_points=g),
        "ShapeModel.fit": lambda g: ShapeModel(n_points=16).fit(g),
        "ShapeModel.fit([good, g])": lambda g: ShapeModel(n_points=16).fit([GOOD, g]),
        "ShapeModel.log_likelihood": model.log_likelihood,
        "ShapeModel.score_samples": model.score_samples,
        "ShapeModel.sample(k)": lambda g: model.sample(g),
        "ShapeModel.sample(rng)": lambda g: model.sample(2, rng=g),
        "ShapeModel.sample(size)": lambda g: model.sample(2, size=g),
        "ShapeModel.mode(i)": lambda g: model.mode(g, 1.0),
        "ShapeModel.mode(t)": lambda g: model.mode(0, g),
        "ShapeModel.mode(size)": lambda g: model.mode(0, 1.0, size=g),
        "ShapeLibrary.fit(contours)": lambda g: ShapeLibrary(n_points=16).fit(g, ["a", "b"] * 2),
        # garbage labels may well make one class: its warning is not what is tested here
        "ShapeLibrary.fit(labels)": lambda g: _no_warnings(
            lambda: ShapeLibrary(n_points=16).fit([GOOD] * 4, g)
        ),
        "ShapeLibrary.fit([..., g])": lambda g: ShapeLibrary(n_points=16).fit(
            [GOOD, GOOD * 2, g, GOOD * 3], ["a", "a", "b", "b"]
        ),
        "ShapeLibrary.predict": lib.predict,
        "ShapeLibrary.predict([g])": lambda g: lib.predict([g]),
        "ShapeLibrary.predict_proba([good, g])": lambda g: lib.predict_proba([GOOD, g]),
        "ShapeLibrary.log_likelihoods": lib.log_likelihoods,
        "ShapeLibrary.score(labels)": lambda g: lib.score([GOOD], g),
        "ShapeLibrary.complete": lib.complete,
        "ShapeLibrary.complete(top)": lambda g: lib.complete(SEGMENT, top=g),
        # complete
        "complete(segments)": lambda g: complete(g, model),
        "complete([g])": lambda g: complete([SEGMENT, g], model),
        "complete(model)": lambda g: complete(SEGMENT, g),
        "complete(hidden_fraction)": lambda g: complete(SEGMENT, model, hidden_fraction=g),
        "complete(n_offsets)": lambda g: complete(SEGMENT, model, n_offsets=g),
    }


_ENTRY_NAMES = sorted(_entries(ShapeLibrary(), ShapeModel()).keys())

# a fixed menu of the classic mistakes, each tried on every entry point
CLASSIC_GARBAGE = {
    "None": None,
    "str": "contour.png",
    "bytes": b"\x00\x01",
    "int": 3,
    "nan": float("nan"),
    "inf": float("inf"),
    "huge int": 2**1100,
    "bool": True,
    "complex": 1 + 2j,
    "flat list": [1, 2, 3],
    "ragged list": [[1, 2], [3]],
    "ragged nested": [[[1, 2], [3, 4]], [[1]]],
    "empty list": [],
    "empty (0, 2)": np.zeros((0, 2)),
    "0-d array": np.array(5.0),
    "object array": np.array([object()] * 6, dtype=object).reshape(3, 2),
    "string array": np.array([["a", "b"]] * 4),
    "date array": np.zeros((3, 2), dtype="M8[D]"),
    "complex contour": GOOD.astype(complex),
    "3-d array": np.zeros((3, 3, 3)),
    "NaN points": np.array([[0.0, 0.0], [1.0, np.nan], [2.0, 3.0]]),
    "inf points": np.array([[0.0, 0.0], [1.0, np.inf], [2.0, 3.0]]),
    "huge points": GOOD * 1e300,
    "tiny points": GOOD * 1e-300,
    "two points": np.array([[0.0, 0.0], [1.0, 1.0]]),
    "all equal": np.ones((6, 2)),
    "collinear": np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.0, 3.0]]),
    "figure eight": np.array([[0.0, 0.0], [2.0, 2.0], [2.0, 0.0], [0.0, 2.0]]),
    "bowtie": np.array([[0.0, 0.0], [3.0, 3.0], [3.0, 0.0], [0.0, 1.0]]),
    "duplicates": np.repeat(GOOD, 3, axis=0),
    "int64 huge": np.array([[2**62, 0], [0, 2**62], [2**62, 2**62]], dtype=np.int64),
    "uint8 image": (np.eye(8) * 255).astype(np.uint8),
    "dict": {"a": 1},
    "set": {1, 2},
    "generator": None,  # replaced per call (generators are single-use)
}


def _no_warnings(fn):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return fn()


@pytest.mark.parametrize("entry", _ENTRY_NAMES)
def test_classic_mistakes_raise_only_shapegrasp_errors(entry, fitted):
    lib, model, _, _ = fitted
    fn = _entries(lib, model)[entry]
    for label, g in CLASSIC_GARBAGE.items():
        if label == "generator":
            g = (np.float64(i) for i in range(3))
        try:
            fn(g)
        except ShapeGraspError as exc:
            assert str(exc)
        except Exception as exc:  # pragma: no cover - the failure message
            pytest.fail(f"{entry} with {label}: {type(exc).__name__}: {exc}")


@fast(400)
@given(data=st.data())
def test_random_garbage_raises_only_shapegrasp_errors(data, fitted):
    lib, model, _, _ = fitted
    entries = _entries(lib, model)
    name = data.draw(st.sampled_from(_ENTRY_NAMES), label="entry")
    g = data.draw(garbage, label="garbage")
    works_or_shapegrasp_error(entries[name], g)


def test_bad_input_errors_are_also_builtin_errors():
    # callers who know nothing of shapegrasp.errors can still catch ValueError / TypeError
    with pytest.raises(ValueError, match="contour"):
        orient(np.zeros((2, 2)))
    with pytest.raises(TypeError, match="contour"):
        orient(None)
    with pytest.raises(ValueError, match="skip_cost"):
        copap(np.ones((2, 2)), skip_cost=-1.0)
    with pytest.raises(errors.InvalidContourError, match="at most 1e"):
        orient(GOOD * 1e300)
    with pytest.raises(errors.InvalidInputError, match="n must be <="):
        resample(GOOD, 10**12)
    with pytest.raises(errors.InputTypeError, match="model must be a ShapeModel"):
        complete(SEGMENT, "ellipse")
    with pytest.raises(errors.InputTypeError, match="path"):
        load_library(None)
    with pytest.raises(errors.NotFittedError):
        ShapeLibrary().predict([GOOD])


# --------------------------------------------------------------------------------------------
# Random contours: invariances and "only ShapeGraspError"
# --------------------------------------------------------------------------------------------


@st.composite
def star_contours(draw, min_n: int = 12, max_n: int = 60):
    """A random simple (star-shaped) polygon, positive orientation, in pixel-like units."""
    n = draw(st.integers(min_n, max_n))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    c = blob(rng, n=n, k=draw(st.integers(1, 5)), amp=draw(st.floats(0.0, 0.6)))
    scale = draw(st.sampled_from([1e-3, 1.0, 10.0, 1e6]))
    # far from the origin, but not so far that float64 cannot resolve the shape
    offset = draw(st.sampled_from([0.0, 500.0, -1e4, 1e9 if scale >= 10 else 1e5]))
    return c * scale + offset


@st.composite
def similarities(draw):
    """A similarity transform (scale, angle, shift) that keeps the orientation."""
    scale = draw(st.floats(0.01, 100.0))
    angle = draw(st.floats(-math.pi, math.pi))
    shift = draw(st.tuples(st.floats(-1e4, 1e4), st.floats(-1e4, 1e4)))
    return scale, angle, shift


# any polygon: self-intersecting, collinear, repeated points, wild coordinates
any_polygons = hnp.arrays(
    np.float64,
    st.tuples(st.integers(0, 40), st.just(2)),
    elements=st.one_of(
        st.floats(-100, 100),
        st.sampled_from([0.0, 1.0, 1e-300, 1e12, -1e12, 1e99, 1e101, np.nan, np.inf]),
    ),
)


@fast(60)
@given(c=star_contours())
def test_orient_is_idempotent_and_orientation_free(c):
    a = orient(c)
    assert signed_area(a) > 0
    np.testing.assert_array_equal(orient(a), a)
    b = orient(c[::-1])
    assert signed_area(b) == pytest.approx(signed_area(a), rel=1e-9)
    np.testing.assert_array_equal(np.sort(a, axis=0), np.sort(b, axis=0))


@fast(60)
@given(c=star_contours(), t=similarities())
def test_area_and_perimeter_transform_as_they_should(c, t):
    scale, angle, shift = t
    moved = similarity(c, scale, angle, shift)
    rel = 1e-6
    assert signed_area(moved) == pytest.approx(scale**2 * signed_area(c), rel=rel)
    assert signed_area(c[::-1]) == pytest.approx(-signed_area(c), rel=1e-12)
    assert arc_length(moved) == pytest.approx(scale * arc_length(c), rel=rel)


@fast(60)
@given(c=star_contours(), n=st.integers(3, 200), start=st.integers(-100, 100))
def test_resample_shape_start_and_length(c, n, start):
    r = resample(c, n, start=start)
    assert r.shape == (n, 2) and np.all(np.isfinite(r))
    np.testing.assert_array_equal(r[0], orient(c)[start % len(orient(c))])
    # chords of the polygon are never longer than the polygon
    assert arc_length(r) <= arc_length(c) * (1 + 1e-9)


@fast(40)
@given(c=star_contours(max_n=40), t=similarities(), n=st.integers(8, 64))
def test_resample_commutes_with_similarities(c, t, n):
    c = c / np.abs(c).max() * 50  # moderate coordinates: compare to 1e-6 of the size
    scale, angle, shift = t
    a = resample(similarity(c, scale, angle, shift), n)
    b = similarity(resample(c, n), scale, angle, shift)
    np.testing.assert_allclose(a, b, atol=1e-6 * scale * 50 + 1e-9 * np.abs(shift).max())


@fast(60)
@given(a=star_contours(max_n=30), b=star_contours(max_n=30), t=similarities())
def test_procrustes_distance_is_a_shape_metric(a, b, t):
    a, b = resample(a, 30), resample(b, 30)
    d = procrustes_distance(a, b)
    assert 0.0 <= d <= math.pi / 2 + 1e-12
    assert d == pytest.approx(procrustes_distance(b, a), abs=1e-9)
    moved = similarity(a, *t)
    assert procrustes_distance(moved, a) == pytest.approx(0.0, abs=2e-6)
    assert procrustes_distance(moved, b) == pytest.approx(d, abs=2e-6)
    z = preshape(a)
    assert abs(z.sum()) < 1e-9 and np.linalg.norm(z) == pytest.approx(1.0)
    scale, angle, shift = similarity_fit(a, moved)
    assert scale == pytest.approx(t[0], rel=1e-6)


@fast(30)
@given(c=star_contours(max_n=30), ts=st.lists(similarities(), min_size=1, max_size=4))
def test_procrustes_mean_of_similar_shapes_is_the_shape(c, ts):
    c = resample(c, 24)
    shapes = np.stack([c] + [similarity(c, *t) for t in ts])
    mu = procrustes_mean(shapes)
    assert procrustes_distance(mu, c) == pytest.approx(0.0, abs=1e-6)
    v = to_tangent(shapes, mu)
    np.testing.assert_allclose(v, 0.0, atol=1e-6)
    assert procrustes_distance(from_tangent(v[0], mu), c) == pytest.approx(0.0, abs=1e-6)


costs = st.tuples(st.integers(1, 6), st.integers(1, 6)).flatmap(
    lambda nm: hnp.arrays(
        np.float64,
        nm,
        elements=st.one_of(st.floats(-5, 5), st.sampled_from([0.0, 1.0, -1e6, 1e6])),
    )
)


def _objective(cost, assignment, skip):
    matched = assignment >= 0
    rows = np.flatnonzero(matched)
    n, m = cost.shape
    return float(cost[rows, assignment[rows]].sum() + skip * (n + m - 2 * len(rows)))


def _is_cyclic_increasing(cols, m):
    if len(cols) <= 1:
        return True
    drops = int(np.sum(np.diff(cols) <= 0))
    return len(set(cols.tolist())) == len(cols) and (
        drops == 0 or (drops == 1 and cols[-1] < cols[0])
    )


@fast(100)
@given(cost=costs, skip=st.sampled_from([0.0, 0.1, 0.5, 2.0, 100.0]), roll=st.integers(0, 5))
def test_copap_solvers_agree_and_report_their_objective(cost, skip, roll):
    res = copap(cost, skip_cost=skip)
    a = res.assignment
    cols = a[a >= 0]
    assert a.shape == (cost.shape[0],)
    assert np.all((a >= -1) & (a < cost.shape[1]))
    assert _is_cyclic_increasing(cols, cost.shape[1])
    scale = 1 + np.abs(cost).sum() + skip * sum(cost.shape)
    assert res.cost == pytest.approx(_objective(cost, a, skip), abs=1e-9 * scale)
    for solver in ("all_cuts", "brute_force"):
        assert copap(cost, skip_cost=skip, solver=solver).cost == pytest.approx(
            res.cost, abs=1e-9 * scale
        )
    # the problem is cyclic in the columns: rotating them changes nothing
    rolled = copap(np.roll(cost, roll, axis=1), skip_cost=skip)
    assert rolled.cost == pytest.approx(res.cost, abs=1e-9 * scale)


@fast(30)
@given(a=star_contours(max_n=30), b=star_contours(max_n=30), t=similarities())
def test_plsd_cost_is_similarity_invariant(a, b, t):
    a, b = resample(a, 24), resample(b, 20)
    c = plsd_cost(a, b)
    assert c.shape == (24, 20) and np.all(c >= -1e-12) and np.all(np.isfinite(c))
    np.testing.assert_allclose(plsd_cost(a, similarity(b, *t)), c, atol=1e-6)
    assert np.all(np.diag(plsd_cost(a, a)) < 1e-6)


@fast(30)
@given(c=star_contours(max_n=48), t=similarities(), friction=st.sampled_from([0.2, 0.5, 1.0]))
def test_grasps_are_force_closed_and_move_with_the_object(c, t, friction):
    c = c / np.abs(c - c.mean(axis=0)).max() * 50  # (plan_grasps is scale-free; keep it tame)
    grasps = plan_grasps(c, friction=friction, top=3)
    qualities = [round(g.quality, 9) for g in grasps]
    assert qualities == sorted(qualities, reverse=True)
    for g in grasps:
        assert 0 <= g.quality <= 1
        assert is_force_closure(g.contacts, g.normals, friction)
    moved = plan_grasps(similarity(c, 1.0, t[1], t[2]), friction=friction, top=3)
    assert [round(g.quality, 6) for g in moved] == [round(q, 6) for q in qualities]


@fast(60)
@given(
    p=hnp.arrays(np.float64, (2, 2), elements=st.floats(-1e3, 1e3)),
    n=hnp.arrays(np.float64, (2, 2), elements=st.floats(-1, 1)),
    t=similarities(),
    friction=st.floats(0, 3),
)
def test_force_closure_is_invariant_under_rigid_motion_and_swap(p, n, t, friction):
    if np.any(np.hypot(n[:, 0], n[:, 1]) < 1e-3):
        return
    fc = is_force_closure(p, n, friction)
    assert is_force_closure(p[::-1], n[::-1], friction) == fc
    _, angle, shift = t
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    moved = is_force_closure(p @ rot.T + np.asarray(shift), n @ rot.T, friction)
    # (a contact exactly on a cone boundary may flip by rounding: only check clear cases)
    d = p[1] - p[0]
    if np.hypot(*d) > 1e-6:
        u = d / np.hypot(*d)
        nn = n / np.hypot(n[:, 0], n[:, 1])[:, None]
        margin = min(
            abs(math.acos(np.clip(nn[0] @ u, -1, 1)) - math.atan(friction)),
            abs(math.acos(np.clip(-nn[1] @ u, -1, 1)) - math.atan(friction)),
        )
        if margin > 1e-6:
            assert moved == fc


@fast(100)
@given(c=any_polygons)
def test_any_polygon_through_the_contour_stages(c):
    works_or_shapegrasp_error(orient, c)
    works_or_shapegrasp_error(resample, c, 16)
    works_or_shapegrasp_error(arc_length, c)
    works_or_shapegrasp_error(preshape, c)
    works_or_shapegrasp_error(plan_grasps, c, top=2)
    works_or_shapegrasp_error(correspond, c, GOOD, n_points=16)
    works_or_shapegrasp_error(correspond, GOOD, c, method="shift", allow_reflection=True)


@fast(25)
@given(c=any_polygons)
def test_any_polygon_through_the_models(c, fitted):
    lib, model, contours, _ = fitted
    works_or_shapegrasp_error(ShapeModel(n_points=16).fit, [GOOD, c])
    works_or_shapegrasp_error(lib.predict_proba, [c])
    works_or_shapegrasp_error(complete, c, model)


@fast(25)
@given(
    cs=st.lists(star_contours(max_n=40), min_size=2, max_size=4),
    method=st.sampled_from(["shift", "copap"]),
    reflection=st.booleans(),
    n_components=st.integers(0, 4),
    n_modes=st.integers(1, 2),
)
def test_models_fit_and_predict_on_random_contours(cs, method, reflection, n_components, n_modes):
    model = ShapeModel(
        n_points=16,
        n_components=n_components,
        n_modes=n_modes,
        correspondence=method,
        allow_reflection=reflection,
    ).fit(cs)
    ll = model.score_samples(cs)
    assert ll.shape == (len(cs),) and np.all(np.isfinite(ll))
    shapes = model.sample(3, rng=0)
    assert shapes.shape == (3, 16, 2) and np.all(np.isfinite(shapes))
    lib = ShapeLibrary(n_points=16, correspondence=method).fit(
        cs + [ellipse(30), ellipse(30, 30, 10)], ["x"] * len(cs) + ["e", "e"]
    )
    proba = lib.predict_proba(cs)
    assert np.all((proba >= 0) & (proba <= 1))
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)


@fast(25)
@given(k=st.integers(0, 7), t=similarities())
def test_classification_is_similarity_invariant(fitted, k, t):
    lib, _, contours, _ = fitted
    c = contours[k]
    a = lib.log_likelihoods([c])
    b = lib.log_likelihoods([similarity(c, *t)])
    np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-6)


@fast(12)
@given(seg=star_contours(max_n=40), frac=st.floats(0.3, 0.9))
def test_completion_of_random_observations(fitted, seg, frac):
    _, model, _, _ = fitted
    seg = orient(seg)
    visible = seg[: max(2, int(frac * len(seg)))]
    res = works_or_shapegrasp_error(complete, visible, model)
    if not isinstance(res, ShapeGraspError):
        assert res.contour.shape == (16, 2) and np.all(np.isfinite(res.contour))
        assert np.isfinite(res.log_likelihood) and 0 <= res.hidden_fraction <= 1


def test_bad_observations_for_completion(fitted):
    model = fitted[1]
    with pytest.raises(errors.InvalidContourError, match="crosses itself"):
        complete([np.array([[0, 0], [2, 2], [2, 0], [0, 2.0]])], model)
    with pytest.raises(errors.InvalidContourError, match="cross each other"):
        complete([np.array([[0, 0], [2, 2.0]]), np.array([[0, 2], [2, 0.0]])], model)
    with pytest.raises(errors.InvalidContourError, match="empty"):
        complete([], model)
    with pytest.raises(errors.InvalidContourError, match="at least 2 distinct"):
        complete([np.ones((4, 2))], model)
    with pytest.raises(errors.NotFittedError):
        complete(SEGMENT, ShapeModel())


masks = hnp.arrays(np.bool_, st.tuples(st.integers(1, 24), st.integers(1, 24)))


@fast(60)
@given(m=masks)
def test_random_masks_give_a_contour_or_a_clear_error(m):
    c = works_or_shapegrasp_error(contour_from_mask, m)
    if isinstance(c, ShapeGraspError):
        assert not m.any()
        assert isinstance(c, errors.InvalidImageError)
    else:
        assert signed_area(c) > 0
        # the outer boundary encloses at least the largest component's pixels
        assert signed_area(c) >= 0.5
    for cc in works_or_shapegrasp_error(contours_from_mask, m) or []:
        assert signed_area(cc) > 0


@fast(40)
@given(m=masks, dy=st.integers(0, 5), dx=st.integers(0, 5))
def test_mask_contour_moves_with_the_mask_and_polarity_is_detected(m, dy, dx):
    if not m.any():
        return
    shifted = np.pad(m, ((dy, 0), (dx, 0)))
    np.testing.assert_allclose(contour_from_mask(shifted), contour_from_mask(m) + [dx, dy])
    framed = np.pad(m, 2)  # background all around: the polarity is unambiguous
    img = (framed * 255).astype(np.uint8)
    np.testing.assert_array_equal(mask_from_image(img), framed)
    np.testing.assert_array_equal(mask_from_image(255 - img), framed)
    np.testing.assert_array_equal(mask_from_image(np.dstack([img] * 3)), framed)


def test_degenerate_masks():
    one = np.zeros((5, 5), bool)
    one[0, 0] = True  # a one-pixel mask in the corner
    assert signed_area(contour_from_mask(one)) == pytest.approx(0.5)
    assert contours_from_mask(np.zeros((3, 3), bool)) == []
    assert contours_from_labels(np.zeros((3, 3), np.int32)) == {}
    c = contour_from_mask(np.ones((1, 1), bool))  # a 1x1 all-true image
    assert signed_area(c) == pytest.approx(0.5)
    with pytest.raises(errors.InvalidImageError, match="2-D"):
        as_mask(np.zeros(5, bool))
    with pytest.raises(errors.InvalidImageError, match="uniform"):
        mask_from_image(np.ones((4, 4), bool))


def test_images_of_wrong_dtype_shape_and_channels():
    with pytest.raises(errors.InvalidImageError, match=r"\(H, W\)"):
        mask_from_image(np.zeros((4, 4, 2)))
    with pytest.raises(errors.InvalidImageError, match=r"\(H, W\)"):
        mask_from_image(np.zeros((4, 4, 3, 1)))
    with pytest.raises(errors.InputTypeError, match="complex"):
        mask_from_image(np.eye(4) * 1j)
    with pytest.raises(errors.InputTypeError, match="dtype"):
        mask_from_image(np.array([["a", "b"], ["c", "d"]]))
    with pytest.raises(errors.InvalidImageError, match="NaN"):
        mask_from_image(np.array([[0.0, np.nan], [1.0, 0.0]]))
    with pytest.raises(errors.InvalidImageError, match=r"\(H, W\)"):
        mask_from_image(np.zeros((0, 5)))
    # RGBA works (alpha dropped), 16-bit works
    rgba = np.zeros((6, 6, 4), np.uint8)
    rgba[2:4, 2:4, :3] = 255
    assert mask_from_image(rgba).sum() == 4
    assert mask_from_image((np.eye(6) * 60000).astype(np.uint16)).sum() == 6


def test_100_megapixel_arrays_are_refused_without_copying():
    # a 10 000 x 10 000 view of one byte: refused from its shape, before any conversion
    big = np.broadcast_to(np.zeros(1, np.uint8), (10_000, 10_000))
    for fn in (mask_from_image, as_mask, contour_from_mask, contours_from_mask):
        with pytest.raises(errors.InvalidImageError, match="max_pixels"):
            fn(big)
    with pytest.raises(errors.InvalidImageError, match="max_pixels"):
        mask_from_image(np.broadcast_to(np.zeros(1, np.uint8), (10_000, 10_000, 3)))
    with pytest.raises(errors.InvalidImageError, match="max_pixels"):
        contours_from_labels(np.broadcast_to(np.zeros(1, np.int32), (10_000, 10_000)))


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


@pytest.mark.parametrize("side, match", [(10_000, "max_pixels"), (20_000, "too large")])
def test_huge_image_header_refused_without_reading_pixels(tmp_path, side, match):
    # a 57-byte file whose header claims 100 (or 400) megapixels
    ihdr = struct.pack(">IIBBBBB", side, side, 8, 0, 0, 0, 0)
    p = tmp_path / "bomb-1.png"
    p.write_bytes(b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", ihdr) + _png_chunk(b"IEND", b""))
    with pytest.raises(errors.InvalidImageError, match=match):
        read_image(p)
    with pytest.raises(errors.InvalidImageError, match="bomb-1.png"):
        read_mask(p)


@pytest.fixture(scope="module")
def image_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("images")
    m = np.zeros((30, 40), np.uint8)
    m[8:22, 10:30] = 255
    files = {}
    for ext in ("png", "gif", "bmp", "tif", "jpg", "pgm"):
        f = folder / f"obj-1.{ext}"
        Image.fromarray(m).save(f)
        files[ext] = f.read_bytes()
    return files


@fast(60)
@given(data=st.data())
def test_truncated_and_corrupted_images(image_files, tmp_path_factory, data):
    ext = data.draw(st.sampled_from(sorted(image_files)), label="format")
    raw = bytearray(image_files[ext])
    how = data.draw(st.sampled_from(["truncate", "flip", "garbage"]), label="how")
    if how == "truncate":
        raw = raw[: data.draw(st.integers(0, len(raw) - 1), label="cut")]
    elif how == "flip":
        for _ in range(data.draw(st.integers(1, 8))):
            k = data.draw(st.integers(0, len(raw) - 1))
            raw[k] ^= 1 << data.draw(st.integers(0, 7))
    else:
        raw = bytearray(data.draw(st.binary(max_size=64)))
    p = tmp_path_factory.mktemp("bad") / f"obj-1.{ext}"
    p.write_bytes(bytes(raw))
    res = works_or_shapegrasp_error(read_mask, p)
    if isinstance(res, ShapeGraspError):
        assert isinstance(res, errors.InvalidImageError) and "obj-1" in str(res)
    else:  # a flip in a part the decoder ignores, or a lossy format: still a mask
        assert res.dtype == np.bool_ and res.ndim == 2


# --------------------------------------------------------------------------------------------
# Model files
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def library_bytes(fitted, tmp_path_factory):
    lib = fitted[0]
    path = tmp_path_factory.mktemp("lib") / "lib.npz"
    lib.save(path)
    return path.read_bytes()


@fast(80)
@given(data=st.data())
def test_corrupted_model_files_never_load_wrongly(library_bytes, tmp_path_factory, data, fitted):
    raw = bytearray(library_bytes)
    how = data.draw(st.sampled_from(["truncate", "flip", "garbage", "zeros"]), label="how")
    if how == "truncate":
        raw = raw[: data.draw(st.integers(0, len(raw) - 1), label="cut")]
    elif how == "flip":
        for _ in range(data.draw(st.integers(1, 4))):
            k = data.draw(st.integers(0, len(raw) - 1))
            raw[k] ^= 1 << data.draw(st.integers(0, 7))
    elif how == "zeros":
        a = data.draw(st.integers(0, len(raw) - 1))
        b = a + data.draw(st.integers(1, 64))
        raw[a:b] = bytes(len(raw[a:b]))
    else:
        raw = bytearray(data.draw(st.binary(max_size=256)))
    p = tmp_path_factory.mktemp("bad") / "lib.npz"
    p.write_bytes(bytes(raw))
    res = works_or_shapegrasp_error(load_library, p)
    if isinstance(res, ShapeGraspError):
        assert isinstance(res, errors.ModelFileError) and "lib.npz" in str(res)
    else:  # the damage hit bytes nobody reads (zip timestamps...): the library is intact
        np.testing.assert_allclose(
            res.log_likelihoods([GOOD]), fitted[0].log_likelihoods([GOOD]), rtol=1e-12
        )


def _edit(path: Path, mutate) -> None:
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    original = arrays["__header__"]
    header = json.loads(bytes(original).decode())
    new = mutate(header, arrays)
    if isinstance(new, bytes):
        arrays["__header__"] = np.frombuffer(new, dtype=np.uint8)
    elif arrays["__header__"] is original:
        arrays["__header__"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    np.savez(path, **arrays, allow_pickle=True)


@pytest.mark.parametrize(
    "mutate",
    [
        pytest.param(lambda h, a: json.dumps([h]).encode(), id="header-is-a-list"),
        pytest.param(lambda h, a: b"\xff\xfe not utf-8", id="header-not-utf8"),
        pytest.param(lambda h, a: b"[" * 100_000, id="header-nested-100k-deep"),
        pytest.param(lambda h, a: b'{"format": "shapegrasp-library"', id="header-truncated"),
        pytest.param(lambda h, a: h.update(extra=[1, 2]), id="extra-not-an-object"),
        pytest.param(lambda h, a: h.update(extra="text"), id="extra-a-string"),
        pytest.param(lambda h, a: h.update(format="other"), id="other-format"),
        pytest.param(lambda h, a: h.update(version="1"), id="version-as-string"),
        pytest.param(lambda h, a: h.pop("version"), id="no-version"),
        pytest.param(lambda h, a: h.update(params=[1, 2]), id="params-a-list"),
        pytest.param(lambda h, a: h["params"].update(bogus=1), id="params-unknown-key"),
        pytest.param(lambda h, a: h["params"].update(n_points=10**12), id="params-huge-n"),
        pytest.param(
            lambda h, a: h["params"].update(correspondence="copap", correspondence_options=[1]),
            id="params-bad-options",
        ),
        pytest.param(lambda h, a: h.update(classes="ab"), id="classes-a-string"),
        pytest.param(lambda h, a: h.update(classes=[]), id="no-classes"),
        pytest.param(lambda h, a: h["classes"][0].update(modes=[]), id="class-without-modes"),
        pytest.param(lambda h, a: h["classes"][0].update(size=float("nan")), id="size-nan"),
        pytest.param(lambda h, a: h["classes"][0].update(size=-1.0), id="size-negative"),
        pytest.param(lambda h, a: h["classes"][0].update(n_train="many"), id="n-train-text"),
        pytest.param(lambda h, a: h["classes"][1].update(label="ellipse"), id="duplicate-label"),
        pytest.param(
            lambda h, a: h["classes"][0]["modes"][0].update(weight=2.0), id="weight-above-1"
        ),
        pytest.param(
            lambda h, a: a.update(c0_class_components=np.zeros((3, 7))), id="components-shape"
        ),
        pytest.param(
            lambda h, a: a.update(c0_m0_mean=np.zeros((32, 2), np.float32)), id="mean-float32"
        ),
        pytest.param(
            lambda h, a: a.update(c0_class_variances=np.array([np.inf, 1.0, 1.0])), id="var-inf"
        ),
        pytest.param(
            lambda h, a: h["classes"][0].update(bandwidth=0.0), id="kernel-bandwidth-zero"
        ),
        pytest.param(lambda h, a: h["classes"][0].pop("bandwidth"), id="kernel-bandwidth-missing"),
        # no fit gives these: 1e308 was an OverflowError, 1e-200 NaN posteriors
        pytest.param(
            lambda h, a: h["classes"][0].update(bandwidth=1e308), id="kernel-bandwidth-huge"
        ),
        pytest.param(
            lambda h, a: h["classes"][0].update(bandwidth=1e-200), id="kernel-bandwidth-tiny"
        ),
        pytest.param(
            lambda h, a: h.update(open_world={"unknown": h["classes"][0]["label"]}),
            id="unknown-label-is-a-class",
        ),
        pytest.param(lambda h, a: h.update(model="svm"), id="model-unknown"),
        # coerced before (true -> 1.0, "0.5" -> 0.5, null -> the class "None", [] -> {})
        pytest.param(
            lambda h, a: h["classes"][0]["modes"][0].update(residual=True), id="residual-bool"
        ),
        pytest.param(
            lambda h, a: h["classes"][0]["modes"][0].update(weight="0.5"), id="weight-text"
        ),
        pytest.param(lambda h, a: h["classes"][0].update(label=None), id="label-null"),
        pytest.param(lambda h, a: h["classes"][0].update(label=5), id="label-number"),
        pytest.param(lambda h, a: h.update(params=list(h["params"].items())), id="params-pairs"),
        pytest.param(lambda h, a: h.update(extra=[]), id="extra-empty-list"),
        pytest.param(lambda h, a: h.update(open_world=[]), id="open-world-empty-list"),
        pytest.param(
            lambda h, a: h["classes"][0].update(n_train=float("inf")), id="n-train-infinity"
        ),
        # every class naming one class's arrays: each decompressed them again (600 MiB
        # from a few kB)
        pytest.param(
            lambda h, a: h["classes"][1]["modes"][0].update(
                arrays=h["classes"][0]["modes"][0]["arrays"]
            ),
            id="arrays-of-another-class",
        ),
        pytest.param(
            lambda h, a: h["classes"][1]["modes"][0].update(
                shared=h["classes"][0].get("class_mode", h["classes"][0]["modes"][0])["arrays"]
            ),
            id="shares-another-class",
        ),
        pytest.param(
            lambda h, a: a.update(__header__=np.array([{"format": 1}], dtype=object)),
            id="header-pickled",
        ),
    ],
)
def test_hand_edited_model_files_are_refused(library_bytes, tmp_path, mutate):
    path = tmp_path / "lib.npz"
    path.write_bytes(library_bytes)
    _edit(path, mutate)
    with pytest.raises(errors.ModelFileError, match="lib.npz"):
        load_library(path)


def _raw_npy(header: str) -> bytes:
    h = header.encode()
    h += b" " * (64 - (10 + len(h) + 1) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + len(h).to_bytes(2, "little") + h


@pytest.mark.parametrize(
    "member",
    [
        # a negative dimension made the declared total shrink, so that a large array after
        # it was decompressed past the bound
        "{'descr': '|u1', 'fortran_order': False, 'shape': (-1099511627776,), }",
        # an unbalanced header: numpy's tokenizer raised tokenize.TokenError (exit 1)
        "{'descr': '<f8', 'fortran_order': False, 'shape': (3, }",
    ],
    ids=["negative-shape", "unbalanced-header"],
)
def test_hostile_member_headers_are_refused(library_bytes, tmp_path, member):
    path = tmp_path / "lib.npz"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("pad.npy", _raw_npy(member))  # first: members are checked in order
        with zipfile.ZipFile(_io.BytesIO(library_bytes)) as good:
            for info in good.infolist():
                zf.writestr(info.filename, good.read(info))
    with pytest.raises(errors.ModelFileError, match="lib.npz"):
        load_library(path)


def test_model_file_paths(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_library(tmp_path)  # a folder is not a model file
    with pytest.raises(errors.InputTypeError, match="path"):
        load_library(b"lib.npz")
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    with pytest.raises(errors.ModelFileError, match="empty.npz"):
        load_library(empty)


def test_unnamed_pickled_member_is_never_unpickled(library_bytes, tmp_path):
    # a valid library plus an extra pickled member: the pickle is never unpickled, and a
    # member the header does not name is ignored
    path = tmp_path / "lib.npz"
    path.write_bytes(library_bytes)
    buf = _io.BytesIO()
    np.save(buf, np.array([{"evil": 1}], dtype=object), allow_pickle=True)
    with zipfile.ZipFile(path, "a") as zf:
        zf.writestr("payload.npy", buf.getvalue())
    lib = load_library(path)
    assert lib.classes_.tolist() == ["ellipse", "star"]


# --------------------------------------------------------------------------------------------
# Atomic writes
# --------------------------------------------------------------------------------------------


def test_atomic_write_never_replaces_what_it_was_not_asked_to(tmp_path):
    # another process creating the file between the check and the rename: its file is
    # kept and this write refused (both "won" before, the first one's file lost)
    dest = tmp_path / "lib.npz"

    def racing(tmp):
        dest.write_bytes(b"theirs")  # the other writer, meanwhile
        Path(tmp).write_bytes(b"mine")

    with pytest.raises(FileExistsError, match="--force"):
        atomic_write(dest, racing)
    assert dest.read_bytes() == b"theirs"
    assert [p.name for p in tmp_path.iterdir()] == ["lib.npz"]
    # a pipe (or a device: as root, -o /dev/null --force replaced the system's) is refused
    # even with overwrite; a link is written through, not replaced by a file
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(errors.InvalidInputError, match="not a regular file"):
        atomic_write(fifo, lambda tmp: Path(tmp).write_bytes(b"x"), overwrite=True)
    link = tmp_path / "link.npz"
    link.symlink_to(dest)
    atomic_write(link, lambda tmp: Path(tmp).write_bytes(b"new"), overwrite=True)
    assert link.is_symlink() and dest.read_bytes() == b"new"
    with pytest.raises(errors.InputTypeError, match="path must be a file path"):
        atomic_write(None, lambda tmp: None)


def _half_write_then_interrupt(real):
    def fake(target, *args, **kwargs):
        fh = open(target, "wb") if isinstance(target, (str, Path)) else target
        fh.write(b"PK\x03\x04 half a file")
        fh.flush()
        raise KeyboardInterrupt

    return fake


def test_atomic_write_contract(tmp_path):
    dest = tmp_path / "sub" / "out.bin"
    atomic_write(dest, lambda tmp: Path(tmp).write_bytes(b"one"))
    assert dest.read_bytes() == b"one"
    with pytest.raises(FileExistsError, match="--force"):
        atomic_write(dest, lambda tmp: Path(tmp).write_bytes(b"two"))
    assert dest.read_bytes() == b"one"

    def broken(tmp):
        Path(tmp).write_bytes(b"tw")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(dest, broken, overwrite=True)
    assert dest.read_bytes() == b"one"
    assert sorted(p.name for p in dest.parent.iterdir()) == ["out.bin"]


def test_interrupted_overwrite_keeps_the_old_library(fitted, tmp_path, monkeypatch):
    lib = fitted[0]
    path = tmp_path / "lib.npz"
    save_library(lib, path)
    before = path.read_bytes()
    monkeypatch.setattr(np, "savez_compressed", _half_write_then_interrupt(np.savez_compressed))
    with pytest.raises(KeyboardInterrupt):
        save_library(lib, path, overwrite=True)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["lib.npz"]
    assert load_library(path).classes_.tolist() == lib.classes_.tolist()


def test_an_interrupted_fit_leaves_the_library_as_it_was(monkeypatch):
    # fit set the classes and models first and calibrated after: Ctrl-C during the
    # calibration left a library that had worked failing every prediction ("bandwidth must
    # be finite, got nan"), and a fresh one not "not fitted"
    import shapegrasp.library._library as L
    from shapegrasp import ShapeLibrary, load_toys

    contours, labels = load_toys()
    some = [i for i, lab in enumerate(labels) if lab in ("mug", "banana") and i % 2]
    shapes, names = [contours[i] for i in some], [labels[i] for i in some]
    lib = ShapeLibrary(unknown=None).fit(shapes, names)
    before = lib.predict_proba(shapes)

    def stop(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(L, "select_library_bandwidth", stop)
    other = [i for i, lab in enumerate(labels) if lab in ("fish", "teddy", "wrench") and i % 2]
    with pytest.raises(KeyboardInterrupt):
        lib.fit([contours[i] for i in other], [labels[i] for i in other])
    assert lib.classes_.tolist() == ["banana", "mug"]
    np.testing.assert_array_equal(lib.predict_proba(shapes), before)
    fresh = ShapeLibrary(unknown=None)
    with pytest.raises(KeyboardInterrupt):
        fresh.fit(shapes, names)
    with pytest.raises(errors.NotFittedError):
        fresh.predict(shapes)


def test_interrupted_plot_save_leaves_nothing(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    from shapegrasp.plot import plot_contour, save

    ax = plot_contour(GOOD)
    target = tmp_path / "pic.png"
    save(ax, target)
    before = target.read_bytes()

    def interrupted(self, fname, **kwargs):
        Path(fname).write_bytes(b"\x89PNG half")
        raise KeyboardInterrupt

    monkeypatch.setattr(Figure, "savefig", interrupted)
    with pytest.raises(KeyboardInterrupt):
        save(ax, target)
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["pic.png"]


def test_interrupted_scene_save_keeps_old_files(tmp_path, monkeypatch):
    from shapegrasp.datasets import load_scene, make_scene

    scene = make_scene(ellipse(80), hidden_fraction=0.2, rng=3)
    folder = tmp_path / "scene"
    scene.save(folder)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}

    def interrupted(tmp):
        raise KeyboardInterrupt

    import shapegrasp.synthetic.scenes as scenes_mod

    real = scenes_mod.atomic_write

    def atomic_then_interrupt(path, write, **kw):
        return real(path, interrupted, **kw)

    monkeypatch.setattr(scenes_mod, "atomic_write", atomic_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        scene.save(folder, overwrite=True)
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
    load_scene(folder)


# --------------------------------------------------------------------------------------------
# The command line
# --------------------------------------------------------------------------------------------


def _one_error_line(capsys, status, code=2):
    err = capsys.readouterr().err
    # progress of the steps before the error is reported as "shapegrasp: <step> ..." lines
    progress = [
        ln
        for ln in err.strip().splitlines()
        if ln.startswith("shapegrasp: ") and (ln.endswith(" ...") or " done in " in ln)
    ]
    lines = [ln for ln in err.strip().splitlines() if ln not in progress]
    assert status == code, err
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def _demo_labels():
    from shapegrasp.demo import demo_scene_path

    return demo_scene_path(labels=True)


@pytest.mark.parametrize(
    "argv, match",
    [
        (["nonsense"], "invalid choice"),
        (["train"], "required"),
        (["train", "{data}", "-o", "{tmp}/l.npz", "--points", "many"], "whole number"),
        (["train", "{data}", "-o", "{tmp}/l.npz", "--points", "3"], "n_points must be >= 8"),
        (["train", "{data}", "-o", "{tmp}/l.npz", "--points", "10000000000"], "n_points must"),
        (["train", "{data}", "-o", "{tmp}/l.npz", "--components", "-1"], "n_components"),
        (["train", "{data}", "-o", "{tmp}", "--force"], "tmp"),  # output is a folder
        (["train", "{tmp}/nothing-here", "-o", "{tmp}/l.npz"], "no folder"),
        (["train", "{empty}", "-o", "{tmp}/l.npz"], "no labelled"),
        (["classify", "{tmp}/missing.npz", "x.png"], "missing.npz"),
        (["classify", "{notlib}", "{img}"], "notlib.npz"),
        (["classify", "{lib}", "{tmp}/none.png"], "none.png"),
        (["classify", "{lib}", "{truncated}"], "truncated.png"),
        (["classify", "{lib}", "{uniform}"], "uniform"),
        (["classify", "{lib}", "{tmp}"], "no image file"),
        (["retrieve", "{data}", "--skip-cost", "nan"], "skip_cost"),
        (["retrieve", "{data}", "--skip-cost", "-1"], "skip_cost"),
        # 1e17 lost the matched costs in rounding (bullseye 100 -> 84 %); with shift the
        # COPAP options were ignored, even invalid ones
        (["retrieve", "{data}", "--skip-cost", "1e17"], "skip_cost must be <= 1e+06"),
        (["retrieve", "{data}", "--method", "shift", "--skip-cost", "nan"], "options of --method"),
        (["retrieve", "{data}", "--method", "shift", "--cost", "plsd"], "options of --method"),
        (["retrieve", "{data}", "--points", "2"], "n must be >= 3"),
        (["retrieve", "{data}", "--out", "{existing}"], "--force"),
        (["evaluate", "{tmp}/nothing-here"], "no folder"),
        # every output is checked before the work (each wrote or failed after it before)
        (["classify", "{lib}", "{img}", "--plot", "{picture}"], "--force"),
        (["classify", "{lib}", "{img}", "--plot", "{img}"], "is an input"),
        (["classify", "{lib}", "{img}", "--plot", "{tmp}/p.npz"], "cannot write .npz"),
        (["classify", "{lib}", "{img}", "--plot", "{tmp}/no/p.png"], "does not exist"),
        (["retrieve", "{data}", "--plot", "{picture}"], "--force"),
        (["evaluate", "{data}", "--plot", "{picture}"], "--force"),
        (["train", "{data}", "-o", "{tmp}/same.png", "--plot", "{tmp}/same.png"], "same file"),
        (["calibrate", "{lib}", "{bad_scene}", "-o", "{tmp}/c.npz"], "must be a numeric"),
        (["grasp", "{truncated_npy}"], "not a readable array"),
        (["grasp", "{img}", "--plot", "{picture}"], "--force"),
        (["retrieve", "{one}", "--quiet"], "at least 2 shapes"),
        (["grasp", "{contour_npy}", "--object", "1"], "need a label image"),  # were ignored
        (["grasp", "{img}", "--clearance", "nan"], "--clearance is the gripper's"),
        # thresholded as a mask, only its highest label (the occluder) was planned on
        (["grasp", "{scene_labels}"], "is a label image of 4 objects: pass --object K"),
        # it said "class 'a' has 1 contour", of a class of 3
        (["evaluate", "{data}", "--folds", "2"], "with 2 folds a training fold holds 1"),
    ],
)
def test_cli_bad_input_is_one_line_and_status_2(argv, match, shapes_dir, tmp_path, capsys):
    lib = tmp_path / "lib.npz"
    contours, labels = _training_set()
    ShapeLibrary(n_points=16).fit(contours, labels).save(lib)
    empty = tmp_path / "empty"
    empty.mkdir()
    notlib = tmp_path / "notlib.npz"
    notlib.write_bytes(b"PK\x03\x04 not really")
    img = sorted(shapes_dir.glob("*.png"))[0]
    truncated = tmp_path / "truncated.png"
    truncated.write_bytes(img.read_bytes()[:60])
    uniform = tmp_path / "uniform.png"
    Image.fromarray(np.zeros((8, 8), np.uint8)).save(uniform)
    existing = tmp_path / "d.npy"
    existing.write_bytes(b"keep")
    picture = tmp_path / "old.png"
    picture.write_bytes(b"keep")
    bad_scene = tmp_path / "scene.json"
    bad_scene.write_text(json.dumps({"objects": [{"contour": [["a", "b"], [1, 0], [0, 1]]}]}))
    truncated_npy = tmp_path / "c.npy"
    np.save(truncated_npy, np.zeros((40, 2)))
    truncated_npy.write_bytes(truncated_npy.read_bytes()[:150])
    contour_npy = tmp_path / "square.npy"
    np.save(contour_npy, np.array([[0, 0], [10, 0], [10, 10], [0, 10.0]]))
    one = tmp_path / "one"
    one.mkdir()
    (one / img.name).write_bytes(img.read_bytes())
    subs = {
        "picture": picture,
        "bad_scene": bad_scene,
        "truncated_npy": truncated_npy,
        "contour_npy": contour_npy,
        "scene_labels": _demo_labels(),
        "one": one,
        "data": shapes_dir,
        "tmp": tmp_path,
        "lib": lib,
        "empty": empty,
        "notlib": notlib,
        "img": img,
        "truncated": truncated,
        "uniform": uniform,
        "existing": existing,
    }
    capsys.readouterr()
    status = main([a.format(**subs) for a in argv])
    line = _one_error_line(capsys, status)
    assert line.startswith("shapegrasp"), line
    assert match in line, line
    assert existing.read_bytes() == b"keep" and picture.read_bytes() == b"keep"


def test_cli_internal_error_is_status_1_with_a_debug_pointer(shapes_dir, monkeypatch, capsys):
    import shapegrasp.cli as cli

    def bug(args):
        raise ZeroDivisionError("a bug")

    monkeypatch.setitem(cli.COMMANDS, "evaluate", bug)
    status = main(["evaluate", str(shapes_dir)])
    line = _one_error_line(capsys, status, code=1)
    assert "internal error" in line and "--debug" in line and "ZeroDivisionError" in line
    assert main(["--debug", "evaluate", str(shapes_dir)]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and "ZeroDivisionError: a bug" in err


def test_cli_interrupted_train_keeps_the_old_library(shapes_dir, tmp_path, monkeypatch, capsys):
    out = tmp_path / "lib.npz"
    assert main(["train", str(shapes_dir), "-o", str(out), "--points", "16"]) == 0
    before = out.read_bytes()
    capsys.readouterr()
    monkeypatch.setattr(np, "savez_compressed", _half_write_then_interrupt(np.savez_compressed))
    status = main(["train", str(shapes_dir), "-o", str(out), "--points", "16", "--force"])
    line = _one_error_line(capsys, status, code=130)
    assert "interrupted" in line
    assert out.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["lib.npz"]
    assert load_library(out).classes_.tolist() == ["box", "disc"]


def test_cli_interrupted_first_train_leaves_no_file(shapes_dir, tmp_path, monkeypatch, capsys):
    out = tmp_path / "lib.npz"

    def interrupt_fit(self, *args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(ShapeLibrary, "fit", interrupt_fit)
    assert main(["train", str(shapes_dir), "-o", str(out)]) == 130
    assert list(tmp_path.iterdir()) == []


def test_cli_existing_outputs_are_kept_without_force(shapes_dir, tmp_path, capsys):
    out = tmp_path / "lib.npz"
    plot = tmp_path / "modes.png"
    plot.write_bytes(b"old picture")
    status = main(["train", str(shapes_dir), "-o", str(out), "--plot", str(plot)])
    assert "--force" in _one_error_line(capsys, status)
    assert plot.read_bytes() == b"old picture" and not out.exists()
    d = tmp_path / "d.npy"
    argv = ["retrieve", str(shapes_dir), "--method", "shift", "--points", "16", "--out", str(d)]
    assert main(argv) == 0
    first = np.load(d)
    assert first.shape == (6, 6)
    d.write_bytes(b"edited")
    assert "--force" in _one_error_line(capsys, main(argv))
    assert d.read_bytes() == b"edited"
    assert main([*argv, "--force"]) == 0
    np.testing.assert_array_equal(np.load(d), first)


def _rng_takers():
    from shapegrasp.evaluate import occlusion_benchmark
    from shapegrasp.evaluate.simulation import retrieval_simulation
    from shapegrasp.library.calibrate import stratified_folds
    from shapegrasp.synthetic.piles import make_pile, pile_from_contours
    from shapegrasp.synthetic.render import render_labels, table_image
    from shapegrasp.synthetic.toys import toy_dataset, toy_mask

    sq = np.array([[0, 0], [40, 0], [40, 30], [0, 30.0]])
    lab = np.zeros((20, 20), int)
    lab[5:10, 5:10] = 1
    return {
        "table_image": lambda r: table_image("wood", r, (20, 20)),
        "render_labels": lambda r: render_labels(lab, [(255, 0, 0)], rng=r),
        "make_pile": lambda r: make_pile(r),
        "pile_from_contours": lambda r: pile_from_contours([sq, sq * 1.2], rng=r),
        "toy_mask": lambda r: toy_mask("fish", r),
        "toy_dataset": lambda r: toy_dataset(1, rng=r),
        "stratified_folds": lambda r: stratified_folds(["a"] * 5 + ["b"] * 5, 2, rng=r),
        "occlusion_benchmark": lambda r: occlusion_benchmark(
            [sq] * 4, ["a", "a", "b", "b"], folds=2, rng=r
        ),
        "retrieval_simulation": lambda r: retrieval_simulation(None, piles=1, rng=r),
    }


@pytest.mark.parametrize("name", list(_rng_takers()))
@pytest.mark.parametrize(
    "rng, kind",
    [("abc", errors.InputTypeError), (1.5, errors.InputTypeError), (-1, errors.InvalidInputError)],
)
def test_a_bad_rng_is_named(name, rng, kind):
    # numpy's own messages ("SeedSequence expects int ...") name no argument
    with pytest.raises(kind, match="rng must be"):
        _rng_takers()[name](rng)
