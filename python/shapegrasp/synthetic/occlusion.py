"""Occluded observations with ground truth: making the scenes of the occlusion benchmark.

Shape completion (paper §V) starts from an observation of *part* of an object's contour, and
the experiments of §VII classify and grasp toys that other toys partly cover.
:func:`make_scene` places one target silhouette in a square image under a random similarity
transform and covers part of it by occluders: other silhouettes of the collection or simple
shapes (discs, rectangles, ellipses), placed on the target's boundary and sized by bisection
until the hidden part of the boundary is the requested fraction (within a tolerance), never
hiding the whole object. :func:`make_scenes` builds a whole benchmark from a labelled
collection and can save it. The record, its depth order and its files are in
:mod:`shapegrasp.synthetic.scenes`.

Polygons are filled by :func:`~shapegrasp.synthetic.render.fill_polygon` (the scanline
fill: the benchmark's scenes were made with its boundary rule), visible runs found by
:func:`shapegrasp.contour.cyclic_runs`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.path import Path as _MplPath
from numpy.typing import NDArray
from scipy import ndimage as ndi

from .._files import atomic_write
from .._validate import as_contour, check_positive_int, check_real
from ..contour import cumulative_arc_length, cyclic_runs, resample, signed_area
from ..errors import InputTypeError, InvalidInputError
from .render import fill_polygon as _fill
from .scenes import (
    _INDEX_FILE,
    MAX_HIDDEN_FRACTION,
    MIN_VISIBLE_AREA,
    SCENE_FORMAT,
    SCENE_VERSION,
    Scene,
)

__all__ = ["make_scene", "make_scenes"]

_MIN_TARGET_POINTS = 200
_MAX_TARGET_POINTS = 1600
_SIMPLE_SHAPES = ("disc", "rectangle", "ellipse")

# ------------------------------------------------------------------------------------------
# geometry helpers
# ------------------------------------------------------------------------------------------


def _rotation(angle: float) -> NDArray[np.float64]:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def _inside(polygon: NDArray[np.float64], pts: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Which of `pts` lie inside the closed `polygon` (bounding-box prefilter)."""
    lo = polygon.min(axis=0)
    hi = polygon.max(axis=0)
    cand = np.all((pts >= lo) & (pts <= hi), axis=1)
    out = np.zeros(len(pts), dtype=bool)
    if cand.any():
        out[cand] = _MplPath(polygon).contains_points(pts[cand])
    return out


def _edge_weights(contour: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per-point share of the perimeter: half of each adjacent edge, normalised to sum 1."""
    edges = np.diff(cumulative_arc_length(contour))
    w = 0.5 * (edges + np.roll(edges, 1))
    return w / w.sum()


def _runs(visible: NDArray[np.bool_]) -> list[NDArray[np.intp]]:
    """Index arrays of the maximal cyclic runs of True, ordered by first index."""
    return sorted(cyclic_runs(visible), key=lambda r: int(r[0]))


def _simple_shape(kind: str, rng: np.random.Generator) -> NDArray[np.float64]:
    """A disc, rectangle or ellipse of unit equivalent radius centred at the origin."""
    if kind == "disc":
        t = np.linspace(0.0, 2.0 * np.pi, 96, endpoint=False)
        return np.column_stack([np.cos(t), np.sin(t)])
    if kind == "ellipse":
        ratio = rng.uniform(0.35, 0.8)
        a = 1.0 / math.sqrt(ratio)
        t = np.linspace(0.0, 2.0 * np.pi, 96, endpoint=False)
        return np.column_stack([a * np.cos(t), a * ratio * np.sin(t)])
    ratio = rng.uniform(0.25, 1.0)
    w = math.sqrt(math.pi / ratio)
    h = w * ratio
    k = 12
    u = np.arange(k) / k
    corners = np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2.0
    sides = [corners[i] + np.outer(u, corners[(i + 1) % 4] - corners[i]) for i in range(4)]
    return np.vstack(sides)


def _normalise_silhouette(contour: NDArray[np.float64]) -> NDArray[np.float64]:
    """Shift a silhouette so its deepest interior point is the origin, scale to unit radius.

    The deepest point (largest distance to the boundary, found on a small raster) is the
    anchor the occluder is grown about (a vertex mean can lie outside, e.g. for a banana).
    """
    pts = contour - contour.mean(axis=0)
    pts = pts / math.sqrt(abs(signed_area(pts)) / math.pi)
    lo = pts.min(axis=0)
    span = float((pts.max(axis=0) - lo).max())
    res = 63.0 / span
    grid = (pts - lo) * res + 2.0
    mask = _fill(grid, (68, 68))
    if mask.any():
        dist = ndi.distance_transform_edt(mask)
        r, c = np.unravel_index(int(np.argmax(dist)), dist.shape)
        anchor = (np.array([c, r], dtype=np.float64) - 2.0) / res + lo
    else:
        anchor = np.zeros(2)
    return pts - anchor


# ------------------------------------------------------------------------------------------
# making scenes
# ------------------------------------------------------------------------------------------


def _as_generator(rng: Any) -> tuple[np.random.Generator, int]:
    """The scene generator and its seed from an int seed, a Generator, or None."""
    if rng is None:
        seed = int(np.random.default_rng().integers(2**32))
    elif isinstance(rng, np.random.Generator):
        seed = int(rng.integers(2**32))
    elif isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        seed = int(rng)
        if seed < 0:
            raise InvalidInputError(f"rng seed must be >= 0, got {seed}")
    else:
        raise InputTypeError(
            f"rng must be an int seed, a numpy Generator or None, got {type(rng).__name__}"
        )
    return np.random.default_rng(seed), seed


def _occluder_list(occluders: Any, name: str = "occluders") -> list[NDArray[np.float64]]:
    if isinstance(occluders, np.ndarray) and occluders.ndim == 2:
        raise InputTypeError(f"{name} must be a sequence of (M, 2) contours, not one array")
    if isinstance(occluders, (str, bytes)) or not isinstance(occluders, (Sequence, np.ndarray)):
        raise InputTypeError(f"{name} must be a sequence of (M, 2) contours")
    return [as_contour(o, name=f"{name}[{i}]") for i, o in enumerate(occluders)]


class _Trial:
    """One random placement of occluders on the target, grown together by a scale factor."""

    def __init__(
        self,
        target: NDArray[np.float64],
        shapes: list[NDArray[np.float64]],
        rng: np.random.Generator,
    ) -> None:
        n = len(target)
        self.target = target
        first = int(rng.integers(n))
        idx = [first]
        if len(shapes) > 1:
            idx.append((first + int(rng.uniform(0.3, 0.7) * n)) % n)
        self.parts = []
        for k, (shape, i) in enumerate(zip(shapes, idx, strict=True)):
            p = target[i]
            tangent = target[(i + 1) % n] - target[i - 1]
            normal = np.array([tangent[1], -tangent[0]]) / max(np.hypot(*tangent), 1e-12)
            local = shape @ _rotation(rng.uniform(0.0, 2.0 * np.pi)).T
            rel = 1.0 if k == 0 else rng.uniform(0.75, 1.25)
            offset = rng.uniform(-0.3, 0.6)  # along the outward normal, in occluder radii
            self.parts.append((p, normal * offset, local, rel))

    def polygons(self, s: float) -> list[NDArray[np.float64]]:
        return [p + rel * s * (shift + local) for p, shift, local, rel in self.parts]

    def hidden(self, s: float) -> tuple[NDArray[np.bool_], list[NDArray[np.bool_]]]:
        each = [_inside(poly, self.target) for poly in self.polygons(s)]
        return np.logical_or.reduce(each), each


def _bisect(
    trial: _Trial, weights: NDArray[np.float64], goal: float, tol: float, s_hi: float
) -> float | None:
    """Scale at which the hidden fraction is within `tol` of `goal` (> 0), or None."""

    def frac(s: float) -> float:
        return float(weights[trial.hidden(s)[0]].sum())

    if frac(s_hi) < goal - tol:
        return None
    lo, hi = 0.0, s_hi
    best: tuple[float, float] | None = None
    for _ in range(48):
        mid = 0.5 * (lo + hi)
        h = frac(mid)
        if h > 0.0 and abs(h - goal) <= tol:
            if best is None or abs(h - goal) < best[1]:
                best = (mid, abs(h - goal))
            if abs(h - goal) <= 0.2 * tol:
                break
        if h < goal:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-9 * s_hi:
            break
    return None if best is None else best[0]


def make_scene(
    target: Any,
    occluders: Sequence[Any] = (),
    *,
    hidden_fraction: float = 0.3,
    rng: Any = None,
    label: str = "",
    size: int = 256,
    tolerance: float = 0.05,
    max_tries: int = 50,
    occluder_labels: Sequence[str] | None = None,
) -> Scene:
    """Place a target silhouette in a scene and occlude a requested fraction of its boundary.

    The target is rotated by a random angle in [0, 2π), scaled so its larger extent is a
    random 40–60 % of `size`, and placed at random with a margin of 5 % of `size` to the
    image border. Then, up to `max_tries` times: one occluder (two, at boundary points about
    half the perimeter apart, for requests >= 0.4; either for requests in [0.2, 0.4)) is put
    on random boundary points of the target, offset a little along the outward normal, and
    grown by bisection on its scale until the measured hidden fraction is within `tolerance`
    of the request. A placement is accepted when, in addition, at least 25 % of the boundary
    and 20 % of the target's pixels stay visible, every occluder hides part of the boundary,
    and every visible run has at least two points.

    Parameters
    ----------
    target : (N, 2) array_like
        Closed contour of the target, any scale and position, either orientation.
    occluders : sequence of (M, 2) array_like
        Silhouettes to occlude with (chosen at random per occluder, with random rotation).
        If empty, simple shapes are used: discs, rectangles and ellipses.
    hidden_fraction : float
        Requested hidden boundary length / perimeter, in [0, 0.75]. 0 gives a scene without
        occluders whose single segment is the whole contour.
    rng : int, numpy.random.Generator or None
        Seed (>= 0) or generator; an int always gives the identical scene. A generator (or
        None: fresh entropy) is used to draw the scene's seed, stored in ``Scene.seed``.
    label : str
        Class name of the target, stored in the scene.
    size : int
        Width and height of the square scene, in pixels (>= 32).
    tolerance : float
        Largest accepted |measured - requested| hidden fraction, in (0, 0.5].
    max_tries : int
        Number of random occluder placements before giving up (>= 1).
    occluder_labels : sequence of str, optional
        Names of `occluders` (e.g. their class names), stored in the scene.

    Returns
    -------
    scene : Scene
        The target contour has max(200, min(4 N, 1600)) points evenly spaced by arc length.

    Raises
    ------
    InvalidInputError
        A bad argument, or no acceptable placement in `max_tries` tries.
    InputTypeError
        An argument of the wrong type.
    InvalidContourError
        A malformed contour.
    """
    contour = as_contour(target, name="target")
    occ_in = _occluder_list(occluders)
    fraction = check_real(
        hidden_fraction, "hidden_fraction", minimum=0.0, maximum=MAX_HIDDEN_FRACTION
    )
    size = check_positive_int(size, "size", minimum=32)
    tol = check_real(tolerance, "tolerance", minimum=0.0, maximum=0.5, strict_min=True)
    max_tries = check_positive_int(max_tries, "max_tries")
    if not isinstance(label, str):
        raise InputTypeError(f"label must be a str, got {type(label).__name__}")
    if occluder_labels is None:
        names_in = ["silhouette"] * len(occ_in)
    else:
        names_in = list(occluder_labels)
        if len(names_in) != len(occ_in) or not all(isinstance(s, str) for s in names_in):
            raise InvalidInputError(
                f"occluder_labels must be {len(occ_in)} strings, one per occluder"
            )
    gen, seed = _as_generator(rng)

    # the similarity transform and the dense target
    angle = float(gen.uniform(0.0, 2.0 * np.pi))
    rot = _rotation(angle)
    rotated = contour @ rot.T
    extent = float(np.ptp(rotated, axis=0).max())
    scale = float(gen.uniform(0.4, 0.6)) * size / extent
    rotated *= scale
    lo = rotated.min(axis=0)
    span = rotated.max(axis=0) - lo
    margin = 0.05 * size
    room = np.maximum((size - 1.0 - 2.0 * margin) - span, 0.0)
    shift = margin + gen.uniform(0.0, 1.0, size=2) * room - lo
    placed = rotated + shift
    n_dense = max(_MIN_TARGET_POINTS, min(4 * len(contour), _MAX_TARGET_POINTS))
    dense = resample(placed, n_dense)
    transform = {"scale": scale, "angle": angle, "tx": float(shift[0]), "ty": float(shift[1])}
    shape = (size, size)
    target_mask = _fill(dense, shape)
    target_pixels = int(np.count_nonzero(target_mask))

    def finish(
        occ: list[NDArray[np.float64]], names: list[str], visible: NDArray[np.bool_]
    ) -> Scene:
        labels = np.zeros(shape, dtype=np.int32)
        labels[target_mask] = 1
        for k, poly in enumerate(occ):
            labels[_fill(poly, shape)] = k + 2
        if visible.all():
            segments = [dense.copy()]
        else:
            segments = [dense[r] for r in _runs(visible)]
        return Scene(
            labels=labels,
            target=dense,
            visible=visible,
            segments=segments,
            hidden_fraction=float(weights[~visible].sum()),
            occluders=occ,
            transform=transform,
            label=label,
            seed=seed,
            occluder_labels=names,
            requested_fraction=fraction,
        )

    weights = _edge_weights(dense)
    if fraction == 0.0:
        return finish([], [], np.ones(n_dense, dtype=bool))

    silhouettes = [_normalise_silhouette(o) for o in occ_in]
    s_hi = 2.0 * float(np.hypot(*span))
    reasons: dict[str, int] = {}  # why each placement was rejected, for the error message
    for _ in range(max_tries):
        if fraction >= 0.4:
            count = 2
        elif fraction >= 0.2:
            count = 1 + int(gen.integers(2))
        else:
            count = 1
        shapes, names = [], []
        for _k in range(count):
            if silhouettes:
                j = int(gen.integers(len(silhouettes)))
                shapes.append(silhouettes[j])
                names.append(names_in[j])
            else:
                kind = _SIMPLE_SHAPES[int(gen.integers(len(_SIMPLE_SHAPES)))]
                shapes.append(_simple_shape(kind, gen))
                names.append(kind)
        trial = _Trial(dense, shapes, gen)
        s = _bisect(trial, weights, fraction, tol, s_hi)
        if s is None:
            reasons["hidden fraction not reached"] = (
                reasons.get("hidden fraction not reached", 0) + 1
            )
            continue
        hidden, each = trial.hidden(s)
        visible = ~hidden
        h = float(weights[hidden].sum())
        why: str | None = None
        if h > MAX_HIDDEN_FRACTION:
            why = "less than 25% of the boundary visible"
        elif not all(e.any() for e in each):
            why = "an occluder misses the boundary"
        elif any(len(r) < 2 for r in _runs(visible)):
            why = "a visible run of a single point"
        if why is None:
            scene = finish(trial.polygons(s), names, visible)
            if np.count_nonzero(scene.labels == 1) >= MIN_VISIBLE_AREA * target_pixels:
                return scene
            why = "less than 20% of the area visible"
        reasons[why] = reasons.get(why, 0) + 1
    detail = ", ".join(f"{k}: {v}" for k, v in sorted(reasons.items()))
    raise InvalidInputError(
        f"could not hide {fraction:.3f} ± {tol:.3f} of the target's boundary while keeping "
        f">= 25% of the boundary and >= 20% of the area visible, in {max_tries} placements "
        f"({detail}); request a smaller hidden_fraction, a larger tolerance or more max_tries"
    )


def make_scenes(
    contours: Sequence[Any],
    labels: Sequence[str],
    *,
    hidden_fractions: Sequence[float] = (0.1, 0.2, 0.3, 0.45, 0.6),
    per_shape: int = 1,
    rng: Any = 0,
    folder: Any = None,
    size: int = 256,
    tolerance: float = 0.05,
    overwrite: bool = False,
) -> list[Scene]:
    """Build an occlusion benchmark: scenes of every shape at every hidden fraction.

    For each contour (in order), each fraction (in order) and each of `per_shape`
    repetitions, one scene is made by :func:`make_scene` with its own seed drawn from `rng`.
    With probability 1/2 (and when the collection has other classes) its occluders are drawn
    from up to three random shapes of the collection with a *different* label; otherwise
    simple shapes are used. If the silhouette occluders cannot meet the request, the scene
    is remade with simple shapes from the same seed.

    Parameters
    ----------
    contours : sequence of (N, 2) array_like
        The labelled silhouettes.
    labels : sequence of str
        Class name of each contour.
    hidden_fractions : sequence of float
        Requested hidden fractions, each in [0, 0.75].
    per_shape : int
        Scenes per (shape, fraction) pair.
    rng : int or numpy.random.Generator
        Seed or generator; the same seed gives the same benchmark.
    folder : str or os.PathLike, optional
        If given, scene k is saved into ``folder/<k:04d>/`` and ``folder/index.json`` lists
        the scenes (folder, shape index, label, requested and measured fraction, seed).
    size : int
        Scene size in pixels.
    tolerance : float
        Hidden fraction tolerance, as in :func:`make_scene`.
    overwrite : bool
        Replace existing scene files in `folder`.

    Returns
    -------
    scenes : list of Scene
        In the order described above.

    Raises
    ------
    InvalidInputError
        Bad arguments, or a scene that cannot be made even with simple occluders.
    """
    if isinstance(contours, np.ndarray) and contours.ndim == 2:
        raise InputTypeError("contours must be a sequence of (N, 2) contours, not one array")
    shapes = _occluder_list(contours, "contours")
    if not shapes:
        raise InvalidInputError("contours is empty")
    if isinstance(labels, str) or not isinstance(labels, (Sequence, np.ndarray)):
        raise InputTypeError("labels must be a sequence of str")
    names = [str(x) if isinstance(x, np.str_) else x for x in labels]
    if len(names) != len(shapes) or not all(isinstance(x, str) for x in names):
        raise InvalidInputError(f"labels must be {len(shapes)} strings, one per contour")
    if isinstance(hidden_fractions, (str, bytes)) or not isinstance(
        hidden_fractions, (Sequence, np.ndarray)
    ):
        raise InputTypeError("hidden_fractions must be a sequence of numbers")
    fractions = [
        check_real(f, f"hidden_fractions[{i}]", minimum=0.0, maximum=MAX_HIDDEN_FRACTION)
        for i, f in enumerate(hidden_fractions)
    ]
    if not fractions:
        raise InvalidInputError("hidden_fractions is empty")
    per_shape = check_positive_int(per_shape, "per_shape")
    if isinstance(rng, np.random.Generator):
        master = rng
    elif isinstance(rng, (int, np.integer)) and not isinstance(rng, bool) and rng >= 0:
        master = np.random.default_rng(int(rng))
    else:
        raise InputTypeError(f"rng must be an int seed >= 0 or a numpy Generator, got {rng!r}")
    root = None if folder is None else Path(folder)

    scenes: list[Scene] = []
    entries: list[dict[str, Any]] = []
    for i, (contour, name) in enumerate(zip(shapes, names, strict=True)):
        others = [j for j, other in enumerate(names) if other != name]
        for f in fractions:
            for _ in range(per_shape):
                seed = int(master.integers(2**32))
                use_silhouettes = bool(master.random() < 0.5) and bool(others) and f > 0
                occ: list[NDArray[np.float64]] = []
                occ_names: list[str] = []
                if use_silhouettes:
                    pick = master.choice(len(others), size=min(3, len(others)), replace=False)
                    occ = [shapes[others[int(k)]] for k in pick]
                    occ_names = [names[others[int(k)]] for k in pick]
                for attempt in (occ, []) if occ else ([],):
                    try:
                        scene = make_scene(
                            contour,
                            attempt,
                            hidden_fraction=f,
                            rng=seed,
                            label=name,
                            size=size,
                            tolerance=tolerance,
                            occluder_labels=occ_names if attempt else None,
                        )
                        break
                    except InvalidInputError as exc:
                        if attempt:  # silhouettes failed: remake with simple shapes
                            continue
                        raise InvalidInputError(
                            f"scene for contour {i} ({name!r}) at hidden fraction {f} could "
                            f"not be made even with simple occluders: {exc}"
                        ) from None
                k = len(scenes)
                scenes.append(scene)
                entries.append(
                    {
                        "index": k,
                        "folder": f"{k:04d}",
                        "shape": i,
                        "label": name,
                        "requested_fraction": f,
                        "hidden_fraction": scene.hidden_fraction,
                        "seed": scene.seed,
                        "occluder_labels": list(scene.occluder_labels),
                    }
                )
                if root is not None:
                    scene.save(root / f"{k:04d}", overwrite=overwrite)
    if root is not None:
        index = {
            "format": SCENE_FORMAT + "-index",
            "version": SCENE_VERSION,
            "size": size,
            "tolerance": tolerance,
            "hidden_fractions": fractions,
            "per_shape": per_shape,
            "rng": int(rng) if not isinstance(rng, np.random.Generator) else None,
            "scenes": entries,
        }
        text = json.dumps(index, indent=1, allow_nan=False)
        atomic_write(
            root / _INDEX_FILE,
            lambda tmp: Path(tmp).write_text(text + "\n", encoding="utf-8"),
            overwrite=overwrite,
            suffix=".json",
        )
    return scenes
