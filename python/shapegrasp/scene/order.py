"""Stage 2: visibility and depth order -- who borders whom, who lies in front of whom.

From a label image alone (any segmenter's): every segment's outer contour and, at each
contour point, the label just outside it (:func:`boundary_neighbours`); then for each pair
of adjacent segments which one is in front (:class:`_DepthOrder`: T-junction evidence, else
the class models); from that, each segment's boundary split into the observed part
(against the background or a segment behind it) and hidden gaps (against a segment in
front, or the image border). :func:`_occlusion_order` takes the pairwise rule as an
argument, so another rule (measured depth) yields the same :class:`._types._Occlusions`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage as ndi

from ..contour import contour_from_mask, cyclic_runs
from ._explain import _Explainer, _Visibility
from ._types import BORDER, _Occlusions, _Piece, _Segments

__all__ = ["boundary_neighbours"]

# distances (pixels) along the outward normal at which the label outside is read
_PROBE = (1.5, 2.5, 3.5)
# a piece smaller than this many pixels is ignored (specks of a label image)
_MIN_PIECE = 12
# T-junction evidence (radians) from which the geometric cue decides alone
_JUNCTION_MARGIN = 0.5


# ------------------------------------------------------------------------------------------
# contours and who borders whom
# ------------------------------------------------------------------------------------------


def _outward_normals(contour: NDArray[np.float64], window: int = 2) -> NDArray[np.float64]:
    """Outward unit normals of a positively oriented contour (chord over ±window points)."""
    t = np.roll(contour, -window, axis=0) - np.roll(contour, window, axis=0)
    nrm = np.column_stack([t[:, 1], -t[:, 0]])
    length = np.hypot(nrm[:, 0], nrm[:, 1])
    return nrm / np.maximum(length, 1e-12)[:, None]


def boundary_neighbours(contour: Any, labels: Any, own: int) -> NDArray[np.intp]:
    """The label just outside every point of a segment's contour.

    The label image is read 1.5 px along the outward normal (then 2.5 and 3.5 px where the
    first probe still falls on the segment itself, e.g. on a staircase corner). Points whose
    probe leaves the image get :data:`BORDER`; runs of one or two points that disagree with
    both their neighbours (probe noise at junctions) take their neighbours' value.

    Parameters
    ----------
    contour : (N, 2) array_like
        The segment's outer contour, positive orientation (as traced by
        :func:`~shapegrasp.contour.contour_from_mask`).
    labels : (H, W) array_like of int
        The label image (0 background).
    own : int
        The segment's own label.

    Returns
    -------
    neighbours : (N,) ndarray of intp
        0 background, :data:`BORDER` outside the image, else the other segment's label.
    """
    c = np.asarray(contour, dtype=np.float64)
    lab = np.asarray(labels)
    h, w = lab.shape
    nrm = _outward_normals(c)
    out = np.full(len(c), -2, dtype=np.intp)
    for d in _PROBE:
        p = np.rint(c + d * nrm).astype(np.intp)
        inside = (p[:, 0] >= 0) & (p[:, 0] < w) & (p[:, 1] >= 0) & (p[:, 1] < h)
        val = np.full(len(c), BORDER, dtype=np.intp)
        val[inside] = lab[p[inside, 1], p[inside, 0]]
        take = (out == -2) & (val != own)
        out[take] = val[take]
    unresolved = out == -2
    if unresolved.all():
        return np.zeros(len(c), dtype=np.intp)
    if unresolved.any():  # nearest resolved value along the contour
        idx = np.flatnonzero(~unresolved)
        pos = np.arange(len(c))
        j = np.searchsorted(idx, pos) % len(idx)
        jm = (j - 1) % len(idx)
        da = (idx[j] - pos) % len(c)
        db = (pos - idx[jm]) % len(c)
        out[unresolved] = np.where(da <= db, out[idx[j]], out[idx[jm]])[unresolved]
    # isolated flicker: short runs whose two neighbouring runs agree
    for _ in range(2):
        change = np.flatnonzero(out != np.roll(out, 1))
        if len(change) < 3:
            break
        starts = change
        lengths = (np.roll(starts, -1) - starts) % len(c)
        fixed = False
        for r in range(len(starts)):
            if lengths[r] <= 2:
                prev_val = out[(starts[r] - 1) % len(c)]
                next_val = out[(starts[r] + lengths[r]) % len(c)]
                if prev_val == next_val:
                    out[(starts[r] + np.arange(lengths[r])) % len(c)] = prev_val
                    fixed = True
        if not fixed:
            break
    return out


def _pieces(labels: NDArray[np.int32]) -> list[_Piece]:
    """Connected components (8-connected) of every segment, largest first per label."""
    out: list[_Piece] = []
    boxes = ndi.find_objects(labels)
    eight = np.ones((3, 3), dtype=bool)
    for value, box in enumerate(boxes, start=1):
        if box is None:
            continue
        sub = labels[box] == value
        comp, count = ndi.label(sub, structure=eight)
        sizes = np.bincount(comp.ravel(), minlength=count + 1)
        for k in np.argsort(sizes[1:])[::-1] + 1:
            if sizes[k] < _MIN_PIECE:
                continue
            m = comp == k
            c = contour_from_mask(m) + np.array([box[1].start, box[0].start], dtype=np.float64)
            out.append(
                _Piece(value, c, boundary_neighbours(c, labels, value), int(sizes[k]), box, m)
            )
    return out


def _merge_enclosed(labels: NDArray[np.int32]) -> NDArray[np.int32]:
    """Merge every segment enclosed by a single other segment into it (markings, holes).

    A segment whose contour borders only one other segment (no background, no image
    border) lies inside that segment's outline; the outline is what a gripper touches, so
    it is taken as a marking on the enclosing object (a limitation: a small object lying
    entirely on a larger one is not separated).
    """
    labels = labels.copy()
    for _ in range(10):
        changed = False
        for piece in _pieces(labels):
            others = np.unique(piece.nbr)
            if len(others) == 1 and others[0] > 0 and others[0] != piece.label:
                if np.count_nonzero(labels == piece.label) == piece.area:
                    labels[labels == piece.label] = others[0]
                    changed = True
                    break
        if not changed:
            break
    return labels


def _segments(labels: NDArray[np.int32]) -> _Segments:
    """Contours of a label image's segments (enclosed ones merged) and their adjacency."""
    labels = _merge_enclosed(labels)
    pieces = _pieces(labels)
    by_label: dict[int, list[int]] = {}
    for i, p in enumerate(pieces):
        by_label.setdefault(p.label, []).append(i)
    neighbours: dict[int, set[int]] = {u: set() for u in by_label}
    for p in pieces:
        for v in np.unique(p.nbr):
            if v > 0 and v != p.label and v in neighbours:
                neighbours[p.label].add(int(v))
                neighbours[int(v)].add(p.label)
    return _Segments(labels, pieces, by_label, neighbours)


# ------------------------------------------------------------------------------------------
# depth order
# ------------------------------------------------------------------------------------------


def _junction_turn(piece: _Piece, other: int) -> float | None:
    """Mean absolute turning angle (radians) of `piece`'s contour where it meets `other`.

    At a T-junction the occluder's edge runs on smoothly while the occluded segment's
    contour turns onto it; the ends of the runs of points bordering `other` are the
    junctions. None when the piece does not border `other` (or borders nothing else).
    """
    flags = piece.nbr == other
    if not flags.any() or flags.all():
        return None
    c = piece.contour
    n = len(c)
    spacing = piece.perimeter / n
    k = max(2, int(round(4.0 / max(spacing, 1e-6))))
    angles = []
    for r in cyclic_runs(flags):
        for i in (int(r[0]), int(r[-1])):
            a = c[i] - c[(i - k) % n]
            b = c[(i + k) % n] - c[i]
            angles.append(abs(np.arctan2(a[0] * b[1] - a[1] * b[0], a @ b)))
    return float(np.mean(angles))


def _junction_evidence(
    u: int, v: int, pieces: list[_Piece], by_label: dict[int, list[int]]
) -> float | None:
    """T-junction evidence (radians) that u lies in front of v: v's turn minus u's."""
    tu = [t for t in (_junction_turn(pieces[p], v) for p in by_label[u]) if t is not None]
    tv = [t for t in (_junction_turn(pieces[p], u) for p in by_label[v]) if t is not None]
    if not tu or not tv:
        return None
    return float(np.mean(tv) - np.mean(tu))


class _DepthOrder:
    """Pairwise depth decisions; the model-based score of a segment is computed lazily."""

    def __init__(
        self,
        explainer: _Explainer,
        by_label: dict[int, list[int]],
        neighbours: dict[int, set[int]],
        visibility: _Visibility,
    ):
        self.explainer = explainer
        self.by_label = by_label
        self.neighbours = neighbours
        self.visibility = visibility
        self.scores: dict[int, float] = {}
        self.decisions: dict[tuple[int, int], str] = {}

    def score(self, u: int) -> float:
        """Evidence (nats per hidden model point) that u's whole contour is its own."""
        if u not in self.scores:
            pieces = self.explainer.pieces
            pids = self.by_label[u]
            full = self.explainer.explain({p: pieces[p].nbr != BORDER for p in pids})
            part = self.explainer.explain({p: pieces[p].nbr == 0 for p in pids})
            if part is None:
                value = np.inf  # nothing seen against the background: on top of its neighbours
            elif full is None:
                value = -np.inf
            else:
                cf = full.best(self.visibility.mask(frozenset()))
                cp = part.best(self.visibility.mask(frozenset(self.neighbours[u])))
                gained = max(int(cp.hidden.sum()) - int(cf.hidden.sum()), 1)
                value = (cf.log_likelihood - cp.log_likelihood) / gained
            self.scores[u] = float(value)
        return self.scores[u]

    def junction(self, u: int, v: int) -> bool | None:
        """The T-junction cue alone: whether u lies in front of v, None when it is weak."""
        d = _junction_evidence(u, v, self.explainer.pieces, self.by_label)
        return None if d is None or abs(d) < _JUNCTION_MARGIN else bool(d > 0)

    def in_front(self, u: int, v: int) -> bool:
        """Whether segment u lies in front of its neighbour v (see :func:`analyze_scene`)."""
        cue = self.junction(u, v)
        if cue is not None:
            self.decisions[(u, v)] = "junction"
            return cue
        d = _junction_evidence(u, v, self.explainer.pieces, self.by_label)
        su, sv = self.score(u), self.score(v)
        if su != sv:
            self.decisions[(u, v)] = "model"
            return su > sv
        self.decisions[(u, v)] = "tie"
        if d is not None and d != 0:
            return d > 0
        return u < v

    def decide(self, u: int, v: int) -> tuple[bool, str]:
        """Whether u lies in front of v, and the cue that decided ("junction", "model", "tie")."""
        front = self.in_front(u, v)
        return front, self.decisions[(u, v)]


def _occlusion_order(
    segments: _Segments,
    in_front: Callable[[int, int], tuple[bool, str]],
    extra: Sequence[tuple[int, int]] = (),
) -> _Occlusions:
    """Order every adjacent pair by `in_front(u, v)` -> (u in front of v, cue); u < v.

    `extra` (front, back) pairs of segments that are not adjacent are added with cue
    "depth" (measured across a band of dropouts).
    """
    by_label, neighbours = segments.by_label, segments.neighbours
    behind: dict[int, set[int]] = {u: set() for u in by_label}
    pairs: list[tuple[int, int, str]] = []
    for u, v in extra:
        if u in by_label and v in by_label and v not in neighbours[u]:
            behind[u].add(v)
            pairs.append((u, v, "depth"))
    for u in sorted(by_label):
        for v in sorted(neighbours[u]):
            if u < v:
                front, cue = in_front(u, v)
                if front:
                    behind[u].add(v)
                    pairs.append((u, v, cue))
                else:
                    behind[v].add(u)
                    pairs.append((v, u, cue))
    front_of = {u: {v for v in by_label if u in behind[v]} for u in by_label}
    observed = _observed(segments.pieces, by_label, behind)
    return _Occlusions(behind, front_of, pairs, observed)


def _observed(
    pieces: list[_Piece], by_label: dict[int, list[int]], behind: dict[int, set[int]]
) -> dict[int, dict[int, NDArray[np.bool_]]]:
    """Per segment and piece, the contour points whose boundary is the segment's own.

    A point is observed when the label outside it is the background or a segment behind
    this one; the others (a segment in front, the image border) are hidden gaps.
    """
    return {
        u: {p: (pieces[p].nbr == 0) | np.isin(pieces[p].nbr, list(behind[u])) for p in by_label[u]}
        for u in by_label
    }


def _object_occluders(
    groups: list[tuple[int, ...]], front_of: dict[int, set[int]]
) -> tuple[list[tuple[int, ...]], list[int]]:
    """Objects (groups of segments) in front of each object, and each one's depth in the pile."""
    seg_to_obj = {u: k for k, g in enumerate(groups) for u in g}
    occluders = [
        tuple(sorted({seg_to_obj[v] for u in g for v in front_of[u] if v in seg_to_obj} - {k}))
        for k, g in enumerate(groups)
    ]
    return occluders, _depths(occluders)


def _depths(occluders: list[tuple[int, ...]]) -> list[int]:
    """Depth in the pile: 0 with nothing in front, else 1 + max depth of those in front."""
    depth: dict[int, int] = {}

    def visit(k: int, seen: frozenset[int]) -> int:
        if k in depth:
            return depth[k]
        fronts = [j for j in occluders[k] if j not in seen]
        d = 0 if not fronts else 1 + max(visit(j, seen | {k}) for j in fronts)
        depth[k] = d
        return d

    return [visit(k, frozenset()) for k in range(len(occluders))]
