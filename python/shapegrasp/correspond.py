"""Point correspondences between contours: rigid cyclic shift, and COPAP over the PLSD cost.

Stage 3 of the pipeline (paper §IV). Before two contours can be compared by the
Procrustes metric, point k of one must be known to correspond to point φ_k of the other.

* ``method="shift"`` — both contours resampled to the same n points evenly by arc length,
  and the best cyclic shift of the start point chosen by FFT cross-correlation (the rigid
  correspondence of the paper's baseline). O(n log n).
* ``method="copap"`` — the cyclic order-preserving assignment (§IV-C, eq. 20) on the
  Procrustean Local Shape Distance (§IV-B, eq. 14–15), with a skip cost λ for unmatched
  points; solved in the Rust core by dynamic programming in O(nm log m).

The result is a :class:`Correspondence`: ``assignment[i]`` is the index of the target
point matched to source point i (-1 where source point i is skipped). A wildcard (hidden)
source point is simply a row of zero cost (§V-B); see :func:`copap`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._validate import as_contour, check_positive_int
from .contour import cumulative_arc_length, resample
from .errors import InvalidInputError
from .procrustes import preshape

__all__ = ["Correspondence", "correspond", "correspond_shift", "best_cyclic_shift", "mirror"]


def mirror(contour: NDArray[np.float64]) -> NDArray[np.float64]:
    """Mirror image of a canonical contour (x → -x), re-oriented to positive area.

    Point k of the result is point ``(n - 1 - k)`` of the input, mirrored.
    """
    out = contour[::-1].copy()
    out[:, 0] = -out[:, 0]
    return out


@dataclass(frozen=True)
class Correspondence:
    """A cyclic order-preserving correspondence from `source` points to `target` points.

    Attributes
    ----------
    source : (n, 2) ndarray of float64
        Source contour (canonical), e.g. a class mean shape.
    target : (m, 2) ndarray of float64
        Target contour (canonical), in its own frame.
    assignment : (n,) ndarray of intp
        ``assignment[i]`` is the target index matched to source point i, or -1 (skipped).
        Matched indices are cyclically increasing (in the mirrored order if `reflected`).
    cost : float
        The objective of the method: for ``"copap"`` the summed PLSD cost plus λ per
        skipped point (eq. 20); for ``"shift"`` the Procrustes distance after the shift.
    reflected : bool
        True when the target was matched as its mirror image (``allow_reflection=True``).
    method : str
        ``"shift"`` or ``"copap"``.
    """

    source: NDArray[np.float64]
    target: NDArray[np.float64]
    assignment: NDArray[np.intp]
    cost: float
    reflected: bool = False
    method: str = "shift"
    skip_cost: float = field(default=0.0)

    @property
    def matched_fraction(self) -> float:
        """Fraction of source points that are matched (not skipped)."""
        return float(np.mean(self.assignment >= 0))

    def resample_target(self) -> NDArray[np.float64]:
        """The target resampled in the source's point order.

        Row i is the target point matched to source point i; skipped source points are
        placed along the target's boundary, by arc length, evenly between the target points
        matched to their nearest matched neighbours. If `reflected`, the points are still in
        the target's frame (not mirrored) — the shape so traced is the mirror image's order.

        Returns
        -------
        points : (n, 2) ndarray of float64
        """
        tgt = self.target
        m = len(tgt)
        a = self.assignment
        order = np.arange(m)[::-1] if self.reflected else np.arange(m)
        pos = np.empty(m, dtype=np.intp)  # position of each target index along the match order
        pos[order] = np.arange(m)
        matched = np.flatnonzero(a >= 0)
        if len(matched) == 0:
            raise InvalidInputError("correspondence matches no point")
        walk = tgt[order]
        s = cumulative_arc_length(walk)  # (m + 1,), s[-1] = perimeter
        perim = s[-1]
        spos = s[pos[a[matched]]]  # arc-length coordinate of each matched target point
        # matched targets are cyclically increasing: unwrap the (single) wrap-around
        spos = spos + perim * np.concatenate([[0], np.cumsum(np.diff(spos) < 0)])
        n = len(a)
        # interpolate over the source index cyclically: one source lap is one target lap
        xi = np.concatenate([[matched[-1] - n], matched, [matched[0] + n]]).astype(np.float64)
        yi = np.concatenate([[spos[-1] - perim], spos, [spos[0] + perim]])
        t = np.interp(np.arange(n, dtype=np.float64), xi, yi) % perim
        closed = np.vstack([walk, walk[:1]])
        return np.column_stack([np.interp(t, s, closed[:, 0]), np.interp(t, s, closed[:, 1])])

    def plot(self, ax: Any = None, *, every: int = 1, offset: float | None = None) -> Any:
        """Draw both contours and the matched pairs as thin lines (like Fig. 3).

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Axes to draw into (a new figure if None).
        every : int
            Draw every `every`-th match line.
        offset : float, optional
            Horizontal offset added to the target for legibility (default: side by side).

        Returns
        -------
        ax : matplotlib Axes
        """
        from .plot import plot_correspondence

        return plot_correspondence(self, ax=ax, every=every, offset=offset)


def best_cyclic_shift(
    reference: NDArray[np.complex128], shapes: NDArray[np.complex128]
) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """Best cyclic shift of each shape onto the reference, by FFT cross-correlation.

    Parameters
    ----------
    reference : (n,) ndarray of complex128
        A pre-shape.
    shapes : (k, n) ndarray of complex128
        Pre-shapes.

    Returns
    -------
    shifts : (k,) ndarray of intp
        s maximising ``|sum_i conj(ref_i) · shape_{(i+s) mod n}|``.
    similarity : (k,) ndarray of float64
        That maximum, ``cos d_P`` at the best shift.
    """
    c = np.fft.ifft(np.conj(np.fft.fft(reference))[None, :] * np.fft.fft(shapes, axis=-1), axis=-1)
    mag = np.abs(c)
    shifts = np.argmax(mag, axis=-1).astype(np.intp)
    return shifts, np.clip(mag[np.arange(len(shapes)), shifts], 0.0, 1.0)


def correspond_shift(
    source: Any, target: Any, *, n_points: int | None = None, allow_reflection: bool = False
) -> Correspondence:
    """Rigid correspondence: the best cyclic shift of the target's start point.

    Both contours are resampled to `n_points` evenly spaced points (default: the number of
    source points) and the target's start point is chosen to maximise the Procrustes fit.

    Parameters
    ----------
    source, target : (N, 2) array_like
        Closed contours.
    n_points : int, optional
        Resampling size (>= 3).
    allow_reflection : bool
        Also try the target's mirror image and keep the better fit.

    Returns
    -------
    Correspondence
        With ``method="shift"`` and no skipped point; `source` and `target` are the
        resampled contours.
    """
    src = as_contour(source, name="source")
    tgt = as_contour(target, name="target")
    n = len(src) if n_points is None else check_positive_int(n_points, "n_points", minimum=3)
    src = resample(src, n) if len(src) != n else src
    tgt = resample(tgt, n)
    ref = preshape(src)
    cands = [preshape(tgt)]
    if allow_reflection:
        cands.append(preshape(mirror(tgt)))
    shifts, sim = best_cyclic_shift(ref, np.stack(cands))
    best = int(np.argmax(sim))
    idx = (np.arange(n) + shifts[best]) % n
    if best == 1:
        idx = (n - 1) - idx  # indices of the mirrored copy refer back to the original target
    return Correspondence(
        source=src,
        target=tgt,
        assignment=idx.astype(np.intp),
        cost=float(np.arccos(sim[best])),
        reflected=bool(best == 1),
        method="shift",
    )


def correspond(
    source: Any,
    target: Any,
    *,
    method: str = "shift",
    allow_reflection: bool = False,
    **options: Any,
) -> Correspondence:
    """Correspondence from `source` points to `target` points by the named method.

    Parameters
    ----------
    source, target : (N, 2) array_like
        Closed contours.
    method : {"shift", "copap"}
        Rigid cyclic shift, or COPAP on the PLSD cost.
    allow_reflection : bool
        Also match the target's mirror image.
    **options
        Passed to the method (``n_points`` for shift; ``skip_cost``, ``scales`` for copap).

    Returns
    -------
    Correspondence
    """
    if method == "shift":
        return correspond_shift(source, target, allow_reflection=allow_reflection, **options)
    raise InvalidInputError(f"method must be 'shift' or 'copap', got {method!r}")


def align_many(
    points: NDArray[np.float64],
    reference: NDArray[np.complex128],
    *,
    method: str = "shift",
    allow_reflection: bool = False,
    **options: Any,
) -> tuple[NDArray[np.complex128], NDArray[np.bool_], NDArray[np.float64]]:
    """Put many contours into the point order of a reference pre-shape.

    This is the correspondence step of model learning and classification (§IV intro):
    each contour is corresponded to the reference (a class mean) and re-sampled in the
    reference's point order.

    Parameters
    ----------
    points : (k, n, 2) ndarray of float64
        Canonical contours resampled to n points evenly by arc length.
    reference : (n,) ndarray of complex128
        Reference pre-shape (e.g. a class mean).
    method : {"shift", "copap"}
        Correspondence method.
    allow_reflection : bool
        Also match each contour's mirror image; mirrored matches are returned mirrored.
    **options
        Method options (see :func:`correspond`).

    Returns
    -------
    preshapes : (k, n) ndarray of complex128
        Pre-shapes in the reference's point order (mirrored where `reflected`).
    reflected : (k,) ndarray of bool
    cost : (k,) ndarray of float64
        The correspondence objective of each contour.
    """
    if method == "shift":
        z = preshape(points)
        shifts, sim = best_cyclic_shift(reference, z)
        n = z.shape[-1]
        idx = (np.arange(n)[None, :] + shifts[:, None]) % n
        out = np.take_along_axis(z, idx, axis=-1)
        refl = np.zeros(len(z), dtype=bool)
        if allow_reflection:
            zm = np.conj(z[:, ::-1])  # mirror image (x -> -x up to a rotation by pi)
            shifts_m, sim_m = best_cyclic_shift(reference, zm)
            refl = sim_m > sim
            idx_m = (np.arange(n)[None, :] + shifts_m[:, None]) % n
            out = np.where(refl[:, None], np.take_along_axis(zm, idx_m, axis=-1), out)
            sim = np.maximum(sim, sim_m)
        return out, refl, np.arccos(sim)
    raise InvalidInputError(f"method must be 'shift' or 'copap', got {method!r}")
