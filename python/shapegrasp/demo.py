"""``shapegrasp demo``: the main job on the bundled data, end to end, into one folder.

Trains a library on the bundled toy silhouettes, classifies held-out ones, and writes a
picture of the learned models (the analogue of the paper's Fig. 2b), a picture of the
held-out predictions and a JSON summary. Then it runs the whole pipeline (Algorithm 1,
:func:`shapegrasp.scene.analyze_scene`) on the bundled scene ``data/demo_scene.png``: a
small pile of toys whose target (a mug) is partly covered by a hammer, like the paper's
Fig. 7, and writes the Fig. 7/8-style picture ``scene.png`` and ``scene.json``. The toys
in the scene are held-out instances (``tools/make_demo_scene.py`` renders it), so the
library never saw them.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["run_demo", "demo_scene_path", "demo_rgbd_path", "DEMO_TARGET"]

#: The class the demo retrieves from the bundled scene.
DEMO_TARGET = "mug"


def demo_scene_path(labels: bool = False) -> Path:
    """The bundled demo scene picture (or, with `labels`, its ground-truth label image)."""
    name = "demo_scene_labels.png" if labels else "demo_scene.png"
    return Path(__file__).resolve().parent / "data" / name


def demo_rgbd_path() -> Path:
    """The bundled synthetic RGB-D frame (a folder).

    It holds rgb.png, depth.png (16-bit millimetres), camera.json and the ground truth
    (truth.json, masks.npz), made by ``tools/make_demo_rgbd.py``.
    """
    return Path(__file__).resolve().parent / "data" / "demo_rgbd"


def run_demo(out: Path, *, seed: int = 0) -> dict[str, Any]:
    """Run the demo, writing into `out`; returns the JSON summary (also written there)."""
    from matplotlib.figure import Figure

    from ._files import atomic_write
    from .datasets import load_toys
    from .evaluate import summarize_predictions
    from .library import ShapeLibrary
    from .plot import plot_contour, plot_model_modes, save

    out.mkdir(parents=True, exist_ok=True)
    contours, labels = load_toys()
    test = np.zeros(len(labels), dtype=bool)
    test[2::3] = True  # every third shape of each class is held out
    train_c = [c for c, t in zip(contours, test, strict=True) if not t]
    train_l = [c for c, t in zip(labels, test, strict=True) if not t]
    test_c = [c for c, t in zip(contours, test, strict=True) if t]
    test_l = [c for c, t in zip(labels, test, strict=True) if t]
    lib = ShapeLibrary(allow_reflection=True, rng=seed).fit(train_c, train_l)
    lib.save(out / "library.npz", overwrite=True)
    proba = lib.predict_proba(test_c)
    summary = summarize_predictions(proba, test_l, lib.classes_.tolist())

    names = lib.classes_.tolist()
    fig = Figure(figsize=(6.4, 1.9 * len(names)))
    for r, name in enumerate(names):
        axes = [fig.add_subplot(len(names), 2, 2 * r + k + 1) for k in range(2)]
        plot_model_modes(lib.models_[name], title=name, axes=axes)
    fig.suptitle("Learned class models: mean (red), ±1, ±2 s.d. along PC 1 and PC 2", fontsize=10)
    models_png = out / "models.png"
    save(fig, models_png)

    cols = 8
    rows = int(np.ceil(len(test_c) / cols))
    fig = Figure(figsize=(1.6 * cols, 1.7 * rows))
    for k, (c, truth, row) in enumerate(zip(test_c, test_l, proba, strict=True)):
        ax = fig.add_subplot(rows, cols, k + 1)
        best = int(np.argmax(row))
        ok = names[best] == truth
        plot_contour(c, ax=ax, color="tab:green" if ok else "tab:red")
        ax.set_title(f"{names[best]} {row[best]:.2f}", fontsize=7)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle("Held-out toys: predicted class and posterior (red = wrong)", fontsize=10)
    pred_png = out / "predictions.png"
    save(fig, pred_png)

    scene = _run_scene(lib, out)
    rgbd = _run_rgbd(lib, out)

    result = {
        "classes": names,
        "n_train": len(train_l),
        "n_test": len(test_l),
        "accuracy": summary["accuracy"],
        "detect_5pct": summary["detect_5pct"],
        "predictions": [
            {"truth": t, "label": names[int(np.argmax(p))], "posterior": float(np.max(p))}
            for t, p in zip(test_l, proba, strict=True)
        ],
        "scene": scene,
        "rgbd": rgbd,
        "files": [
            str(out / "library.npz"),
            str(models_png),
            str(pred_png),
            *scene["files"],
            *rgbd["files"],
        ],
    }
    summary_path = out / "summary.json"
    result["files"].append(str(summary_path))
    atomic_write(
        summary_path,
        lambda tmp: Path(tmp).write_text(json.dumps(result, indent=2)),
        overwrite=True,
    )
    return result


def _run_scene(lib: Any, out: Path) -> dict[str, Any]:
    """Algorithm 1 on the bundled scene; writes scene.png and scene.json into `out`."""
    from ._files import atomic_write
    from .datasets import read_image
    from .plot import plot_scene_panels, save
    from .scene import analyze_scene

    picture = read_image(demo_scene_path())
    analysis = analyze_scene(picture, lib, target=DEMO_TARGET)
    scene_png = out / "scene.png"
    save(plot_scene_panels(analysis), scene_png)
    scene_json = out / "scene.json"
    payload = analysis.to_dict()
    atomic_write(
        scene_json,
        lambda tmp: Path(tmp).write_text(json.dumps(payload, indent=1)),
        overwrite=True,
    )
    plan = analysis.plan
    obj = None if plan["object"] is None else analysis.objects[plan["object"]]
    return {
        "target": DEMO_TARGET,
        "objects": [
            {"id": o.id, "label": o.label, "posterior": o.posterior, "occluded_by": o.occluded_by}
            for o in analysis.objects
        ],
        "action": plan["action"],
        "object": plan["object"],
        "label": None if obj is None else obj.label,
        "posterior": None if obj is None else obj.posterior,
        "reason": plan["reason"],
        "seconds": analysis.timings.get("total"),
        "files": [str(scene_png), str(scene_json)],
    }


def _run_rgbd(lib: Any, out: Path) -> dict[str, Any]:
    """Algorithm 1 on the bundled RGB-D frame (objects from depth, grasps in metres)."""
    from ._files import atomic_write
    from .datasets import read_image
    from .io.frames import read_camera, read_depth
    from .plot import plot_scene_panels, save
    from .scene import analyze_scene

    folder = demo_rgbd_path()
    picture = read_image(folder / "rgb.png")
    depth = read_depth(folder / "depth.png", shape=picture.shape[:2])
    camera = read_camera(folder / "camera.json")
    analysis = analyze_scene(picture, lib, depth=depth, camera=camera)
    png, js = out / "rgbd_scene.png", out / "rgbd_scene.json"
    save(plot_scene_panels(analysis), png)
    payload = analysis.to_dict()
    atomic_write(
        js, lambda tmp: Path(tmp).write_text(json.dumps(payload, indent=1)), overwrite=True
    )
    openings = [
        g["opening"] for o in payload["objects"] for g in o["grasps"][:1] if g.get("opening")
    ]
    return {
        "objects": len(analysis.objects),
        "support_plane": payload.get("support_plane"),
        "openings_m": openings,
        "action": analysis.plan["action"],
        "object": analysis.plan["object"],
        "reason": analysis.plan["reason"],
        "seconds": analysis.timings.get("total"),
        "files": [str(png), str(js)],
    }
