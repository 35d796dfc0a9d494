"""Private Rust core of shapegrasp (PyO3). Use the public API in shapegrasp.correspond.

Errors are raised as the classes of :mod:`shapegrasp.errors` (``InvalidInputError``,
``InvalidCostError``, ``CompletionError``) or ``KeyboardInterrupt``; results are the
read-only classes below.
"""

from typing import final

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "CopapSolution",
    "PairBatch",
    "PairCorrespondence",
    "CompletionFit",
    "CompletionLayout",
    "LayoutCompletion",
    "core_version",
    "copap",
    "copap_many",
    "plsd_cost",
    "plsd_descriptors",
    "correspond_pair",
    "correspond_many",
    "height_cost",
    "height_correspond_many",
    "num_threads",
    "complete_fit",
    "completion_layout",
    "complete_at",
    "complete_grid",
    "PARALLEL_THRESHOLD",
]

PARALLEL_THRESHOLD: int

@final
class CopapSolution:
    @property
    def assignment(self) -> NDArray[np.int64]: ...
    @property
    def cost(self) -> float: ...
    @property
    def cut(self) -> int: ...

@final
class PairBatch:
    @property
    def assignment(self) -> NDArray[np.int64]: ...
    @property
    def cost(self) -> NDArray[np.float64]: ...

@final
class PairCorrespondence:
    @property
    def assignment(self) -> NDArray[np.int64]: ...
    @property
    def cost(self) -> float: ...
    @property
    def reflected(self) -> bool: ...

@final
class CompletionFit:
    @property
    def a(self) -> complex: ...
    @property
    def t(self) -> complex: ...
    @property
    def c(self) -> NDArray[np.float64]: ...
    @property
    def z(self) -> NDArray[np.complex128]: ...
    @property
    def u(self) -> NDArray[np.float64]: ...
    @property
    def rms(self) -> float: ...
    @property
    def cov(self) -> NDArray[np.float64]: ...

@final
class CompletionLayout:
    @property
    def slots(self) -> NDArray[np.complex128]: ...
    @property
    def observed(self) -> NDArray[np.bool_]: ...
    @property
    def counts(self) -> NDArray[np.int64]: ...

@final
class LayoutCompletion:
    @property
    def contour(self) -> NDArray[np.complex128]: ...
    @property
    def hidden(self) -> NDArray[np.bool_]: ...
    @property
    def fit(self) -> CompletionFit: ...
    @property
    def inferred_fraction(self) -> float: ...
    @property
    def evidence(self) -> float: ...

def core_version() -> str: ...
def copap(cost: NDArray[np.float64], skip: float, solver: str = "fast") -> CopapSolution: ...
def copap_many(costs: list[NDArray[np.float64]], skip: float) -> list[CopapSolution]: ...
def plsd_cost(
    a_re: NDArray[np.float64],
    a_im: NDArray[np.float64],
    b_re: NDArray[np.float64],
    b_im: NDArray[np.float64],
    weights: NDArray[np.float64],
    geodesic: bool,
) -> NDArray[np.float64]: ...
def plsd_descriptors(
    points: NDArray[np.float64], *, scales: list[float], samples: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...
def correspond_pair(
    source: NDArray[np.float64],
    target: NDArray[np.float64],
    *,
    scales: list[float],
    samples: int,
    weights: list[float],
    geodesic: bool,
    skip: float,
    reflection: bool,
) -> PairCorrespondence: ...
def correspond_many(
    re: list[NDArray[np.float64]],
    im: list[NDArray[np.float64]],
    pairs: NDArray[np.int64],
    weights: NDArray[np.float64],
    geodesic: bool,
    skip: float,
) -> PairBatch: ...
def height_cost(
    a: NDArray[np.float64], b: NDArray[np.float64], weights: NDArray[np.float64]
) -> NDArray[np.float64]: ...
def height_correspond_many(
    descriptors: list[NDArray[np.float64]],
    pairs: NDArray[np.int64],
    weights: NDArray[np.float64],
    skip: float,
) -> PairBatch: ...
def num_threads() -> int: ...
def complete_fit(
    y: NDArray[np.complex128],
    slots: NDArray[np.int64],
    counts: NDArray[np.int64],
    offsets: NDArray[np.int64],
    *,
    mean: NDArray[np.complex128],
    basis: NDArray[np.complex128],
    prior: NDArray[np.float64],
    residual: float,
    n_offsets: int,
    iters: int,
    refine: int,
) -> CompletionFit: ...
def completion_layout(
    segments: list[NDArray[np.float64]], *, n: int, h: float, gaps: str = "bridge"
) -> CompletionLayout: ...
def complete_at(
    segments: list[NDArray[np.float64]],
    *,
    h: float,
    offsets: NDArray[np.int64],
    mean: NDArray[np.complex128],
    basis: NDArray[np.complex128],
    prior: NDArray[np.float64],
    residual: float,
    weight: float,
    n_offsets: int,
    iters: int,
    refine: int,
    gaps: str = "bridge",
) -> LayoutCompletion: ...
def complete_grid(
    segments: list[NDArray[np.float64]],
    *,
    hs: list[float],
    gaps: list[str],
    mean: NDArray[np.complex128],
    basis: NDArray[np.complex128],
    prior: NDArray[np.float64],
    residual: float,
    weight: float,
    n_offsets: int,
    iters: int,
    refine: int,
) -> list[LayoutCompletion]: ...
