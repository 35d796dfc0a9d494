"""Write the bundled toy silhouettes to python/shapegrasp/data/toys/.

Usage (from anywhere; the repository layout is found from this file's location)::

    python3 tools/make_toy_data.py            # (re)write the PNG files
    python3 tools/make_toy_data.py --check    # only verify that the files are up to date

The files are ``<class>-<k>.png`` for every class of ``shapegrasp.synthetic.toys.TOY_CLASSES`` and
k = 1..12 (MPEG-7 naming, not zero-padded): 8-bit greyscale, 128 x 128, 0 = background,
255 = object. They are ``toy_dataset(12, rng=2026, size=128)`` in order, so re-running the
script reproduces them byte for byte. Needs only numpy, scipy, scikit-image and pillow; the
compiled core of shapegrasp need not be built.
"""

from __future__ import annotations

import argparse
import importlib
import io
import sys
import types
from pathlib import Path

import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parent.parent
PKG_DIR = ROOT / "python" / "shapegrasp"
OUT_DIR = PKG_DIR / "data" / "toys"


def load_toys() -> types.ModuleType:
    """Import shapegrasp.synthetic.toys from this checkout, without needing the compiled core."""
    sys.path.insert(0, str(PKG_DIR.parent))
    try:
        return importlib.import_module("shapegrasp.synthetic.toys")
    except ImportError:
        # the package __init__ may import the (unbuilt) Rust extension: load the pure
        # Python submodules under a bare package object instead
        for name in [m for m in sys.modules if m == "shapegrasp" or m.startswith("shapegrasp.")]:
            del sys.modules[name]
        pkg = types.ModuleType("shapegrasp")
        pkg.__path__ = [str(PKG_DIR)]
        sys.modules["shapegrasp"] = pkg
        return importlib.import_module("shapegrasp.synthetic.toys")


def png_bytes(mask: np.ndarray) -> bytes:
    """Encode a boolean mask as an 8-bit greyscale PNG (0 / 255)."""
    img = Image.fromarray(np.where(mask, 255, 0).astype(np.uint8))
    assert img.mode == "L"
    buf = io.BytesIO()
    img.save(buf, format="PNG", optimize=True)
    return buf.getvalue()


def expected_files() -> dict[str, bytes]:
    """File name -> PNG bytes of the whole bundled set."""
    toys = load_toys()
    n = toys.BUNDLED_PER_CLASS
    masks, labels = toys.toy_dataset(n, rng=toys.BUNDLED_SEED, size=toys.BUNDLED_SIZE)
    files: dict[str, bytes] = {}
    for i, (mask, name) in enumerate(zip(masks, labels, strict=True)):
        k = i % n + 1
        files[f"{name}-{k}.png"] = png_bytes(mask)
    return files


def main(argv: list[str] | None = None) -> int:
    """Write (or with ``--check`` verify) the bundled files; return the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--check", action="store_true", help="verify the files instead of writing them"
    )
    args = parser.parse_args(argv)
    files = expected_files()
    if args.check:
        stale = [
            name
            for name, data in files.items()
            if not (OUT_DIR / name).is_file() or (OUT_DIR / name).read_bytes() != data
        ]
        if stale:
            print(f"{len(stale)} of {len(files)} files missing or out of date: {stale[:5]} ...")
            return 1
        print(f"all {len(files)} files in {OUT_DIR} are up to date")
        return 0
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        (OUT_DIR / name).write_bytes(data)
    total = sum(len(d) for d in files.values())
    print(f"wrote {len(files)} files, {total} bytes in all, to {OUT_DIR}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
