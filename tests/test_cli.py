import json

import numpy as np
import pytest
from PIL import Image

from shapegrasp.cli import main
from shapegrasp.datasets import toys_path


def test_demo_writes_picture_and_json(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["accuracy"] > 0.8
    for f in summary["files"]:
        assert (tmp_path / "demo" / f.split("/")[-1]).stat().st_size > 0
    with Image.open(out / "models.png") as im:
        assert im.size[0] > 300


def test_train_classify_evaluate_roundtrip(tmp_path, capsys):
    lib = tmp_path / "lib.npz"
    assert main(["train", str(toys_path()), "-o", str(lib), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert len(info["classes"]) == 8
    # refuses to overwrite without --force, keeps the file
    before = lib.read_bytes()
    assert main(["train", str(toys_path()), "-o", str(lib)]) == 2
    err = capsys.readouterr().err
    assert "--force" in err and "Traceback" not in err
    assert lib.read_bytes() == before
    assert (
        main(
            [
                "train",
                str(toys_path()),
                "-o",
                str(lib),
                "--force",
                "--plot",
                str(tmp_path / "m.png"),
            ]
        )
        == 0
    )
    assert (tmp_path / "m.png").exists()
    capsys.readouterr()
    img = sorted(toys_path().glob("mug-*.png"))[0]
    assert main(["classify", str(lib), str(img), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)["results"][0]
    assert res["label"] == "mug"
    assert main(["evaluate", str(toys_path()), "--folds", "3", "--json"]) == 0
    ev = json.loads(capsys.readouterr().out)
    for key in ("folds", "n", "classes", "accuracy", "detect_5pct", "per_class", "seconds"):
        assert key in ev
    assert ev["n"] == 96 and ev["accuracy"] > 0.8


def test_train_exemplar_library_on_the_height_cost(tmp_path, capsys):
    lib = tmp_path / "kern.npz"
    argv = ["train", str(toys_path()), "-o", str(lib), "--exemplars"]
    argv += ["--correspondence", "copap", "--cost", "height", "--json"]
    assert main(argv) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["params"]["exemplars"] is True
    assert info["params"]["correspondence_options"] == {"cost": "height"}
    img = sorted(toys_path().glob("hammer-*.png"))[0]
    assert main(["classify", str(lib), str(img), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["results"][0]["label"] == "hammer"


@pytest.mark.parametrize(
    "argv",
    [
        ["classify", "missing.npz", "x.png"],
        ["train", "no-such-folder", "-o", "x.npz"],
        ["evaluate", "no-such-folder"],
        ["train", str(toys_path()), "-o", "x.npz", "--cost", "height"],  # --cost needs copap
        ["train", str(toys_path()), "-o", "x.npz", "--exemplars", "--modes", "2"],
        ["train", str(toys_path()), "-o", "x.npz", "--cut-width", "-0.1"],
        ["evaluate", str(toys_path()), "--cut-width", "nan"],
        ["nonsense"],
        [],
    ],
)
def test_bad_input_is_one_line_exit_2(argv, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err


def test_corrupt_library_and_bad_image(tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"PK\x03\x04 truncated")
    img = tmp_path / "a.png"
    Image.fromarray((np.eye(20) * 255).astype(np.uint8)).save(img)
    assert main(["classify", str(bad), str(img)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.npz" in err[0]
