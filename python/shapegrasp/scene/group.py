"""Stage 3: segments into objects -- fragments, pieces cut apart by an occluder merged.

Segments whose visible boundary is too short to classify are fragments; pieces of one
object cut apart by an occluder are merged when one completed shape explains them
consistently with the image (§V-B; "Grouping rule" in :func:`.analyze.analyze_scene`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..complete import Completion
from ..contour import polygon_mask
from ._explain import _MERGE_UNSEEN, _Explainer, _Explanation, _unexplained_hidden, _Visibility
from ._types import _MIN_OBJECT_LENGTH, _Occlusions, _Segments

# share of each piece's pixels the merged shape must cover, the misfit allowance (pixels,
# ratio to the separate completions), and how near candidate pieces must lie
# (max(pixels, half the larger piece's extent))
_MERGE_COVER = 0.8
_MERGE_RMS = 1.5
_MERGE_RATIO = 1.5
_MERGE_GAP = 20.0


def _group_objects(
    segments: _Segments,
    occlusions: _Occlusions,
    explainer: _Explainer,
    visibility: _Visibility,
    *,
    merge: bool,
) -> tuple[list[tuple[int, ...]], frozenset[int]]:
    """Candidate objects (sorted tuples of segment labels) and the fragments.

    Marks the fragments on `visibility` (boundary may be inferred over them); with `merge`,
    groups pieces of one object (:func:`_group`).
    """
    observed = occlusions.observed
    fragments = frozenset(
        u for u in segments.by_label if explainer.visible_length(observed[u]) < _MIN_OBJECT_LENGTH
    )
    visibility.fragments = fragments
    groups: list[tuple[int, ...]] = [(u,) for u in sorted(segments.by_label) if u not in fragments]
    if merge:
        groups = _group(
            groups,
            explainer,
            segments.labels,
            observed,
            occlusions.front_of,
            segments.neighbours,
            visibility,
        )
    return groups, fragments


def _pooled_rms(parts: Sequence[tuple[Completion, _Explanation]]) -> float:
    """RMS misfit (pixels) of several completions, pooled over their observed lengths."""
    total = sum(e.visible_length for _, e in parts)
    sse = sum(c.fit_rms**2 * e.visible_length for c, e in parts)
    return float(np.sqrt(sse / max(total, 1e-9)))


def _group(
    groups: list[tuple[int, ...]],
    explainer: _Explainer,
    labels: NDArray[np.int32],
    observed: dict[int, dict[int, NDArray[np.bool_]]],
    front_of: dict[int, set[int]],
    neighbours: dict[int, set[int]],
    visibility: _Visibility,
) -> list[tuple[int, ...]]:
    """Merge groups of segments into objects (greedy; see "Grouping rule" in analyze_scene)."""

    def fronts(g: tuple[int, ...]) -> frozenset[int]:
        return frozenset(set().union(*(front_of[u] for u in g)) - set(g))

    def obs_of(g: tuple[int, ...]) -> dict[int, NDArray[np.bool_]]:
        return {p: f for u in g for p, f in observed[u].items()}

    def best(g: tuple[int, ...], e: _Explanation) -> tuple[Completion, float]:
        mask = visibility.mask(fronts(g))
        c = e.best(mask)
        return c, _unexplained_hidden(c, mask)

    points = {u: np.vstack([explainer.pieces[p].contour for p in observed[u]]) for u in observed}

    def near(gi: tuple[int, ...], gj: tuple[int, ...]) -> bool:
        """Cheap test before completing: the pieces lie within half an object of each other."""
        a = np.vstack([points[u] for u in gi])
        b = np.vstack([points[u] for u in gj])
        a, b = a[:: max(1, len(a) // 200)], b[:: max(1, len(b) // 200)]
        gap = float(np.sqrt(np.min(np.sum((a[:, None] - b[None]) ** 2, axis=2))))
        size = max(float(np.ptp(a, axis=0).max()), float(np.ptp(b, axis=0).max()))
        return gap <= max(_MERGE_GAP, 0.5 * size)

    def score(gi: tuple[int, ...], gj: tuple[int, ...]) -> float | None:
        touch = any(v in neighbours[u] for u in gi for v in gj)
        if touch or not (fronts(gi) & fronts(gj)) or not near(gi, gj):
            return None
        return _merge_candidate(gi, gj, explainer, labels, obs_of, best)

    return greedy_merge(groups, score, keep_sorted=True)


def greedy_merge(
    groups: list[tuple[int, ...]],
    score: Callable[[tuple[int, ...], tuple[int, ...]], float | None],
    *,
    keep_sorted: bool = False,
) -> list[tuple[int, ...]]:
    """Merge pairs of groups greedily, the smallest `score` first, until none passes.

    ``score(gi, gj)`` is None for a pair that must not merge (never asked again). The
    merged group (sorted labels) goes to the end of the list, or the list is kept sorted.
    """
    groups = list(groups)
    rejected: set[tuple[tuple[int, ...], tuple[int, ...]]] = set()
    while True:
        choice: tuple[float, int, int] | None = None
        for i in range(len(groups)):
            for j in range(i + 1, len(groups)):
                gi, gj = groups[i], groups[j]
                if (gi, gj) in rejected:
                    continue
                ev = score(gi, gj)
                if ev is None:
                    rejected.add((gi, gj))
                elif choice is None or ev < choice[0]:
                    choice = (ev, i, j)
        if choice is None:
            return groups
        _, i, j = choice
        merged = tuple(sorted(groups[i] + groups[j]))
        groups = [g for k, g in enumerate(groups) if k not in (i, j)] + [merged]
        if keep_sorted:
            groups.sort()


def _absorb_fragments(
    explained: list[tuple[tuple[int, ...], list[Completion]]],
    fragments: frozenset[int],
    labels: NDArray[np.int32],
) -> list[tuple[tuple[int, ...], list[Completion]]]:
    """Add every fragment to the object whose completed region covers most of it (> 50 %)."""
    regions = [polygon_mask(comps[0].contour, labels.shape) for _, comps in explained]
    groups = [list(g) for g, _ in explained]
    for u in sorted(fragments):
        px = labels == u
        cover = [np.count_nonzero(r & px) for r in regions]
        k = int(np.argmax(cover))
        if cover[k] > 0.5 * np.count_nonzero(px):
            groups[k].append(u)
    return [(tuple(sorted(g)), e) for g, (_, e) in zip(groups, explained, strict=True)]


def _merge_candidate(
    gi: tuple[int, ...],
    gj: tuple[int, ...],
    explainer: _Explainer,
    labels: NDArray[np.int32],
    obs_of: Any,
    best: Any,
) -> float | None:
    """Score of merging two groups (smaller is better), or None when the merge is rejected."""
    ei, ej = explainer.explain(obs_of(gi)), explainer.explain(obs_of(gj))
    if ei is None or ej is None:
        return None
    if min(ei.visible_length, ej.visible_length) < _MIN_OBJECT_LENGTH:
        return None
    gm = tuple(sorted(gi + gj))
    em = explainer.explain(obs_of(gm))
    if em is None:
        return None
    m, unseen = best(gm, em)
    if unseen > _MERGE_UNSEEN:
        return None
    region = polygon_mask(m.contour, labels.shape)
    for g in (gi, gj):
        px = np.isin(labels, g)
        if np.count_nonzero(region & px) < _MERGE_COVER * np.count_nonzero(px):
            return None
    (ci, ui), (cj, uj) = best(gi, ei), best(gj, ej)
    if max(ui, uj) > _MERGE_UNSEEN:
        return 0.0  # two objects would need boundary where it would have been seen
    allowed = max(_MERGE_RMS, _MERGE_RATIO * _pooled_rms([(ci, ei), (cj, ej)]))
    if m.fit_rms > allowed:
        return None
    return float(m.fit_rms / allowed)
