import itertools

import numpy as np
import pytest

from conftest import blob, similarity, star
from shapegrasp import errors
from shapegrasp.correspond import (
    PLSDOptions,
    copap,
    correspond,
    correspond_many,
    plsd_cost,
    plsd_descriptors,
)


def brute_force_copap(cost, skip):
    """Enumerate every cyclic order-preserving assignment straight from the definition."""
    n, m = cost.shape
    best = skip * (n + m)  # nothing matched
    for k in range(1, min(n, m) + 1):
        for rows in itertools.combinations(range(n), k):
            for cols in itertools.combinations(range(m), k):
                for r in range(k):  # cyclic rotations of the matched columns
                    cc = cols[r:] + cols[:r]
                    matched = sum(cost[i, j] for i, j in zip(rows, cc, strict=True))
                    total = matched + skip * (n + m - 2 * k)
                    best = min(best, total)
    return best


@pytest.mark.parametrize("seed", range(25))
def test_copap_matches_python_brute_force(seed):
    rng = np.random.default_rng(seed)
    n, m = rng.integers(1, 6, size=2)
    cost = rng.normal(0.5, 0.5, (n, m))
    skip = float(rng.uniform(0, 1))
    res = copap(cost, skip_cost=skip)
    assert res.cost == pytest.approx(brute_force_copap(cost, skip), abs=1e-9)
    # the reported cost is that of the returned assignment
    a = res.assignment
    matched = a >= 0
    recomputed = cost[np.flatnonzero(matched), a[matched]].sum() + skip * (
        (~matched).sum() + m - matched.sum()
    )
    assert recomputed == pytest.approx(res.cost, abs=1e-9)
    for solver in ("all_cuts", "brute_force"):
        assert copap(cost, skip_cost=skip, solver=solver).cost == pytest.approx(res.cost, abs=1e-9)


def test_copap_assignment_is_cyclic_and_injective():
    rng = np.random.default_rng(1)
    cost = rng.random((40, 37))
    a = copap(cost, skip_cost=0.2).assignment
    cols = a[a >= 0]
    assert len(set(cols.tolist())) == len(cols)
    drops = np.sum(np.diff(cols) < 0) + (cols[0] < cols[-1]) * 0
    assert drops <= 1  # one wrap point at most


def test_wildcard_rows_cost_nothing():
    rng = np.random.default_rng(2)
    cost = rng.random((10, 10)) + 0.5
    cost[3:6] = 0.0  # hidden points: may go anywhere for free
    res = copap(cost, skip_cost=10.0)
    assert np.all(res.assignment[3:6] >= 0)


def test_copap_errors():
    with pytest.raises(errors.InvalidCostError, match="not finite"):
        copap(np.array([[0.0, np.nan]]), skip_cost=1)
    with pytest.raises(errors.InvalidCostError, match="empty"):
        copap(np.zeros((0, 3)), skip_cost=1)
    with pytest.raises(errors.InvalidInputError):
        copap(np.zeros((3, 3)), skip_cost=-1)
    with pytest.raises(errors.InvalidInputError):
        copap(np.zeros((3, 3)), skip_cost=float("nan"))
    with pytest.raises(errors.InvalidCostError, match="2-D"):
        copap(np.zeros(3), skip_cost=1)
    with pytest.raises(errors.InputTypeError):
        copap(np.zeros((2, 2), complex), skip_cost=1)
    with pytest.raises(errors.InvalidCostError, match="brute"):
        copap(np.zeros((9, 9)), skip_cost=1, solver="brute_force")


def test_problems_too_large_for_memory_are_refused_before_the_core_allocates():
    # 200000 points a side asked the native core for 320 GB, whose failed allocation
    # aborted the Python process (no exception to catch)
    from shapegrasp.correspond import MAX_COPAP_POINTS, align_many, height_cost
    from shapegrasp.model import ShapeModel

    big = MAX_COPAP_POINTS + 1
    t = np.linspace(0, 2 * np.pi, big, endpoint=False)
    ring = np.column_stack([np.cos(t), np.sin(t)]) * 100
    small = ring[:: big // 50][:50]
    too_large = f"of {big} and {big} points: at most {MAX_COPAP_POINTS} each"
    with pytest.raises(errors.InvalidInputError, match=too_large):
        correspond(ring, 1.1 * ring, n_points=None)
    for cost in ("plsd", "height"):  # resampled to more points than the cap: its bound
        with pytest.raises(
            errors.InvalidInputError, match=f"n_points must be <= {MAX_COPAP_POINTS}"
        ):
            correspond(small, small, n_points=big, cost=cost)
    with pytest.raises(errors.InvalidInputError, match=too_large):
        plsd_cost(ring, ring)
    with pytest.raises(errors.InvalidInputError, match=too_large):
        height_cost(ring, ring)
    with pytest.raises(errors.InvalidInputError, match=f"of {big} and 3 points"):
        copap(np.zeros((big, 3)), skip_cost=1)
    with pytest.raises(errors.InvalidInputError, match=f"n_points must be <= {MAX_COPAP_POINTS}"):
        correspond_many([small, small], n_points=big)
    with pytest.raises(errors.InvalidInputError, match=f"n_points must be <= {MAX_COPAP_POINTS}"):
        ShapeModel(n_points=big)
    z = (ring[:, 0] + 1j * ring[:, 1])[None]
    with pytest.raises(errors.InvalidInputError, match=too_large):
        align_many(ring[None], z[0], method="copap")
    # at most the cap a side is solved: a 3 x cap problem (cheap) has its optimum
    res = copap(np.ones((3, MAX_COPAP_POINTS)), skip_cost=0.4)
    assert np.isclose(res.cost, 0.4 * (3 + MAX_COPAP_POINTS))  # skipping beats matching at 1


def test_plsd_descriptors_are_preshapes_and_invariant():
    s = blob(np.random.default_rng(3))
    d = plsd_descriptors(s)
    assert d.shape == (4, 100, 9)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0)
    np.testing.assert_allclose(d.sum(axis=-1), 0.0, atol=1e-12)
    # similarity-invariant cost: the diagonal stays zero after moving the target
    c = plsd_cost(s, similarity(s, 3.0, 1.1, (5, 7)))
    np.testing.assert_allclose(np.diag(c), 0.0, atol=1e-6)
    assert np.all(c >= 0)


def test_plsd_cost_symmetric():
    rng = np.random.default_rng(4)
    a, b = blob(rng), blob(rng, n=80)
    np.testing.assert_allclose(plsd_cost(a, b), plsd_cost(b, a).T, atol=1e-12)


def test_correspond_recovers_a_shift_under_similarity():
    base = star(120)
    target = similarity(np.roll(base, 37, axis=0), 0.5, 2.0, (100, 40))
    c = correspond(base, target, n_points=None)
    assert np.mean((c.assignment - np.arange(120)) % 120 == 37) > 0.9  # target i + 37 is source i
    assert c.matched_fraction > 0.9


def test_correspond_reflection_finds_mirror():
    rng = np.random.default_rng(5)
    s = blob(rng, amp=0.6)
    mirrored = s * np.array([-1.0, 1.0])
    plain = correspond(s, mirrored)
    refl = correspond(s, mirrored, allow_reflection=True)
    assert refl.reflected and refl.cost < plain.cost
    # resampling the target in source order then mirroring gives back the source shape
    from shapegrasp.procrustes import preshape, procrustes_distance

    z = np.conj(preshape(refl.resample_target()))
    assert procrustes_distance(z, refl.source) < 0.05


def test_resample_target_interpolates_skips():
    rng = np.random.default_rng(6)
    a = blob(rng)
    c = correspond(a, np.roll(a, 10, axis=0), skip_cost=0.01, n_points=None)
    r = c.resample_target()
    assert r.shape == (100, 2)
    # every resampled point lies on the target's boundary
    from shapegrasp.contour import resample

    dense = resample(c.target, 5000)
    d = np.min(np.linalg.norm(r[:, None] - dense[None], axis=2), axis=1)
    assert d.max() < 0.1


def test_correspond_many_equals_single_calls():
    rng = np.random.default_rng(7)
    shapes = [blob(rng) for _ in range(5)]
    batch = correspond_many(shapes[:2], shapes[2:], allow_reflection=True)
    assert batch.assignment.shape == (6, 100) and batch.pairs.shape == (6, 2)
    for k, (i, j) in enumerate(batch.pairs):
        single = correspond(shapes[i], shapes[j], allow_reflection=True)
        assert batch.cost[k] == pytest.approx(single.cost)
        np.testing.assert_array_equal(batch.assignment[k], single.assignment)
        assert batch.reflected[k] == single.reflected
    # explicit pairs, and chunking does not change the results
    again = correspond_many(shapes, pairs=[[0, 2], [1, 4]], chunk=1, allow_reflection=True)
    np.testing.assert_allclose(again.cost, batch.cost[[0, 5]])


def test_options_validation():
    with pytest.raises(errors.InvalidInputError):
        PLSDOptions(scales=())
    with pytest.raises(errors.InvalidInputError):
        PLSDOptions(scales=(0.1, 1.5))
    with pytest.raises(errors.InvalidInputError):
        PLSDOptions(distance="manhattan")
    with pytest.raises(errors.InvalidInputError):
        correspond(star(), star(), method="magic")
    with pytest.raises(errors.InvalidInputError, match="pairs"):
        correspond_many([star(), star()], pairs=[[0, 5]])


def test_global_term_is_rigid_procrustes_fit():
    # with only the global scale, cost[i, j] is the Procrustes distance between the contours
    # started at i and j (sampled at `samples` points): a function of j - i only for a shape
    # compared with itself
    s = blob(np.random.default_rng(8))
    from shapegrasp.contour import resample
    from shapegrasp.procrustes import procrustes_distance

    r = resample(s, 100)  # evenly spaced, so sample k of point i is point i - 50 + 5k
    opt = PLSDOptions(scales=(1.0,), samples=20)
    c = plsd_cost(r, r, options=opt)
    sub = np.arange(20) * 5
    expected = procrustes_distance(r[sub], np.roll(r, -15, axis=0)[sub])
    # (the chords of the resampled polygon are only nearly equal: samples fall a hair off
    # the vertices)
    assert c[0, 15] == pytest.approx(expected, abs=2e-3)


@pytest.mark.parametrize(
    "method, options",
    [("shift", {}), ("copap", {}), ("copap", {"cost": "height", "skip_cost": 0.3})],
)
def test_align_many_to_several_references_equals_one_at_a_time(method, options):
    """Aligning to r references at once (descriptors computed once) is the same as r calls."""
    from shapegrasp.contour import resample
    from shapegrasp.correspond import align_many
    from shapegrasp.procrustes import preshape

    rng = np.random.default_rng(3)
    pts = np.stack([resample(blob(rng, 200), 40) for _ in range(5)] + [resample(star(200), 40)])
    refs = preshape(pts[[0, 5]])
    z, refl, cost = align_many(pts, refs, method=method, allow_reflection=True, **options)
    assert z.shape == (2, 6, 40) and refl.shape == cost.shape == (2, 6)
    for q in range(2):
        z1, r1, c1 = align_many(pts, refs[q], method=method, allow_reflection=True, **options)
        np.testing.assert_array_equal(z[q], z1)
        np.testing.assert_array_equal(refl[q], r1)
        np.testing.assert_array_equal(cost[q], c1)
    # each reference's own contour comes back in place, at zero cost
    assert cost[0, 0] == pytest.approx(0, abs=1e-6) and cost[1, 5] == pytest.approx(0, abs=1e-6)
    with pytest.raises(errors.InvalidInputError, match="reference"):
        align_many(pts, np.ones((2, 2, 40), complex), method=method)


def test_correspond_many_on_an_executor_equals_local():
    """Blocks of pairs submitted to any executor come back in order, equal to the local run."""
    from concurrent.futures import ThreadPoolExecutor

    from shapegrasp.correspond import pairwise_distances

    rng = np.random.default_rng(3)
    shapes = [blob(rng, n=60) for _ in range(5)]
    local = correspond_many(shapes, allow_reflection=True)
    with ThreadPoolExecutor(2) as pool:
        spread = correspond_many(shapes, allow_reflection=True, chunk=3, executor=pool)
        dist = pairwise_distances(shapes, chunk=2, executor=pool)
    np.testing.assert_array_equal(spread.assignment, local.assignment)
    np.testing.assert_array_equal(spread.cost, local.cost)
    np.testing.assert_array_equal(spread.reflected, local.reflected)
    np.testing.assert_array_equal(dist, pairwise_distances(shapes))
    with pytest.raises(errors.InvalidInputError, match="not both"):
        correspond_many(shapes, client="tcp://127.0.0.1:9", executor=pool)


def test_a_process_pool_that_forks_is_refused_and_one_that_spawns_works():
    # a forked worker inherits the Rust core's thread pool without its threads: after a fit
    # in the parent, cross_validate on a default ProcessPoolExecutor() hung for ever
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    rng = np.random.default_rng(3)
    shapes = [blob(rng, n=40) for _ in range(3)]
    with ProcessPoolExecutor(1, mp_context=mp.get_context("fork")) as pool:
        with pytest.raises(errors.InvalidInputError, match="forks hangs.*spawn"):
            correspond_many(shapes, chunk=2, executor=pool)
    with ProcessPoolExecutor(1, mp_context=mp.get_context("spawn")) as pool:
        spread = correspond_many(shapes, chunk=2, executor=pool)
    np.testing.assert_array_equal(spread.cost, correspond_many(shapes).cost)


# -- the single pair in the core -----------------------------------------------------------
def _numpy_descriptor_pair(src, tgt, opt, skip, reflection):
    """The single-pair path before the core built descriptors: numpy descriptors, then the
    core's PLSD cost and COPAP, for the target and (with `reflection`) its mirror image."""
    from shapegrasp.correspond import mirror
    from shapegrasp.correspond.costs import _local_cost

    best = None
    for k, cand in enumerate([tgt, mirror(tgt)] if reflection else [tgt]):
        res = copap(_local_cost(src, cand, opt), skip_cost=skip)
        if best is None or res.cost < best[0]:
            a = res.assignment.copy()
            if k == 1:
                a[a >= 0] = len(tgt) - 1 - a[a >= 0]
            best = (res.cost, a, k == 1)
    return best


@pytest.mark.parametrize(
    "opt",
    [
        PLSDOptions(),
        PLSDOptions(samples=21, global_weight=0.5),
        PLSDOptions(scales=(0.3,), samples=5, distance="full"),
        PLSDOptions(samples=71),  # more than 64 samples: the recursive pairwise mean
    ],
)
def test_core_descriptors_and_single_pair_equal_the_numpy_path(opt):
    from shapegrasp import _core
    from shapegrasp.contour import resample

    rng = np.random.default_rng(11)
    worst = 0.0
    for trial in range(12):
        a, b = blob(rng, n=90 + trial), blob(rng, n=130)
        src, tgt = resample(a, 100), resample(b, 80 + 3 * trial)
        want = plsd_descriptors(src, opt)
        re, im = _core.plsd_descriptors(src, scales=list(opt.all_scales), samples=opt.samples)
        got = (re + 1j * im).reshape(want.shape)
        worst = max(worst, float(np.abs(got - want).max()))
        for reflection in (False, True):
            c = correspond(src, tgt, allow_reflection=reflection, n_points=None, options=opt)
            src_c, tgt_c = c.source, c.target
            cost, assign, refl = _numpy_descriptor_pair(src_c, tgt_c, opt, 0.3, reflection)
            assert c.cost == pytest.approx(cost, rel=1e-12, abs=1e-12)
            np.testing.assert_array_equal(c.assignment, assign)
            assert c.reflected == refl
    # bit for bit where numpy's complex product uses FMA (x86-64-v3); rounding elsewhere
    assert worst <= 1e-14


def test_ctrl_c_stops_a_long_native_batch_within_a_second(tmp_path):
    """SIGINT to a process inside one long native batch: KeyboardInterrupt, promptly."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    import shapegrasp

    script = tmp_path / "long_batch.py"
    script.write_text(
        "import sys\n"
        "import time\n"
        "import numpy as np\n"
        "from shapegrasp.correspond import correspond_many\n"
        "t = np.linspace(0, 2 * np.pi, 300, endpoint=False)\n"
        "shapes = [np.column_stack([(3 + np.sin(k * t)) * np.cos(t), 2 * np.sin(t)])\n"
        "          for k in (2, 3)]\n"
        "pairs = np.tile([[0, 1]], (200_000, 1))  # minutes of work in one native call\n"
        "print('started', flush=True)\n"
        "try:\n"
        "    correspond_many(shapes, pairs=pairs, n_points=300, chunk=10**6)\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted', time.monotonic(), flush=True)\n"
        "    sys.exit(3)\n"
        "sys.exit(0)\n"
    )
    env = dict(os.environ, PYTHONPATH=str(Path(shapegrasp.__file__).parents[1]))
    proc = subprocess.Popen(
        [sys.executable, str(script)], stdout=subprocess.PIPE, env=env, text=True
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "started"
        time.sleep(1.5)  # descriptors done, well inside the native batch
        assert proc.poll() is None, "the batch ended before the signal"
        # the interrupt's latency is from the signal to the KeyboardInterrupt in the child
        # (the system-wide monotonic clock): the interpreter's teardown after it is not
        # the batch's, and on a loaded machine it alone took over a second (0.1 s idle)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=60)
        code = proc.returncode
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if proc.stdout is not None:
            proc.stdout.close()
    assert code == 3, "the batch did not end with KeyboardInterrupt"
    word, stamp = out.split()
    elapsed = float(stamp) - t0
    assert word == "interrupted" and elapsed < 2.0, f"stopped {elapsed:.2f} s after Ctrl-C"
