"""The result of grasp planning: a two-finger grasp with its independent contact regions."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InvalidInputError

__all__ = ["Grasp"]


def _frozen(value: ArrayLike, dtype: Any) -> NDArray[Any]:
    arr = np.array(value, dtype=dtype, copy=True)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Grasp:
    """A two-finger grasp with its independent contact regions.

    Attributes
    ----------
    contacts : (2, 2) ndarray of float64
        Recommended finger points (x, y), one per row: for each region, the contour point
        closest (by arc length) to the middle of the region (of two as close, the first).
        Contour units. Their distance is the property `width` (contour units too: pixels
        in a scene, beside the metric ``opening`` of an RGB-D frame's JSON).
    normals : (2, 2) ndarray of float64
        Inward unit normals of the contour at `contacts` (the planner's smoothed estimate).
    regions : tuple of two (k_i, 2) ndarrays of float64
        Contour points where finger i may be placed; any pair of points, one from each region,
        is force-closed (and within the gripper opening, if one was given).
    indices : tuple of two (k_i,) ndarrays of intp
        Indices of the `regions` points in the contour passed to :func:`plan_grasps`
        (``contour[indices[i]] == regions[i]``); each is a contiguous run of the closed contour
        listed in increasing (cyclic) index order.
    quality : float
        Placement tolerance (Nguyen's criterion): arc length of the shorter region divided by
        the contour perimeter. Dimensionless, in [0, 0.5].
    epsilon : float
        Ferrari-Canny ε of the recommended contacts: radius of the largest origin-centred
        ball inside the convex hull of the four contact wrenches (each friction cone linearised
        by its two unit edge forces; torque about the contour's area centroid divided by the
        contour's RMS radius). Dimensionless; 0 if the contacts are not force-closed (always 0
        for ``friction == 0``, whose cones are degenerate).
    friction : float
        Coulomb friction coefficient the grasp was planned for.
    contour : (N, 2) ndarray of float64
        The contour the grasp was planned on (as passed in, as float64), for plotting.
    nominal_indices : tuple of two (k_i,) ndarrays of intp
        Nguyen's regions with the planning polygon's own normals (``robust=False`` in
        :func:`plan_grasps`): the largest such rectangle around the grasp. Same convention as
        `indices`; equal to it for a nominal grasp.
    robust_indices : tuple of two (k_i,) ndarrays of intp
        The robust regions (``robust=True``): force-closed for every placement between the
        planning points and every normal within the margin of the dense boundary's, corners
        cut (:mod:`shapegrasp.grasp.boundary`). Equal to `indices` for a robust grasp; for a
        nominal grasp, the largest robust rectangle inside its regions (possibly empty).
    margin : float
        Margin angle (radians) of the robust regions; 0 if they were not computed.
    robust : bool
        Whether `regions` are the robust regions (else the nominal ones).
    """

    contacts: NDArray[np.float64]
    normals: NDArray[np.float64]
    regions: tuple[NDArray[np.float64], NDArray[np.float64]]
    indices: tuple[NDArray[np.intp], NDArray[np.intp]]
    quality: float
    epsilon: float
    friction: float
    contour: NDArray[np.float64] = field(repr=False)
    nominal_indices: tuple[NDArray[np.intp], NDArray[np.intp]] | None = field(
        default=None, repr=False
    )
    robust_indices: tuple[NDArray[np.intp], NDArray[np.intp]] | None = field(
        default=None, repr=False
    )
    margin: float = 0.0
    robust: bool = False

    def __post_init__(self) -> None:
        contacts = _frozen(self.contacts, np.float64)
        normals = _frozen(self.normals, np.float64)
        if contacts.shape != (2, 2) or normals.shape != (2, 2):
            raise InvalidInputError(
                f"Grasp contacts and normals must have shape (2, 2), got {contacts.shape} "
                f"and {normals.shape}"
            )
        if len(self.regions) != 2 or len(self.indices) != 2:
            raise InvalidInputError("Grasp regions and indices must be pairs")
        regions = tuple(_frozen(r, np.float64).reshape(-1, 2) for r in self.regions)
        indices = tuple(_frozen(i, np.intp).reshape(-1) for i in self.indices)
        object.__setattr__(self, "contacts", contacts)
        object.__setattr__(self, "normals", normals)
        object.__setattr__(self, "regions", regions)
        object.__setattr__(self, "indices", indices)
        object.__setattr__(self, "quality", float(self.quality))
        object.__setattr__(self, "epsilon", float(self.epsilon))
        object.__setattr__(self, "friction", float(self.friction))
        object.__setattr__(self, "contour", _frozen(self.contour, np.float64).reshape(-1, 2))
        object.__setattr__(self, "margin", float(self.margin))
        object.__setattr__(self, "robust", bool(self.robust))
        empty = (np.zeros(0, np.intp), np.zeros(0, np.intp))
        for name, default in (
            ("nominal_indices", empty if self.robust else indices),
            ("robust_indices", indices if self.robust else empty),
        ):
            value = getattr(self, name)
            if value is None:
                value = default
            if len(value) != 2:
                raise InvalidInputError(f"Grasp {name} must be a pair")
            object.__setattr__(self, name, tuple(_frozen(i, np.intp).reshape(-1) for i in value))

    @property
    def nominal_regions(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Contour points of `nominal_indices`, (k_i, 2) each."""
        assert self.nominal_indices is not None  # set by __post_init__
        return (self.contour[self.nominal_indices[0]], self.contour[self.nominal_indices[1]])

    @property
    def robust_regions(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Contour points of `robust_indices`, (k_i, 2) each (empty if there are none)."""
        assert self.robust_indices is not None  # set by __post_init__
        return (self.contour[self.robust_indices[0]], self.contour[self.robust_indices[1]])

    @property
    def width(self) -> float:
        """Distance between the two recommended contacts (the gripper opening), contour units."""
        return float(np.hypot(*(self.contacts[1] - self.contacts[0])))

    def to_dict(self) -> dict[str, Any]:
        """Return the grasp as JSON-friendly Python lists, ints and floats.

        Returns
        -------
        dict
            Keys ``contacts`` and ``normals`` (2 x 2 nested lists), ``regions`` (two lists of
            [x, y]), ``indices`` (two lists of int), ``quality``, ``epsilon``, ``friction`` and
            ``width`` (floats), ``nominal_indices`` and ``robust_indices`` (two lists of int
            each), ``margin`` (float) and ``robust`` (bool). The contour is not included.
        """
        return {
            "contacts": self.contacts.tolist(),
            "normals": self.normals.tolist(),
            "regions": [r.tolist() for r in self.regions],
            "indices": [[int(k) for k in i] for i in self.indices],
            "quality": self.quality,
            "epsilon": self.epsilon,
            "friction": self.friction,
            "width": self.width,
            "nominal_indices": [[int(k) for k in i] for i in self.nominal_indices or ()],
            "robust_indices": [[int(k) for k in i] for i in self.robust_indices or ()],
            "margin": self.margin,
            "robust": self.robust,
        }

    def plot(self, ax: Any = None) -> Any:
        """Draw the contour, the two contact regions, the contacts and their friction cones.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw into. If None, a new :class:`matplotlib.figure.Figure` (not registered
            with pyplot, so this works with any backend, including Agg) is created; reach it
            through ``ax.figure``.

        Returns
        -------
        matplotlib.axes.Axes
            The axes drawn into, with equal aspect and the y axis pointing down (image frame).
        """
        if ax is None:
            from matplotlib.figure import Figure

            ax = Figure().add_subplot()
        closed = np.vstack([self.contour, self.contour[:1]])
        ax.plot(closed[:, 0], closed[:, 1], color="0.4", lw=1.0, label="contour")
        colours = ("tab:red", "tab:blue")
        for k in range(2):
            reg = self.regions[k]
            ax.plot(
                reg[:, 0],
                reg[:, 1],
                color=colours[k],
                lw=4.0,
                solid_capstyle="round",
                label=f"region {k + 1}",
            )
        ax.plot(self.contacts[:, 0], self.contacts[:, 1], "k--", lw=0.8)
        ax.plot(
            self.contacts[:, 0],
            self.contacts[:, 1],
            "o",
            ms=9,
            mfc="none",
            mec="k",
            mew=1.5,
            label="contacts",
        )
        span = float(np.ptp(self.contour, axis=0).max())
        length = 0.15 * span
        alpha = float(np.arctan(self.friction))
        for k in range(2):
            c = self.contacts[k]
            n = self.normals[k]
            edges = [_rotate(n, s * alpha) for s in (1.0, -1.0)]
            wedge = np.array([c, c + length * edges[0], c + length * edges[1]])
            ax.fill(wedge[:, 0], wedge[:, 1], color=colours[k], alpha=0.25, lw=0)
            for e in edges:
                ax.plot(
                    [c[0], c[0] + length * e[0]],
                    [c[1], c[1] + length * e[1]],
                    color=colours[k],
                    lw=1.0,
                )
        ax.set_aspect("equal")
        if not ax.yaxis_inverted():
            ax.invert_yaxis()
        ax.set_title(f"quality {self.quality:.3f}, epsilon {self.epsilon:.3f}")
        return ax


def _rotate(v: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])
