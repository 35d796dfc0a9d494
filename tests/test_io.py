import io as _io
import json
import zipfile

import numpy as np
import pytest

from conftest import ellipse, star
from shapegrasp import errors
from shapegrasp.io import load_library, save_library
from shapegrasp.library import ShapeLibrary


@pytest.fixture
def library(rng):
    contours, labels = [], []
    for name, s in {"a": star(), "b": ellipse()}.items():
        for _ in range(6):
            contours.append(s * (1 + 0.02 * rng.standard_normal(s.shape)))
            labels.append(name)
    lib = ShapeLibrary(model="paper").fit(contours, labels)
    lib.extra_ = {"note": "test"}
    return lib, contours


def test_roundtrip_gives_identical_predictions(library, tmp_path):
    lib, contours = library
    path = tmp_path / "lib.npz"
    lib.save(path)
    back = ShapeLibrary.load(path)
    assert back.classes_.tolist() == lib.classes_.tolist()
    assert back.params == lib.params
    assert back.extra_ == {"note": "test"}
    np.testing.assert_array_equal(back.log_likelihoods(contours), lib.log_likelihoods(contours))


def test_refuses_to_overwrite_without_flag(library, tmp_path):
    lib, _ = library
    path = tmp_path / "lib.npz"
    path.write_bytes(b"keep me")
    with pytest.raises(FileExistsError):
        save_library(lib, path)
    assert path.read_bytes() == b"keep me"
    save_library(lib, path, overwrite=True)
    assert load_library(path).classes_.tolist() == ["a", "b"]


def test_interrupted_write_leaves_no_file(library, tmp_path, monkeypatch):
    lib, _ = library
    path = tmp_path / "lib.npz"

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez_compressed", boom)
    with pytest.raises(KeyboardInterrupt):
        save_library(lib, path)
    assert not path.exists()
    assert list(tmp_path.iterdir()) == []


def _rewrite(path, mutate):
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(bytes(arrays["__header__"]).decode())
    mutate(header, arrays)
    arrays["__header__"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    np.savez(path, **arrays)


def test_truncated_file(library, tmp_path):
    lib, _ = library
    path = tmp_path / "lib.npz"
    lib.save(path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(errors.ModelFileError):
        load_library(path)


def test_other_version_refused(library, tmp_path):
    lib, _ = library
    path = tmp_path / "lib.npz"
    lib.save(path)
    _rewrite(path, lambda h, a: h.update(version=99))
    with pytest.raises(errors.ModelFileError, match="version 99"):
        load_library(path)


@pytest.mark.parametrize(
    "mutate",
    [
        lambda h, a: h.pop("classes"),
        lambda h, a: h["classes"][0]["modes"][0].update(residual=-1.0),
        lambda h, a: h["classes"][0]["modes"][0].update(arrays="nope"),
        lambda h, a: h["params"].update(n_points="many"),
        lambda h, a: a.update(c0_m0_mean=np.zeros((3, 2))),
        lambda h, a: a.update(c0_m0_variances=np.array([np.nan, 1.0, 1.0])),
        lambda h, a: h["extra"].update(temperature=-2.0),
        lambda h, a: h["extra"].update(partial_temperature="hot"),
        lambda h, a: h["extra"].update(partial_temperature=True),
    ],
)
def test_hand_edited_files_refused(library, tmp_path, mutate):
    lib, _ = library
    path = tmp_path / "lib.npz"
    lib.save(path)
    _rewrite(path, mutate)
    with pytest.raises(errors.ModelFileError):
        load_library(path)


def test_files_without_a_partial_temperature_load_with_raw_posteriors(library, tmp_path):
    # model files written before partial posteriors had their own temperature
    lib, _ = library
    path = tmp_path / "lib.npz"
    lib.save(path)
    _rewrite(path, lambda h, a: h["extra"].pop("partial_temperature", None))
    assert load_library(path).partial_temperature_ == 1.0


def test_pickles_refused(library, tmp_path):
    lib, _ = library
    path = tmp_path / "lib.npz"
    lib.save(path)
    # replace an array by an object array: loading it would need pickle
    _rewrite(path, lambda h, a: a.update(c0_m0_mean=np.array([{"evil": 1}], dtype=object)))
    with pytest.raises(errors.ModelFileError, match="not a plain array"):
        load_library(path)


def test_not_a_model_file(tmp_path):
    p = tmp_path / "x.npz"
    p.write_text("hello")
    with pytest.raises(errors.ModelFileError):
        load_library(p)
    np.savez(tmp_path / "y.npz", a=np.zeros(3))
    with pytest.raises(errors.ModelFileError, match="header"):
        load_library(tmp_path / "y.npz")
    buf = _io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("__header__.npy", b"garbage")
    (tmp_path / "z.npz").write_bytes(buf.getvalue())
    with pytest.raises(errors.ModelFileError):
        load_library(tmp_path / "z.npz")
    with pytest.raises(FileNotFoundError):
        load_library(tmp_path / "missing.npz")


def test_exemplar_library_roundtrip_stores_shared_arrays_once(rng, tmp_path):
    contours, labels = [], []
    for name, s in {"a": star(), "b": ellipse()}.items():
        for _ in range(6):
            contours.append(s * (1 + 0.02 * rng.standard_normal(s.shape)))
            labels.append(name)
    lib = ShapeLibrary(exemplars=True).fit(contours, labels)
    path = tmp_path / "kern.npz"
    lib.save(path)
    with np.load(path) as arrays:
        assert sum(k.endswith("_components") for k in arrays.files) == 2  # one per class
    back = ShapeLibrary.load(path)
    np.testing.assert_array_equal(back.log_likelihoods(contours), lib.log_likelihoods(contours))
    for label in lib.classes_:
        a, b = lib.models_[label], back.models_[label]
        assert len(b.modes_) == 6
        assert all(m.components is b.class_mode_.components for m in b.modes_)
        np.testing.assert_array_equal(a.class_mode_.mean, b.class_mode_.mean)
        np.testing.assert_array_equal(a.mean_shape, b.mean_shape)


def test_height_options_are_stored_field_by_field(library, tmp_path):
    """A height-cost library saves its options explicitly (an options object included), so
    it computes the same descriptors after a change of defaults; it predicts the same."""
    from shapegrasp.correspond import HeightOptions

    _, contours = library
    labels = ["a"] * 6 + ["b"] * 6
    opts = {"cost": "height", "options": HeightOptions(window=7), "skip_cost": 0.3}
    lib = ShapeLibrary(correspondence="copap", correspondence_options=opts).fit(contours, labels)
    path = tmp_path / "lib.npz"
    lib.save(path)
    back = load_library(path)
    co = back.params["correspondence_options"]
    assert co == {
        "cost": "height",
        "window": 7,
        "decay": 0.25,
        "normalize": "local",
        "skip_cost": 0.3,
    }
    np.testing.assert_allclose(
        back.log_likelihoods(contours), lib.log_likelihoods(contours), rtol=1e-12
    )


def test_height_files_from_before_local_normalisation_keep_radius_units(library, tmp_path):
    _, contours = library
    labels = ["a"] * 6 + ["b"] * 6
    lib = ShapeLibrary(correspondence="copap", correspondence_options={"cost": "height"})
    lib.fit(contours, labels)
    path = tmp_path / "lib.npz"
    lib.save(path)
    # what such a file held: only the options given at training time
    _rewrite(path, lambda h, a: h["params"].update(correspondence_options={"cost": "height"}))
    co = load_library(path).params["correspondence_options"]
    assert co == {"cost": "height", "window": 10, "decay": 0.25, "normalize": "radius"}
