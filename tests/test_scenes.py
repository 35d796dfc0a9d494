"""Tests of the occlusion benchmark scenes (shapegrasp.synthetic: scenes, occlusion)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
from matplotlib.path import Path as MplPath
from skimage.draw import polygon as draw_polygon

from conftest import star
from shapegrasp.contour import cumulative_arc_length
from shapegrasp.errors import (
    InputTypeError,
    InvalidContourError,
    InvalidImageError,
    InvalidInputError,
    ShapeGraspError,
)
from shapegrasp.synthetic import (
    Scene,
    load_scene,
    make_scene,
    make_scenes,
    segment_observation,
)
from shapegrasp.synthetic.render import fill_polygon as _fill


def disc(n: int = 200, r: float = 30.0) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([r * np.cos(t), r * np.sin(t)])


def rectangle(w: float = 60.0, h: float = 25.0, per_side: int = 50) -> np.ndarray:
    u = np.arange(per_side) / per_side
    c = np.array([[0, 0], [w, 0], [w, h], [0, h]], dtype=float)
    return np.vstack([c[i] + np.outer(u, c[(i + 1) % 4] - c[i]) for i in range(4)])


SHAPES = {"disc": disc(), "rectangle": rectangle(), "star": star(200)}


def inside(poly: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return MplPath(poly).contains_points(pts)


def raster(poly: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    rr, cc = draw_polygon(poly[:, 1], poly[:, 0], shape=shape)
    m = np.zeros(shape, dtype=bool)
    m[rr, cc] = True
    return m


def point_to_polygon_distance(pts: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance of each point to the closed polyline `poly`."""
    a = poly
    b = np.roll(poly, -1, axis=0)
    ab = b - a
    ap = pts[:, None, :] - a[None, :, :]
    t = np.clip(np.sum(ap * ab, axis=2) / np.maximum(np.sum(ab * ab, axis=1), 1e-300), 0, 1)
    proj = a[None] + t[..., None] * ab[None]
    return np.min(np.linalg.norm(pts[:, None, :] - proj, axis=2), axis=1)


def segment_indices(scene: Scene) -> list[np.ndarray]:
    """Index into scene.target of every segment point (segments are target points)."""
    out = []
    for seg in scene.segments:
        d = np.linalg.norm(seg[:, None, :] - scene.target[None], axis=2)
        idx = np.argmin(d, axis=1)
        assert np.allclose(d[np.arange(len(seg)), idx], 0.0)
        out.append(idx)
    return out


def test_fill_matches_skimage_polygon():
    rng = np.random.default_rng(0)
    for k in range(100):
        n = int(rng.integers(3, 60))
        if k % 2:
            p = rng.uniform(-20, 80, (n, 2))  # self-intersecting, partly outside the image
        else:
            t = np.sort(rng.uniform(0, 2 * np.pi, n))
            p = np.column_stack([np.cos(t), np.sin(t)]) * rng.uniform(5, 30, (n, 1))
            p += rng.uniform(0, 64, 2)
        assert np.array_equal(_fill(p, (64, 48)), raster(p, (64, 48)))


# ------------------------------------------------------------------------------------------
# hidden fraction and segments
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(SHAPES))
@pytest.mark.parametrize("fraction", [0.1, 0.3, 0.6])
def test_hidden_fraction_and_segments(name, fraction):
    contour = SHAPES[name]
    for seed in range(4):
        scene = make_scene(contour, hidden_fraction=fraction, rng=seed, tolerance=0.05)
        assert abs(scene.hidden_fraction - fraction) <= 0.05
        assert scene.requested_fraction == fraction
        assert len(scene.target) >= 200
        assert scene.visible.shape == (len(scene.target),)
        # the measured fraction is the hidden share of the (evenly sampled) boundary
        # (chords across corners are a little shorter than the spacing: not exactly 1/N)
        assert scene.hidden_fraction == pytest.approx(1 - scene.visible.mean(), abs=2e-3)
        # segments cover exactly the visible points, each once, in contour order
        idx = segment_indices(scene)
        allidx = np.concatenate(idx)
        assert len(np.unique(allidx)) == len(allidx)
        assert set(allidx.tolist()) == set(np.flatnonzero(scene.visible).tolist())
        n = len(scene.target)
        for seg, ix in zip(scene.segments, idx, strict=True):
            assert len(seg) >= 2
            assert np.all(np.diff(ix) % n == 1)  # consecutive, following the orientation
            assert not scene.visible[(ix[0] - 1) % n]  # maximal runs
            assert not scene.visible[(ix[-1] + 1) % n]
        starts = [int(ix[0]) for ix in idx]
        assert starts == sorted(starts)
        # total segment length / perimeter ~ 1 - hidden fraction (each run of k points is
        # k - 1 edges long, so the runs fall short by about one spacing each)
        perimeter = cumulative_arc_length(scene.target)[-1]
        seg_len = sum(cumulative_arc_length(s, closed=False)[-1] for s in scene.segments)
        spacing = perimeter / n
        assert seg_len / perimeter == pytest.approx(
            1 - scene.hidden_fraction, abs=1.5 * len(scene.segments) * spacing / perimeter + 2e-3
        )
        # never hides too much
        assert scene.hidden_fraction <= 0.75
        assert 1 <= len(scene.occluders) <= 2


def test_wrapping_run_is_joined():
    """A visible run through the contour's start point is one segment, not two."""
    found = 0
    for seed in range(40):
        scene = make_scene(disc(), hidden_fraction=0.2, rng=seed)
        if scene.visible[0] and scene.visible[-1]:
            found += 1
            idx = segment_indices(scene)
            wrapping = [ix for ix in idx if 0 in ix]
            assert len(wrapping) == 1 and len(scene.target) - 1 in wrapping[0]
            assert wrapping[0] is idx[-1]  # ordered by first index: it starts last
    assert found >= 5


def test_visibility_geometry():
    for seed, (name, contour) in enumerate(SHAPES.items()):
        scene = make_scene(contour, hidden_fraction=0.45, rng=seed)
        for seg in scene.segments:  # visible segments lie on the true contour
            assert point_to_polygon_distance(seg, scene.target).max() < 1e-9
        hidden_by = np.zeros(len(scene.target), dtype=bool)
        for occ in scene.occluders:
            ins = inside(occ, scene.target)
            assert not np.any(ins & scene.visible), name  # visible points outside every occluder
            assert ins.any()  # each occluder overlaps the boundary
            hidden_by |= ins
        assert np.array_equal(hidden_by, ~scene.visible)  # hidden points inside at least one
        for seg in segment_observation(scene):
            for occ in scene.occluders:
                assert not inside(occ, seg).any()


def test_silhouette_occluders(toys):
    contours, labels = toys
    target = contours[0]
    others = [c for c, lab in zip(contours, labels, strict=True) if lab != labels[0]][:3]
    names = [lab for lab in labels if lab != labels[0]][:3]
    for seed in range(5):
        scene = make_scene(
            target, others, hidden_fraction=0.3, rng=seed, label=labels[0], occluder_labels=names
        )
        assert abs(scene.hidden_fraction - 0.3) <= 0.05
        assert scene.label == labels[0]
        assert set(scene.occluder_labels) <= set(names)
        assert len(scene.occluder_labels) == len(scene.occluders)


def test_zero_fraction():
    scene = make_scene(star(), hidden_fraction=0.0, rng=3)
    assert scene.hidden_fraction == 0.0
    assert scene.visible.all()
    assert scene.occluders == []
    assert len(scene.segments) == 1 and np.array_equal(scene.segments[0], scene.target)
    assert set(np.unique(scene.labels)) == {0, 1}


# ------------------------------------------------------------------------------------------
# label image
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("fraction", [0.1, 0.45, 0.6])
def test_label_image(fraction, toys):
    contours, labels = toys
    for seed, (target, occ) in enumerate(
        [(SHAPES["star"], ()), (SHAPES["rectangle"], ()), (contours[5], contours[40:42])]
    ):
        scene = make_scene(target, occ, hidden_fraction=fraction, rng=seed)
        h, w = scene.labels.shape
        assert scene.labels.dtype == np.int32 and (h, w) == (256, 256)
        assert set(np.unique(scene.labels).tolist()) <= set(range(2 + len(scene.occluders)))
        rows, cols = np.nonzero(scene.labels == 1)
        centres = np.column_stack([cols, rows]).astype(float)
        assert inside(scene.target, centres).mean() > 0.99
        for occ_poly in scene.occluders:
            assert inside(occ_poly, centres).mean() < 0.01
        union = raster(scene.target, (h, w))
        for occ_poly in scene.occluders:
            union |= raster(occ_poly, (h, w))
        got = scene.labels >= 1
        iou = np.count_nonzero(got & union) / np.count_nonzero(got | union)
        assert iou > 0.99
        # each occluder's label marks its pixels where it is the front-most
        for k, occ_poly in enumerate(scene.occluders):
            mine = scene.labels == k + 2
            assert mine.any()
            assert np.all(raster(occ_poly, (h, w))[mine])
        # visible area constraint
        assert np.count_nonzero(scene.labels == 1) >= 0.2 * np.count_nonzero(
            raster(scene.target, (h, w))
        )


def test_target_inside_scene_and_scaled():
    for seed in range(10):
        scene = make_scene(SHAPES["rectangle"], hidden_fraction=0.3, rng=seed, size=128)
        lo, hi = scene.target.min(axis=0), scene.target.max(axis=0)
        assert np.all(lo >= 0.05 * 128 - 1e-9) and np.all(hi <= 127 - 0.05 * 128 + 1e-9)
        assert 0.4 * 128 - 1e-6 <= (hi - lo).max() <= 0.6 * 128 + 1e-6


# ------------------------------------------------------------------------------------------
# determinism, transform
# ------------------------------------------------------------------------------------------


def test_determinism(toys):
    contours, _ = toys
    for args in [(SHAPES["star"], ()), (contours[1], contours[30:33])]:
        a = make_scene(*args, hidden_fraction=0.45, rng=7)
        b = make_scene(*args, hidden_fraction=0.45, rng=7)
        c = make_scene(*args, hidden_fraction=0.45, rng=8)
        assert a == b
        assert np.array_equal(a.labels, b.labels) and np.array_equal(a.target, b.target)
        assert a != c and not np.array_equal(a.target, c.target)
    gen = np.random.default_rng(5)
    s1 = make_scene(SHAPES["disc"], hidden_fraction=0.3, rng=gen)
    assert make_scene(SHAPES["disc"], hidden_fraction=0.3, rng=s1.seed) == s1


def test_transform_reproduces_target():
    for seed, contour in enumerate(SHAPES.values()):
        scene = make_scene(contour, hidden_fraction=0.3, rng=seed)
        tr = scene.transform
        c, s = np.cos(tr["angle"]), np.sin(tr["angle"])
        rot = np.array([[c, -s], [s, c]])
        mapped = tr["scale"] * contour @ rot.T + np.array([tr["tx"], tr["ty"]])
        assert np.allclose(scene.target[0], mapped[0])
        assert point_to_polygon_distance(scene.target, mapped).max() < 1e-8
        assert point_to_polygon_distance(mapped, scene.target).max() < 0.5  # resampling only
        assert 0 <= tr["angle"] < 2 * np.pi and tr["scale"] > 0


def test_reversed_input_orientation_gives_canonical_scene():
    scene = make_scene(SHAPES["star"][::-1], hidden_fraction=0.3, rng=1)
    x, y = scene.target.T
    assert np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y) > 0
    for occ in scene.occluders:
        x, y = occ.T
        assert np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y) > 0


# ------------------------------------------------------------------------------------------
# saving and loading
# ------------------------------------------------------------------------------------------


def test_dict_roundtrip():
    scene = make_scene(SHAPES["star"], hidden_fraction=0.45, rng=2, label="star")
    data = json.loads(json.dumps(scene.to_dict()))
    assert Scene.from_dict(data) == scene


def test_save_load_roundtrip(tmp_path):
    scene = make_scene(SHAPES["star"], hidden_fraction=0.6, rng=4, label="star")
    scene.save(tmp_path / "s")
    assert (tmp_path / "s" / "labels.png").is_file()
    back = load_scene(tmp_path / "s")
    assert back == scene
    with pytest.raises(FileExistsError):
        scene.save(tmp_path / "s")
    scene.save(tmp_path / "s", overwrite=True)


def test_save_16_bit_labels(tmp_path):
    scene = make_scene(SHAPES["disc"], hidden_fraction=0.3, rng=4)
    many = [scene.occluders[0]] * 300
    labels = np.array(scene.labels)
    labels[0, 0] = 301
    big = Scene(
        labels=labels,
        target=scene.target,
        visible=scene.visible,
        segments=scene.segments,
        hidden_fraction=scene.hidden_fraction,
        occluders=many,
        transform=scene.transform,
    )
    big.save(tmp_path)
    assert load_scene(tmp_path) == big


def test_load_errors(tmp_path):
    scene = make_scene(SHAPES["rectangle"], hidden_fraction=0.3, rng=0)
    folder = tmp_path / "s"
    scene.save(folder)
    truth = folder / "truth.json"
    text = truth.read_text()

    with pytest.raises(InvalidInputError, match="no scene folder"):
        load_scene(tmp_path / "nope")

    truth.write_text(text[: len(text) // 2])  # truncated
    with pytest.raises(InvalidInputError, match="not valid JSON"):
        load_scene(folder)

    data = json.loads(text)
    data["visible"] = data["visible"][:-3]  # edited
    truth.write_text(json.dumps(data))
    with pytest.raises(InvalidInputError, match="visible"):
        load_scene(folder)

    data = json.loads(text)
    data["format"] = "something-else"
    truth.write_text(json.dumps(data))
    with pytest.raises(InvalidInputError, match="not a shapegrasp scene"):
        load_scene(folder)

    data = json.loads(text)
    data["target"][3] = [1.0]  # ragged
    truth.write_text(json.dumps(data))
    with pytest.raises(ShapeGraspError):
        load_scene(folder)

    data = json.loads(text)
    del data["transform"]["angle"]
    truth.write_text(json.dumps(data))
    with pytest.raises(InvalidInputError, match="angle"):
        load_scene(folder)

    data = json.loads(text)
    data["size"] = [100, 100]
    truth.write_text(json.dumps(data))
    with pytest.raises(InvalidImageError, match="does not match"):
        load_scene(folder)

    truth.write_text(text)
    (folder / "labels.png").write_bytes(b"\x89PNG garbage")
    with pytest.raises(InvalidImageError, match="labels.png"):
        load_scene(folder)

    (folder / "labels.png").unlink()
    with pytest.raises(InvalidImageError, match="missing"):
        load_scene(folder)

    truth.unlink()
    with pytest.raises(InvalidInputError, match="truth.json"):
        load_scene(folder)


def test_scene_validates_fields():
    scene = make_scene(SHAPES["disc"], hidden_fraction=0.3, rng=0)
    data = scene.to_dict()
    bad = dict(data, visible=data["visible"][:-1])
    with pytest.raises(InvalidInputError):
        Scene.from_dict(bad)
    bad = dict(data, hidden_fraction=float("nan"))
    with pytest.raises(InvalidInputError):
        Scene.from_dict(bad)
    bad = dict(data, segments=data["segments"][:-1] if len(data["segments"]) > 1 else [])
    with pytest.raises(InvalidInputError, match="segments"):
        Scene.from_dict(bad)
    labels = np.array(data["labels"])
    labels[0, 0] = 9
    with pytest.raises(InvalidInputError, match="labels"):
        Scene.from_dict(dict(data, labels=labels.tolist()))
    with pytest.raises(InvalidInputError):
        Scene.from_dict([1, 2])
    assert scene.labels.flags.writeable is False
    segs = segment_observation(scene)
    segs[0][0, 0] = -1.0  # a copy
    assert scene.segments[0][0, 0] != -1.0


# ------------------------------------------------------------------------------------------
# bad requests
# ------------------------------------------------------------------------------------------


def test_bad_arguments():
    c = SHAPES["disc"]
    for kwargs in [
        {"hidden_fraction": 0.8},
        {"hidden_fraction": -0.1},
        {"size": 16},
        {"tolerance": 0.0},
        {"max_tries": 0},
        {"rng": -1},
    ]:
        with pytest.raises(InvalidInputError):
            make_scene(c, **kwargs)
    with pytest.raises(InputTypeError):
        make_scene(c, rng="seed")
    with pytest.raises(InputTypeError):
        make_scene(c, c)  # one array instead of a list of occluders
    with pytest.raises(InvalidContourError):
        make_scene(np.zeros((5, 2)))
    with pytest.raises(InvalidContourError):
        make_scene(c, [np.ones((2, 2))])
    with pytest.raises(InvalidInputError):
        make_scene(c, [c], occluder_labels=["a", "b"])


def test_impossible_request_fails_fast():
    t0 = time.perf_counter()
    # measured fractions are multiples of 1/800 here: 0.33337 +- 1e-6 cannot be met
    with pytest.raises(InvalidInputError, match="could not hide"):
        make_scene(disc(), hidden_fraction=0.33337, tolerance=1e-6, rng=0, max_tries=20)
    # a tiny occluder set (a thin sliver) that must hide almost everything
    sliver = np.array([[0, 0], [40, 0.0], [40, 0.5], [0, 0.5]])
    try:
        scene = make_scene(
            disc(), [sliver], hidden_fraction=0.74, tolerance=0.005, rng=0, max_tries=10
        )
    except InvalidInputError as exc:
        assert "placements" in str(exc)
    else:  # if it can be met, every constraint holds
        assert abs(scene.hidden_fraction - 0.74) <= 0.005
        assert np.count_nonzero(scene.labels == 1) >= 0.2 * np.count_nonzero(
            raster(scene.target, scene.labels.shape)
        )
    assert time.perf_counter() - t0 < 5.0


def test_near_limit_requests_satisfy_constraints():
    for seed in range(6):
        try:
            scene = make_scene(disc(), hidden_fraction=0.74, rng=seed, max_tries=20)
        except InvalidInputError:
            continue
        assert scene.hidden_fraction <= 0.75
        assert abs(scene.hidden_fraction - 0.74) <= 0.05
        area = np.count_nonzero(raster(scene.target, scene.labels.shape))
        assert np.count_nonzero(scene.labels == 1) >= 0.2 * area


# ------------------------------------------------------------------------------------------
# benchmark sets
# ------------------------------------------------------------------------------------------


def test_make_scenes(toys, tmp_path):
    contours, labels = toys
    pick = [0, 12, 24, 36, 48, 60]
    cs, ls = [contours[i] for i in pick], [labels[i] for i in pick]
    fractions = (0.1, 0.3, 0.6)
    scenes = make_scenes(cs, ls, hidden_fractions=fractions, rng=3, folder=tmp_path / "bench")
    assert len(scenes) == len(pick) * len(fractions)
    for k, scene in enumerate(scenes):
        assert scene.label == ls[k // len(fractions)]
        assert scene.requested_fraction == fractions[k % len(fractions)]
        assert abs(scene.hidden_fraction - scene.requested_fraction) <= 0.05
        assert scene.label not in scene.occluder_labels
    kinds = {name for s in scenes for name in s.occluder_labels}
    assert kinds & {"disc", "rectangle", "ellipse"} and kinds - {"disc", "rectangle", "ellipse"}
    again = make_scenes(cs, ls, hidden_fractions=fractions, rng=3)
    assert all(a == b for a, b in zip(scenes, again, strict=True))
    other = make_scenes(cs, ls, hidden_fractions=fractions, rng=4)
    assert any(a != b for a, b in zip(scenes, other, strict=True))
    index = json.loads((tmp_path / "bench" / "index.json").read_text())
    assert len(index["scenes"]) == len(scenes)
    for entry, scene in zip(index["scenes"], scenes, strict=True):
        assert load_scene(tmp_path / "bench" / entry["folder"]) == scene
        assert entry["label"] == scene.label and entry["seed"] == scene.seed
    with pytest.raises(InvalidInputError):
        make_scenes(cs, ls[:-1])
    with pytest.raises(InvalidInputError):
        make_scenes(cs, ls, hidden_fractions=(0.9,))


def test_speed():
    contour = star(200)
    make_scene(contour, hidden_fraction=0.3, rng=0)
    t0 = time.perf_counter()
    for seed in range(30):
        make_scene(contour, hidden_fraction=(0.1, 0.3, 0.45)[seed % 3], rng=seed)
    per_scene = (time.perf_counter() - t0) / 30
    assert per_scene < 0.06  # ~5 ms on a laptop; generous for slow CI machines


# ------------------------------------------------------------------------------------------
# contact sheet (look at it: /tmp/scenes_sheet.png)
# ------------------------------------------------------------------------------------------


def test_contact_sheet(toys):
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure

    cmap = ListedColormap(["#1d1d1d", "#f4a261", "#2a9d8f", "#457b9d", "#8ab17d", "#6d597a"])

    contours, labels = toys
    jobs = []
    for k in range(12):
        fraction = (0.1, 0.2, 0.3, 0.45, 0.6, 0.0)[k % 6]
        if k < 4:
            target, occ = list(SHAPES.values())[k % 3], ()
        else:
            i = (k * 7) % len(contours)
            target = contours[i]
            occ = [c for c, lab in zip(contours, labels, strict=True) if lab != labels[i]]
            occ = occ[k::20][:3]
            if k % 2:
                occ = ()
        jobs.append((target, occ, fraction, labels[i] if k >= 4 else ""))
    fig = Figure(figsize=(16, 12))
    for k, (target, occ, fraction, lab) in enumerate(jobs):
        scene = make_scene(target, occ, hidden_fraction=fraction, rng=100 + k, label=lab)
        ax = fig.add_subplot(3, 4, k + 1)
        ax.imshow(scene.labels, cmap=cmap, vmin=0, vmax=5, interpolation="nearest")
        ax.plot(*np.vstack([scene.target, scene.target[:1]]).T, "w--", lw=0.6)
        for seg in scene.segments:
            ax.plot(seg[:, 0], seg[:, 1], "-", color="#e63946", lw=2)
            ax.plot(*seg[0], "o", color="yellow", ms=4)  # start: segments follow orientation
        ax.set_title(
            f"{lab or 'analytic'} ask {fraction:.2f} got {scene.hidden_fraction:.3f} "
            f"{len(scene.segments)} seg",
            fontsize=8,
        )
        ax.set_xticks([])
        ax.set_yticks([])
    out = Path("/tmp/scenes_sheet.png")
    fig.savefig(out, dpi=80)
    assert out.stat().st_size > 10_000
