"""The library's account of what a set of visible boundary runs is, cached per observation.

Every stage after segmentation asks the same question -- which classes complete these
visible runs, and how well -- the depth order for single segments, grouping for unions of
them, the objects at the end. :class:`_Explainer` answers it once per observation;
:class:`_Visibility` says where inferred boundary may lie (behind the segments in front).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage as ndi

from ..complete import Completion, _complete_closed, _score, _tempered
from ..contour import cumulative_arc_length, cyclic_runs, resample_polyline
from ..errors import ShapeGraspError
from ._types import _Piece

# consistency: pixels around an occluder that still count as behind it (junctions, blur),
# and the largest share of a completion's inferred points where nothing could hide them
_JUNCTION_SLACK = 3.0
_MERGE_UNSEEN = 0.15


class _Visibility:
    """Where the hidden boundary of an object may lie: behind the segments in front of it.

    ``mask(fronts)`` marks the pixels of the segments `fronts` and of the fragments (too
    small to be objects, so unexplained), widened by a few pixels for junctions and
    blurred edges. Inferred boundary anywhere else inside the image would have been seen,
    except outside `field` (rows r0..r1, columns c0..c1): what a depth camera does not see
    (:func:`~shapegrasp.scene.rgbd.depth_field`) hides as the image's frame does.
    """

    def __init__(self, labels: NDArray[np.int32], field: tuple[int, int, int, int] | None = None):
        self.labels = labels
        self.fragments: frozenset[int] = frozenset()
        self._cache: dict[tuple[frozenset[int], frozenset[int]], NDArray[np.bool_]] = {}
        self._outside = np.zeros(labels.shape, dtype=bool)
        if field is not None:
            r0, r1, c0, c1 = field
            self._outside[:r0], self._outside[r1 + 1 :] = True, True
            self._outside[:, :c0], self._outside[:, c1 + 1 :] = True, True

    def mask(self, fronts: frozenset[int]) -> NDArray[np.bool_]:
        key = (fronts, self.fragments)
        if key not in self._cache:
            m = np.isin(self.labels, list(fronts | self.fragments)) | self._outside
            self._cache[key] = ndi.distance_transform_edt(~m) <= _JUNCTION_SLACK if m.any() else m
        return self._cache[key]


@dataclass
class _Explanation:
    """The library's account of one observation (a set of visible runs)."""

    completions: list[Completion]  # every completed class, posterior order
    visible_length: float  # pixels
    temperature: float = 1.0  # of the library's posteriors for these completions
    novelty: float = float("nan")  # open-world p-value of a wholly seen outline (NaN: none)

    def ranked(
        self, can_hide: NDArray[np.bool_] | None, covers: NDArray[np.bool_] | None = None
    ) -> list[Completion]:
        """Completions consistent with the image first, posteriors renormalised over them.

        A completion is consistent when at most 15 % of its inferred points lie where
        nothing could hide them (see :class:`_Visibility`); the others get posterior 0.
        If none is consistent, those that put the least boundary where it would have been
        seen are kept: the fewest unexplained inferred points (a share of a share would
        prefer a completion inferring most of a wholly seen outline, 81 % of it unexplained,
        to one bridging a gap of two points that the camera saw). `covers` (one flag per
        completion, optional) says which completions contain what was measured of the
        object: of the consistent ones, those that do not are inconsistent too, unless no
        consistent one does.
        """
        comps = self.completions
        if can_hide is None or not any(c.hidden.any() for c in comps):
            return comps
        viol = np.array([_unexplained_hidden(c, can_hide) for c in comps])
        ok = viol <= _MERGE_UNSEEN
        if not ok.any():
            seen = viol * np.array([np.count_nonzero(c.hidden) for c in comps])
            ok = seen <= seen.min() + 1e-9
        if covers is not None and (ok & covers).any():
            ok = ok & covers
        ll = _tempered([_score(c) for c in comps], self.temperature)
        post = np.zeros(len(comps))
        post[ok] = np.exp(ll[ok] - ll[ok].max())
        post /= post.sum()
        order = sorted(range(len(comps)), key=lambda i: (not ok[i], -ll[i]))
        return [comps[i].with_posterior(comps[i].label, float(post[i])) for i in order]

    def best(self, can_hide: NDArray[np.bool_] | None) -> Completion:
        """The most probable completion consistent with the image."""
        return self.ranked(can_hide)[0]


class _Explainer:
    def __init__(self, library: Any, pieces: list[_Piece], *, top: int, prefilter: int | None):
        self.library = library
        self.pieces = pieces
        self.top = top
        self.prefilter = prefilter
        self.cache: dict[Any, _Explanation | None] = {}
        self.seconds = 0.0

    def runs(
        self, observed: dict[int, NDArray[np.bool_]]
    ) -> tuple[list[NDArray[np.float64]], NDArray[np.float64] | None]:
        """Visible runs of the pieces (piece index -> per-point observed flags).

        Returns the closed contour instead when a single piece is wholly observed.
        """
        if len(observed) == 1:
            ((pid, flags),) = observed.items()
            if flags.all():
                return [], self.pieces[pid].contour
        runs: list[NDArray[np.float64]] = []
        for pid, flags in observed.items():
            piece = self.pieces[pid]
            min_len = max(4.0, 0.02 * piece.perimeter)
            if flags.all():  # a wholly seen piece of a larger object: cut it open
                runs.append(piece.contour[np.r_[np.arange(len(flags)), 0]][:-1])
                continue
            for r in cyclic_runs(flags):
                if len(r) < 2:
                    continue
                pts = piece.contour[r]
                if cumulative_arc_length(pts, closed=False)[-1] >= min_len:
                    runs.append(pts)
        return runs, None

    def visible_length(self, observed: dict[int, NDArray[np.bool_]]) -> float:
        """Total length (pixels) of the visible runs of an observation."""
        runs, closed = self.runs(observed)
        if closed is not None:
            return float(cumulative_arc_length(closed)[-1])
        return float(sum(cumulative_arc_length(r, closed=False)[-1] for r in runs))

    def explain(self, observed: dict[int, NDArray[np.bool_]]) -> _Explanation | None:
        key = tuple(sorted((pid, f.tobytes()) for pid, f in observed.items()))
        if key in self.cache:
            return self.cache[key]
        t0 = time.perf_counter()
        runs, closed = self.runs(observed)
        result = None
        try:
            if closed is not None:
                result = self._explain_closed(closed)
            elif runs:
                result = self._explain_runs(runs)
        except ShapeGraspError:
            # e.g. thinned runs of a very thin part crossing each other: keep the longest
            if len(runs) > 1:
                longest = max(runs, key=lambda r: cumulative_arc_length(r, closed=False)[-1])
                try:
                    result = self._explain_runs([longest])
                except ShapeGraspError:
                    result = None
        self.cache[key] = result
        self.seconds += time.perf_counter() - t0
        return result

    def _explain_closed(self, contour: NDArray[np.float64]) -> _Explanation:
        lib = self.library
        # the class log-likelihoods and the open-world p-value from one set of distances
        # to the exemplars; each completion keeps its class's log-likelihood
        lls, p = lib._scores([contour], novelty=lib.unknown is not None)
        ll = lls[0]
        post = np.exp(ll - ll.max())
        post /= post.sum()
        order = np.argsort(-ll)[: max(1, self.top)]
        pts = np.asarray(contour, dtype=np.float64)
        names = [str(lib.classes_[i]) for i in order]
        comps = [
            _complete_closed(pts, lib.models_[c], float(ll[i])).with_posterior(c, float(post[i]))
            for c, i in zip(names, order, strict=True)
        ]
        length = float(cumulative_arc_length(contour)[-1])
        return _Explanation(comps, length, lib.temperature_, float(p[0]))

    def _explain_runs(self, runs: list[NDArray[np.float64]]) -> _Explanation:
        lengths = [float(cumulative_arc_length(r, closed=False)[-1]) for r in runs]
        total = sum(lengths)
        budget = 2 * self.library.n_points
        thin = [
            resample_polyline(r, max(2, int(round(budget * le / total))))
            for r, le in zip(runs, lengths, strict=True)
        ]
        lib = self.library
        comps = lib.complete(thin, prefilter=self.prefilter)
        return _Explanation(comps, total, lib.partial_temperature_)


def _unexplained_hidden(completion: Completion, can_hide: NDArray[np.bool_]) -> float:
    """Share of a completion's inferred points lying where nothing could hide them.

    `can_hide` marks the pixels of the segments in front of the object (widened by a few
    pixels for the junctions); inferred boundary anywhere else in the image (open
    background, the object's own visible pixels, or a segment that is not in front of
    it) would have been seen. Points outside the image are hidden by the frame, and so are
    points without an image position (NaN: a table-frame completion mapped into the image
    reaching behind the camera, :meth:`~shapegrasp.camera.Camera.project`).
    """
    hid = completion.contour[completion.hidden]
    if len(hid) == 0:
        return 0.0
    h, w = can_hide.shape
    p = np.full(hid.shape, -1, dtype=np.intp)
    placed = np.isfinite(hid).all(axis=1)
    p[placed] = np.rint(hid[placed]).astype(np.intp)
    inside = (p[:, 0] >= 0) & (p[:, 0] < w) & (p[:, 1] >= 0) & (p[:, 1] < h)
    seen = np.zeros(len(hid), dtype=bool)
    seen[inside] = ~can_hide[p[inside, 1], p[inside, 0]]
    return float(np.count_nonzero(seen) / len(hid))
