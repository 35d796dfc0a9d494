"""The Rust completion (``_core.completion_layout``, ``complete_at``, ``complete_fit``).

``complete._fit_at`` runs the layout, the fits, the correspondence refinement, the assembly
and the evidence in Rust (only the FFT ranking of offsets stays in numpy);
``tests/oracles/completion.py`` is the same algorithm in numpy. They must agree to rounding
on every observation the pipeline can produce, and bad input to the kernels must raise a
shapegrasp error, never crash.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from oracles import completion as oracle
from shapegrasp import _core
from shapegrasp import complete as C
from shapegrasp import observation as O
from shapegrasp.contour import resample
from shapegrasp.errors import CompletionError, InvalidInputError
from shapegrasp.library import ShapeLibrary

N_DENSE = 240


@pytest.fixture(scope="module")
def toys_data():
    from shapegrasp.datasets import load_toys

    return load_toys()


def _library(toys_data, **params):
    contours, labels = toys_data
    return ShapeLibrary(partial_temperature=1.0, temperature=1.0, **params).fit(contours, labels)


@pytest.fixture(scope="module")
def libraries(toys_data):
    """Default models (q = 3, n = 100), no coefficients, q = 8 on n = 150, q = 11 on 64."""
    return {
        "default": _library(toys_data),
        "q0": _library(toys_data, n_components=0),
        "q8": _library(toys_data, n_components=8, n_points=150),
        "q12n64": _library(toys_data, n_components=12, n_points=64),
    }


def _observation(rng, contour, hidden, n_segments):
    """1-3 visible segments of a contour, `hidden` of its points missing, in order."""
    dense = np.roll(resample(contour, N_DENSE), -int(rng.integers(N_DENSE)), axis=0)
    n_vis = int(round(N_DENSE * (1 - hidden)))
    visible = dense[:n_vis]
    if n_segments == 1:
        return [visible]
    # cut the visible run into pieces separated by small gaps (each piece >= 8 points)
    gap = max(2, int(0.04 * N_DENSE))
    usable = n_vis - gap * (n_segments - 1)
    if usable < 8 * n_segments:
        return [visible]
    cuts = np.sort(rng.choice(np.arange(8, usable - 7), n_segments - 1, replace=False))
    cuts = [c for i, c in enumerate(cuts) if i == 0 or c - cuts[i - 1] >= 8]
    segs, start = [], 0
    for k, c in enumerate(cuts):
        segs.append(visible[start + k * gap : c + k * gap])
        start = c
    segs.append(visible[start + len(cuts) * gap :])
    return segs


def _rust_u(segs, mode, h, n_offsets, iters, refine):
    """The final positions u of the observed points on the Rust path of `_fit_at`.

    One call per gap rule with all `n_offsets` starts; the rule whose fit has the least
    rms / |a| is the one `_fit_at` keeps.
    """
    best = None
    for rule in C._fit_gaps(segs):
        lay = _core.completion_layout(segs, n=len(mode.mean), h=h, gaps=rule)
        scores = O._offset_scores(lay.slots, lay.observed.astype(np.float64), mode.mean)
        out = _core.complete_at(
            segs,
            h=h,
            offsets=np.argsort(scores, kind="stable")[:n_offsets],
            **C._mode_arrays(mode),
            n_offsets=n_offsets,
            iters=iters,
            refine=refine,
            gaps=rule,
        )
        key = out.fit.rms / abs(out.fit.a)
        if best is None or key < best[0]:
            best = (key, out.fit.u)
    return best[1]


def _assert_same(got, want, scale, where, u=None):
    """Equal to rounding; with `u`, points where the assembly is discontinuous are excused.

    ``_assemble`` puts model point i on the observed arc when a segment's first or last
    position is <= i, and interpolates y at i along u; both jump when some u_k is i to the
    last bit (a point projected onto a vertex), so a difference of one ulp in u moves such
    a point between "observed" and "inferred" or between two observed neighbours. Points
    differing are excused only if some u_k is within 1e-9 of them (cyclically).
    """
    contour, hidden, fit, g, ev = got
    contour0, hidden0, fit0, g0, ev0 = want
    differ = (hidden != hidden0) | (np.abs(contour - contour0) > 1e-9 * scale)
    excused = 0
    if differ.any():
        assert u is not None, f"{where}: points {np.flatnonzero(differ)} differ"
        n = len(contour)
        dist = np.abs((u[None, :] - np.arange(n)[:, None] + n / 2) % n - n / 2).min(axis=1)
        bad = np.flatnonzero(differ & (dist > 1e-9))
        assert bad.size == 0, f"{where}: points {bad} differ away from any u_k"
        excused = int(differ.sum())
    assert abs(fit.a - fit0.a) <= 1e-9 * abs(fit0.a), where
    assert abs(fit.t - fit0.t) <= 1e-9 * scale, where
    np.testing.assert_allclose(fit.c, fit0.c, rtol=1e-9, atol=1e-11, err_msg=where)
    np.testing.assert_allclose(fit.z, fit0.z, rtol=0, atol=1e-11, err_msg=where)
    assert fit.rms == pytest.approx(fit0.rms, rel=1e-9, abs=1e-12 * scale), where
    cov_scale = float(np.abs(fit0.cov).max()) if fit0.cov.size else 1.0
    np.testing.assert_allclose(fit.cov, fit0.cov, rtol=0, atol=1e-9 * cov_scale, err_msg=where)
    assert fit.cov.shape == fit0.cov.shape == (len(fit0.c), len(fit0.c)), where
    if not excused:
        assert g == pytest.approx(g0, abs=1e-9), where
    assert ev == pytest.approx(ev0, rel=1e-9, abs=1e-9), where
    return excused


def _random_cases(rng, lib, contours, count):
    names = list(lib.classes_)
    for _ in range(count):
        mode = lib.models_[names[int(rng.integers(len(names)))]].modes_[0]
        contour = contours[int(rng.integers(len(contours)))]
        segs = _observation(rng, contour, rng.uniform(0.02, 0.7), int(rng.integers(1, 4)))
        segs = C.as_segments(segs)
        if rng.random() < 0.3:
            segs = C._mirror(segs)
        h = float(rng.choice([rng.uniform(0.02, 0.7), *C._H_GRID]))
        n_offsets = int(rng.choice([1, 3, 5]))
        refine = int(rng.choice([0, 1, 4, 4]))
        yield segs, mode, h, n_offsets, refine


@pytest.mark.parametrize("kind,count", [("default", 400), ("q0", 60), ("q8", 120), ("q12n64", 150)])
def test_rust_fit_equals_numpy_oracle(libraries, toys_data, kind, count):
    lib = libraries[kind]
    rng = np.random.default_rng({"default": 1, "q0": 2, "q8": 3, "q12n64": 4}[kind])
    excused = 0
    for i, (segs, mode, h, n_off, refine) in enumerate(
        _random_cases(rng, lib, toys_data[0], count)
    ):
        where = f"{kind} case {i}: {len(segs)} segments, h={h:.3f}, n_offsets={n_off}"
        scale = float(np.abs(np.vstack(segs)).max())
        got = C._fit_at(segs, mode, h, n_off, 30, refine)
        want = oracle.fit_at(segs, mode, h, n_off, 30, refine)
        u = _rust_u(segs, mode, h, n_off, 30, refine)
        excused += _assert_same(got, want, scale, where, u) > 0
    # ties at a vertex to the last bit are rare (about 1 case in 500 on coarse models)
    assert excused <= max(2, count // 50)


def test_the_grid_in_one_call_equals_one_call_per_fraction(libraries, toys_data):
    """``_fit_grid`` runs the fractions in parallel: the same fits as one at a time."""
    rng = np.random.default_rng(8)
    for segs, mode, _, n_off, refine in _random_cases(rng, libraries["default"], toys_data[0], 12):
        hs = [*C._H_GRID, float(rng.uniform(0.02, 0.7))]
        together = C._fit_grid(segs, mode, hs, n_off, 30, refine)
        for h, got in zip(hs, together, strict=True):
            alone = C._fit_at(segs, mode, h, n_off, 30, refine)
            np.testing.assert_array_equal(got[0], alone[0])
            np.testing.assert_array_equal(got[1], alone[1])
            assert got[3] == alone[3] and got[4] == alone[4]


def test_layout_equals_the_oracle(libraries, toys_data):
    """The slots, mask and counts the FFT ranking sees are those of the numpy layout."""
    rng = np.random.default_rng(6)
    for segs, mode, h, _, _ in _random_cases(rng, libraries["default"], toys_data[0], 200):
        for n, rule in itertools.product((len(mode.mean), 37), ("bridge", "equal")):
            lay = _core.completion_layout(segs, n=n, h=h, gaps=rule)
            y, obs, counts = lay.slots, lay.observed, lay.counts
            y0, obs0, counts0 = oracle.layout(segs, n, h, rule)
            np.testing.assert_array_equal(obs, obs0)
            np.testing.assert_array_equal(counts, counts0)
            scale = float(np.abs(y0).max())
            np.testing.assert_allclose(y, y0, rtol=0, atol=1e-12 * scale)


def test_few_iterations_and_no_refinement_agree(libraries, toys_data):
    """Unconverged fits (iters 1-3) follow the same path step by step."""
    lib = libraries["default"]
    rng = np.random.default_rng(4)
    for segs, mode, h, n_off, _ in _random_cases(rng, lib, toys_data[0], 20):
        scale = float(np.abs(np.vstack(segs)).max())
        for iters in (1, 3):
            got = C._fit_at(segs, mode, h, n_off, iters, 2)
            want = oracle.fit_at(segs, mode, h, n_off, iters, 2)
            u = _rust_u(segs, mode, h, n_off, iters, 2)
            _assert_same(got, want, scale, f"iters={iters}", u)


def test_complete_is_unchanged_by_the_kernel(libraries, toys_data, monkeypatch):
    """The whole completion (grid of h, secant roots, orders) picks the same answer."""
    contours, labels = toys_data
    lib = libraries["default"]
    rng = np.random.default_rng(5)
    for k in (0, 13, 40):
        segs = _observation(rng, contours[k], 0.3, 1 + k % 3)
        model = lib.models_[labels[(k + 1) % len(labels)]]
        fast = C.complete(segs, model)
        monkeypatch.setattr(C, "_fit_at", oracle.fit_at)
        monkeypatch.setattr(
            C, "_fit_grid", lambda s, m, hs, *a: [oracle.fit_at(s, m, h, *a) for h in hs]
        )
        slow = C.complete(segs, model)
        monkeypatch.undo()
        np.testing.assert_array_equal(fast.hidden, slow.hidden)
        np.testing.assert_allclose(fast.contour, slow.contour, rtol=0, atol=1e-7)
        assert fast.evidence == pytest.approx(slow.evidence, rel=1e-9)
        assert fast.log_likelihood == pytest.approx(slow.log_likelihood, rel=1e-9)
        assert fast.order == slow.order and fast.reflected == slow.reflected


# -- bad input to the kernel -------------------------------------------------------------
def _kernel_args(n=20, q=2, k=8):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    mean = (np.cos(t) + 0.5j * np.sin(t)).astype(np.complex128)
    mean /= np.linalg.norm(mean)
    basis = np.stack([np.exp(1j * (j + 2) * t) * 0.1 for j in range(q)]).astype(np.complex128)
    y = 50 * mean[:k] + (3 + 4j)
    return dict(
        y=y,
        slots=np.arange(k, dtype=np.int64),
        counts=np.array([k // 2, k - k // 2], dtype=np.int64),
        offsets=np.array([0, 1, 2], dtype=np.int64),
        mean=mean,
        basis=basis,
        prior=np.full(q, 0.01),
        residual=1e-4,
        n_offsets=3,
        iters=30,
        refine=4,
    )


def _run(**changes):
    args = _kernel_args()
    args.update(changes)
    return _core.complete_fit(**args)


def test_kernel_runs_on_the_reference_arguments():
    fit = _run()
    assert isinstance(fit.a, complex) and isinstance(fit.t, complex)
    assert fit.c.shape == (2,) and fit.z.shape == (20,) and fit.u.shape == (8,)
    assert fit.cov.shape == (2, 2) and fit.z.dtype == np.complex128 and np.isfinite(fit.rms)
    assert abs(fit.a) == pytest.approx(50, rel=1e-3)
    # no coefficients at all
    fit = _run(basis=np.zeros((0, 20), np.complex128), prior=np.zeros(0))
    assert fit.c.shape == (0,) and fit.cov.shape == (0, 0)


nan_y = _kernel_args()["y"].copy()
nan_y[2] = np.nan
inf_mean = _kernel_args()["mean"].copy()
inf_mean[5] = np.inf + 0j


@pytest.mark.parametrize(
    "changes,match",
    [
        ({"y": nan_y}, r"y\[2\] is not finite"),
        ({"mean": inf_mean}, r"mean\[5\] is not finite"),
        ({"basis": np.zeros((2, 19), np.complex128)}, "basis has shape"),
        ({"basis": np.zeros((3, 20), np.complex128)}, "basis has shape"),
        ({"prior": np.array([0.01, 0.0])}, r"prior\[1\] must be finite and > 0"),
        ({"prior": np.array([0.01, np.nan])}, r"prior\[1\]"),
        ({"residual": 0.0}, "residual must be finite and > 0"),
        ({"residual": float("inf")}, "residual"),
        ({"slots": np.arange(7, dtype=np.int64)}, "7 slots given for 8"),
        ({"slots": np.arange(8, dtype=np.int64) - 1}, r"slots\[0\] = -1 is negative"),
        ({"slots": np.arange(8, dtype=np.int64) + 13}, r"slots\[7\] = 20 is outside 0..20"),
        ({"counts": np.array([4, 5], dtype=np.int64)}, "sum to 9"),
        ({"counts": np.array([-1, 9], dtype=np.int64)}, "negative"),
        ({"offsets": np.array([20], dtype=np.int64)}, r"offsets\[0\] = 20 is outside"),
        ({"offsets": np.zeros(0, dtype=np.int64)}, "no offsets"),
        ({"n_offsets": 0}, "n_offsets must be >= 1"),
        ({"iters": -1}, "iters = -1 is negative"),
        ({"refine": -3}, "refine = -3 is negative"),
        (
            {
                "y": np.zeros(0, np.complex128),
                "slots": np.zeros(0, np.int64),
                "counts": np.zeros(0, np.int64),
            },
            "0 observed points",
        ),
        (
            {
                "y": np.array([1 + 1j]),
                "slots": np.zeros(1, np.int64),
                "counts": np.ones(1, np.int64),
            },
            "at least 2",
        ),
        (
            {
                "mean": np.array([1, 1j], np.complex128),
                "basis": np.zeros((2, 2), np.complex128),
                "slots": np.zeros(8, np.int64),
                "offsets": np.zeros(1, np.int64),
            },
            "at least 3 are needed",
        ),
        ({"y": np.full(8, 3 + 4j)}, "degenerated"),
        ({"y": _kernel_args()["y"] * 1e300}, "not finite|degenerated|overflows"),
    ],
)
def test_kernel_bad_input_raises_a_clear_error(changes, match):
    with pytest.raises(CompletionError, match=match):
        _run(**changes)


def _segment_args():
    mode_args = _kernel_args()
    t = np.linspace(0, 1.5 * np.pi, 30)
    seg = np.column_stack([40 * np.cos(t), 20 * np.sin(t)])
    return dict(
        segments=[seg],
        h=0.25,
        offsets=np.array([0, 1, 2], dtype=np.int64),
        mean=mode_args["mean"],
        basis=mode_args["basis"],
        prior=mode_args["prior"],
        residual=mode_args["residual"],
        weight=1.0,
        n_offsets=3,
        iters=30,
        refine=4,
    )


def _run_at(**changes):
    args = _segment_args()
    args.update(changes)
    return _core.complete_at(args.pop("segments"), **args)


def _layout(segments, n, h, gaps="bridge"):
    return _core.completion_layout(segments, n=n, h=h, gaps=gaps)


def test_complete_at_runs_on_the_reference_arguments():
    out = _run_at()
    assert out.contour.shape == (20,) and out.hidden.dtype == np.bool_ and out.hidden.any()
    assert 0 < out.inferred_fraction < 1 and np.isfinite(out.evidence)
    lay = _layout(_segment_args()["segments"], 20, 0.25)
    assert lay.slots.shape == lay.observed.shape == (20,) and lay.counts.tolist() == [15]


seg0 = _segment_args()["segments"][0]


@pytest.mark.parametrize(
    "changes,match",
    [
        ({"segments": []}, "no segments"),
        ({"segments": [seg0[:1]]}, r"segments\[0\] has 1 points"),
        ({"segments": [np.vstack([seg0[:3], [[np.nan, 0.0]]])]}, r"segments\[0\]\[3\] is not"),
        ({"segments": [np.zeros((5, 2))]}, "length 0"),
        ({"segments": [np.zeros((5, 3))]}, r"shape \(5, 3\)"),
        ({"segments": [seg0[i : i + 2] for i in range(0, 22, 2)]}, "11 segments need"),
        ({"h": float("nan")}, "hidden fraction NaN is not finite"),
        ({"weight": -1.0}, "weight must be finite"),
        ({"mean": inf_mean}, r"mean\[5\] is not finite"),
        ({"offsets": np.array([-2], dtype=np.int64)}, "negative"),
        ({"n_offsets": 0}, "n_offsets"),
    ],
)
def test_complete_at_bad_input_raises_a_clear_error(changes, match):
    with pytest.raises(CompletionError, match=match):
        _run_at(**changes)
    if set(changes) <= {"segments", "h"}:  # the layout alone checks the same
        args = _segment_args() | changes
        with pytest.raises(CompletionError, match=match):
            _layout(args["segments"], 20, args["h"])


def test_unknown_gap_rule_is_an_input_error():
    with pytest.raises(InvalidInputError, match="gaps must be 'bridge' or 'equal', got 'longest'"):
        _run_at(gaps="longest")
    with pytest.raises(InvalidInputError, match="gaps must be"):
        _layout(_segment_args()["segments"], 20, 0.25, "longest")


def test_equal_gap_rule_reaches_the_kernel():
    """Two segments: the kernel's fit differs between the rules, one segment: it does not."""
    seg = _segment_args()["segments"][0]
    two = [seg[:12], seg[16:]]
    bridge, equal = _run_at(segments=two), _run_at(segments=two, gaps="equal")
    assert not np.array_equal(bridge.fit.u, equal.fit.u)  # the observed points' positions
    one, ref = _run_at(gaps="equal"), _run_at()
    assert np.array_equal(one.contour, ref.contour) and one.evidence == ref.evidence


def test_huge_counts_mean_no_limit():
    """n_offsets, iters, refine beyond int64 are accepted as numpy's range() accepts them."""
    ref = _run()
    huge = _run(n_offsets=2**1100, iters=2**1100, refine=2**70)
    assert huge.a == ref.a and np.array_equal(huge.u, ref.u)
    with pytest.raises(CompletionError, match="iters is negative"):
        _run(iters=-(2**1100))
    with pytest.raises(CompletionError, match="at most"):
        _layout(_segment_args()["segments"], 2**1100, 0.3)


def test_kernel_wrong_types_raise_not_crash():
    with pytest.raises(TypeError):
        _run(slots=np.arange(8, dtype=np.float64))
    with pytest.raises(TypeError):
        _run(y=np.zeros(8))  # real, not complex
    with pytest.raises(TypeError):
        _run(iters=3.5)
    with pytest.raises(ValueError, match="contiguous"):
        _run(y=np.repeat(_kernel_args()["y"], 2)[::2])


def test_fit_at_rejects_a_corrupt_mode(libraries, toys_data):
    import dataclasses

    lib = libraries["default"]
    mode = lib.models_[lib.classes_[0]].modes_[0]
    segs = C.as_segments(_observation(np.random.default_rng(0), toys_data[0][0], 0.3, 1))
    mean = mode.mean.copy()
    mean[7] = np.nan
    bad = dataclasses.replace(mode, mean=mean)
    with pytest.raises(InvalidInputError, match=r"mean\[7\] is not finite"):
        C._fit_at(segs, bad, 0.3, 3, 30)
