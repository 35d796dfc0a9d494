"""Dask execution (shapegrasp.distributed): equal to the local run, survives a lost worker.

One real two-process LocalCluster (loopback only) serves the whole module.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from shapegrasp.correspond import (
    DEFAULT_SKIP_COST,
    PLSDOptions,
    correspond_many,
    pairwise_distances,
    prepare_descriptors,
    run_pair_chunks,
)
from shapegrasp.datasets import toys_path
from shapegrasp.evaluate import cross_validate
from shapegrasp.library import ShapeLibrary

pytestmark = pytest.mark.dask


def _distributed():
    return pytest.importorskip(
        "distributed", reason='dask.distributed is not installed (pip install "shapegrasp[dask]")'
    )


@pytest.fixture(scope="module")
def cluster(dask_cluster):
    return dask_cluster  # one cluster for the session (conftest.py)


@pytest.fixture(scope="module")
def client(dask_client):
    return dask_client


@pytest.fixture(scope="module")
def subset(toys):
    contours, labels = toys
    return contours[::3][:30], labels[::3][:30]


def _assert_batch_equal(a, b):
    for name in ("pairs", "assignment", "cost", "reflected"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype, name
        np.testing.assert_array_equal(x, y, err_msg=name)


def test_correspond_many_equals_local(client, subset):
    contours, _ = subset
    local = correspond_many(contours, n_points=50, chunk=100)
    remote = correspond_many(contours, n_points=50, chunk=100, client=client)
    _assert_batch_equal(local, remote)
    # sources x targets with mirror images, and explicit pairs
    kw = {"allow_reflection": True, "n_points": 50, "chunk": 40}
    local = correspond_many(contours[:12], contours[12:], **kw)
    remote = correspond_many(contours[:12], contours[12:], client=client, **kw)
    assert remote.reflected.any()
    _assert_batch_equal(local, remote)
    pairs = np.array([[3, 1], [0, 29], [7, 7], [29, 0]])
    _assert_batch_equal(
        correspond_many(contours, pairs=pairs),
        correspond_many(contours, pairs=pairs, client=client),
    )


def test_pairwise_distances_equals_local_via_address(cluster, subset, capsys):
    contours, _ = subset
    local = pairwise_distances(contours, n_points=50, chunk=64)
    capsys.readouterr()
    remote = pairwise_distances(
        contours, n_points=50, chunk=64, client=cluster.scheduler_address, progress=True
    )
    np.testing.assert_array_equal(local, remote)
    assert "copap" in capsys.readouterr().err  # the progress bar followed the futures


def test_run_pairs_stats_blocks_and_rayon_threads(client, subset):
    from shapegrasp.distributed import run_pairs

    contours, _ = subset
    opt = PLSDOptions()
    from shapegrasp.contour import resample

    desc = prepare_descriptors([resample(c, 60) for c in contours], opt, False)
    pairs = np.column_stack(np.triu_indices(len(contours), 1)).astype(np.int64)  # 435
    stats: dict = {}
    got = run_pairs(client, desc, pairs, opt, DEFAULT_SKIP_COST, 100, stats=stats)
    want = run_pair_chunks(desc, pairs, opt, DEFAULT_SKIP_COST, 100)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(g, w)
    assert stats["block_size"] == 100 and stats["blocks"] == 5
    assert len(stats["task_seconds"]) == 5 and min(stats["task_seconds"]) > 0
    assert stats["rayon_threads"] == [1]  # RAYON_NUM_THREADS reached the worker processes
    assert stats["scatter_seconds"] >= 0 and stats["wall_seconds"] > 0
    # no pairs: no cluster work, the local empty shapes
    empty = run_pairs(client, desc, pairs[:0], opt, DEFAULT_SKIP_COST, 100)
    assert [a.shape for a in empty] == [(0, 60), (0,), (0,)]


def test_cross_validate_equals_local(client, toys):
    contours, labels = toys
    local = cross_validate(contours, labels, folds=3, rng=1).to_dict()
    remote = cross_validate(contours, labels, folds=3, rng=1, client=client).to_dict()
    for d in (local, remote):
        d.pop("seconds")
    assert remote == local


def test_library_fit_equals_local(client, toys):
    contours, labels = toys
    # the class fits are what run on the cluster: the local calibration is left out
    params = {"model": "paper", "n_modes": 2, "rng": 3, "partial_temperature": 1.0}
    local = ShapeLibrary(**params).fit(contours, labels)
    remote = ShapeLibrary(**params).fit(contours, labels, client=client)
    np.testing.assert_array_equal(remote.classes_, local.classes_)
    for c in local.classes_:
        for m_local, m_remote in zip(
            local.models_[c].modes_, remote.models_[c].modes_, strict=True
        ):
            np.testing.assert_array_equal(m_local.mean, m_remote.mean)
            np.testing.assert_array_equal(m_local.variances, m_remote.variances)
    np.testing.assert_array_equal(local.predict_proba(contours), remote.predict_proba(contours))


def test_task_errors_are_raised_and_validation_is_local(client, toys):
    from shapegrasp.errors import InvalidContourError, InvalidInputError

    contours, labels = toys
    with pytest.raises(InvalidInputError, match="at least 2"):
        ShapeLibrary().fit(contours[:3], ["a", "a", "b"], client=client)
    with pytest.raises(InvalidInputError):  # bad parameters: refused before any task is sent
        cross_validate(contours, labels, folds=3, n_points=2, client=client)
    bad = list(contours)
    bad[0] = np.zeros((5, 2))  # degenerate: fails inside the fold tasks that train on it
    with pytest.raises(InvalidContourError):
        cross_validate(bad, labels, folds=3, client=client)


def test_get_client_opens_and_closes(cluster, client):
    from shapegrasp.distributed import get_client
    from shapegrasp.errors import InputTypeError

    with get_client(client) as c:
        assert c is client
    assert client.status == "running"
    with get_client(cluster.scheduler_address) as c:
        assert c is not client and sum(c.nthreads().values()) == 2
    assert c.status == "closed"
    with pytest.raises(InputTypeError), get_client(8786):
        pass


def test_unreachable_scheduler_is_a_clear_error():
    import dask

    from shapegrasp.distributed import SchedulerConnectionError, get_client

    _distributed()
    with dask.config.set({"distributed.comm.timeouts.connect": "0.5s"}):
        with (
            pytest.raises(SchedulerConnectionError, match="127.0.0.1:9"),
            get_client(
                "tcp://127.0.0.1:9"  # the discard port: nothing listens there
            ),
        ):
            pass


def test_a_peer_that_is_no_scheduler_or_a_bad_address_fails_at_once_and_cleanly():
    # a half-made client lived on in the error's traceback; at the interpreter's exit its
    # close waited 60 s and printed "Exception ignored ... TimeoutError"
    import socket

    _distributed()
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    port = server.getsockname()[1]

    def babble() -> None:  # answers every connection with bytes no scheduler sends
        while True:
            try:
                conn, _ = server.accept()
            except OSError:
                return
            conn.sendall(b"HTTP/1.1 200 OK\r\n\r\n" + bytes(range(256)) * 8)
            conn.close()

    threading.Thread(target=babble, daemon=True).start()
    try:
        for address, said in ((f"tcp://127.0.0.1:{port}", f"127.0.0.1:{port}"), ("nohost", "port")):
            run = subprocess.run(
                [sys.executable, "-m", "shapegrasp", "evaluate", str(toys_path()), "--quiet"]
                + ["--scheduler", address],
                capture_output=True,
                text=True,
                timeout=45,  # the exit's close alone took 60 s
            )
            assert run.returncode == 2, run.stderr
            assert "could not connect to a Dask scheduler" in run.stderr and said in run.stderr
            assert "Exception ignored" not in run.stderr, run.stderr
    finally:
        server.close()


def test_missing_dask_is_a_clear_error(monkeypatch):
    from shapegrasp.distributed import DaskUnavailableError, get_client

    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    with pytest.raises(DaskUnavailableError, match=r"shapegrasp\[dask\]"), get_client("x"):
        pass


def test_local_path_never_imports_dask():
    code = (
        "import shapegrasp, sys\n"
        "from shapegrasp.correspond import correspond_many, pairwise_distances\n"
        "from shapegrasp.evaluate import cross_validate\n"
        "from shapegrasp.library import ShapeLibrary\n"
        "import shapegrasp.distributed, shapegrasp.cli\n"
        "c, l = shapegrasp.load_toys()\n"
        "correspond_many(c[:4], allow_reflection=True)\n"
        "pairwise_distances(c[:5])\n"
        "cross_validate(c, l, folds=2)\n"
        "ShapeLibrary(partial_temperature=1.0).fit(c, l)\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed'))\n"
        "assert not bad, bad\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr


def _toy_folder(tmp_path, per_class=5, classes=("mug", "banana")):
    folder = tmp_path / "data"
    folder.mkdir()
    for c in classes:
        for f in sorted(toys_path().glob(f"{c}-*.png"))[:per_class]:
            shutil.copy(f, folder / f.name)
    return folder


def test_cli_retrieve_evaluate_train_with_scheduler(cluster, tmp_path, capsys):
    from shapegrasp.cli import main

    data = _toy_folder(tmp_path)
    addr = cluster.scheduler_address
    base = ["retrieve", str(data), "--json", "--out"]
    assert main([*base, str(tmp_path / "local.npy")]) == 0
    local = json.loads(capsys.readouterr().out)
    assert main([*base, str(tmp_path / "dask.npy"), "--scheduler", addr]) == 0
    remote = json.loads(capsys.readouterr().out)
    np.testing.assert_array_equal(np.load(tmp_path / "local.npy"), np.load(tmp_path / "dask.npy"))
    assert remote["pairs"] == 45 and remote["bullseye"] == local["bullseye"]

    base = ["evaluate", str(toys_path()), "--folds", "3", "--json"]
    assert main(base) == 0
    local = json.loads(capsys.readouterr().out)
    assert main([*base, "--scheduler", addr]) == 0
    remote = json.loads(capsys.readouterr().out)
    for d in (local, remote):
        d.pop("seconds")
    assert remote == local

    lib = tmp_path / "lib.npz"
    assert main(["train", str(data), "-o", str(lib), "--scheduler", addr, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["classes"] == ["banana", "mug"]
    # an address where no scheduler listens: one line on stderr, exit status 2
    import dask

    with dask.config.set({"distributed.comm.timeouts.connect": "0.5s"}):
        assert main(["retrieve", str(data), "--scheduler", "tcp://127.0.0.1:9"]) == 2
    err = capsys.readouterr().err
    assert "could not connect" in err and "Traceback" not in err


def _our_tasks(dask_scheduler, victim):
    """On the scheduler: our tasks it still knows, and how many the victim is running."""
    ws = dask_scheduler.workers.get(victim)
    known = sum(1 for k in dask_scheduler.tasks if str(k).startswith("shapegrasp-copap"))
    return known, (len(ws.processing) if ws is not None else 0)


def test_worker_killed_mid_run_loses_nothing(client, toys):
    """Kill -9 a worker while it runs blocks: the result is still complete and equal."""
    contours = toys[0][:50]  # 2500 pairs in 313 blocks of 8
    expected = correspond_many(contours, n_points=40, chunk=512)
    out: dict = {}

    def run():
        try:
            out["batch"] = correspond_many(contours, n_points=40, chunk=8, client=client)
        except BaseException as exc:  # reported by the main thread
            out["error"] = exc

    workers = sorted(client.scheduler_info()["workers"])
    victim = workers[0]
    pid = client.run(os.getpid, workers=[victim])[victim]
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 60
    while True:
        known, busy = client.run_on_scheduler(_our_tasks, victim=victim)
        if busy and 30 <= known <= 290:  # mid-run: some blocks done, most to come
            break
        assert thread.is_alive() and time.monotonic() < deadline, "never caught the run mid-way"
        time.sleep(0.01)
    os.kill(pid, signal.SIGKILL)
    thread.join(timeout=120)
    assert not thread.is_alive(), "the run did not finish after the worker was killed"
    assert "error" not in out, out.get("error")
    _assert_batch_equal(expected, out["batch"])
    assert victim not in client.scheduler_info()["workers"]
    client.wait_for_workers(2, timeout=60)  # the nanny restarted it (for any later test)


def _unaligned(a):
    """A copy of `a` on memory offset by one byte (as Dask may deliver arrays)."""
    buf = np.empty(a.nbytes + 1, dtype=np.uint8)
    out = np.frombuffer(buf.data[1:], dtype=a.dtype).reshape(a.shape)
    out[...] = a
    assert not out.flags.aligned
    return out


def test_block_task_accepts_unaligned_arrays(subset):
    from shapegrasp.contour import resample
    from shapegrasp.distributed import _solve_block

    contours, _ = subset
    opt = PLSDOptions()
    desc = prepare_descriptors([resample(c, 40) for c in contours[:6]], opt, True)
    pairs = np.column_stack(np.triu_indices(6, 1)).astype(np.int64)
    want = run_pair_chunks(desc, pairs, opt, DEFAULT_SKIP_COST, 100)
    bad = dict(desc, re=[_unaligned(a) for a in desc["re"]], im=[_unaligned(a) for a in desc["im"]])
    got = _solve_block((bad, _unaligned(pairs), opt, DEFAULT_SKIP_COST), (0, len(pairs)))
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(g, w)
