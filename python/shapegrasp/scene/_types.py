"""What several stages of the scene pipeline share: pieces, segments, occlusions, objects.

The stages (:mod:`.segment` → :mod:`.order` → :mod:`.group` → :mod:`.decide`, driven by
:mod:`.analyze`) pass these plain containers forward; none of them imports a later stage.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..complete import Completion
from ..contour import cumulative_arc_length
from ..grasp import Grasp

__all__ = ["BORDER", "SceneObject"]

#: Neighbour code of contour points whose outside lies beyond the image border.
BORDER = -1

# objects whose visible boundary is shorter than this (pixels) are fragments, not reported
_MIN_OBJECT_LENGTH = 30.0


@dataclass
class _Piece:
    """One connected component of a segment, with its contour and per-point neighbours."""

    label: int
    contour: NDArray[np.float64]
    nbr: NDArray[np.intp]
    area: int
    slices: tuple[slice, slice]
    mask: NDArray[np.bool_]  # within `slices`

    @property
    def perimeter(self) -> float:
        return float(cumulative_arc_length(self.contour)[-1])


@dataclass
class _Segments:
    """The contours of a label image and who borders whom (:func:`.order._segments`)."""

    labels: NDArray[np.int32]  # (H, W), 0 background, enclosed segments merged
    pieces: list[_Piece]
    by_label: dict[int, list[int]]  # segment label -> indices into `pieces`
    neighbours: dict[int, set[int]]  # segment label -> labels of adjacent segments


@dataclass
class _Occlusions:
    """Who lies in front of whom, and the boundary each segment shows (:mod:`.order`).

    Any rule for the pairwise order (T-junctions and the class models today, measured
    depth later) produces this; grouping and the objects' occluders are read from it.
    """

    behind: dict[int, set[int]]  # behind[u]: the segments u covers
    front_of: dict[int, set[int]]  # front_of[u]: the segments covering u
    pairs: list[tuple[int, int, str]]  # (front, behind, cue) per adjacent pair
    # observed[u][p]: (n_p,) flags of piece p of segment u, True where its boundary is its
    # own (against the background or a segment behind it), False in the hidden gaps
    observed: dict[int, dict[int, NDArray[np.bool_]]]


@dataclass(frozen=True, eq=False)
class SceneObject:
    """One object of a scene: its segments, class, completed contour and grasps.

    Attributes
    ----------
    id : int
        Index of the object in :attr:`SceneAnalysis.objects`, the number it has in every
        output (JSON, pictures, the CLI's ``--object``). Objects are numbered in the order
        of their smallest segment label, so from a label image whose values 1..n are one
        object each, the object of pixel value v has id v - 1: a label image stores id + 1.
        A segment too small to be an object (a speck) is dropped, and the ones after it
        move down one id; ``segments`` keeps each object's own pixel values.
    segments : tuple of int
        Label values (of :attr:`SceneAnalysis.labels`) that make up the object.
    label : str
        Most probable class.
    posterior : float
        Its posterior probability (uniform prior over the library's classes, eq. 33).
    completion : Completion
        The completed contour (n, 2) in image pixels, with ``hidden`` (n,) flags.
    alternatives : list of Completion
        The next most probable completions (other classes), best first.
    grasps : list of Grasp
        Two-finger grasps on the completed contour with finger regions on observed
        boundary only, best first (may be empty).
    occluded_by : tuple of int
        Ids of the objects in front of this one (sharing an occlusion boundary with it).
    visible_fraction : float
        Observed share of the completed perimeter, in [0, 1].
    depth : int
        0 for an object with nothing in front of it, else 1 + the largest depth of the
        objects in front of it.
    known : bool
        False when the library's open-world test says the object is of no class it knows
        (:meth:`~shapegrasp.library.ShapeLibrary.novelty`); `label` is then the library's
        `unknown` label, the completion keeps the closest class, and the object is never
        taken for a target (it is still an obstacle, with grasps to remove it).
    """

    id: int
    segments: tuple[int, ...]
    label: str
    posterior: float
    completion: Completion
    alternatives: list[Completion]
    grasps: list[Grasp]
    occluded_by: tuple[int, ...]
    visible_fraction: float
    depth: int = 0
    known: bool = True

    def __repr__(self) -> str:
        under = f", under {list(self.occluded_by)}" if self.occluded_by else ""
        return (
            f"SceneObject(id={self.id}, label={self.label!r}, posterior={self.posterior:.3f}, "
            f"{self.visible_fraction:.0%} visible, {len(self.grasps)} grasps{under})"
        )

    @property
    def class_text(self) -> str:
        """Its class as a person reads it: ``"mug (p=0.93)"``.

        For an unknown object (:attr:`known` False) the posterior belongs to the closest
        class, not to the answer, so it is named with it:
        ``"unknown (closest: mug, p=0.93)"``.
        """
        if self.known:
            return f"{self.label} (p={self.posterior:.2f})"
        return f"{self.label} (closest: {self.completion.label}, p={self.posterior:.2f})"

    @property
    def best_grasp(self) -> Grasp | None:
        """The best grasp, or None."""
        return self.grasps[0] if self.grasps else None

    def probability(self, label: str) -> float:
        """Posterior of `label` among this object's completions (0 if not among them).

        0 for an unknown object (:attr:`known` False): it is no class's instance.
        """
        if not self.known:
            return 0.0
        for c in [self.completion, *self.alternatives]:
            if c.label == label:
                return float(c.posterior)
        return 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict (contour as lists, grasps as their ``to_dict``)."""
        return {
            "id": self.id,
            "segments": list(self.segments),
            "label": self.label,
            "known": self.known,
            "closest_class": self.completion.label,
            "posterior": self.posterior,
            "contour": self.completion.contour.tolist(),
            "hidden": self.completion.hidden.tolist(),
            "visible_fraction": self.visible_fraction,
            "occluded_by": list(self.occluded_by),
            "depth": self.depth,
            "alternatives": [
                {"label": c.label, "posterior": float(c.posterior)} for c in self.alternatives
            ],
            "grasps": [g.to_dict() for g in self.grasps],
        }
