"""The depth sensor's noise model: checked, read from JSON, and passed to every depth stage."""

import json
import math
import sys
import warnings
from dataclasses import dataclass

import numpy as np
import pytest

from shapegrasp.errors import InputTypeError, InvalidInputError, MissingFileError
from shapegrasp.scene import analyze_scene
from shapegrasp.scene.noise import KINECT_V1, DepthNoise, pixel_scatter, scatter_hint
from shapegrasp.synthetic import make_rgbd_scene

#: a sensor without a matching window, a disparity or a projector shadow (time of flight)
TOF = DepthNoise(random=2e-3, baseline=0.0, subpixel=0.0, window=1)


@pytest.fixture(scope="module")
def lib(toys_library):
    return toys_library  # the suite's toys library (conftest), fitted once


@pytest.mark.parametrize(
    ("fields", "error", "words"),
    [
        ({"random": -1e-3}, InvalidInputError, "DepthNoise.random must be >= 0"),
        ({"random": 0.2}, InvalidInputError, "DepthNoise.random must be <= 0.05"),
        ({"random": math.nan}, InvalidInputError, "DepthNoise.random must be finite"),
        ({"focal_ir": 0.0}, InvalidInputError, "DepthNoise.focal_ir must be >= 10"),
        ({"storage": 0.0}, InvalidInputError, "DepthNoise.storage must be > 0"),
        ({"baseline": 0.0}, InvalidInputError, "needs a baseline > 0"),
        ({"subpixel": -8.0}, InvalidInputError, "DepthNoise.subpixel must be >= 0"),
        ({"subpixel": "8"}, InputTypeError, "DepthNoise.subpixel must be a real number, got str"),
        ({"window": 9.5}, InputTypeError, "DepthNoise.window must be an integer"),
        ({"focal_ir": 1e6}, InvalidInputError, "DepthNoise.focal_ir must be <= 100000"),
        # every field in range, the whole sigma not: 0.4 m, or ~1e-200 m, at 1 m
        ({"subpixel": 1e-300}, InvalidInputError, "sigma at 1 m is inf m, outside"),
        (
            {"random": 0.0, "storage": 1e-200, "subpixel": 0.0, "baseline": 0.0},
            InvalidInputError,
            "sigma at 1 m is 0 m, outside what a depth camera has",
        ),
        ({"window": -1}, InvalidInputError, "DepthNoise.window must be >= 0"),
        ({"baseline": True}, InputTypeError, "DepthNoise.baseline must be a real number"),
    ],
)
def test_a_field_out_of_range_is_named(fields, error, words):
    with pytest.raises(error, match=words):
        DepthNoise(**fields)


def test_fields_round_trip_through_a_dict_and_a_json_file(tmp_path):
    from shapegrasp.io.frames import read_depth_noise

    assert DepthNoise.from_dict(KINECT_V1.to_dict()) == KINECT_V1
    assert DepthNoise.from_dict({}) == KINECT_V1  # a field left out keeps the Kinect's
    # an infinite disparity resolution is none, as 0 is (and JSON can hold it)
    assert DepthNoise(subpixel=math.inf).subpixel == 0.0
    assert DepthNoise(subpixel=math.inf).step(0.8) == DepthNoise(subpixel=0).step(0.8) == 1e-3
    assert DepthNoise(subpixel=10**400).subpixel == 0.0  # beyond the float range: as inf
    assert DepthNoise(window=9.0) == KINECT_V1  # JSON writers give 9.0
    path = tmp_path / "tof.json"
    path.write_text(json.dumps(TOF.to_dict()))
    assert read_depth_noise(path) == TOF
    path.write_text(json.dumps({"random": 2e-3, "sigma": 1.0}))
    with pytest.raises(InvalidInputError, match=r"depth noise field\(s\) sigma; the fields"):
        read_depth_noise(path)
    path.write_text("[0.002]")
    with pytest.raises(InputTypeError, match="mapping of field names, got list"):
        read_depth_noise(path)
    path.write_text("{random: 1}")
    with pytest.raises(InvalidInputError, match="not valid JSON"):
        read_depth_noise(path)
    with pytest.raises(MissingFileError):
        read_depth_noise(tmp_path / "absent.json")


def test_the_scatter_reads_the_generators_white_noise():
    # independent truth: the generator draws sigma = k z^2 per pixel (1 mm steps on top)
    for k in (2e-3, 5e-3, 1e-2):
        sc = make_rgbd_scene(n_objects=3, rng=4, depth_noise=k)
        got, z = pixel_scatter(sc.depth)
        assert got == pytest.approx(k, rel=0.05) and 0.6 < z < 1.3
    assert pixel_scatter(sc.depth.tolist()) == (got, z)  # array_like
    for nothing in (np.full((4, 2), np.nan), np.zeros((10, 10))):  # 0 = no reading
        assert all(math.isnan(v) for v in pixel_scatter(nothing))
    with pytest.raises(InvalidInputError, match=r"\(H, W\) array of metres, got shape \(3,\)"):
        pixel_scatter([0.8, 0.8, 0.8])


@dataclass(frozen=True)
class _Spy(DepthNoise):
    """A DepthNoise that records the modules reading it (its fields and methods)."""

    def __getattribute__(self, name):
        if name in _READ:  # (module, whether it read the default)
            _SEEN.add((sys._getframe(1).f_globals.get("__name__"), self is KINECT_V1))
        return object.__getattribute__(self, name)


_READ = {
    *("random", "focal_ir", "baseline", "subpixel", "storage", "window"),
    *("sigma", "step", "surface_step", "shadow", "firm", "image_pixels"),
}
_SEEN: set[tuple[str, bool]] = set()


@pytest.mark.parametrize("table_frame", [True, False])
def test_every_depth_stage_reads_the_given_model_and_none_the_default(lib, table_frame):
    sc = make_rgbd_scene(n_objects=5, rng=0)
    # the default model is watched too (its class swapped for the spy's, and back): with
    # another model given, no stage may fall back to it
    object.__setattr__(KINECT_V1, "__class__", _Spy)
    try:
        _SEEN.clear()
        analyze_scene(sc.rgb, lib, depth=sc.depth, camera=sc.camera, table_frame=table_frame)
        by_default = set(_SEEN)
        _SEEN.clear()
        given = _Spy(random=1.7e-3)
        a = analyze_scene(
            sc.rgb, lib, depth=sc.depth, camera=sc.camera, table_frame=table_frame,
            depth_noise=given,
        )  # fmt: skip
    finally:
        object.__setattr__(KINECT_V1, "__class__", DepthNoise)
    # the plane, the segmentation and its stacks, the measured order, the resting test,
    # the table outlines and (in the table frame) the shadow of the hiding region
    stages = {"plane", "depth", "stacks", "occlusion", "rgbd", "metric"} | (
        {"table"} if table_frame else set()
    )
    assert {(f"shapegrasp.scene.{s}", True) for s in stages} <= by_default
    assert {(f"shapegrasp.scene.{s}", False) for s in stages} <= _SEEN
    assert not [m for m, default in _SEEN if default]
    assert a.objects and a.to_dict()["depth_noise"]["random"] == 1.7e-3


def test_a_noisier_sensor_is_read_with_its_own_model_and_told_otherwise(lib):
    # four times a Kinect's random error: with the Kinect's model every reading steps
    # from its neighbours beyond one surface's, and nothing is left standing on the table
    sc = make_rgbd_scene(n_objects=4, rng=0, depth_noise=0.01)
    kinect = analyze_scene(sc.rgb, lib, depth=sc.depth, camera=sc.camera)
    assert not kinect.objects
    reason = kinect.plan["reason"]
    assert reason.startswith("no object found: no object stands on the support plane; ")
    assert "times the noise model's" in reason and "--depth-noise" in reason
    assert kinect.to_dict()["message"] in reason
    own = analyze_scene(sc.rgb, lib, depth=sc.depth, camera=sc.camera, depth_noise={"random": 0.01})
    seen = [t for t in sc.objects if t.visible.any()]
    assert len(own.objects) >= len(seen) / 2
    owners = []
    for o in own.objects:  # each one true object's, a different one each
        m = np.isin(own.labels, o.segments)
        share, owner = max((np.logical_and(m, t.visible).sum() / m.sum(), t.id) for t in seen)
        assert share > 0.9
        owners.append(owner)
    assert len(set(owners)) == len(owners)
    assert own.to_dict()["depth_noise"] == DepthNoise(random=0.01).to_dict()
    assert scatter_hint(sc.depth, {"random": 0.01}) == ""


def test_objects_found_on_a_noisier_sensor_come_with_a_warning(lib):
    from shapegrasp.scene.depth import segment_depth

    # 7.5 mm/m^2: the readings step 4 model sigmas (the generator's truth against the
    # model's sigma); the Kinect's model still finds objects, fewer than the sensor's own
    sc = make_rgbd_scene(n_objects=4, rng=0, depth_noise=7.5e-3)
    with pytest.warns(UserWarning, match=r"times the noise model's .*may be missed or merged"):
        seg = segment_depth(sc.depth, sc.camera)
    assert seg.n_objects and not seg.message
    with pytest.warns(UserWarning, match="a noisier sensor than the model"):
        a = analyze_scene(sc.rgb, lib, depth=sc.depth, camera=sc.camera)
    assert a.objects
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # with its own model: nothing to say
        own = segment_depth(sc.depth, sc.camera, noise=DepthNoise(random=7.5e-3))
    assert own.n_objects
    # a simulator's exact depth scatters by nothing, far under any model: while objects
    # are found it warns of nothing (with none found the message says it, as below)
    exact = np.full((120, 160), 0.8)
    exact[40:80, 60:100] = 0.7
    assert pixel_scatter(exact)[0] == 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        seg = segment_depth(exact, {"fx": 525, "fy": 525, "cx": 79.5, "cy": 59.5})
    assert seg.n_objects == 1


def test_the_scatter_read_on_every_fourth_line_is_the_scatter():
    for k in (None, 5e-3):
        sc = make_rgbd_scene(n_objects=4, rng=1, depth_noise=k)
        every, z = pixel_scatter(sc.depth)
        fourth, z4 = pixel_scatter(sc.depth, lines=4)
        assert fourth == pytest.approx(every, rel=0.02) and z4 == pytest.approx(z, abs=2e-3)
    assert pixel_scatter(sc.depth, lines=1) == (every, z)
    for bad in (0, 1.5, True, "4"):
        with pytest.raises(InvalidInputError, match="lines must be a whole number >= 1"):
            pixel_scatter(sc.depth, lines=bad)


def test_a_kinects_own_frames_are_not_called_noisier(lib):
    sc = make_rgbd_scene(n_objects=3, rng=2)  # the generator's default: 1.5-3 mm/m^2
    assert scatter_hint(sc.depth, KINECT_V1) == scatter_hint(sc.depth) == ""
    a = analyze_scene(sc.rgb, lib, depth=sc.depth, camera=sc.camera)
    assert a.objects and "message" not in a.to_dict()


def test_a_model_far_noisier_than_the_frame_is_told_too():
    sc = make_rgbd_scene(n_objects=3, rng=2)
    k, z = pixel_scatter(sc.depth)
    loud = DepthNoise(random=0.05)  # sigma 32 mm at 0.8 m, 25 times a Kinect's
    ratio = k * z * z / float(loud.sigma(z))
    assert ratio < 0.1
    hint = scatter_hint(sc.depth, loud)
    assert f"{ratio:.2g} times the noise model's" in hint
    assert "a model far noisier than the sensor" in hint


def test_a_time_of_flight_camera_casts_no_projector_shadow():
    from shapegrasp.camera import Camera, TableFrame
    from shapegrasp.scene.table import hiding_region, shadow_width

    # a 10 cm box 0.8 m away beside a band of unmeasured pixels (its shadow on a Kinect)
    cam = Camera(fx=525.0, fy=525.0, cx=40.0, cy=30.0)
    frame = TableFrame.from_plane([0.0, 0.0, 0.9], [0.0, 0.0, -1.0])
    depth = np.full((60, 80), 0.9)
    labels = np.zeros((60, 80), np.int32)
    labels[20:40, 20:40], depth[20:40, 20:40] = 1, 0.8
    depth[20:40, 40:60] = np.nan
    reach = shadow_width(0.1, 0.8, cam.fx, KINECT_V1.baseline)
    assert reach == math.ceil(525.0 * 0.075 * 0.1 / 0.64) == 7
    kinect = hiding_region(labels, {1}, depth, cam, frame, noise=KINECT_V1)
    tof = hiding_region(labels, {1}, depth, cam, frame, noise=TOF)
    row = 30  # along a row through the box: 3 px of junction slack, and the shadow
    assert kinect[row, 40 : 40 + reach + 3].all() and not kinect[row, 40 + reach + 3]
    assert tof[row, 40:43].all() and not tof[row, 43:70].any()  # (the image border's band)


def test_the_model_goes_with_depth_and_is_a_model(lib):
    sc = make_rgbd_scene(n_objects=2, rng=1)
    with pytest.raises(InvalidInputError, match="depth_noise describes a depth sensor"):
        analyze_scene(sc.rgb, lib, depth_noise=KINECT_V1)
    with pytest.raises(InputTypeError, match="depth_noise must be a DepthNoise or a dict"):
        analyze_scene(sc.rgb, lib, depth=sc.depth, camera=sc.camera, depth_noise="kinect")
    with pytest.raises(InvalidInputError, match="unknown depth noise field"):
        analyze_scene(sc.rgb, lib, depth=sc.depth, camera=sc.camera, depth_noise={"k": 1})
    # a dict is the model it spells
    a = analyze_scene(sc.rgb, lib, depth=sc.depth, camera=sc.camera, depth_noise={"window": 9})
    b = analyze_scene(sc.rgb, lib, depth=sc.depth, camera=sc.camera)
    assert np.array_equal(a.labels, b.labels)
    assert [o.label for o in a.objects] == [o.label for o in b.objects]


def test_cli_reads_the_noise_model_and_checks_it_goes_with_depth(
    toys_library_file, tmp_path, capsys
):
    from shapegrasp.cli import main
    from shapegrasp.demo import demo_rgbd_path

    folder = demo_rgbd_path()
    rgb, depth, cam = (str(folder / n) for n in ("rgb.png", "depth.png", "camera.json"))
    noise = tmp_path / "noise.json"
    noise.write_text(json.dumps({"random": 2.5e-3}))
    missing = str(tmp_path / "missing.npz")  # never read: the flags are checked first
    for given in (str(noise), ""):  # an empty name is a name, not the flag left out
        assert main(["scene", rgb, "--library", missing, "--depth-noise", given]) == 2
        assert "--depth-noise describes the depth sensor" in capsys.readouterr().err
    argv = ["scene", rgb, "--library", str(toys_library_file), "--depth", depth, "--camera", cam]
    assert main([*argv, "--depth-noise", str(noise), "--json", "--quiet"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["depth_noise"] == DepthNoise(random=2.5e-3).to_dict() and payload["objects"]
    noise.write_text(json.dumps({"random": -1}))
    assert main([*argv, "--depth-noise", str(noise), "--json", "--quiet"]) == 2
    assert "DepthNoise.random must be >= 0" in capsys.readouterr().err
