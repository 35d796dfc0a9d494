import numpy as np
import pytest
from PIL import Image

from shapegrasp import errors
from shapegrasp.datasets import load_shapes, mask_from_image, parse_name, read_image, read_mask


def disc(h=40, w=50, r=12):
    yy, xx = np.mgrid[:h, :w]
    return (xx - w / 2) ** 2 + (yy - h / 2) ** 2 <= r * r


def square(h=40, w=50):
    m = np.zeros((h, w), bool)
    m[10:30, 15:35] = True
    return m


@pytest.mark.parametrize(
    "stem, expected",
    [
        ("apple-1", ("apple", 1)),
        ("bottle-01", ("bottle", 1)),
        ("device0-20", ("device0", 20)),
        ("sea_snake-3", ("sea_snake", 3)),
        ("cellular_phone-10", ("cellular_phone", 10)),
        ("README", None),
    ],
)
def test_parse_name(stem, expected):
    assert parse_name(stem) == expected


def test_polarity_detected_both_ways():
    m = disc()
    white_on_black = (m * 255).astype(np.uint8)
    black_on_white = 255 - white_on_black
    np.testing.assert_array_equal(mask_from_image(white_on_black), m)
    np.testing.assert_array_equal(mask_from_image(black_on_white), m)
    with pytest.raises(errors.InvalidImageError, match="uniform"):
        mask_from_image(np.zeros((5, 5)))


def test_inverted_palette_gif(tmp_path):
    m = disc()
    im = Image.fromarray(m.astype(np.uint8), mode="P")
    im.putpalette([255, 255, 255, 0, 0, 0])  # index 0 = white background: inverted palette
    im.save(tmp_path / "x-1.gif")
    np.testing.assert_array_equal(read_mask(tmp_path / "x-1.gif"), m)


def _write(path, mask, invert=False):
    arr = (mask * 255).astype(np.uint8)
    Image.fromarray(255 - arr if invert else arr).save(path)


def test_load_mpeg7_style_names_with_padding_and_junk(tmp_path):
    for k in (1, 2, 10):
        _write(tmp_path / f"disc-{k}.png", disc(r=10 + k))
    for k in ("01", "02"):
        _write(tmp_path / f"sq-{k}.gif", square(), invert=True)
    (tmp_path / "README.md").write_text("not an image")
    (tmp_path / "notes.png.txt").write_text("x")
    contours, labels = load_shapes(tmp_path)
    assert labels == ["disc", "disc", "disc", "sq", "sq"]
    # sorted by number, not by string: disc-10 is the largest and comes last among discs
    radii = [np.ptp(c[:, 0]) for c in contours[:3]]
    assert radii == sorted(radii)
    assert load_shapes(tmp_path, classes=["sq"])[1] == ["sq", "sq"]
    assert load_shapes(tmp_path, limit_per_class=1)[1] == ["disc", "sq"]


def test_load_class_folders(tmp_path):
    (tmp_path / "round").mkdir()
    (tmp_path / "boxy").mkdir()
    for k in range(3):
        _write(tmp_path / "round" / f"img{k}.png", disc())
        _write(tmp_path / "boxy" / f"{k}.bmp", square())
    contours, labels = load_shapes(tmp_path)
    assert sorted(set(labels)) == ["boxy", "round"] and len(labels) == 6


def test_hidden_files_and_folders_are_not_shapes(tmp_path):
    # macOS leaves "._name" resource forks (not images) beside every file copied; a ".x.png"
    # was read as a class ".x" (flat) or as one more shape of its class (folders)
    for k in (1, 2):
        _write(tmp_path / f"disc-{k}.png", disc())
        _write(tmp_path / f".disc-{k}.png", square())
        (tmp_path / f"._disc-{k}.png").write_bytes(b"\x00\x05\x16\x07 AppleDouble")
    assert load_shapes(tmp_path)[1] == ["disc", "disc"]
    folders = tmp_path / "folders"
    for name in ("round", ".cache"):
        (folders / name).mkdir(parents=True)
        _write(folders / name / "a.png", disc())
    _write(folders / "round" / ".b.png", square())
    (folders / "round" / "._a.png").write_bytes(b"\x00\x05\x16\x07")
    assert load_shapes(folders)[1] == ["round"]


def test_unreadable_and_truncated_images(tmp_path):
    p = tmp_path / "a-1.png"
    _write(p, disc())
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 3])
    with pytest.raises(errors.InvalidImageError, match="a-1.png"):
        load_shapes(tmp_path)
    p.write_bytes(b"\x89PNG not really")
    with pytest.raises(errors.InvalidImageError):
        read_image(p)
    with pytest.raises(errors.InvalidInputError, match="no labelled"):
        load_shapes(_empty(tmp_path))
    with pytest.raises(FileNotFoundError):
        load_shapes(tmp_path / "nope")


def _empty(tmp_path):
    d = tmp_path / "empty"
    d.mkdir()
    return d


def test_huge_image_refused_without_decoding(tmp_path):
    # a 100-megapixel PNG: refused from its header, before the pixels are decoded
    p = tmp_path / "big-1.png"
    Image.new("1", (10_000, 10_000)).save(p)
    with pytest.raises(errors.InvalidImageError, match="max_pixels"):
        read_image(p)


def test_bundled_toys(toys):
    contours, labels = toys
    assert len(set(labels)) == 8 and len(labels) == 96
    assert all(c.shape[1] == 2 and len(c) > 50 for c in contours)


def test_mpeg7_quirks(mpeg7_dir):
    contours, labels = load_shapes(mpeg7_dir, classes=["bottle", "Bone", "frog"])
    assert labels.count("bottle") == 20 and labels.count("Bone") == 20
    # frog touches the border in every file: still closed curves of plausible size
    assert all(np.ptp(c, axis=0).min() > 20 for c in contours)


def test_mpeg7_slits_are_bridged_with_cut_width(mpeg7_dir):
    from shapegrasp.contour import arc_length, signed_area

    # device9-4 is a disc cut through by a slit of about 10 px (its radius is about 200 px)
    plain, _ = load_shapes(mpeg7_dir, classes=["device9"], limit_per_class=4)
    bridged, _ = load_shapes(mpeg7_dir, classes=["device9"], limit_per_class=4, cut_width=0.06)
    p, b = plain[3], bridged[3]
    assert signed_area(b) > signed_area(p) * 1.005  # the slit is filled: it only adds
    r = np.sqrt(signed_area(b) / np.pi)
    # a disc's perimeter, up to the zig-zag of a digitised circle
    assert 2 * np.pi * r < arc_length(b) < 1.08 * 2 * np.pi * r
    assert arc_length(p) > 1.3 * arc_length(b)  # traced into and out of the slit


def test_image_readers_leave_the_warning_filters_alone_under_threads(monkeypatch):
    # warnings.catch_warnings saves and restores the process's one filter list: two reads
    # overlapping in threads restored each other's temporary filters for good, and every
    # UserWarning of the process became an error
    import threading
    import time
    import warnings
    from concurrent.futures import ThreadPoolExecutor

    from PIL import Image

    from shapegrasp.datasets import read_image
    from shapegrasp.demo import demo_scene_path
    from shapegrasp.io.frames import read_scene_image

    real_open = Image.open
    inside = threading.Barrier(2, timeout=0.5)

    def slow_open(*args, **kwargs):  # two reads inside their filters at once, if they can
        try:
            inside.wait()
        except threading.BrokenBarrierError:
            pass
        time.sleep(0.02)
        return real_open(*args, **kwargs)

    monkeypatch.setattr(Image, "open", slow_open)
    before = list(warnings.filters)
    path = demo_scene_path()
    with ThreadPoolExecutor(4) as pool:
        jobs = [pool.submit(read_image, path) for _ in range(4)]
        jobs += [pool.submit(read_scene_image, path) for _ in range(4)]
        for j in jobs:
            j.result(timeout=60)
    assert warnings.filters == before
