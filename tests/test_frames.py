"""Files of a camera frame (shapegrasp.io.frames, io.coco) and the overlap rule (scene_masks)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from conftest import ROOT, TABLETOP
from shapegrasp import errors
from shapegrasp.camera import Camera
from shapegrasp.contour import polygon_mask
from shapegrasp.io.frames import (
    decode_rle,
    encode_rle,
    looks_like_labels,
    read_camera,
    read_depth,
    read_label_image,
    read_masks,
    read_scene_image,
    write_labels,
)
from shapegrasp.scene.masks import labels_from_masks, mask_order

H, W = 48, 64

# worktrees sit one folder deeper than a clone next to ../shared
_PHOTOS = next(
    (p for p in (TABLETOP, ROOT.parent.parent / "shared/data/tabletop-photos") if p.is_dir()),
    None,
)


def photos(sub: str, pattern: str):
    if _PHOTOS is None or not (_PHOTOS / sub).is_dir():
        pytest.skip(f"tabletop photos not found at {TABLETOP} (expected ../shared/data)")
    files = sorted((_PHOTOS / sub).glob(pattern))
    if not files:
        pytest.skip(f"no {pattern} in {_PHOTOS / sub}")
    return files


def mode_of(path):
    with Image.open(path) as im:
        return im.mode


def grey_of(path):
    with Image.open(path) as im:
        return np.asarray(im.convert("L"))


def rgb_of(path):
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


def png(path, array, mode=None):
    Image.fromarray(array, mode=mode).save(path) if mode else Image.fromarray(array).save(path)
    return path


# --- depth --------------------------------------------------------------------------------


def test_depth_png_in_millimetres(tmp_path):
    mm = np.random.default_rng(0).integers(300, 2000, (H, W)).astype(np.uint16)
    mm[5, 7] = 0  # no measurement
    p = png(tmp_path / "d.png", mm)
    assert mode_of(p) == "I;16"
    d = read_depth(p, shape=(H, W, 3))
    assert d.dtype == np.float64 and d.shape == (H, W)
    assert np.isnan(d[5, 7]) and np.isnan(d).sum() == 1
    ok = mm != 0
    np.testing.assert_allclose(d[ok], mm[ok] / 1000.0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(read_depth(p, scale=0.0001)[ok], mm[ok] / 10000.0, atol=1e-15)


def test_depth_npy_in_metres(tmp_path):
    m = np.random.default_rng(1).uniform(0.5, 1.2, (H, W)).astype(np.float32)
    m[0, :3] = np.nan
    m[1, 0] = 0.0
    np.save(tmp_path / "d.npy", m)
    d = read_depth(tmp_path / "d.npy", shape=(H, W))
    assert np.isnan(d[0, :3]).all() and np.isnan(d[1, 0]) and np.isnan(d).sum() == 4
    ok = np.isfinite(m) & (m > 0)
    np.testing.assert_array_equal(d[ok], m[ok].astype(np.float64))
    # an integer .npy is sensor units, like a PNG
    np.save(tmp_path / "u.npy", np.full((H, W), 800, np.uint16))
    assert np.all(read_depth(tmp_path / "u.npy") == 0.8)


def test_osd_disparity_is_depth_in_millimetres():
    f = photos("osd-subset/disparity", "*.png")[0]
    d = read_depth(f, shape=(480, 640, 3))
    # the table is at about 800 mm (issue 20)
    assert 0.6 < np.nanmedian(d) < 1.0 and 0 < np.isnan(d).mean() < 0.5


def test_uoais_depth_visualisations_are_refused():
    f = photos("uoais-kinect-samples", "depth_*.png")[0]
    with pytest.raises(errors.InvalidImageError, match="visualisation"):
        read_depth(f)


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda p: png(p / "a.png", np.full((H, W), 90, np.uint8)), "8-bit.*visualisation"),
        (lambda p: png(p / "b.png", np.zeros((H, W, 3), np.uint8)), "colour.*visualisation"),
        (lambda p: png(p / "c.png", np.zeros((H, W), np.uint16)), "no pixel has a measurement"),
        (lambda p: _npy(p / "d.npy", np.full((H, W), np.nan)), "no pixel has a measurement"),
        (lambda p: _npy(p / "e.npy", np.full((H, W), -1.0)), "negative"),
        (lambda p: _npy(p / "f.npy", np.full((H, W), 800.0)), "median depth 800 m"),
        (lambda p: _npy(p / "g.npy", np.ones((H, W, 3))), r"\(H, W\) array"),
        (lambda p: _npy(p / "h.npy", np.array([{"x": 1}] * 4, dtype=object)), "pickle"),
        (lambda p: p / "missing.png", "depth: no file"),
        (lambda p: _text(p / "i.png", "not an image"), "not a readable image"),
        (lambda p: _truncated(p / "j.png"), "not a readable image"),
        (lambda p: _npy(p / "k.npy", np.ones((H, W), bool)), r"\(H, W\) array"),
        # millimetres / 10 in 8 bits: read as 90 mm, a silent "no object found" before
        (lambda p: _npy(p / "l.npy", np.full((H, W), 90, np.uint8)), "8-bit.*visualisation"),
    ],
)
def test_bad_depth(tmp_path, make, match):
    path = make(tmp_path)
    with pytest.raises((errors.InvalidImageError, errors.MissingFileError), match=match) as e:
        read_depth(path)
    assert isinstance(e.value, errors.ShapeGraspError) and "depth" in str(e.value)


def test_depth_of_another_size_names_both(tmp_path):
    p = png(tmp_path / "d.png", np.full((H, W), 800, np.uint16))
    with pytest.raises(errors.InvalidImageError, match=rf"{W}x{H} pixels but the image is 640x480"):
        read_depth(p, shape=(480, 640, 3))
    np.save(tmp_path / "d.npy", np.ones((H, W)))
    with pytest.raises(errors.InvalidImageError, match="the image is 640x480"):
        read_depth(tmp_path / "d.npy", shape=(480, 640))
    with pytest.raises(errors.InvalidInputError, match="scale must be > 0"):
        read_depth(p, scale=0)


def _npy(path, array):
    np.save(path, array, allow_pickle=True)
    return path


def _truncated(path):
    png(path, np.random.default_rng(0).integers(1, 2000, (H, W)).astype(np.uint16))
    path.write_bytes(path.read_bytes()[:-200])
    return path


def _text(path, text):
    path.write_text(text)
    return path


# --- camera -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "content",
    [
        {"fx": 525.0, "fy": 520.0, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480},
        {"K": [525, 0, 319.5, 0, 520, 239.5, 0, 0, 1], "width": 640, "height": 480},
        {"k": [[525, 0, 319.5], [0, 520, 239.5], [0, 0, 1]], "width": 640, "height": 480},
        {
            "camera_matrix": {
                "rows": 3,
                "cols": 3,
                "data": [525, 0, 319.5, 0, 520, 239.5, 0, 0, 1],
            },
            "image_width": 640,
            "image_height": 480,
        },
    ],
)
def test_camera_files(tmp_path, content):
    p = tmp_path / "cam.json"
    p.write_text(json.dumps(content))
    assert read_camera(p) == Camera(525.0, 520.0, 319.5, 239.5, width=640, height=480)


def test_camera_round_trips_through_to_dict(tmp_path):
    cam = Camera(600.0, 601.0, 320.0, 240.0)
    p = tmp_path / "cam.json"
    p.write_text(json.dumps(cam.to_dict()))
    assert read_camera(p) == cam


@pytest.mark.parametrize(
    "text, error, match",
    [
        ('{"fx": 525, "fy": 525, "cx": 320}', errors.InvalidInputError, "needs the keys"),
        (
            '{"fx": -5, "fy": 525, "cx": 320, "cy": 240}',
            errors.InvalidInputError,
            "fx must be positive",
        ),
        (
            '{"fx": 5, "fy": 0, "cx": 320, "cy": 240}',
            errors.InvalidInputError,
            "fy must be positive",
        ),
        (
            '{"fx": "a", "fy": 5, "cx": 320, "cy": 240}',
            errors.InputTypeError,
            "fx must be a number",
        ),
        ('{"K": [1, 2, 3]}', errors.InvalidInputError, "9 numbers"),
        ('{"K": [5, 0, 3, 0, 5, 2, 0, 0, 1], "width": -640}', errors.InvalidInputError, "width"),
        ("[525, 525, 320, 240]", errors.InputTypeError, "dict with fx"),
        ("{fx: 525", errors.InvalidInputError, "not valid JSON"),
    ],
)
def test_bad_camera_files(tmp_path, text, error, match):
    p = tmp_path / "cam.json"
    p.write_text(text)
    with pytest.raises(error, match=match) as e:
        read_camera(p)
    assert "camera" in str(e.value) and "cam.json" in str(e.value)
    with pytest.raises(errors.MissingFileError, match="camera"):
        read_camera(tmp_path / "nope.json")


# --- COCO RLE -----------------------------------------------------------------------------


def brute_runs(mask):
    """Run lengths of a mask read column by column, pixel by pixel, from a run of 0s."""
    runs, cur, n = [], False, 0
    for x in range(mask.shape[1]):
        for y in range(mask.shape[0]):
            if bool(mask[y, x]) != cur:
                runs.append(n)
                cur, n = not cur, 0
            n += 1
    return [*runs, n]


def brute_decode_string(s):
    """COCO's maskApi.c rleFrString, character by character."""
    counts, p = [], 0
    while p < len(s):
        x = k = 0
        more = 1
        while more:
            c = ord(s[p]) - 48
            x |= (c & 0x1F) << (5 * k)
            more = c & 0x20
            p += 1
            k += 1
            if not more and (c & 0x10):
                x |= -1 << (5 * k)
        if len(counts) > 2:
            x += counts[-2]
        counts.append(x)
    return counts


def brute_mask(runs, h, w):
    mask = np.zeros((h, w), bool)
    i, value = 0, False
    for r in runs:
        for _ in range(r):
            mask[i % h, i // h] = value
            i += 1
        value = not value
    return mask


def test_rle_known_answer():
    # column-major: 1 0 0 | 0 1 0 | 0 0 1 -> runs 0,1,3,1,3,1; deltas from the 4th on: 0,0,0
    assert encode_rle(np.eye(3, dtype=bool)) == {"size": [3, 3], "counts": "013000"}
    # a negative delta takes COCO's sign bit: runs 0, 10, 2, 3 -> 3 - 10 = -7 -> 'I'
    flat = np.zeros(15, bool)
    flat[0:10] = True
    flat[12:15] = True
    m = flat.reshape((5, 3), order="F")
    assert encode_rle(m)["counts"] == "0:2I"
    np.testing.assert_array_equal(decode_rle({"size": [5, 3], "counts": "0:2I"}), m)


@pytest.mark.parametrize("seed", range(6))
def test_rle_round_trip_against_brute_force(seed):
    r = np.random.default_rng(seed)
    h, w = int(r.integers(1, 40)), int(r.integers(1, 40))
    yy, xx = np.mgrid[:h, :w]
    mask = (xx - r.uniform(0, w)) ** 2 + (yy - r.uniform(0, h)) ** 2 < r.uniform(1, 30) ** 2
    mask ^= r.random((h, w)) < 0.05  # some noise: short runs, long ones, negative deltas
    rle = encode_rle(mask)
    assert brute_decode_string(rle["counts"]) == brute_runs(mask)
    np.testing.assert_array_equal(brute_mask(brute_runs(mask), h, w), mask)
    np.testing.assert_array_equal(decode_rle(rle), mask)
    np.testing.assert_array_equal(decode_rle({"size": [h, w], "counts": brute_runs(mask)}), mask)


# --- masks --------------------------------------------------------------------------------


def three_masks():
    yy, xx = np.mgrid[:H, :W]
    a = (xx - 20) ** 2 + (yy - 20) ** 2 < 12**2
    b = (abs(xx - 40) < 10) & (abs(yy - 25) < 8)
    c = np.zeros((H, W), bool)
    c[40:46, 2:60] = True
    return np.stack([a, b, c])


def test_masks_npz_and_npy(tmp_path):
    m = three_masks()
    np.savez(tmp_path / "m.npz", masks=m, scores=np.array([0.9, 0.8, 0.3]))
    got, scores = read_masks(tmp_path / "m.npz", (H, W, 3))
    np.testing.assert_array_equal(got, m)
    np.testing.assert_array_equal(scores, [0.9, 0.8, 0.3])
    np.save(tmp_path / "m.npy", m.astype(np.uint8))
    got, scores = read_masks(tmp_path / "m.npy", (H, W))
    assert got.dtype == bool and scores is None
    np.testing.assert_array_equal(got, m)
    np.save(tmp_path / "one.npy", m[0])
    assert read_masks(tmp_path / "one.npy", (H, W))[0].shape == (1, H, W)


@pytest.mark.parametrize("counts", ["compressed", "uncompressed"])
@pytest.mark.parametrize("container", ["list", "dict"])
def test_masks_coco_rle(tmp_path, counts, container):
    m = three_masks()
    anns = []
    for i, mask in enumerate(m):
        rle = (
            encode_rle(mask)
            if counts == "compressed"
            else {"size": [H, W], "counts": brute_runs(mask)}
        )
        anns.append({"image_id": 7, "segmentation": rle, "score": 1.0 - 0.1 * i, "iscrowd": 0})
    data = anns if container == "list" else {"images": [{"id": 7}], "annotations": anns}
    p = tmp_path / "m.json"
    p.write_text(json.dumps(data))
    got, scores = read_masks(p, (H, W))
    np.testing.assert_array_equal(got, m)
    np.testing.assert_allclose(scores, [1.0, 0.9, 0.8])


def test_masks_coco_polygons(tmp_path):
    # COCO coordinates measure from the image's corner: this square covers columns 2..5, rows 1..3
    square = [2, 1, 6, 1, 6, 4, 2, 4]
    tri = [30, 10, 50, 10, 40, 30]
    anns = [
        {"segmentation": [square]},
        {"segmentation": [tri, [10, 30, 14, 30, 14, 34, 10, 34]]},  # two parts of one object
    ]
    p = tmp_path / "poly.json"
    p.write_text(json.dumps(anns))
    got, scores = read_masks(p, (H, W))
    assert scores is None and got.shape == (2, H, W)
    expected = np.zeros((H, W), bool)
    expected[1:4, 2:6] = True
    np.testing.assert_array_equal(got[0], expected)
    tri_px = polygon_mask(np.array(tri, float).reshape(-1, 2) - 0.5, (H, W))
    assert (got[1] & tri_px).sum() == tri_px.sum() and got[1][30:34, 10:14].all()
    assert got[1].sum() == tri_px.sum() + 16


def test_masks_coco_image_id(tmp_path):
    m = three_masks()
    anns = [{"image_id": k, "segmentation": encode_rle(m[k])} for k in range(3)]
    p = tmp_path / "m.json"
    p.write_text(json.dumps({"annotations": anns}))
    with pytest.raises(errors.InvalidInputError, match="annotations of 3 images"):
        read_masks(p, (H, W))
    np.testing.assert_array_equal(read_masks(p, (H, W), image_id=1)[0], m[1:2])
    with pytest.raises(errors.InvalidInputError, match=r"no annotation of image_id 9 .*0, 1, 2"):
        read_masks(p, (H, W), image_id=9)
    # with the file's "images" the frame's own file name picks its annotations
    images = [{"id": k, "file_name": f"frames/rgb_{k}.png"} for k in range(3)]
    p.write_text(json.dumps({"images": images, "annotations": anns}))
    got = read_masks(p, (H, W), file_name="/data/run/rgb_2.png")[0]
    np.testing.assert_array_equal(got, m[2:3])
    with pytest.raises(errors.InvalidInputError, match=r"CLI: --image-id"):
        read_masks(p, (H, W), file_name="other.png")


@pytest.mark.parametrize(
    "make, error, match",
    [
        (
            lambda p: _npz(p, masks=np.zeros((2, H, W), bool)),
            errors.InvalidImageError,
            "all 2 masks are empty",
        ),
        (
            lambda p: _npz(p, masks=np.ones((2, 30, 40), bool)),
            errors.InvalidImageError,
            f"40x30 pixels but the image is {W}x{H}",
        ),
        (
            lambda p: _npz(p, other=np.ones((2, H, W), bool)),
            errors.InvalidImageError,
            r"no array named 'masks' in the .npz \(it holds 'other'",
        ),
        (lambda p: _npz(p, masks=np.full((1, H, W), 3)), errors.InvalidImageError, "boolean"),
        (
            lambda p: _npz(p, masks=np.ones((2, H, W), bool), scores=np.ones(3)),
            errors.InvalidInputError,
            "one finite number per mask",
        ),
        (  # the shape is right; it said "must be one finite number per mask, got shape (2,)"
            lambda p: _npz(p, masks=np.ones((2, H, W), bool), scores=np.array([0.5, np.nan])),
            errors.InvalidInputError,
            r"scores must be finite; scores\[1\] is nan",
        ),
        (
            lambda p: _npz(p, masks=np.ones((2, H, W), bool), scores=np.ones(2, bool)),
            errors.InvalidInputError,
            "numbers, got bool of shape",
        ),
        (
            lambda p: _npy(p / "o.npy", np.array([None] * 3, dtype=object)),
            errors.InvalidImageError,
            "pickle",
        ),
        (
            lambda p: _text(p / "m.json", json.dumps([{"bbox": [0, 0, 5, 5]}])),
            errors.InvalidInputError,
            "no annotation has a 'segmentation'",
        ),
        (
            lambda p: _text(p / "m.json", json.dumps({"images": []})),
            errors.InvalidInputError,
            "COCO annotations",
        ),
        (
            lambda p: _text(
                p / "m.json", json.dumps([{"segmentation": {"size": [H, W], "counts": [5, 3]}}])
            ),
            errors.InvalidInputError,
            "sum to 8",
        ),
        (
            lambda p: _text(
                p / "m.json", json.dumps([{"segmentation": encode_rle(np.ones((10, 10), bool))}])
            ),
            errors.InvalidImageError,
            "10x10 pixels but the image",
        ),
        (
            lambda p: _text(p / "m.json", json.dumps([{"segmentation": [[1, 2, 3]]}])),
            errors.InvalidInputError,
            "at least 3 points",
        ),
        (
            lambda p: _text(
                p / "m.json",
                json.dumps(
                    [
                        {"segmentation": [[1, 1, 9, 1, 9, 9]], "score": 1},
                        {"segmentation": [[1, 1, 9, 1, 9, 9]]},
                    ]
                ),
            ),
            errors.InvalidInputError,
            "some annotations only",
        ),
        (lambda p: _text(p / "m.txt", "x"), errors.InvalidInputError, "expected an .npz or .npy"),
        (lambda p: p / "missing.npz", errors.MissingFileError, "masks: no file"),
    ],
)
def test_bad_masks(tmp_path, make, error, match):
    with pytest.raises(error, match=match) as e:
        read_masks(make(tmp_path), (H, W, 3))
    assert "masks" in str(e.value)


def _npz(folder, **arrays):
    np.savez(folder / "m.npz", **arrays)
    return folder / "m.npz"


# --- label images -------------------------------------------------------------------------


def test_palette_labels_are_read_by_index_not_grey_level(tmp_path):
    labels = np.zeros((H, W), np.uint8)
    labels[5:20, 5:25] = 1
    labels[25:40, 5:25] = 2
    labels[5:20, 30:60] = 3
    labels[25:40, 30:60] = 4
    im = Image.fromarray(labels, mode="P")
    # grey levels that are not monotone in the index, and two labels of the same colour
    palette = [0, 0, 0, 255, 255, 255, 10, 10, 10, 200, 0, 0, 200, 0, 0]
    im.putpalette(palette + [0] * (768 - len(palette)))
    p = tmp_path / "pal.png"
    im.save(p)
    assert mode_of(p) == "P"
    grey = grey_of(p)  # the old reading: labels change and merge
    assert len(np.unique(grey)) == 4 and grey[10, 10] > grey[30, 10]
    got = read_label_image(p)
    assert got.dtype == np.int32
    np.testing.assert_array_equal(got, labels)
    assert read_scene_image(p)[1] == "labels"
    np.testing.assert_array_equal(read_scene_image(p)[0], labels)


def test_sixteen_bit_labels_round_trip(tmp_path):
    labels = np.zeros((H, W), np.int64)
    labels[2:10, 2:10] = 1
    labels[20:30, 5:40] = 300
    labels[35:45, 45:60] = 65535
    p = write_labels(tmp_path / "out.png", labels)
    assert mode_of(p) == "I;16"
    got = read_label_image(p)
    assert got.dtype == np.int32
    np.testing.assert_array_equal(got, labels)
    with pytest.raises(FileExistsError):
        write_labels(p, labels)
    write_labels(p, labels // 2, overwrite=True)
    np.testing.assert_array_equal(read_label_image(p), labels // 2)


def test_write_labels_refuses_what_a_16_bit_png_cannot_hold(tmp_path):
    for bad, match in [
        (np.full((4, 4), 65536), "0..65535"),
        (np.full((4, 4), -1), "0..65535"),
        (np.full((4, 4), 0.5), "integers"),
        (np.zeros((4, 4, 3), int), r"\(H, W\)"),
    ]:
        with pytest.raises(errors.InvalidImageError, match=match):
            write_labels(tmp_path / "x.png", bad)
    assert not (tmp_path / "x.png").exists()


def test_eight_bit_labels_and_colour_refused(tmp_path):
    labels = np.zeros((H, W), np.uint8)
    labels[10:20, 10:20] = 7
    np.testing.assert_array_equal(read_label_image(png(tmp_path / "l.png", labels)), labels)
    rgb = np.zeros((H, W, 3), np.uint8)
    rgb[..., 0] = 200
    with pytest.raises(errors.InvalidImageError, match="colour image"):
        read_label_image(png(tmp_path / "c.png", rgb))
    grey_rgb = np.repeat(labels[..., None], 3, axis=2)  # grey saved as RGB
    np.testing.assert_array_equal(read_label_image(png(tmp_path / "g.png", grey_rgb)), labels)


# --- looks_like_labels --------------------------------------------------------------------


def synthetic_labels(seed, n=12, h=240, w=320):
    r = np.random.default_rng(seed)
    yy, xx = np.mgrid[:h, :w]
    out = np.zeros((h, w), np.int32)
    for k in range(1, n + 1):
        cx, cy, rad = r.uniform(0, w), r.uniform(0, h), r.uniform(10, 40)
        out[(xx - cx) ** 2 + (yy - cy) ** 2 < rad**2] = k
    return out


@pytest.mark.parametrize("seed", range(4))
def test_label_images_look_like_labels(seed):
    labels = synthetic_labels(seed)
    assert looks_like_labels(labels)
    assert looks_like_labels(labels.astype(np.uint16))
    assert looks_like_labels(labels > 0)  # a binary mask is a label image of one object
    assert looks_like_labels(np.repeat(labels[..., None], 3, axis=2))  # grey as colour


def test_demo_label_image_looks_like_labels():
    p = ROOT / "python/shapegrasp/data/demo_scene_labels.png"
    assert looks_like_labels(read_label_image(p))
    assert read_scene_image(p)[1] == "labels"
    assert read_scene_image(ROOT / "python/shapegrasp/data/demo_scene.png")[1] == "image"


def test_noise_and_gradients_do_not_look_like_labels():
    r = np.random.default_rng(3)
    h, w = 240, 320
    yy, xx = np.mgrid[:h, :w]
    assert not looks_like_labels(r.integers(0, 256, (h, w)))  # noise
    assert not looks_like_labels(np.round(xx * 255 / (w - 1)).astype(np.uint8))  # a fine ramp
    # a slow gradient: wide constant bands, but single steps between them
    assert not looks_like_labels((xx // 16 + yy // 16).astype(np.uint8))
    # a smooth shaded disc (a rendered sphere) with a little noise
    sphere = np.sqrt(np.clip(1 - ((xx - 160) ** 2 + (yy - 120) ** 2) / 100.0**2, 0, 1))
    assert not looks_like_labels(
        np.clip(sphere * 200 + r.normal(0, 2, (h, w)), 0, 255).astype(np.uint8)
    )
    # labels seen through a camera: blurred edges and noise make it a photograph
    from scipy.ndimage import gaussian_filter

    photo = gaussian_filter(synthetic_labels(0).astype(float) * 20, 1.5) + r.normal(0, 1.5, (h, w))
    assert not looks_like_labels(np.clip(photo, 0, 255).astype(np.uint8))
    assert not looks_like_labels(r.uniform(0, 1, (h, w)))  # non-integer values
    rgb = np.stack([xx % 256, yy % 256, (xx + yy) % 256], axis=2).astype(np.uint8)
    assert not looks_like_labels(rgb)  # unequal channels
    # one grey everywhere is a blank picture (it was read as one object over the frame);
    # all zero is an empty label image
    assert not looks_like_labels(np.full((h, w, 3), 200, np.uint8))
    assert looks_like_labels(np.zeros((h, w), np.uint8))


def test_photos_do_not_look_like_labels(tmp_path):
    for f in (
        photos("osd-subset/image_color", "*.png")[:2]
        + photos("uoais-kinect-samples", "rgb_*.png")[:2]
    ):
        rgb = rgb_of(f)
        grey = grey_of(f)
        assert not looks_like_labels(rgb), f
        assert not looks_like_labels(grey), f  # the grey photo that was taken for labels
        p = png(tmp_path / f"grey-{f.name}", grey)
        img, kind = read_scene_image(p)
        assert kind == "image" and img.shape == grey.shape
        assert read_scene_image(p, kind="labels")[1] == "labels"  # forced: --input labels


def test_read_scene_image_kind_is_checked(tmp_path):
    p = png(tmp_path / "l.png", synthetic_labels(0).astype(np.uint8))
    assert read_scene_image(p, kind="image")[1] == "image"
    with pytest.raises(errors.InvalidInputError, match="kind must be"):
        read_scene_image(p, kind="label")


# --- the overlap rule ---------------------------------------------------------------------


def overlapping_pair():
    """Two masks sharing columns 30..39: A on columns 10..39, B on 30..59."""
    m = np.zeros((2, H, W), bool)
    m[0, 10:30, 10:40] = True
    m[1, 10:30, 30:60] = True
    return m


def test_nearer_mask_wins_the_overlap_even_against_the_score():
    m = overlapping_pair()
    depth = np.full((H, W), 0.90)
    depth[:, 30:60] = 0.80  # B stands nearer (its surface, and the shared part, at 0.80)
    labels, kept = labels_from_masks(m, scores=[0.99, 0.10], depth=depth)
    assert kept.tolist() == [0, 1]
    assert (labels[10:30, 30:40] == 2).all()  # B's
    assert (labels[10:30, 10:30] == 1).all() and (labels[10:30, 40:60] == 2).all()
    assert (labels[m.sum(0) == 0] == 0).all()
    # A nearer: A wins
    depth[:, 10:30] = 0.5
    labels, _ = labels_from_masks(m, scores=[0.10, 0.99], depth=depth)
    assert (labels[10:30, 30:40] == 1).all()


def test_without_depth_the_higher_score_then_the_earlier_mask_wins():
    m = overlapping_pair()
    labels, _ = labels_from_masks(m, scores=[0.3, 0.7])
    assert (labels[10:30, 30:40] == 2).all()
    labels, _ = labels_from_masks(m)
    assert (labels[10:30, 30:40] == 1).all()
    labels, _ = labels_from_masks(m, scores=[0.5, 0.5], depth=np.full((H, W), 0.8))
    assert (labels[10:30, 30:40] == 1).all()  # equal depth, equal score: the earlier


def test_masks_that_lose_every_pixel_are_dropped_and_said():
    m = np.zeros((4, H, W), bool)
    m[0, 5:40, 5:40] = True
    m[1, 10:20, 10:20] = True  # inside mask 0, and ranks behind it
    m[2, 30:45, 45:60] = True
    # mask 3 empty
    labels, kept = labels_from_masks(m, scores=[0.9, 0.5, 0.4, 0.8])
    assert kept.tolist() == [0, 2]
    assert set(np.unique(labels)) == {0, 1, 2}
    np.testing.assert_array_equal(labels == 1, m[0])
    np.testing.assert_array_equal(labels == 2, m[2])


def test_three_way_overlap_follows_one_order():
    m = np.zeros((3, H, W), bool)
    m[0, 0:30, 0:30] = True
    m[1, 10:40, 10:40] = True
    m[2, 20:48, 20:48] = True
    depth = np.full((H, W), 1.0)
    depth[20:48, 20:48] = 0.6  # mask 2 nearest where it is
    depth[10:20, 10:40] = 0.8
    depth[20:40, 10:20] = 0.8  # mask 1 next
    order = mask_order(m, depth=depth)
    assert order.tolist() == [2, 1, 0]
    labels, _ = labels_from_masks(m, depth=depth)
    assert labels[25, 25] == 3 and labels[15, 15] == 2 and labels[5, 5] == 1


def test_masks_without_measured_depth_rank_behind():
    m = overlapping_pair()
    depth = np.full((H, W), np.nan)
    depth[:, 40:] = 2.0  # only B's own part is measured (far away, yet measured)
    labels, _ = labels_from_masks(m, depth=depth)
    assert (labels[10:30, 30:40] == 2).all()


def test_overlap_rule_bad_input():
    m = overlapping_pair()
    with pytest.raises(errors.InvalidImageError, match="depth has shape"):
        labels_from_masks(m, depth=np.ones((H, W + 1)))
    with pytest.raises(errors.InvalidInputError, match="scores must be 2"):
        labels_from_masks(m, scores=[1.0])
    with pytest.raises(errors.InvalidInputError, match="scores must be 2"):
        labels_from_masks(m, scores=[1.0, np.nan])
    with pytest.raises(errors.InvalidImageError, match="masks must be"):
        labels_from_masks(np.ones((2, 3, 4, 5), bool))
    with pytest.raises(errors.InvalidImageError, match="boolean"):
        labels_from_masks(np.full((1, 4, 4), 2))
