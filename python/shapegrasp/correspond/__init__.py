"""Point correspondences between contours: rigid cyclic shift, and COPAP over a local cost.

Stage 3 of the pipeline (paper §IV). Before two contours can be compared by the
Procrustes metric, point k of one must be known to correspond to point φ_k of the other.

* ``method="shift"`` — both contours resampled to the same n points evenly by arc length,
  and the best cyclic shift of the start point chosen by FFT cross-correlation (the rigid
  correspondence of the paper's baseline). O(n log n).
* ``method="copap"`` — the cyclic order-preserving assignment (§IV-C, eq. 20) on the
  Procrustean Local Shape Distance (§IV-B, eq. 14–15; ``cost="plsd"``, the default) or on
  height functions (``cost="height"``: every other point's distance to the tangent line,
  a point descriptor with global context), with a skip cost λ for unmatched points;
  solved in the Rust core by dynamic programming in O(nm log m).

The result is a :class:`Correspondence`: ``assignment[i]`` is the index of the target
point matched to source point i (-1 where source point i is skipped). A wildcard (hidden)
source point is simply a row of zero cost (§V-B); see :func:`copap`.
"""

from __future__ import annotations

from .batch import (
    CorrespondenceBatch,
    align_many,
    correspond_many,
)
from .batch import _chunks as _chunks
from .batch import _n_points as _n_points
from .batch import _solve_block as _solve_block
from .batch import prepare_descriptors as prepare_descriptors
from .batch import run_pair_chunks as run_pair_chunks
from .batch import run_pairs as run_pairs
from .batch import solve_pairs as solve_pairs
from .costs import COSTS as COSTS
from .costs import DEFAULT_GLOBAL_WEIGHT as DEFAULT_GLOBAL_WEIGHT
from .costs import DEFAULT_HEIGHT_SKIP_COST as DEFAULT_HEIGHT_SKIP_COST
from .costs import (
    DEFAULT_SCALES,
    HeightOptions,
    PLSDOptions,
    copap_options,
    height_cost,
    height_descriptors,
    local_options,
    mirror,
    plsd_cost,
    plsd_descriptors,
)
from .costs import DEFAULT_SKIP_COST as DEFAULT_SKIP_COST
from .costs import HEIGHT_NORMALIZATIONS as HEIGHT_NORMALIZATIONS
from .costs import MAX_COPAP_POINTS as MAX_COPAP_POINTS
from .costs import MAX_HEIGHT_WINDOW as MAX_HEIGHT_WINDOW
from .costs import _default_skip as _default_skip
from .costs import _height_options as _height_options
from .costs import _local_cost as _local_cost
from .costs import _options as _options
from .costs import _split as _split
from .retrieval import (
    DEFAULT_PROCRUSTES_WEIGHT,
    RETRIEVAL_HEIGHT_OPTIONS,
    matched_distance,
    pairwise_distances,
)
from .retrieval import RETRIEVAL_DISTANCES as RETRIEVAL_DISTANCES
from .retrieval import _matched_distances as _matched_distances
from .solver import _SOLVERS as _SOLVERS
from .solver import (
    CopapResult,
    Correspondence,
    best_cyclic_shift,
    copap,
    correspond,
    correspond_copap,
    correspond_shift,
)
from .solver import _as_cost as _as_cost

__all__ = [
    "Correspondence",
    "CopapResult",
    "CorrespondenceBatch",
    "PLSDOptions",
    "HeightOptions",
    "copap",
    "plsd_descriptors",
    "plsd_cost",
    "height_descriptors",
    "height_cost",
    "local_options",
    "copap_options",
    "correspond",
    "correspond_shift",
    "correspond_copap",
    "correspond_many",
    "align_many",
    "best_cyclic_shift",
    "mirror",
    "pairwise_distances",
    "matched_distance",
    "DEFAULT_SCALES",
    "RETRIEVAL_HEIGHT_OPTIONS",
    "DEFAULT_PROCRUSTES_WEIGHT",
    "MAX_COPAP_POINTS",
]
