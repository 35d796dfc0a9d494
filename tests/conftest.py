"""Shared fixtures: a seeded rng, analytic shapes, the data folders, one toys library, Dask.

The expensive things are made once per session: the toys library every scene and CLI test
uses (and its file), and the local Dask cluster of every Dask test.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]


def _shared_data() -> Path:
    """The shared data folder: $SHAPEGRASP_DATA, else ``shared/data`` next to the checkout
    or next to its parent (a git worktree lives one level deeper)."""
    if os.environ.get("SHAPEGRASP_DATA"):
        return Path(os.environ["SHAPEGRASP_DATA"])
    for base in (ROOT.parent, ROOT.parent.parent):
        if (base / "shared" / "data").is_dir():
            return base / "shared" / "data"
    return ROOT.parent / "shared" / "data"


MPEG7 = _shared_data() / "mpeg7"
TABLETOP = _shared_data() / "tabletop-photos"
#: one photograph of the shared tabletop set (Object Segmentation Database subset)
TABLETOP_PHOTO = TABLETOP / "osd-subset" / "image_color" / "learn6.png"


def star(n: int = 100, arms: int = 5, depth: float = 0.4, radius: float = 50.0) -> np.ndarray:
    """A smooth star (n, 2), counter-clockwise in (x, y) maths sense = positive shoelace area."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    r = radius * (1 + depth * np.cos(arms * t))
    return np.column_stack([r * np.cos(t), r * np.sin(t)])


def ellipse(n: int = 100, a: float = 40.0, b: float = 20.0) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([a * np.cos(t), b * np.sin(t)])


def blob(rng: np.random.Generator, n: int = 100, k: int = 4, amp: float = 0.25) -> np.ndarray:
    """A random smooth star-shaped blob (Fourier radius), positive orientation."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    r = np.ones(n)
    for j in range(2, 2 + k):
        r += amp / j * rng.standard_normal() * np.cos(j * t + rng.uniform(0, 2 * np.pi))
    r = np.clip(r, 0.3, None) * 30
    return np.column_stack([r * np.cos(t), r * np.sin(t)])


def similarity(points: np.ndarray, scale: float, angle: float, shift) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return scale * points @ np.array([[c, s], [-s, c]]) + np.asarray(shift, dtype=float)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def mpeg7_dir() -> Path:
    if not MPEG7.is_dir():
        pytest.skip(f"MPEG-7 data not found at {MPEG7} (expected ../shared/data/mpeg7)")
    return MPEG7


@pytest.fixture(scope="session")
def toys():
    from shapegrasp.datasets import load_toys

    return load_toys()


@pytest.fixture(scope="module")
def shapes_dir(tmp_path_factory):
    """A tiny labelled folder: 2 classes x 3 silhouettes."""
    folder = tmp_path_factory.mktemp("shapes")
    yy, xx = np.mgrid[:40, :50]
    for k in range(3):
        disc = (xx - 25) ** 2 + (yy - 20) ** 2 <= (10 + k) ** 2
        Image.fromarray((disc * 255).astype(np.uint8)).save(folder / f"disc-{k + 1}.png")
        box = np.zeros((40, 50), np.uint8)
        box[8 : 30 + k, 10:40] = 255
        Image.fromarray(box).save(folder / f"box-{k + 1}.png")
    return folder


@pytest.fixture(scope="session")
def tabletop_photo() -> Path:
    if not TABLETOP_PHOTO.is_file():
        pytest.skip(f"tabletop photo not found at {TABLETOP_PHOTO} (set SHAPEGRASP_DATA)")
    return TABLETOP_PHOTO


def toys_training_indices(labels) -> list[int]:
    """Every toy but numbers 3, 6, 9, 12 of each class (held out: the scenes use them)."""
    return [i for i in range(len(labels)) if i % 12 % 3 != 2]


@pytest.fixture(scope="session")
def toys_library(toys):
    """A ShapeLibrary of the toys (allow_reflection, rng=0), fitted once per session.

    The same library the demo fits. Treat it as read-only.
    """
    from shapegrasp.library import ShapeLibrary

    contours, labels = toys
    keep = toys_training_indices(labels)
    return ShapeLibrary(allow_reflection=True, rng=0).fit(
        [contours[i] for i in keep], [labels[i] for i in keep]
    )


@pytest.fixture
def reuse_toys_fit(monkeypatch, toys, toys_library):
    """Make ``ShapeLibrary.fit`` of exactly :func:`toys_library`'s fit return a copy of it.

    For code under test that fits the demo's library itself (the demo, the README figures):
    a fit with the same parameters on the same shapes, in the same order, is answered from
    the session's library; any other fit runs. Yields a list that gets one True per reuse,
    so a test can assert that the code asked for exactly that fit.
    """
    import copy

    from shapegrasp.library import ShapeLibrary

    contours, labels = toys
    keep = toys_training_indices(labels)
    real_fit = ShapeLibrary.fit
    reused: list[bool] = []

    def fit(self, x, y, **kwargs):
        same = (
            self.get_params() == toys_library.get_params()
            and list(y) == [labels[i] for i in keep]
            and len(x) == len(keep)
            and all(np.array_equal(a, contours[i]) for a, i in zip(x, keep, strict=True))
        )
        if not same:
            return real_fit(self, x, y, **kwargs)
        self.__dict__.update(copy.deepcopy(toys_library.__dict__))
        reused.append(True)
        return self

    monkeypatch.setattr(ShapeLibrary, "fit", fit)
    return reused


@pytest.fixture(scope="session")
def toys_library_file(toys_library, tmp_path_factory) -> Path:
    """:func:`toys_library` saved once per session (the CLI's ``LIBRARY`` argument)."""
    path = tmp_path_factory.mktemp("library") / "toys.npz"
    toys_library.save(path)
    return path


@pytest.fixture(scope="session")
def toys_subset_dir(tmp_path_factory) -> Path:
    """Three toy classes (banana, hammer, mug), all 12 of each: a folder for the CLI."""
    from shapegrasp.datasets import toys_path

    folder = tmp_path_factory.mktemp("toys3")
    for name in ("banana", "hammer", "mug"):
        for f in sorted(toys_path().glob(f"{name}-*.png")):
            shutil.copy(f, folder / f.name)
    return folder


@pytest.fixture(scope="session")
def dask_cluster():
    """One real two-process LocalCluster (loopback only) for every Dask test.

    The dashboard takes a free port (":0"): the default 8787 may be taken on the machine.
    """
    distributed = pytest.importorskip(
        "distributed", reason='dask.distributed is not installed (pip install "shapegrasp[dask]")'
    )
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=":0",
        env={"RAYON_NUM_THREADS": "1"},  # the documented set-up: 1 Dask thread, rayon sized
    ) as cluster:
        yield cluster


@pytest.fixture(scope="session")
def dask_client(dask_cluster):
    distributed = pytest.importorskip("distributed")
    # closed before the cluster (fixture teardown runs in reverse order)
    with distributed.Client(dask_cluster, set_as_default=False) as client:
        yield client
