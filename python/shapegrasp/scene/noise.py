"""The depth sensor's noise model: how far a reading at depth z may stray, and why.

Scene layer. :class:`DepthNoise` gives every tolerance of the depth stage its number (the
support plane's inlier distance, the height an object must stand above it, the step that
cuts two surfaces apart, the crease scales, the projector's shadow). :data:`KINECT_V1`, the
default, is a Kinect-class structured-light camera:

* random error σ ≈ 1.6 mm · z² (z in metres): Khoshelham & Elberink, "Accuracy and Resolution
  of Kinect Depth Data for Indoor Mapping Applications", Sensors 12 (2012) 1437, who measure
  the random error growing quadratically to about 4 cm at 5 m (4 cm / 25 = 1.6 mm);
* disparity quantisation: 1/8 pixel of disparity with an IR focal length of about 580 px and
  a 7.5 cm baseline (the same paper, eq. 8), i.e. a depth step of z² / (8 · 580 · 0.075);
* storage quantisation: depth stored as whole millimetres (16-bit PNG), a 1 mm step.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage as ndi

from .._validate import check_positive_int, check_real
from ..errors import InputTypeError, InvalidInputError

__all__ = ["KINECT_V1", "DepthNoise"]

#: Steepest surface (to the viewing ray) whose neighbouring pixels are still one surface:
#: structured-light sensors lose the pattern beyond ~75° (Khoshelham & Elberink 2012, sec. 5),
#: so a larger step between neighbours is a discontinuity.
_MAX_SLANT = math.radians(75.0)
#: Gaussian quantile for "consistent with noise": 3 σ keeps 99.7 % of a plane's points.
_K_INLIER = 3.0
#: The σ of a reading at 1 m a depth camera can have, metres: from a metrology sensor's
#: 10 µm to 10 cm (twice the largest random term allowed, 5 cm)
_SIGMA_AT_1M = (1e-5, 0.1)


@dataclass(frozen=True)
class DepthNoise:
    """A depth sensor's noise model: standard deviation of a depth reading at depth z.

    ``sigma(z) = sqrt((random · z²)² + (step(z)² + storage²) / 12)`` with the disparity step
    ``step(z) = z² / (subpixel · focal_ir · baseline)`` (uniform quantisation has variance
    step² / 12).

    Parameters
    ----------
    random : float
        Random error coefficient, metres per m² (σ = random · z²). Default 1.6e-3:
        Khoshelham & Elberink 2012 (about 4 cm at 5 m).
    focal_ir : float
        Focal length of the depth (IR) camera, pixels. Default 580 (Kinect v1).
    baseline : float
        Projector-camera baseline, metres. Default 0.075 (Kinect v1).
    subpixel : float
        Disparity resolution, steps per pixel. Default 8 (Kinect v1, 1/8 px). 0 or inf: none.
    storage : float
        Step of the stored depth values, metres. Default 0.001 (millimetre PNGs).
    window : int
        Side of the sensor's matching window, pixels of the depth camera. Default 9:
        Kinect v1 matches a 9 × 9 (or 9 × 7) window of the speckle pattern (Konolige &
        Mihelich, ROS wiki "kinect_calibration/technical"). 0 or 1 for a sensor measuring
        each pixel alone (time of flight). A reading whose window lost a row's worth of
        pixels to a void was matched on a cut window and leans toward the side it still saw
        (:meth:`firm`).

    Another sensor is another instance (or a JSON file of these fields,
    :meth:`from_dict`; ``shapegrasp scene --depth-noise``). An active stereo camera: its
    depth camera's focal length and baseline, and ``random = σ_d / (focal_ir · baseline)``
    for a disparity error of σ_d pixels (RMS; the vendor's RMS error formula z² σ_d / (f B)
    is this model's random term); `subpixel` its disparity steps per pixel. A
    time-of-flight camera: ``window=1``, ``subpixel=0`` and ``baseline=0`` (no matching
    window, no disparity, no projector shadow), `random` fitted to its σ at the working
    distance. Values are checked: a clear error names a field out of range.

    `window` and :meth:`shadow` count the depth (IR) camera's pixels; in a depth image
    registered to an image of focal length fx one spans fx / `focal_ir` of its pixels
    (:meth:`image_pixels`; 0.91 for a Kinect v1 at 640 × 480, 1.81 at 1280 × 960).
    """

    random: float = 1.6e-3
    focal_ir: float = 580.0
    baseline: float = 0.075
    subpixel: float = 8.0
    storage: float = 1e-3
    window: int = 9

    def __post_init__(self) -> None:
        # each field within what a depth camera has (a focal length of 10 px to 1e5 px, a
        # baseline up to 10 m, a stored step up to 5 cm), and the whole σ at 1 m too
        for name, lo, hi, strict in (
            ("random", 0.0, 0.05, False),
            ("focal_ir", 10.0, 1e5, False),
            ("baseline", 0.0, 10.0, False),
            ("storage", 0.0, 0.05, True),
        ):
            v = check_real(getattr(self, name), f"DepthNoise.{name}", minimum=lo, strict_min=strict)
            if v > hi:
                raise InvalidInputError(f"DepthNoise.{name} must be <= {hi:g}, got {v:g}")
            object.__setattr__(self, name, v)
        sub = self.subpixel
        if isinstance(sub, bool) or not isinstance(sub, (int, float, np.integer, np.floating)):
            raise InputTypeError(
                f"DepthNoise.subpixel must be a real number, got {type(sub).__name__}"
            )
        try:
            sub = float(sub)
        except OverflowError:  # an int beyond the float range: as inf, no step
            sub = math.inf
        sub = 0.0 if sub == math.inf else sub  # inf: no disparity step, as 0
        sub = check_real(sub, "DepthNoise.subpixel", minimum=0.0)
        if sub > 0 and self.baseline == 0:
            raise InvalidInputError(
                "DepthNoise: a disparity step (subpixel > 0) needs a baseline > 0; a sensor "
                "without one (time of flight) has subpixel = 0"
            )
        object.__setattr__(self, "subpixel", sub)
        w = self.window
        if isinstance(w, (float, np.floating)) and float(w).is_integer():
            w = int(w)  # JSON writers give 9.0
        w = check_positive_int(w, "DepthNoise.window", minimum=0, maximum=99, why="pixels")
        object.__setattr__(self, "window", w)
        with np.errstate(over="ignore"):
            s1 = float(self.sigma(1.0))
        lo, hi = _SIGMA_AT_1M
        if not lo <= s1 <= hi:
            raise InvalidInputError(
                f"DepthNoise: sigma at 1 m is {s1:.3g} m, outside what a depth camera has "
                f"({lo:g} to {hi:g} m); check random, storage, subpixel, focal_ir and baseline"
            )

    def to_dict(self) -> dict[str, float | int]:
        """The fields as a JSON-ready dict (what :meth:`from_dict` reads)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_dict(cls, values: Any) -> DepthNoise:
        """A noise model from a mapping of field names to values (missing ones: Kinect v1).

        Raises a clear error for a key that is not a field, or a value out of range.
        """
        if not isinstance(values, Mapping):
            raise InputTypeError(
                f"a depth noise model is a mapping of field names, got {type(values).__name__}"
            )
        names = [f.name for f in fields(cls)]
        unknown = sorted(str(k) for k in values if k not in names)
        if unknown:
            raise InvalidInputError(
                f"unknown depth noise field(s) {', '.join(unknown)}; the fields: {', '.join(names)}"
            )
        return cls(**dict(values))

    def step(self, z: float) -> float:
        """Largest quantisation step (metres) of a reading at depth `z` metres."""
        disp = 0.0
        if self.subpixel > 0 and math.isfinite(self.subpixel):
            disp = z * z / (self.subpixel * self.focal_ir * self.baseline)
        return max(disp, self.storage)

    def sigma(self, z: Any) -> NDArray[np.float64]:
        """Depth standard deviation (metres) at depth `z` (metres, any shape)."""
        z2 = np.square(np.asarray(z, dtype=np.float64))
        var = (self.random * z2) ** 2 + self.storage**2 / 12.0
        if self.subpixel > 0 and math.isfinite(self.subpixel):
            var = var + (z2 / (self.subpixel * self.focal_ir * self.baseline)) ** 2 / 12.0
        return np.sqrt(var)

    def image_pixels(self, n: float, fx: float | None) -> float:
        """Pixels of an image of focal length `fx` (pixels) that `n` depth-camera pixels span.

        ``n · fx / focal_ir``; `n` itself when `fx` is None (the depth image has the
        sensor's own pixels).
        """
        return float(n) if fx is None else float(n) * float(fx) / self.focal_ir

    def shadow(self, z_near: float, z_far: float) -> float:
        """Width (depth-camera pixels) of the band the sensor cannot measure beside an edge.

        The projector, `baseline` metres to the camera's side, does not light the farther
        surface (at `z_far` metres) for a disparity of ``focal_ir · baseline · (1 / z_near -
        1 / z_far)`` pixels next to the nearer one's edge (at `z_near`; Khoshelham &
        Elberink 2012's triangulation, eq. 8). 0 when `z_far` is not farther. In an
        image's pixels: :meth:`image_pixels`.
        """
        return self.focal_ir * self.baseline * max(1.0 / z_near - 1.0 / z_far, 0.0)

    def firm(self, valid: NDArray[np.bool_], fx: float | None = None) -> NDArray[np.bool_]:
        """The readings matched on a whole window: (H, W) bool, a subset of `valid`.

        `valid` (H, W) bool marks the pixels with a measurement. A reading whose window
        (`window` × `window` pixels around it) holds as many pixels without measurement as
        one of its rows was matched on a cut window, and the match leans toward the side it
        still saw: on a table seen at a slant, toward its nearer rows, so readings along a
        void can stand above an object's height threshold though nothing stands there.
        Scattered single dropouts (fewer than a row's worth) do not cut the window.
        `fx` (pixels): the focal length of the image `valid` is registered to; the window
        is then :meth:`image_pixels` of `window`, rounded to the nearest odd side (9 stays
        9 at 640 × 480, 17 at 1280 × 960). None: `valid` has the sensor's own pixels and
        the window is `window`.
        """
        w = max(int(self.window), 1)
        if fx is not None and w > 1:  # a sensor measuring each pixel alone has no window
            w = 2 * int(math.floor((self.image_pixels(w, fx) - 1.0) / 2.0 + 0.5)) + 1
        valid = np.asarray(valid, dtype=bool)
        if w == 1 or valid.all():
            return valid.copy()
        lost = ndi.uniform_filter((~valid).astype(np.float64), w, mode="constant") * (w * w)
        return np.asarray(valid & (np.rint(lost) < w))

    def surface_step(self, z: Any, f: float) -> NDArray[np.float64]:
        """Largest depth difference (metres) of neighbouring pixels on one surface.

        What a surface at the steepest measurable slant (75° to the ray, :data:`_MAX_SLANT`)
        gives over one pixel at depth `z` (metres, any shape) and focal length `f` (pixels),
        z · tan 75° / f, plus 3 σ of the difference of two readings (√2 σ(z)). A larger
        step between neighbours is a depth discontinuity.
        """
        z = np.asarray(z, dtype=np.float64)
        return z * math.tan(_MAX_SLANT) / f + _K_INLIER * math.sqrt(2) * self.sigma(z)


#: The default noise model: a Kinect v1 storing millimetres (the module's references).
KINECT_V1 = DepthNoise()


#: The scatter (:func:`pixel_scatter`) that says a frame is noisier than its model: three
#: times the model's σ. Up to three times a Kinect's random error its model finds as many
#: objects as the frame's own (docs/results.md, "Another sensor's noise"); beyond, fewer and
#: then none. A Kinect v1's own frames read under half of its σ (its noise is correlated
#: over the matching window, which second differences do not see).
_NOISIER = 3.0
#: The scatter that says the model is far noisier than the frame: a tenth of its σ, four
#: times under what a Kinect's own frames read against its model (0.4).
_QUIETER = 0.1


def pixel_scatter(depth: Any, *, lines: int = 1) -> tuple[float, float]:
    """The white depth noise a frame shows, as ``(k, z)``: σ ≈ k z², at median depth z.

    `depth` (H, W) metres, NaN (or 0) where nothing was measured; `lines`: read every
    `lines`-th row and column only (neighbours along each stay neighbours: 4 reads 153,000
    of a 640 x 480 frame's 612,000 second differences, in 3 ms instead of 10). The median
    absolute second difference of neighbouring readings along rows and columns, per z², scaled to a
    Gaussian's σ (MAD · 1.4826 / √6: a second difference of white noise has variance 6 σ²).
    Surfaces are locally linear in depth, so their shape does not enter; edges are too few
    to move the median. It reads white noise (the synthetic frames' k) within 1 % at
    k >= 5 mm/m², within 10 % at 1.6 (where the 1 mm storage steps add), and under-reads
    noise correlated between neighbours: a Kinect v1's frames (OSD, 0.8 m) read 0.7-0.9
    mm/m² against its model's 1.85. NaN (both) when no three readings in a row are measured.
    """
    d = np.asarray(depth, dtype=np.float64)
    if d.ndim != 2:
        raise InvalidInputError(f"depth must be an (H, W) array of metres, got shape {d.shape}")
    if isinstance(lines, bool) or not isinstance(lines, int | np.integer) or lines < 1:
        raise InvalidInputError(f"lines must be a whole number >= 1, got {lines!r}")
    d = np.where(d > 0, d, np.nan)  # 0 (and NaN) = no reading
    step = int(lines)
    meds = []
    for a in (d[::step], d.T[::step]):
        s2 = a[:, :-2] - 2.0 * a[:, 1:-1] + a[:, 2:]
        ok = np.isfinite(s2)
        if ok.any():
            meds.append(float(np.median(np.abs(s2[ok]) / a[:, 1:-1][ok] ** 2)))
    if not meds:
        return math.nan, math.nan
    return float(np.median(meds)) * 1.4826 / math.sqrt(6.0), float(np.nanmedian(d[::step]))


def scatter_hint(depth: Any, noise: Any = None, *, lines: int = 1, quieter: bool = True) -> str:
    """A hint when `depth` scatters far more or far less than `noise` allows, else "".

    More than :data:`_NOISIER` times the model's σ at the frame's median depth: a noisier
    sensor than the model; under :data:`_QUIETER` times (unless `quieter` is False): a
    model far noisier than the sensor. `noise`: a DepthNoise, a dict of its fields, or None
    (Kinect v1); `lines` as :func:`pixel_scatter` takes it.
    """
    noise = _check_noise(noise)
    k, z = pixel_scatter(depth, lines=lines)
    if not (math.isfinite(k) and z > 0):
        return ""
    seen, model = k * z * z, float(noise.sigma(z))
    if (_QUIETER * model <= seen or not quieter) and seen <= _NOISIER * model:
        return ""
    what = (
        "a noisier sensor than the model (pass its depth_noise=, shapegrasp scene --depth-noise)"
        if seen > model
        else "a model far noisier than the sensor, whose tolerances hide what stands low "
        "(check depth_noise=, --depth-noise)"
    )
    return (
        f"the readings scatter by about {1000 * seen:.2g} mm at {z:.2f} m, "
        f"{seen / model:.2g} times the noise model's {1000 * model:.2g} mm: {what}"
    )


def _check_noise(noise: Any, name: str = "noise") -> DepthNoise:
    """`noise` as a DepthNoise: one, a mapping of its fields, or None (:data:`KINECT_V1`)."""
    if noise is None:
        return KINECT_V1
    if isinstance(noise, Mapping):
        return DepthNoise.from_dict(noise)
    if not isinstance(noise, DepthNoise):
        raise InputTypeError(
            f"{name} must be a DepthNoise or a dict of its fields, got {type(noise).__name__}"
        )
    return noise
