"""Stage 4: the decision of §VI -- grasp the target now, or remove an object lying on it.

Input: the objects found (:class:`._types.SceneObject`, with their class posteriors,
grasps and occluders) and, for the target, the force-closure probability of its best grasps
under the class model's shape uncertainty (:mod:`.probability`); output: the plan dict of
:attr:`.analyze.SceneAnalysis.plan`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ._types import _MIN_OBJECT_LENGTH, SceneObject

__all__ = ["plan_text"]


def plan_text(plan: dict[str, Any], objects: list[SceneObject]) -> str:
    """One line describing `plan` (the action, the object with its class, the reason)."""
    obj = plan.get("object")
    if obj is None:
        return f"{plan['action']}: nothing ({plan.get('reason', '')})"
    o = objects[obj]
    return f"{plan['action']} object {obj}, {o.class_text}: {plan.get('reason', '')}"


def _reachable(objects: list[SceneObject], metric: dict[int, dict[str, Any]]) -> list[SceneObject]:
    """The objects as the decision sees them.

    With depth, an object of which no point was measured has no grasp a robot can reach (no
    contact in metres), so none is planned on it.
    """
    from dataclasses import replace

    def unmeasured(k: int) -> bool:
        grasps = metric.get(k, {}).get("grasps") or []
        return bool(grasps) and all(g is None for g in grasps)

    return [replace(o, grasps=_Unmeasured()) if unmeasured(o.id) else o for o in objects]


class _Unmeasured(list[Any]):
    """No grasp: those planned in the image have no contact in metres (said in the plan)."""


def _why_none(message: str, short: int) -> str:
    """What "no object found" adds: the depth stage's `message`, or the `short` segments.

    `short` counts the segments whose visible boundary is under the shortest an object's
    has (:data:`~shapegrasp.scene._types._MIN_OBJECT_LENGTH`): all there were.
    """
    if message:
        return f": {message}"
    if short:
        return (
            f": {short} segment{'s' if short > 1 else ''}, none with {_MIN_OBJECT_LENGTH:g} px "
            "of visible boundary (fragments, not objects: a larger image, or the camera nearer)"
        )
    return ""


def _grasp_quality(obj: SceneObject) -> float:
    return obj.grasps[0].quality if obj.grasps else 0.0


def _top_of_pile(objects: list[SceneObject], exclude: frozenset[int] = frozenset()) -> int | None:
    cands = [o for o in objects if o.id not in exclude]
    if not cands:
        return None
    covers = {o.id: sum(o.id in p.occluded_by for p in objects) for o in objects}
    best = min(cands, key=lambda o: (o.depth, -covers[o.id], -_grasp_quality(o), o.id))
    return best.id


#: Given an object, the index of the grasp to take and its force-closure probability.
Probability = Callable[[SceneObject], tuple[int, float]]


def _plan(
    objects: list[SceneObject],
    target: str | None,
    p_threshold: float,
    min_quality: float,
    min_probability: float | None = None,
    probability: Probability | None = None,
) -> dict[str, Any]:
    """The plan dict; with `probability`, a target's grasp must reach `min_probability`."""
    if not objects:
        return _with_probability(
            {"action": "none", "object": None, "grasp": None, "reason": "no object found"}
        )
    if target is None:
        free = [o for o in objects if not o.occluded_by and o.grasps]
        if free:
            o = max(free, key=lambda o: (o.posterior * _grasp_quality(o), -o.id))
            return _with_probability(
                {
                    "action": "grasp",
                    "object": o.id,
                    "grasp": o.best_grasp,
                    "reason": f"best unoccluded object, {o.class_text}",
                }
            )
        k = _top_of_pile(objects)
        assert k is not None
        return _with_probability(
            {
                "action": "remove",
                "object": k,
                "grasp": objects[k].best_grasp,
                "reason": "no unoccluded object has a grasp",
            }
        )
    probs = [o.probability(target) for o in objects]
    t = int(np.argmax(probs))
    p = probs[t]
    if p < 0.05:
        k = _top_of_pile(objects)
        assert k is not None
        return _with_probability(
            {
                "action": "remove",
                "object": k,
                "grasp": objects[k].best_grasp,
                "reason": f"no {target} found; removing the top of the pile",
            }
        )
    obj = objects[t]
    candidate = bool(obj.label == target and obj.grasps)
    grasp, fc = obj.best_grasp, None
    if candidate and p > p_threshold and probability is not None and min_probability is not None:
        k, fc = probability(obj)
        grasp = obj.grasps[k]
    quality = grasp.quality if grasp is not None else 0.0
    fc_text = "" if fc is None else f"force-closure probability {fc:.2f}, "
    if (
        p > p_threshold
        and candidate
        and quality >= min_quality
        and (fc is None or min_probability is None or fc >= min_probability)
    ):
        passed = "" if fc is None else f"force-closure probability {fc:.2f} >= {min_probability}, "
        return _with_probability(
            {
                "action": "grasp",
                "object": t,
                "grasp": grasp,
                "reason": f"{target} found with p={p:.2f} > {p_threshold}, "
                f"{passed}grasp quality {quality:.3f}",
            },
            fc,
        )
    if p > p_threshold and candidate and not obj.occluded_by:
        # nothing lies on it: removing other objects cannot reveal more of it, so the
        # thresholds (which ask whether a partly hidden target can be taken now) have
        # nothing to wait for
        return _with_probability(
            {
                "action": "grasp",
                "object": t,
                "grasp": grasp,
                "reason": f"{target} found with p={p:.2f} > {p_threshold} and nothing on it; "
                f"{fc_text}grasp quality {quality:.3f}",
            },
            fc,
        )
    if p <= p_threshold:
        why = f"p({target})={p:.2f} <= {p_threshold}"
    elif not candidate and isinstance(objects[t].grasps, _Unmeasured):
        why = "no depth measured on it, so no grasp in metres"
    elif not candidate:
        why = "no grasp on its visible boundary"
    elif quality < min_quality:
        why = f"no grasp of quality >= {min_quality} on its visible boundary"
    else:
        why = f"its best grasp's force-closure probability {fc:.2f} < {min_probability}"
    occ = _occluders_to_remove(objects, t)
    if occ is not None:
        return _with_probability(
            {
                "action": "remove",
                "object": occ,
                "grasp": objects[occ].best_grasp,
                "reason": f"{target} (object {t}) uncertain: {why}; removing "
                + _on_top_text(objects, occ, t),
            },
            fc,
        )
    k = _top_of_pile(objects, exclude=frozenset({t}))
    if k is None:
        k = t
    return _with_probability(
        {
            "action": "remove",
            "object": k,
            "grasp": objects[k].best_grasp,
            "reason": f"{target} candidate (object {t}) is not occluded but {why}; "
            "removing the top of the pile",
        },
        fc,
    )


def _with_probability(plan: dict[str, Any], fc: float | None = None) -> dict[str, Any]:
    """Add the force-closure probabilities (None where not computed).

    ``target_grasp_probability``: that of the target's grasp the decision considered (also
    when it was refused); ``grasp_probability``: that of the plan's own grasp, i.e. the same
    number when the plan grasps the target, None when it removes another object.
    """
    plan["target_grasp_probability"] = None if fc is None else float(fc)
    plan["grasp_probability"] = None if fc is None or plan["action"] != "grasp" else float(fc)
    return plan


def _on_top_text(objects: list[SceneObject], k: int, t: int) -> str:
    """Say which object k is: on the target t, or on the object that lies on t."""
    if k in objects[t].occluded_by:
        return f"object {k} ({objects[k].label}), which lies on it"
    # breadth-first down from k to t: the objects k lies on, then what they lie on, ...
    under = {o.id: [p.id for p in objects if o.id in p.occluded_by] for o in objects}
    came: dict[int, int] = {k: k}
    queue = [k]
    while queue:
        u = queue.pop(0)
        for v in under[u]:
            if v not in came:
                came[v] = u
                queue.append(v)
    chain: list[int] = []
    w = came.get(t)
    while w is not None and w != k:
        chain.append(w)
        w = came[w]
    if not chain:  # not above t after all (a cycle of ties): say only what is removed
        return f"object {k} ({objects[k].label}), above it in the pile"
    first = chain[0]  # the object directly on the target
    via = f"object {first} ({objects[first].label})"
    verb = "lies on" if len(chain) == 1 else "lies above"
    return f"object {k} ({objects[k].label}), which {verb} {via}, which lies on it"


def _occluders_to_remove(objects: list[SceneObject], t: int) -> int | None:
    """An unoccluded object on top of object t (following occluders up the pile)."""
    above: set[int] = set()
    stack = list(objects[t].occluded_by)
    while stack:
        k = stack.pop()
        if k in above or k == t:
            continue
        above.add(k)
        stack.extend(objects[k].occluded_by)
    if not above:
        return None
    direct = set(objects[t].occluded_by)
    free = [objects[k] for k in above if not objects[k].occluded_by]
    if not free:
        free = [objects[k] for k in above]
    best = min(free, key=lambda o: (o.id not in direct, o.depth, -_grasp_quality(o), o.id))
    return best.id
