"""The scripts in examples/ run as documented and write what they say."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

from PIL import Image

ROOT = Path(__file__).resolve().parents[1]


def test_readme_figures_writes_both_pictures(tmp_path, monkeypatch, reuse_toys_fit):
    # run as a script (``__main__``, its own argv) in this process, so that its fit of the
    # demo's library is answered by the session's one (checked to be exactly that fit)
    script = ROOT / "examples" / "readme_figures.py"
    monkeypatch.setattr(sys, "argv", [str(script), str(tmp_path)])
    monkeypatch.chdir(tmp_path)
    runpy.run_path(str(script), run_name="__main__")
    assert reuse_toys_fit == [True]
    for name in ("models.png", "completion.png"):
        with Image.open(tmp_path / name) as im:
            assert im.format == "PNG"
            assert min(im.size) > 200  # a figure, not an empty canvas


def test_readme_figures_help_writes_nothing(tmp_path, monkeypatch, capsys):
    # `--help` was taken for the output folder: a folder named "--help" got both pictures
    import pytest

    script = ROOT / "examples" / "readme_figures.py"
    monkeypatch.setattr(sys, "argv", [str(script), "--help"])
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as stop:
        runpy.run_path(str(script), run_name="__main__")
    assert stop.value.code == 0 and "out_dir" in capsys.readouterr().out
    assert list(tmp_path.iterdir()) == []
