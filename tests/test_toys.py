"""Tests of the procedural toy silhouettes (shapegrasp.synthetic.toys) and the bundled PNG files."""

from __future__ import annotations

import importlib
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from scipy import ndimage
from skimage.measure import label, moments_central, moments_hu, moments_normalized

ROOT = Path(__file__).resolve().parent.parent
PKG_DIR = ROOT / "python" / "shapegrasp"
DATA_DIR = PKG_DIR / "data" / "toys"

EXPECTED_CLASSES = ("bottle", "mug", "hammer", "banana", "teddy", "compass", "fish", "wrench")


def _is_ours(name: str) -> bool:
    return name == "shapegrasp" or name.startswith("shapegrasp.")


@pytest.fixture(scope="module")
def toymod() -> types.ModuleType:
    """shapegrasp.synthetic.toys, imported normally or, if the package cannot be imported (not on
    the path, or its __init__ needs the unbuilt compiled core), loaded from the source tree
    under a bare package object that is removed from sys.modules again afterwards."""
    try:
        return importlib.import_module("shapegrasp.synthetic.toys")
    except ImportError:
        pass
    saved = {k: v for k, v in sys.modules.items() if _is_ours(k)}
    for k in saved:
        del sys.modules[k]
    pkg = types.ModuleType("shapegrasp")
    pkg.__path__ = [str(PKG_DIR)]
    sys.modules["shapegrasp"] = pkg
    try:
        return importlib.import_module("shapegrasp.synthetic.toys")
    finally:
        for k in [k for k in sys.modules if _is_ours(k)]:
            del sys.modules[k]
        sys.modules.update(saved)


# ----------------------------------------------------------------------------- API


def test_classes(toymod):
    assert toymod.TOY_CLASSES == EXPECTED_CLASSES
    for name in toymod.TOY_CLASSES:
        assert name.isascii() and name.islower() and name.isalpha()


def test_mask_type_and_shape(toymod):
    mask = toymod.toy_mask("mug", 0)
    assert isinstance(mask, np.ndarray)
    assert mask.dtype == np.bool_
    assert mask.shape == (128, 128)
    assert toymod.toy_mask("mug", 0, size=96).shape == (96, 96)


def test_bad_arguments(toymod):
    with pytest.raises(ValueError, match="unknown toy class"):
        toymod.toy_mask("giraffe", 0)
    with pytest.raises(ValueError, match="unknown toy class"):
        toymod.toy_dataset(1, rng=0, classes=["mug", "Mug"])
    with pytest.raises(ValueError):
        toymod.toy_mask("mug", 0, size=32)
    with pytest.raises(ValueError):
        toymod.toy_dataset(0, rng=0)
    with pytest.raises(TypeError):
        toymod.toy_dataset(2.5, rng=0)


# ----------------------------------------------------------------------- determinism


def test_same_seed_same_masks(toymod):
    for name in toymod.TOY_CLASSES:
        assert np.array_equal(toymod.toy_mask(name, 123), toymod.toy_mask(name, 123))
    a, la = toymod.toy_dataset(2, rng=5)
    b, lb = toymod.toy_dataset(2, rng=np.random.default_rng(5))  # int seed == Generator
    assert la == lb
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def test_different_seeds_different_masks(toymod):
    for name in toymod.TOY_CLASSES:
        assert not np.array_equal(toymod.toy_mask(name, 1), toymod.toy_mask(name, 2))
        gen = np.random.default_rng(3)
        assert not np.array_equal(toymod.toy_mask(name, gen), toymod.toy_mask(name, gen))
    a, _ = toymod.toy_dataset(2, rng=1)
    b, _ = toymod.toy_dataset(2, rng=2)
    assert not any(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def test_dataset_layout(toymod):
    masks, labels = toymod.toy_dataset(3, rng=9)
    assert len(masks) == len(labels) == 3 * len(toymod.TOY_CLASSES)
    assert labels == [c for c in toymod.TOY_CLASSES for _ in range(3)]
    # order follows TOY_CLASSES; a class's masks do not depend on the other classes
    sub, sub_labels = toymod.toy_dataset(3, rng=9, classes=["wrench", "mug"])
    assert sub_labels == ["mug"] * 3 + ["wrench"] * 3
    for m, lab in zip(sub, sub_labels, strict=True):
        i = toymod.TOY_CLASSES.index(lab)
        assert any(np.array_equal(m, x) for x in masks[3 * i : 3 * i + 3])
    # and the first k masks of a class do not depend on n_per_class
    short, _ = toymod.toy_dataset(1, rng=9)
    for i, m in enumerate(short):
        assert np.array_equal(m, masks[3 * i])


# ----------------------------------------------------------------------- properties


def _check_mask(toymod, mask, size):
    assert mask.shape == (size, size) and mask.dtype == np.bool_
    assert label(mask, connectivity=2).max() == 1, "not one 8-connected component"
    m = toymod.MARGIN
    assert m >= 4
    assert not (mask[:m].any() or mask[-m:].any() or mask[:, :m].any() or mask[:, -m:].any())
    assert 0.05 <= toymod.MIN_FRACTION <= mask.mean() <= toymod.MAX_FRACTION <= 0.45


@pytest.mark.parametrize("name", EXPECTED_CLASSES)
def test_every_class_valid(toymod, name):
    gen = np.random.default_rng(1000 + EXPECTED_CLASSES.index(name))
    for _ in range(20):
        _check_mask(toymod, toymod.toy_mask(name, gen), 128)


def test_small_images_valid(toymod):
    gen = np.random.default_rng(17)
    for name in toymod.TOY_CLASSES:
        for _ in range(4):
            _check_mask(toymod, toymod.toy_mask(name, gen, size=64), 64)


def _n_holes(mask):
    _, n = ndimage.label(~mask)  # 4-connected background: outside + holes
    return n - 1


def test_holes(toymod):
    gen = np.random.default_rng(4)
    for _ in range(8):
        assert _n_holes(toymod.toy_mask("mug", gen)) == 1  # inside of the handle
        assert _n_holes(toymod.toy_mask("wrench", gen)) == 1  # the ring end
        assert _n_holes(toymod.toy_mask("banana", gen)) == 0


# ------------------------------------------------------------------------ bundled data


def _bundled(name, k):
    with Image.open(DATA_DIR / f"{name}-{k}.png") as img:
        assert img.mode == "L"
        return np.array(img)


def test_bundled_files_exist_and_are_binary(toymod):
    assert toymod.BUNDLED_SEED == 2026
    n = toymod.BUNDLED_PER_CLASS
    expected = {f"{c}-{k}.png" for c in toymod.TOY_CLASSES for k in range(1, n + 1)}
    present = {p.name for p in DATA_DIR.glob("*.png")}
    assert present == expected
    total = sum((DATA_DIR / f).stat().st_size for f in expected)
    assert total < 300_000
    for name in toymod.TOY_CLASSES:
        for k in range(1, n + 1):
            img = _bundled(name, k)
            assert img.shape == (128, 128) and img.dtype == np.uint8
            assert set(np.unique(img)) == {0, 255}
    assert (DATA_DIR / "README.md").is_file()


def test_bundled_files_reproduced(toymod):
    n = toymod.BUNDLED_PER_CLASS
    masks, labels = toymod.toy_dataset(n, rng=toymod.BUNDLED_SEED, size=toymod.BUNDLED_SIZE)
    for i, (mask, name) in enumerate(zip(masks, labels, strict=True)):
        assert np.array_equal(_bundled(name, i % n + 1) == 255, mask), f"{name}-{i % n + 1}"


def test_make_toy_data_check_byte_identical():
    script = ROOT / "tools" / "make_toy_data.py"
    res = subprocess.run(
        [sys.executable, str(script), "--check"], capture_output=True, text=True, timeout=60
    )
    assert res.returncode == 0, res.stdout + res.stderr


# ---------------------------------------------------------------- distinguishability


def _hu(mask):
    nu = moments_normalized(moments_central(mask.astype(np.float64), order=3), order=3)
    hu = moments_hu(nu)[:4]
    return np.sign(hu) * np.log10(np.abs(hu) + 1e-30)


def test_classes_distinguishable(toymod):
    """Log Hu moments + nearest class mean must beat chance (1/8) by far."""
    train, ytr = toymod.toy_dataset(20, rng=101)
    test, yte = toymod.toy_dataset(12, rng=202)
    ftr = np.array([_hu(m) for m in train])
    fte = np.array([_hu(m) for m in test])
    mu, sd = ftr.mean(axis=0), ftr.std(axis=0)
    ftr, fte = (ftr - mu) / sd, (fte - mu) / sd
    ytr, yte = np.array(ytr), np.array(yte)
    means = np.array([ftr[ytr == c].mean(axis=0) for c in toymod.TOY_CLASSES])
    dist = ((fte[:, None, :] - means[None]) ** 2).sum(axis=-1)
    pred = np.array(toymod.TOY_CLASSES)[dist.argmin(axis=1)]
    accuracy = float(np.mean(pred == yte))
    assert accuracy >= 0.6, accuracy
