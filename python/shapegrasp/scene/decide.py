"""Stage 4: the decision of §VI -- grasp the target now, or remove an object lying on it.

Input: the objects found (:class:`._types.SceneObject`, with their class posteriors,
grasps and occluders); output: the plan dict of :attr:`.analyze.SceneAnalysis.plan`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._types import SceneObject

__all__ = ["plan_text"]


def plan_text(plan: dict[str, Any], objects: list[SceneObject]) -> str:
    """One line describing `plan` (the action, the object with its class, the reason)."""
    obj = plan.get("object")
    if obj is None:
        return f"{plan['action']}: nothing ({plan.get('reason', '')})"
    o = objects[obj]
    return f"{plan['action']} object {obj} ({o.label} {o.posterior:.2f}): {plan.get('reason', '')}"


def _grasp_quality(obj: SceneObject) -> float:
    return obj.grasps[0].quality if obj.grasps else 0.0


def _top_of_pile(objects: list[SceneObject], exclude: frozenset[int] = frozenset()) -> int | None:
    cands = [o for o in objects if o.id not in exclude]
    if not cands:
        return None
    covers = {o.id: sum(o.id in p.occluded_by for p in objects) for o in objects}
    best = min(cands, key=lambda o: (o.depth, -covers[o.id], -_grasp_quality(o), o.id))
    return best.id


def _plan(
    objects: list[SceneObject], target: str | None, p_threshold: float, min_quality: float
) -> dict[str, Any]:
    if not objects:
        return {"action": "remove", "object": None, "grasp": None, "reason": "no object found"}
    if target is None:
        free = [o for o in objects if not o.occluded_by and o.grasps]
        if free:
            o = max(free, key=lambda o: (o.posterior * _grasp_quality(o), -o.id))
            return {
                "action": "grasp",
                "object": o.id,
                "grasp": o.best_grasp,
                "reason": f"best unoccluded object ({o.label}, p={o.posterior:.2f})",
            }
        k = _top_of_pile(objects)
        assert k is not None
        return {
            "action": "remove",
            "object": k,
            "grasp": objects[k].best_grasp,
            "reason": "no unoccluded object has a grasp",
        }
    probs = [o.probability(target) for o in objects]
    t = int(np.argmax(probs))
    p = probs[t]
    if p < 0.05:
        k = _top_of_pile(objects)
        assert k is not None
        return {
            "action": "remove",
            "object": k,
            "grasp": objects[k].best_grasp,
            "reason": f"no {target} found; removing the top of the pile",
        }
    obj = objects[t]
    grasp_ok = obj.label == target and obj.grasps and obj.grasps[0].quality >= min_quality
    if p > p_threshold and grasp_ok:
        return {
            "action": "grasp",
            "object": t,
            "grasp": obj.best_grasp,
            "reason": f"{target} found with p={p:.2f} > {p_threshold}, "
            f"grasp quality {obj.grasps[0].quality:.3f}",
        }
    if p > p_threshold and obj.label == target and obj.grasps and not obj.occluded_by:
        # nothing lies on it: removing other objects cannot reveal more of it, so the
        # quality threshold (which asks whether a partly hidden target can be taken now)
        # has nothing to wait for
        return {
            "action": "grasp",
            "object": t,
            "grasp": obj.best_grasp,
            "reason": f"{target} found with p={p:.2f} > {p_threshold} and nothing on it; "
            f"best grasp quality {obj.grasps[0].quality:.3f}",
        }
    why = (
        f"p({target})={p:.2f} <= {p_threshold}"
        if p <= p_threshold
        else f"no grasp of quality >= {min_quality} on its visible boundary"
    )
    occ = _occluders_to_remove(objects, t)
    if occ is not None:
        return {
            "action": "remove",
            "object": occ,
            "grasp": objects[occ].best_grasp,
            "reason": f"{target} (object {t}) uncertain: {why}; removing "
            + _on_top_text(objects, occ, t),
        }
    k = _top_of_pile(objects, exclude=frozenset({t}))
    if k is None:
        k = t
    return {
        "action": "remove",
        "object": k,
        "grasp": objects[k].best_grasp,
        "reason": f"{target} candidate (object {t}) is not occluded but {why}; "
        "removing the top of the pile",
    }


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
