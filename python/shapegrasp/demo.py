"""``shapegrasp demo``: the main job on the bundled data, end to end, into one folder.

Trains a library on the bundled toy silhouettes, classifies held-out ones, and writes a
picture of the learned models (the analogue of the paper's Fig. 2b), a picture of the
held-out predictions and a JSON summary. Then it runs the whole pipeline (Algorithm 1,
:func:`shapegrasp.scene.analyze_scene`) on the bundled scene ``data/demo_scene.png``: a
small pile of toys whose target (a mug) is partly covered by a hammer, like the paper's
Fig. 7, and writes the Fig. 7/8-style picture ``scene.png`` and ``scene.json``. The toys
in the scene are held-out instances (``tools/make_demo_scene.py`` renders it), so the
library never saw them. Last, it analyses the bundled synthetic RGB-D frame
``data/demo_rgbd/`` (objects from depth, grasps in metres) with the open-world test
calibrated on measured outlines of toys (:func:`demo_calibration_outlines`): the clean
silhouettes' calibration refuses toys measured through the sensor. Its grasps are planned
for a real parallel gripper (:data:`DEMO_GRIPPER`), so each fits the jaws and keeps the
fingers off the other objects.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "run_demo",
    "demo_scene_path",
    "demo_rgbd_path",
    "demo_calibration_path",
    "demo_calibration_outlines",
    "demo_split",
    "fit_demo_library",
    "DEMO_TARGET",
    "DEMO_GRIPPER",
    "DEMO_CALIBRATION_VERSION",
]

#: The class the demo retrieves from the bundled scene.
DEMO_TARGET = "mug"
#: The gripper the RGB-D frame's grasps are planned for (metres; the
#: :class:`~shapegrasp.grasp.ParallelGripper` fields): jaws opening to 80 mm, the stroke of
#: common tabletop parallel grippers (Franka Hand 80 mm, Robotiq 2F-85 85 mm), with 20 mm
#: wide, 10 mm thick fingers that stop 5 mm short of each contact before closing.
DEMO_GRIPPER = {"finger_width": 0.02, "finger_depth": 0.01, "max_opening": 0.08, "clearance": 0.005}

#: Format version of the bundled calibration outlines (``demo_rgbd/calibration.npz``).
DEMO_CALIBRATION_VERSION = 1
#: The ``format`` its header names.
DEMO_CALIBRATION_FORMAT = "shapegrasp-demo-calibration"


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


def demo_calibration_path() -> Path:
    """The bundled calibration outlines of the RGB-D frame (``demo_rgbd/calibration.npz``)."""
    return demo_rgbd_path() / "calibration.npz"


def demo_calibration_outlines(path: Path | str | None = None) -> list[NDArray[np.float64]]:
    """Measured table-frame outlines of toys, each seen alone: the RGB-D frame's calibration.

    ``tools/make_demo_calibration.py`` renders new random toys one at a time on the table
    (:func:`shapegrasp.synthetic.make_rgbd_scene`, its default random viewpoint and sensor
    noise), analyses each with the demo's library (:func:`fit_demo_library`) and keeps the
    table-frame outline of every frame where exactly one object was reported, wholly seen.
    The demo calibrates the RGB-D frame's open-world test on them
    (:func:`shapegrasp.library.calibrate_open_world`).

    The file holds plain arrays only: ``outlines`` (P, 2) float32, metres, every outline
    one after the other; ``offsets`` (n + 1,) int, outline i being
    ``outlines[offsets[i]:offsets[i + 1]]``; and ``header``, a JSON string (format,
    version, seed, count, renders skipped).

    Parameters
    ----------
    path : path-like, optional
        The file (default :func:`demo_calibration_path`).

    Returns
    -------
    outlines : list of (N_i, 2) ndarray of float64
        Closed outlines in metres, table frame, without a repeated closing point.

    Raises
    ------
    MissingFileError
        The file does not exist.
    InvalidInputError
        It is not such a file: unreadable, another format or version, or inconsistent.
    """
    import io
    import json
    import zipfile

    from .errors import InvalidInputError, MissingFileError

    p = Path(demo_calibration_path() if path is None else path)
    if not p.is_file():
        raise MissingFileError(f"{p}: no such calibration file (tools/make_demo_calibration.py)")

    def bad(why: str) -> InvalidInputError:
        return InvalidInputError(f"{p}: not a {DEMO_CALIBRATION_FORMAT} file ({why})")

    try:
        # from memory: a file that is no zip archive leaves no handle open
        loaded = np.load(io.BytesIO(p.read_bytes()), allow_pickle=False)
        if not hasattr(loaded, "files"):
            raise ValueError("one .npy array, not an .npz archive")
        with loaded as z:
            arrays = {k: z[k] for k in z.files}
        missing = sorted({"header", "outlines", "offsets"} - set(arrays))
        header = json.loads(str(arrays["header"][()])) if "header" in arrays else None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise bad(f"unreadable: {exc}") from None
    if missing:
        raise bad(f"no {', '.join(missing)}")
    points, offsets = arrays["outlines"], arrays["offsets"]
    if not isinstance(header, dict) or header.get("format") != DEMO_CALIBRATION_FORMAT:
        raise bad("its header names another format")
    if header.get("version") != DEMO_CALIBRATION_VERSION:
        raise bad(f"unknown version {header.get('version')!r}")
    if points.ndim != 2 or points.shape[1] != 2 or points.dtype.kind != "f":
        raise bad(f"outlines must be (P, 2) floats, got {points.dtype} {points.shape}")
    if not np.all(np.isfinite(points)):
        raise bad("outlines hold NaN or infinity")
    if offsets.ndim != 1 or offsets.dtype.kind not in "iu" or len(offsets) < 2:
        raise bad("offsets must be a 1-D integer array of at least 2 entries")
    sizes = np.diff(offsets.astype(np.int64))
    if offsets[0] != 0 or offsets[-1] != len(points) or np.any(sizes < 3):
        raise bad("offsets do not split the outlines into pieces of at least 3 points")
    if header.get("count") != len(sizes):
        raise bad(f"the header counts {header.get('count')!r} outlines, the file has {len(sizes)}")
    return [
        np.asarray(points[a:b], dtype=np.float64)
        for a, b in zip(offsets[:-1].tolist(), offsets[1:].tolist(), strict=True)
    ]


def demo_split() -> tuple[
    list[NDArray[np.float64]], list[str], list[NDArray[np.float64]], list[str]
]:
    """The bundled toys as the demo splits them: every third shape of each class held out.

    Returns
    -------
    train_contours, train_labels, test_contours, test_labels
        Contours (N_i, 2) in pixels of the toy silhouettes, and their class names.
    """
    from .datasets import load_toys

    contours, labels = load_toys()
    test = np.zeros(len(labels), dtype=bool)
    test[2::3] = True  # every third shape of each class is held out
    train_c = [c for c, t in zip(contours, test, strict=True) if not t]
    train_l = [c for c, t in zip(labels, test, strict=True) if not t]
    test_c = [c for c, t in zip(contours, test, strict=True) if t]
    test_l = [c for c, t in zip(labels, test, strict=True) if t]
    return train_c, train_l, test_c, test_l


def fit_demo_library(seed: int = 0, *, split: Any = None) -> Any:
    """The demo's library: fitted on the training part of :func:`demo_split`.

    Parameters
    ----------
    seed : int
        The library's ``rng`` (:func:`run_demo`'s `seed`).
    split : tuple, optional
        :func:`demo_split`'s result, if already loaded.

    Returns
    -------
    ShapeLibrary
        ``ShapeLibrary(allow_reflection=True, rng=seed)``, fitted.
    """
    from .library import ShapeLibrary

    train_c, train_l, _, _ = demo_split() if split is None else split
    return ShapeLibrary(allow_reflection=True, rng=seed).fit(train_c, train_l)


def run_demo(out: Path, *, seed: int = 0) -> dict[str, Any]:
    """Run the demo, writing into `out`; returns the JSON summary (also written there)."""
    from matplotlib.figure import Figure

    from ._files import atomic_write
    from .evaluate import summarize_predictions
    from .plot import plot_contour, plot_model_modes, save

    out.mkdir(parents=True, exist_ok=True)
    split = demo_split()
    _, train_l, test_c, test_l = split
    lib = fit_demo_library(seed, split=split)
    lib.save(out / "library.npz", overwrite=True)
    proba = lib.predict_proba(test_c)
    summary = summarize_predictions(proba, test_l, lib.classes_.tolist())

    names = lib.classes_.tolist()
    # constrained: the title sits on the panels (the default left an empty band under it)
    fig = Figure(figsize=(6.4, 1.9 * len(names)), layout="constrained")
    for r, name in enumerate(names):
        axes = [fig.add_subplot(len(names), 2, 2 * r + k + 1) for k in range(2)]
        plot_model_modes(lib.models_[name], title=name, axes=axes)
    fig.suptitle(
        "Learned class models: mean (red); -2, -1 s.d. (green), +1, +2 s.d. (blue) along "
        "PC 1 and PC 2",
        fontsize=9,
    )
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


def _read_rgbd_frame() -> tuple[NDArray[Any], NDArray[np.float64], Any]:
    """The bundled RGB-D frame as the demo reads it: (H, W, 3) picture, (H, W) metres, camera."""
    from .datasets import read_image
    from .io.frames import read_camera, read_depth

    folder = demo_rgbd_path()
    picture = read_image(folder / "rgb.png")
    depth = read_depth(folder / "depth.png", shape=picture.shape[:2])
    return picture, depth, read_camera(folder / "camera.json")


def _run_rgbd(lib: Any, out: Path) -> dict[str, Any]:
    """Algorithm 1 on the bundled RGB-D frame (objects from depth, grasps in metres).

    The frame is analysed with a copy of `lib` whose open-world test is calibrated on the
    bundled measured outlines (:func:`demo_calibration_outlines`); `lib` is not changed.
    """
    import copy

    from ._files import atomic_write
    from .grasp import ParallelGripper
    from .library import calibrate_open_world
    from .plot import plot_scene_panels, save
    from .scene import analyze_scene

    picture, depth, camera = _read_rgbd_frame()
    outlines = demo_calibration_outlines()
    measured = calibrate_open_world(copy.deepcopy(lib), outlines)
    gripper = ParallelGripper(**DEMO_GRIPPER)
    analysis = analyze_scene(picture, measured, depth=depth, camera=camera, gripper=gripper)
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
        "gripper_m": dict(DEMO_GRIPPER),
        "objects_without_grasp": sum(not o["grasps"] for o in payload["objects"]),
        "action": analysis.plan["action"],
        "object": analysis.plan["object"],
        "reason": analysis.plan["reason"],
        "open_world_calibration": {
            "source": measured.extra_["novelty"]["source"],
            "outlines": len(outlines),
        },
        "seconds": analysis.timings.get("total"),
        "files": [str(png), str(js)],
    }
