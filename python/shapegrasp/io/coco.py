"""COCO-style masks: run-length encoding (compressed and uncompressed) and polygons.

Adapters layer, used by :func:`shapegrasp.io.frames.read_masks`. A small decoder of COCO's RLE
(column-major runs, starting with a run of background; the compressed form codes each run,
after the third as the difference to the run two before, in 5-bit groups of the characters
48..111), so pycocotools is not needed; :func:`encode_rle` writes what
``pycocotools.mask.encode`` writes.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._files import read_json
from ..contour import MAX_PIXELS, polygon_mask
from ..errors import InvalidImageError, InvalidInputError

__all__ = ["encode_rle", "decode_rle", "read_coco_masks"]


def encode_rle(mask: Any) -> dict[str, Any]:
    """COCO's compressed RLE of a boolean mask (what ``pycocotools.mask.encode`` writes).

    Parameters
    ----------
    mask : (H, W) array_like of bool

    Returns
    -------
    rle : dict
        ``{"size": [H, W], "counts": str}``: run lengths of the mask read column by column
        (column-major), starting with a run of False, in COCO's 6-bit character code.

    Examples
    --------
    >>> import numpy as np
    >>> rle = encode_rle(np.eye(3, dtype=bool))
    >>> rle["size"], bool((decode_rle(rle) == np.eye(3, dtype=bool)).all())
    ([3, 3], True)
    """
    m = np.asarray(mask, dtype=bool)
    if m.ndim != 2:
        raise InvalidImageError(f"mask must be (H, W), got shape {m.shape}")
    flat = m.ravel(order="F")
    edges = np.flatnonzero(np.diff(flat.astype(np.int8))) + 1
    bounds = np.concatenate([[0], edges, [flat.size]])
    counts = np.diff(bounds).tolist()
    if flat.size and flat[0]:
        counts = [0, *counts]
    out = []
    for i, c in enumerate(counts):
        x = c - counts[i - 2] if i > 2 else c
        while True:
            ch = x & 0x1F
            x >>= 5
            more = x != -1 if ch & 0x10 else x != 0
            out.append(chr(48 + (ch | 0x20 if more else ch)))
            if not more:
                break
    return {"size": [int(m.shape[0]), int(m.shape[1])], "counts": "".join(out)}


def _counts_from_string(s: str, what: str) -> list[int]:
    counts: list[int] = []
    i = 0
    while i < len(s):
        x, k, more = 0, 0, True
        while more:
            if i >= len(s):
                raise InvalidInputError(f"{what}: RLE counts string ends inside a number")
            c = ord(s[i]) - 48
            if not 0 <= c < 64:
                raise InvalidInputError(f"{what}: RLE counts has a character outside COCO's code")
            x |= (c & 0x1F) << (5 * k)
            more = bool(c & 0x20)
            i += 1
            k += 1
            if not more and c & 0x10:
                x |= -1 << (5 * k)
        if len(counts) > 2:
            x += counts[-2]
        counts.append(x)
    return counts


def decode_rle(rle: Any, *, name: str = "rle") -> NDArray[np.bool_]:
    """The boolean mask of a COCO RLE (compressed string or uncompressed list counts).

    Parameters
    ----------
    rle : dict
        ``{"size": [H, W], "counts": str or list of int}``.
    name : str
        The argument's name in error messages.

    Returns
    -------
    mask : (H, W) ndarray of bool
    """
    if not isinstance(rle, dict) or "size" not in rle or "counts" not in rle:
        raise InvalidInputError(f"{name}: an RLE needs 'size' [H, W] and 'counts'")
    try:
        h, w = (int(v) for v in rle["size"])
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name}: RLE 'size' must be [H, W]") from None
    if h < 0 or w < 0 or h * w > MAX_PIXELS:
        raise InvalidInputError(f"{name}: RLE size {[h, w]} is not a usable image size")
    counts = rle["counts"]
    if isinstance(counts, bytes):
        counts = counts.decode("ascii", errors="replace")
    if isinstance(counts, str):
        runs = _counts_from_string(counts, name)
    elif isinstance(counts, list) and all(
        isinstance(c, int) and not isinstance(c, bool) for c in counts
    ):
        runs = counts
    else:
        raise InvalidInputError(f"{name}: RLE 'counts' must be a string or a list of integers")
    r = np.asarray(runs, dtype=np.int64)
    if np.any(r < 0) or int(r.sum()) != h * w:
        raise InvalidInputError(
            f"{name}: RLE runs sum to {int(r.sum())} pixels (or are negative), "
            f"but its size {h}x{w} has {h * w}"
        )
    values = np.arange(len(r)) % 2 == 1
    return np.repeat(values, r).reshape((h, w), order="F")


def read_coco_masks(
    p: Path,
    shape: tuple[int, int],
    *,
    image_id: Any = None,
    max_masks: int = 4096,
    file_name: str | None = None,
) -> tuple[NDArray[np.bool_], NDArray[np.float64] | None]:
    """Masks (N, H, W) and scores (N,) or None of a COCO-style annotation file.

    See :func:`shapegrasp.io.frames.read_masks` for the format and the errors. Without
    `image_id`, a file of several images' annotations is read for the image whose
    ``images[].file_name`` has the base name of `file_name` (the frame being analysed).
    """
    what = f"masks {p}"
    data = read_json(p, what)
    if isinstance(data, dict):
        anns = data.get("annotations", [data] if "segmentation" in data else None)
    else:
        anns = data
    if not isinstance(anns, list) or not all(isinstance(a, dict) for a in anns):
        raise InvalidInputError(
            f"{what}: expected COCO annotations (a list, or a dict with 'annotations')"
        )
    ids = {json.dumps(a.get("image_id")) for a in anns}
    if image_id is None and len(ids) > 1 and file_name and isinstance(data, dict):
        listed = data.get("images")
        images: list[Any] = listed if isinstance(listed, list) else []
        base = Path(file_name).name
        named = [
            i.get("id")
            for i in images
            if isinstance(i, dict) and Path(str(i.get("file_name", ""))).name == base
        ]
        if len(named) == 1:
            image_id = named[0]
    if image_id is not None:
        anns = [a for a in anns if a.get("image_id") == image_id]
        if not anns:
            raise InvalidInputError(
                f"{what}: no annotation of image_id {image_id!r} (the file has image_id "
                f"{', '.join(sorted(ids)[:5])}{'...' if len(ids) > 5 else ''})"
            )
    if image_id is None and len(ids) > 1:
        raise InvalidInputError(
            f"{what}: annotations of {len(ids)} images (image_id {sorted(ids)[:5]}...); "
            "pass image_id= (CLI: --image-id) to pick one frame's"
        )
    if not anns or not any("segmentation" in a for a in anns):
        raise InvalidInputError(f"{what}: no annotation has a 'segmentation' (bbox-only COCO?)")
    h, w = shape
    masks = np.zeros((len(anns), h, w), dtype=bool)
    if len(anns) > max_masks:
        raise InvalidInputError(f"{what}: {len(anns)} annotations, more than {max_masks}")
    for i, ann in enumerate(anns):
        seg = ann.get("segmentation")
        where = f"{what}: annotation {i}"
        if isinstance(seg, dict):
            m = decode_rle(seg, name=where)
            if m.shape != shape:
                raise InvalidImageError(
                    f"{where}'s RLE is {m.shape[1]}x{m.shape[0]} pixels but the image is "
                    f"{w}x{h} (width x height): they must be the same frame"
                )
            masks[i] = m
        elif isinstance(seg, list):
            for poly in seg:
                xy = np.asarray(poly, dtype=np.float64) if isinstance(poly, list) else None
                if xy is None or xy.ndim != 1 or xy.size < 6 or xy.size % 2:
                    raise InvalidInputError(
                        f"{where}: a polygon must be a flat list [x0, y0, x1, y1, ...] of "
                        "at least 3 points"
                    )
                if not np.all(np.isfinite(xy)):
                    raise InvalidInputError(f"{where}: polygon has NaN or infinite coordinates")
                # COCO measures from the image's corner; our pixel centres are at integers
                masks[i] |= polygon_mask(xy.reshape(-1, 2) - 0.5, shape)
        else:
            raise InvalidInputError(f"{where} has no RLE or polygon 'segmentation'")
    has = ["score" in a for a in anns]
    if any(has) and not all(has):
        raise InvalidInputError(f"{what}: 'score' is given on some annotations only")
    scores = None
    if all(has):
        try:
            scores = np.array([float(a["score"]) for a in anns])
        except (TypeError, ValueError):
            raise InvalidInputError(f"{what}: every 'score' must be a number") from None
    return masks, scores
