"""The scripts in examples/ run as documented and write what they say."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from PIL import Image

ROOT = Path(__file__).resolve().parents[1]


def test_readme_figures_writes_both_pictures(tmp_path):
    script = ROOT / "examples" / "readme_figures.py"
    run = subprocess.run(
        [sys.executable, "-W", "error", str(script), str(tmp_path)],
        cwd=tmp_path,
        env=dict(os.environ, MPLBACKEND="Agg"),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    for name in ("models.png", "completion.png"):
        with Image.open(tmp_path / name) as im:
            assert im.format == "PNG"
            assert min(im.size) > 200  # a figure, not an empty canvas
