"""Simulated robot retrieval of one object class from a pile of toys (paper §VI-§VII).

The paper's manipulation experiments (§VII, figures 7-8 and the 20 piles of toys) seek one
object class in a box of toys and count the grasps needed to retrieve it: a naive robot first
removes every object lying on top of the desired one until it is fully in view, while the
model-based robot classifies and completes the partly hidden contours and grasps the desired
object at once when it can (3 grasps down to 1 on the two examples; 33 of 35 grasps executed
on the 20 piles). This module re-creates that experiment synthetically, with the truth known:

* the piles are :class:`shapegrasp.synthetic.Pile` objects drawn by
  :func:`shapegrasp.synthetic.make_pile`: random toys with overlaps (every object stays at
  least 40 % visible), the desired class buried under at least one other object by default;
  :meth:`~shapegrasp.synthetic.Pile.render` draws a pile as a photograph of a wood table
  and returns the ground-truth label image of the top-most object at each pixel;
* :func:`retrieval_simulation` runs the robot loop on seeded piles: render, analyse the
  image with :func:`shapegrasp.scene.analyze_scene` (segmentation, classification, completion,
  grasp planning and the grasp-or-remove decision of §VI), execute the plan on the *true*
  pile, remove what was picked up, and repeat; or the naive baseline, which removes the
  objects above the target using the true depth order and then grasps the fully visible
  target.

Execution model
---------------
A planned grasp is mapped to the true object that has the largest pixel overlap with the
planned object's segments. It is *executed* by snapping each planned contact to the nearest
point of that object's true full contour (resampled to about 2 px spacing) and taking the true
contour's inward normal there (the chord-sum estimate of :mod:`shapegrasp.grasp`); the grasp
succeeds if :func:`shapegrasp.grasp.is_force_closure` accepts those contacts. A successful grasp
lifts the object out of the pile; a failed one leaves the pile unchanged and the robot tries
again at the next step. The simulation is planar: it does not test reachability, collisions of
the fingers with other objects, or whether lifting an object disturbs the rest of the pile.

Coordinates follow the package convention: (x, y) = (column, row) in pixels.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import check_positive_int, check_real, check_rng
from ..errors import InputTypeError, InvalidInputError, ShapeGraspError
from ..grasp import Grasp, _default_window, _normals, is_force_closure, plan_grasps
from ..synthetic import Pile, make_pile

__all__ = ["retrieval_simulation", "check_grasp", "STRATEGIES"]

#: Strategies of :func:`retrieval_simulation`.
STRATEGIES: tuple[str, ...] = ("model", "naive")

_SAME_GRASP = 3.0  # pixels: two contact pairs closer than this are the same grasp


# --------------------------------------------------------------------------------------------
# Executing a grasp on the true shape
# --------------------------------------------------------------------------------------------


def check_grasp(
    contacts: ArrayLike,
    contour: ArrayLike,
    friction: float,
    *,
    normal_window: int | None = None,
) -> tuple[bool, NDArray[np.float64], NDArray[np.intp]]:
    """Execute a planned grasp on the true shape: snap the contacts and test force closure.

    Parameters
    ----------
    contacts : (2, 2) array_like
        Planned finger points (x, y).
    contour : (N, 2) array_like
        The object's true closed contour (e.g. from :func:`~shapegrasp.synthetic.true_contour`).
    friction : float
        Coulomb friction coefficient (>= 0).
    normal_window : int, optional
        Chord-sum half-width of the normal estimate; default as :func:`~shapegrasp.grasp.
        plan_grasps` (``max(1, round(N / 100))``).

    Returns
    -------
    force_closed : bool
        Whether the snapped contacts with the true inward normals are force-closed.
    snap : (2,) ndarray of float64
        Distance of each planned contact to the point it was snapped to (pixels).
    index : (2,) ndarray of intp
        Index in `contour` of each snapped contact.

    Raises
    ------
    InvalidInputError
        If `contacts` is not (2, 2) or `friction` is negative.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    >>> disc = np.c_[30 * np.cos(t), 30 * np.sin(t)]
    >>> ok, snap, _ = check_grasp([[-31.0, 0.0], [29.0, 1.0]], disc, 0.5)
    >>> ok, bool(snap.max() < 1.1)
    (True, True)
    """
    p = np.asarray(contacts, dtype=np.float64)
    if p.shape != (2, 2) or not np.all(np.isfinite(p)):
        raise InvalidInputError(f"contacts must be a finite (2, 2) array, got shape {p.shape}")
    mu = check_real(friction, "friction", minimum=0.0)
    pts = np.asarray(contour, dtype=np.float64)
    n = len(pts)
    w = (
        _default_window(n)
        if normal_window is None
        else check_positive_int(normal_window, "normal_window")
    )
    nrm, _ = _normals(pts, min(w, max(1, (n - 1) // 2)))
    d2 = np.sum((p[:, None, :] - pts[None, :, :]) ** 2, axis=2)
    idx = np.argmin(d2, axis=1).astype(np.intp)
    snap = np.sqrt(d2[np.arange(2), idx])
    q, nq = pts[idx], nrm[idx]
    if not np.all(np.isfinite(nq)) or idx[0] == idx[1]:
        return False, snap, idx
    return bool(is_force_closure(q, nq, mu)), snap, idx


# --------------------------------------------------------------------------------------------
# The robot loop
# --------------------------------------------------------------------------------------------


def _get(obj: Any, name: str, default: Any = None) -> Any:
    if isinstance(obj, Mapping):
        return obj.get(name, default)
    return getattr(obj, name, default)


def _match_true_object(
    seg_labels: NDArray[Any], segments: Sequence[int], truth: NDArray[np.int32], n: int
) -> tuple[int | None, int]:
    """The true object (index) with the largest pixel overlap with the given segments."""
    if seg_labels.shape != truth.shape:
        raise InvalidInputError(
            f"analysis labels have shape {seg_labels.shape}, the image {truth.shape}"
        )
    sel = np.isin(seg_labels, np.asarray(list(segments)))
    counts = np.bincount(truth[sel].ravel(), minlength=n + 1)
    counts[0] = 0
    if counts.max() == 0:
        return None, 0
    best = int(np.argmax(counts))
    return best - 1, int(counts[best])


def _fallback_grasp(obj: Any, friction: float, max_width: float | None) -> Grasp | None:
    """Best grasp on an analysed object's completion, observed points only."""
    comp = _get(obj, "completion")
    grasps = _get(obj, "grasps") or []
    if grasps:
        return grasps[0]
    if comp is None:
        return None
    contour = np.asarray(_get(comp, "contour"), dtype=np.float64)
    hidden = _get(comp, "hidden")
    observed = None if hidden is None else ~np.asarray(hidden, dtype=bool)
    try:
        found = plan_grasps(contour, observed=observed, friction=friction, max_width=max_width)
    except ShapeGraspError:
        return None
    return found[0] if found else None


class _Tally:
    """Counters of one pile."""

    def __init__(self) -> None:
        self.grasps = 0
        self.force_closed = 0
        self.wrong = 0
        self.removals = 0
        self.failed = 0
        self.snap: list[float] = []
        self.analysis_seconds = 0.0
        self.steps: list[dict[str, Any]] = []


def _execute(
    pile: Pile,
    t: int,
    contacts: NDArray[np.float64],
    friction: float,
    snap_tolerance: float | None,
    require_visible_contacts: bool,
    tally: _Tally,
) -> tuple[bool, dict[str, Any]]:
    """Execute a grasp on true object `t`; update the tally; return (success, step info)."""
    contour = pile.contour(t)
    ok, snap, idx = check_grasp(contacts, contour, friction)
    on_hidden = bool(np.any(pile.hidden(t)[idx]))
    if snap_tolerance is not None and float(snap.max()) > snap_tolerance:
        ok = False
    if require_visible_contacts and on_hidden:
        ok = False
    tally.grasps += 1
    tally.force_closed += int(ok)
    tally.failed += int(not ok)
    tally.snap.extend(float(s) for s in snap)
    info = {
        "true_object": int(pile.objects[t]["id"]),
        "true_label": pile.objects[t]["label"],
        "force_closed": ok,
        "snap_distance": float(snap.max()),
        "contact_on_hidden": on_hidden,
    }
    return ok, info


def _near_any(contacts: NDArray[np.float64], tried: list[NDArray[np.float64]]) -> bool:
    """Whether a contact pair is within `_SAME_GRASP` px of a tried pair (either order)."""
    for c in tried:
        same = np.hypot(*(contacts - c).T).max()
        swapped = np.hypot(*(contacts[::-1] - c).T).max()
        if min(same, swapped) <= _SAME_GRASP:
            return True
    return False


def _run_model(
    pile: Pile,
    library: Any,
    analyze: Callable[..., Any],
    opts: dict[str, Any],
    render_gen: np.random.Generator,
    render_options: dict[str, Any],
    use_true_labels: bool,
    max_steps: int,
    friction: float,
    max_width: float | None,
    snap_tolerance: float | None,
    require_visible_contacts: bool,
    avoid_failed_grasps: bool,
    catch_errors: bool,
) -> tuple[_Tally, bool, str | None]:
    tally = _Tally()
    failed_contacts: dict[int, list[NDArray[np.float64]]] = {}  # true id -> failed grasps
    for step in range(max_steps):
        image, truth = pile.render(render_gen, **render_options)
        t0 = time.perf_counter()
        try:
            analysis = analyze(
                truth if use_true_labels else image, library, target=pile.target, **opts
            )
        except Exception as exc:
            if not (catch_errors or isinstance(exc, ShapeGraspError)):
                raise
            return tally, False, f"step {step}: analysis failed ({type(exc).__name__}: {exc})"
        tally.analysis_seconds += time.perf_counter() - t0
        plan = _get(analysis, "plan") or {}
        action = _get(plan, "action")
        obj_id = _get(plan, "object")
        reason = str(_get(plan, "reason", ""))
        rec: dict[str, Any] = {"step": step, "action": action, "reason": reason}
        tally.steps.append(rec)
        if action not in ("grasp", "remove") or obj_id is None:
            return tally, False, f"step {step}: no plan ({reason or action!r})"
        objects = list(_get(analysis, "objects") or [])
        found = [o for o in objects if _get(o, "id") == obj_id]
        if not found:
            return tally, False, f"step {step}: the plan names an unknown object {obj_id!r}"
        obj = found[0]
        rec.update(planned_object=obj_id, planned_label=_get(obj, "label"))
        grasp = _get(plan, "grasp")
        if grasp is None:
            grasp = _fallback_grasp(obj, friction, max_width)
            rec["fallback_grasp"] = grasp is not None
        if grasp is None:
            return tally, False, f"step {step}: no grasp for the planned {action} ({reason})"
        seg_labels = np.asarray(_get(analysis, "labels"))
        t, overlap = _match_true_object(seg_labels, _get(obj, "segments"), truth, len(pile))
        if t is None:  # the planned segments lie on the table: the fingers close on nothing
            tally.grasps += 1
            tally.failed += 1
            rec.update(outcome="missed", force_closed=False)
            continue
        rec["overlap_pixels"] = overlap
        contacts = np.asarray(_get(grasp, "contacts"), dtype=np.float64)
        tried = failed_contacts.setdefault(int(pile.objects[t]["id"]), [])
        if avoid_failed_grasps and _near_any(contacts, tried):
            for k, alt in enumerate(_get(obj, "grasps") or []):
                c = np.asarray(_get(alt, "contacts"), dtype=np.float64)
                if not _near_any(c, tried):
                    contacts = c
                    rec["alternative_grasp"] = k
                    break
        ok, info = _execute(
            pile,
            t,
            contacts,
            friction,
            snap_tolerance,
            require_visible_contacts,
            tally,
        )
        if not ok:
            tried.append(contacts)
        rec.update(info)
        is_target = pile.objects[t]["label"] == pile.target
        if not ok:
            rec["outcome"] = "failed"
            if action == "grasp" and not is_target:
                tally.wrong += 1
            continue
        if is_target:
            if action == "grasp":
                rec["outcome"] = "retrieved"
                return tally, True, None
            rec["outcome"] = "target_removed"
            return tally, False, f"step {step}: the target was removed as an occluder"
        if action == "grasp":
            tally.wrong += 1
            rec["outcome"] = "wrong_object"
        else:
            tally.removals += 1
            rec["outcome"] = "removed"
        pile = pile.remove(t)
    return tally, False, f"not retrieved in {max_steps} steps"


def _run_naive(
    pile: Pile,
    max_steps: int,
    friction: float,
    max_width: float | None,
) -> tuple[_Tally, bool, str | None]:
    tally = _Tally()
    ti = pile.target_index
    assert ti is not None
    target_id = pile.objects[ti]["id"]
    queue = [pile.objects[j]["id"] for j in pile.blocking(ti)] + [target_id]
    step = 0
    while queue:
        if step >= max_steps:
            return tally, False, f"not retrieved in {max_steps} steps"
        oid = queue[0]
        k = pile.index_of(oid)
        contour = pile.contour(k)  # fully visible now: everything above it was removed
        grasps = plan_grasps(contour, friction=friction, max_width=max_width, top=1)
        rec: dict[str, Any] = {
            "step": step,
            "action": "grasp" if oid == target_id else "remove",
            "planned_object": oid,
            "planned_label": pile.objects[k]["label"],
        }
        tally.steps.append(rec)
        if not grasps:
            rec["outcome"] = "no_grasp"
            label = rec["planned_label"]
            return tally, False, f"step {step}: no force-closure grasp on the {label}"
        ok, info = _execute(pile, k, grasps[0].contacts, friction, None, False, tally)
        rec.update(info)
        step += 1
        if not ok:  # pragma: no cover - planned on the true contour itself
            rec["outcome"] = "failed"
            continue
        if oid == target_id:
            rec["outcome"] = "retrieved"
            return tally, True, None
        rec["outcome"] = "removed"
        tally.removals += 1
        pile = pile.remove(k)
        queue.pop(0)
    return tally, False, "nothing left to grasp"  # pragma: no cover


def retrieval_simulation(
    library: Any,
    *,
    piles: int | Sequence[Pile] = 50,
    rng: Any = 0,
    strategy: str = "model",
    max_steps: int = 10,
    analyze_options: Mapping[str, Any] | None = None,
    progress: bool = False,
    use_true_labels: bool = False,
    target: str | None = None,
    pile_options: Mapping[str, Any] | None = None,
    render_options: Mapping[str, Any] | None = None,
    analyze: Callable[..., Any] | None = None,
    snap_tolerance: float | None = None,
    require_visible_contacts: bool = False,
    avoid_failed_grasps: bool = True,
    catch_errors: bool = False,
    keep_records: bool = True,
    on_pile: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Retrieve one object class from seeded random piles of toys; count the grasps.

    For every pile (drawn by :func:`make_pile` from a seed derived from `rng`, so that the
    same `rng` gives the same piles to both strategies), the robot loops for at most
    `max_steps` steps:

    * ``strategy="model"``: render the pile (:meth:`Pile.render`) and analyse the colour image
      (or, with `use_true_labels`, the ground-truth label image, which takes segmentation
      errors out) with ``analyze(image, library, target=pile.target, **analyze_options)``;
      map the planned object to the true object with the largest pixel overlap with its
      segments and execute the planned grasp on the true shape (module docstring). A
      force-closed grasp of the target with ``action == "grasp"`` retrieves it (done); a
      force-closed grasp of another object removes it from the pile (a *wrong-object grasp*
      if the plan said ``"grasp"``, an intended removal if ``"remove"``); picking up the
      target on a ``"remove"`` plan ends the pile as a failure; a grasp that is not
      force-closed leaves the pile as it is. A ``"remove"`` plan without a grasp uses the
      object's best grasp, or one planned on its completion's observed points.
    * ``strategy="naive"``: using the true depth order, remove every object in
      :meth:`Pile.blocking` of the target (top-most first; each is fully visible then), then
      grasp the fully visible target; every grasp is planned with
      :func:`~shapegrasp.grasp.plan_grasps` on the object's true full contour and executed
      the same way.

    Parameters
    ----------
    library : ShapeLibrary
        Fitted library passed to `analyze` (unused by the naive strategy).
    piles : int or sequence of Pile, default 50
        Number of random piles, or the piles themselves (each with ``target`` set).
    rng : int or numpy.random.Generator or None, default 0
        Seed of the pile seeds and the render noise.
    strategy : {"model", "naive"}
    max_steps : int, default 10
        Grasp attempts allowed per pile.
    analyze_options : dict, optional
        Keyword arguments of `analyze` (``p_threshold``, ``min_quality``, ``friction``,
        ``max_width``, ``segment_options``, ``top_classes``). ``friction`` (default 0.5) and
        ``max_width`` (default None) also govern execution and the naive planner.
    progress : bool
        Show a progress bar over the piles (stderr).
    use_true_labels : bool
        Give `analyze` the ground-truth label image instead of the rendered image.
    target : str, optional
        Class to retrieve in every random pile; default a random class per pile.
    pile_options : dict, optional
        Further keyword arguments of :func:`make_pile`.
    render_options : dict, optional
        Keyword arguments of :meth:`Pile.render` (``noise``, ``blur``).
    analyze : callable, optional
        The scene analysis; default :func:`shapegrasp.scene.analyze_scene`. It must return an
        object with ``labels``, ``objects`` (each with ``id``, ``segments``, ``label``,
        ``grasps``, ``completion``) and ``plan`` (a dict with ``action``, ``object``,
        ``grasp``, ``reason``).
    snap_tolerance : float, optional
        If given, a grasp whose planned contact is farther than this from the true contour
        (pixels) fails. Default: no limit, as in the specification.
    require_visible_contacts : bool
        If True, a grasp fails when a snapped contact lies on a part of the true boundary
        that an object above covers (the finger would hit that object).
    avoid_failed_grasps : bool, default True
        The robot remembers the grasps that failed on each object: when a plan repeats one
        (both contacts within 3 px of a failed pair on the same true object), it executes
        the planned object's next grasp (in :attr:`grasps` order) that has not failed yet,
        if any. Without this, a deterministic analysis (e.g. of true labels) repeats a failed
        grasp until `max_steps`.
    catch_errors : bool, default False
        Record any exception raised by `analyze` as the pile's failure instead of only
        :class:`~shapegrasp.errors.ShapeGraspError` (others propagate by default).
    keep_records : bool, default True
        Include the per-pile, per-step records in the result.
    on_pile : callable, optional
        Called with each pile's record (a dict, as in ``records``) as soon as the pile is
        done, e.g. to save partial results of a long run.

    Returns
    -------
    dict
        ``piles``, ``strategy``, ``use_true_labels``, ``mean_grasps`` (over all piles),
        ``mean_grasps_retrieved`` (over piles where the target was retrieved, NaN if none),
        ``success_rate`` (target retrieved within `max_steps`), ``first_grasp_rate`` (piles
        retrieved with a single grasp), ``wrong_object_grasps`` (total), ``removals``
        (intended removals), ``failed_grasps``, ``executed_grasps``,
        ``force_closed_grasps``, ``force_closure_rate`` (over executed grasps, NaN if none),
        ``mean_snap_distance`` (pixels), ``target_removed`` (piles ended by picking up the
        target on a ``"remove"`` plan), ``target_lifted_rate`` (piles where the target left the
        pile by either action), ``missed_grasps`` (planned on segments that cover no
        object), ``mean_objects_above`` (mean size of the target's
        blocking set: the naive count is this + 1), ``grasps_per_pile``, ``failures``
        (one reason string per failed pile), ``seconds``, ``seconds_per_pile`` and, with
        `keep_records`, ``records`` (per pile: seed, target, objects, blocking-set size,
        hidden boundary fraction, grasps, retrieved, failure, seconds, steps).

    Raises
    ------
    InvalidInputError
        Bad arguments.
    ImportError
        If the model strategy needs :mod:`shapegrasp.scene` and it is not available.
    """
    if strategy not in STRATEGIES:
        raise InvalidInputError(f"strategy must be one of {STRATEGIES}, got {strategy!r}")
    max_steps = check_positive_int(max_steps, "max_steps")
    opts = dict(analyze_options or {})
    if "target" in opts:
        raise InvalidInputError("analyze_options must not set 'target'; it is the pile's")
    friction = check_real(opts.get("friction", 0.5), "friction", minimum=0.0)
    max_width = opts.get("max_width")
    ropts = dict(render_options or {})
    popts = dict(pile_options or {})
    if snap_tolerance is not None:
        snap_tolerance = check_real(snap_tolerance, "snap_tolerance", minimum=0.0)
    if strategy == "model" and analyze is None:
        from ..scene import analyze_scene

        analyze = analyze_scene

    gen = np.random.default_rng(check_rng(rng))
    if isinstance(piles, (int, np.integer)) and not isinstance(piles, bool):
        n_piles = check_positive_int(int(piles), "piles")
        given: list[Pile] | None = None
    else:
        given = list(piles)  # type: ignore[arg-type]
        if not given or not all(isinstance(p, Pile) for p in given):
            raise InputTypeError("piles must be a positive int or a non-empty sequence of Pile")
        if any(p.target_index is None for p in given):
            raise InvalidInputError("every given pile must have a target present in it")
        n_piles = len(given)
    seeds = [int(s) for s in gen.integers(0, 2**63 - 1, size=n_piles, dtype=np.int64)]

    from .._progress import progress_bar

    records: list[dict[str, Any]] = []
    t_all = time.perf_counter()
    # a bar on a terminal, a line at the start and end in a log (tqdm wrote its \r there)
    with progress_bar(progress, total=n_piles, desc=f"piles ({strategy})", unit="pile") as bar:
        for k in range(n_piles):
            t0 = time.perf_counter()
            if given is None:
                pile = make_pile(np.random.default_rng([seeds[k], 0]), target=target, **popts)
            else:
                pile = given[k]
            ti = pile.target_index
            assert ti is not None
            n_above = len(pile.blocking(ti))
            hidden = pile.hidden_fraction(ti)
            if strategy == "model":
                assert analyze is not None
                tally, ok, failure = _run_model(
                    pile,
                    library,
                    analyze,
                    opts,
                    np.random.default_rng([seeds[k], 1]),
                    ropts,
                    use_true_labels,
                    max_steps,
                    friction,
                    max_width,
                    snap_tolerance,
                    require_visible_contacts,
                    avoid_failed_grasps,
                    catch_errors,
                )
            else:
                tally, ok, failure = _run_naive(pile, max_steps, friction, max_width)
            records.append(
                {
                    "pile": k,
                    "seed": seeds[k] if given is None else None,
                    "target": pile.target,
                    "objects": [o["label"] for o in pile.objects],
                    "objects_above": n_above,
                    "target_hidden_fraction": hidden,
                    "target_visible_fraction": pile.visible_fraction(ti),
                    "grasps": tally.grasps,
                    "force_closed_grasps": tally.force_closed,
                    "wrong_object_grasps": tally.wrong,
                    "removals": tally.removals,
                    "failed_grasps": tally.failed,
                    "retrieved": ok,
                    "failure": failure,
                    "seconds": time.perf_counter() - t0,
                    "analysis_seconds": tally.analysis_seconds,
                    "steps": tally.steps,
                    "_snap": tally.snap,
                }
            )
            if on_pile is not None:
                on_pile({k: v for k, v in records[-1].items() if k != "_snap"})
            bar.update()
    seconds = time.perf_counter() - t_all
    return _summarise(records, strategy, use_true_labels, seconds, keep_records)


def _summarise(
    records: list[dict[str, Any]],
    strategy: str,
    use_true_labels: bool,
    seconds: float,
    keep_records: bool,
) -> dict[str, Any]:
    n = len(records)
    grasps = [r["grasps"] for r in records]
    done = [r["grasps"] for r in records if r["retrieved"]]
    executed = sum(grasps)
    fc = sum(r["force_closed_grasps"] for r in records)
    snaps = [s for r in records for s in r.pop("_snap")]
    out: dict[str, Any] = {
        "piles": n,
        "strategy": strategy,
        "use_true_labels": bool(use_true_labels) if strategy == "model" else None,
        "mean_grasps": float(np.mean(grasps)),
        "mean_grasps_retrieved": float(np.mean(done)) if done else float("nan"),
        "success_rate": len(done) / n,
        "first_grasp_rate": sum(1 for r in records if r["retrieved"] and r["grasps"] == 1) / n,
        "wrong_object_grasps": sum(r["wrong_object_grasps"] for r in records),
        "removals": sum(r["removals"] for r in records),
        "failed_grasps": sum(r["failed_grasps"] for r in records),
        "executed_grasps": executed,
        "force_closed_grasps": fc,
        "force_closure_rate": fc / executed if executed else float("nan"),
        "mean_snap_distance": float(np.mean(snaps)) if snaps else float("nan"),
        "target_removed": sum(
            1 for r in records for st in r["steps"] if st.get("outcome") == "target_removed"
        ),
        "target_lifted_rate": sum(
            1
            for r in records
            if any(st.get("outcome") in ("retrieved", "target_removed") for st in r["steps"])
        )
        / n,
        "missed_grasps": sum(
            1 for r in records for st in r["steps"] if st.get("outcome") == "missed"
        ),
        "mean_objects_above": float(np.mean([r["objects_above"] for r in records])),
        "grasps_per_pile": grasps,
        "failures": [f"pile {r['pile']}: {r['failure']}" for r in records if r["failure"]],
        "seconds": seconds,
        "seconds_per_pile": seconds / n,
        "analysis_seconds_per_pile": float(np.mean([r["analysis_seconds"] for r in records])),
    }
    if keep_records:
        out["records"] = records
    return out
