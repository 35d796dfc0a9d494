"""Private Rust core of shapegrasp (PyO3). Use the public API in shapegrasp.correspond."""

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "CoreError",
    "core_version",
    "copap",
    "copap_many",
    "plsd_cost",
    "correspond_many",
    "height_cost",
    "height_correspond_many",
    "num_threads",
    "complete_fit",
    "completion_layout",
    "complete_at",
    "PARALLEL_THRESHOLD",
]

PARALLEL_THRESHOLD: int

class CoreError(ValueError): ...

def core_version() -> str: ...
def copap(
    cost: NDArray[np.float64], skip: float, solver: str = "fast"
) -> tuple[NDArray[np.int64], float, int]: ...
def copap_many(
    costs: list[NDArray[np.float64]], skip: float
) -> list[tuple[NDArray[np.int64], float]]: ...
def plsd_cost(
    a_re: NDArray[np.float64],
    a_im: NDArray[np.float64],
    b_re: NDArray[np.float64],
    b_im: NDArray[np.float64],
    weights: NDArray[np.float64],
    geodesic: bool,
) -> NDArray[np.float64]: ...
def correspond_many(
    re: list[NDArray[np.float64]],
    im: list[NDArray[np.float64]],
    pairs: NDArray[np.int64],
    weights: NDArray[np.float64],
    geodesic: bool,
    skip: float,
) -> tuple[NDArray[np.int64], NDArray[np.float64]]: ...
def height_cost(
    a: NDArray[np.float64], b: NDArray[np.float64], weights: NDArray[np.float64]
) -> NDArray[np.float64]: ...
def height_correspond_many(
    descriptors: list[NDArray[np.float64]],
    pairs: NDArray[np.int64],
    weights: NDArray[np.float64],
    skip: float,
) -> tuple[NDArray[np.int64], NDArray[np.float64]]: ...
def num_threads() -> int: ...
def complete_fit(
    y: NDArray[np.complex128],
    slots: NDArray[np.int64],
    counts: NDArray[np.int64],
    offsets: NDArray[np.int64],
    mean: NDArray[np.complex128],
    basis: NDArray[np.complex128],
    prior: NDArray[np.float64],
    residual: float,
    n_offsets: int,
    iters: int,
    refine: int,
) -> tuple[
    complex,
    complex,
    NDArray[np.float64],
    NDArray[np.complex128],
    NDArray[np.float64],
    float,
    NDArray[np.float64],
]: ...
def completion_layout(
    segments: list[NDArray[np.float64]], n: int, h: float, gaps: str = "bridge"
) -> tuple[NDArray[np.complex128], NDArray[np.bool_], NDArray[np.int64]]: ...
def complete_at(
    segments: list[NDArray[np.float64]],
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
) -> tuple[
    NDArray[np.complex128],
    NDArray[np.bool_],
    complex,
    complex,
    NDArray[np.float64],
    NDArray[np.complex128],
    NDArray[np.float64],
    float,
    NDArray[np.float64],
    float,
    float,
]: ...
