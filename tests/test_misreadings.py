"""Inputs that used to be misread silently now say what is wrong (#21, "silent misreadings")."""

import numpy as np
import pytest
from PIL import Image

from shapegrasp.cli import main
from shapegrasp.datasets import load_shapes
from shapegrasp.errors import InvalidInputError
from shapegrasp.evaluate import cross_validate
from shapegrasp.library import ShapeLibrary


def _disc(tmp_path, name, r):
    yy, xx = np.mgrid[:64, :64]
    img = ((xx - 32) ** 2 + (yy - 32) ** 2 < r * r).astype(np.uint8) * 255
    Image.fromarray(img).save(tmp_path / name)


def _blobs(k, rng):
    t = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    out = []
    for _ in range(k):
        r = 20 + rng.normal(0, 0.3, 60)
        out.append(np.column_stack([r * np.cos(t), r * np.sin(t)]))
    return out


def test_camera_file_names_are_not_taken_for_a_class(tmp_path):
    for i in range(1, 4):
        _disc(tmp_path, f"IMG_{i:04d}.png", 10 + i)
    with pytest.raises(InvalidInputError, match=r"IMG_0001\.png.*'IMG' would become a class"):
        load_shapes(tmp_path)
    assert main(["train", str(tmp_path), "-o", str(tmp_path / "lib.npz"), "--quiet"]) == 2


def test_ordinary_class_names_still_parse(tmp_path):
    for i in range(1, 3):
        _disc(tmp_path, f"image_of_mug-{i}.png", 10 + i)  # "image" only as a whole name
        _disc(tmp_path, f"p2-{i}.png", 12 + i)
    _, labels = load_shapes(tmp_path)
    assert sorted(set(labels)) == ["image_of_mug", "p2"]


def test_a_one_class_library_warns(rng):
    with pytest.warns(UserWarning, match="one-class library"):
        ShapeLibrary().fit(_blobs(4, rng), ["mug"] * 4)


def test_accuracy_is_not_reported_for_one_class(rng):
    with pytest.raises(InvalidInputError, match="at least 2 classes"):
        cross_validate(_blobs(6, rng), ["mug"] * 6, folds=2)


def test_the_cli_prints_a_warning_as_one_line(tmp_path, capsys):
    for i in range(1, 5):
        _disc(tmp_path, f"mug-{i}.png", 10 + i)
    assert main(["train", str(tmp_path), "-o", str(tmp_path / "lib.npz"), "--quiet"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "shapegrasp train: warning: a one-class library ('mug') gives every shape that class "
        "with posterior 1: there is nothing to compare it with"
    ]


def test_train_refuses_a_missing_output_folder_before_training(tmp_path, capsys):
    for i in range(1, 5):
        _disc(tmp_path, f"mug-{i}.png", 10 + i)
        _disc(tmp_path, f"cup-{i}.png", 14 + i)
    out = tmp_path / "no" / "such" / "lib.npz"
    assert main(["train", str(tmp_path), "-o", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "does not exist" in err and "fit" not in err
    assert not (tmp_path / "no").exists()
    assert (
        main(
            [
                "train",
                str(tmp_path),
                "-o",
                str(tmp_path / "l.npz"),
                "--plot",
                str(tmp_path),
                "--force",
                "--quiet",
            ]
        )
        == 2
    )
    assert "is a folder" in capsys.readouterr().err
