"""Model files from strangers: a crafted .npz is refused from its declarations alone."""

import struct
import time
import tracemalloc
import zipfile
import zlib

import numpy as np
import pytest

from conftest import ellipse, star
from shapegrasp import errors
from shapegrasp.io import load_library
from shapegrasp.library import ShapeLibrary
from shapegrasp.library.modelfile import MAX_ARRAY_BYTES

MB = 2**20


@pytest.fixture(scope="module")
def members(tmp_path_factory):
    """The members (name -> .npy bytes) of a real two-class library file, and its n_points."""
    lib = ShapeLibrary(model="paper").fit(
        [star(), star() * 1.1, ellipse(), ellipse() * 0.9], list("aabb")
    )
    path = tmp_path_factory.mktemp("lib") / "lib.npz"
    lib.save(path)
    with zipfile.ZipFile(path) as zf:
        return {i.filename: zf.read(i) for i in zf.infolist()}, lib.n_points


def _deflate(data: bytes) -> bytes:
    co = zlib.compressobj(6, zlib.DEFLATED, -15)
    return co.compress(data) + co.flush()


def _npy_header(shape, dtype="<f8") -> bytes:
    head = repr({"descr": dtype, "fortran_order": False, "shape": tuple(shape)}).encode()
    head += b" " * (63 - (len(head) + 10) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(head)) + head


def _zeros_member(shape) -> tuple[bytes, int, int]:
    """A deflated .npy of float64 zeros of `shape`: (raw deflate stream, crc32, size).

    Built from one compressed MiB of zeros repeated (each piece full-flushed, so it stands
    alone), so crafting 800 MB costs a fraction of a second; the stream and its CRC are valid.
    """
    head = _npy_header(shape)
    nbytes = int(np.prod(shape)) * 8
    whole, rest = divmod(nbytes, MB)
    co = zlib.compressobj(9, zlib.DEFLATED, -15)
    first = co.compress(head) + co.flush(zlib.Z_FULL_FLUSH)
    piece = co.compress(bytes(MB)) + co.flush(zlib.Z_FULL_FLUSH)
    last = co.compress(bytes(rest)) + co.flush()  # the remainder and the final block
    crc = zlib.crc32(head)
    zero = bytes(MB)
    for _ in range(whole):
        crc = zlib.crc32(zero, crc)
    crc = zlib.crc32(bytes(rest), crc)
    return first + piece * whole + last, crc, len(head) + nbytes


def _write_zip(path, members: dict[str, tuple[bytes, int, int]]) -> None:
    """A zip archive of deflated members (name -> (raw deflate, crc32, uncompressed size))."""
    out, central = bytearray(), bytearray()
    for name, (raw, crc, size) in members.items():
        fn = name.encode()
        offset = len(out)
        out += struct.pack(
            "<4s5H3L2H", b"PK\x03\x04", 20, 0, 8, 0, 33, crc, len(raw), size, len(fn), 0
        )
        out += fn + raw
        central += struct.pack(
            "<4s6H3L5H2L",
            b"PK\x01\x02",
            20,
            20,
            0,
            8,
            0,
            33,
            crc,
            len(raw),
            size,
            len(fn),
            0,
            0,
            0,
            0,
            0,
            offset,
        )
        central += fn
    end = struct.pack(
        "<4s4H2LH", b"PK\x05\x06", 0, 0, len(members), len(members), len(central), len(out), 0
    )
    path.write_bytes(bytes(out + central + end))


def _crafted(members, tmp_path, name, shape):
    files, _ = members
    entries = {k: (_deflate(v), zlib.crc32(v), len(v)) for k, v in files.items()}
    assert f"{name}.npy" in entries
    entries[f"{name}.npy"] = _zeros_member(shape)
    path = tmp_path / "crafted.npz"
    _write_zip(path, entries)
    return path


def _refused_fast(path, match):
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        with pytest.raises(errors.ModelFileError, match=match):
            load_library(path)
        seconds = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    # decompressing the member would take seconds and its size in memory
    assert peak < 50 * MB, peak
    assert seconds < 2.0, seconds


def test_the_builder_makes_a_valid_archive(members, tmp_path):
    # the crafted member decompresses to what it declares (so the refusal below is earned)
    path = _crafted(members, tmp_path, "c0_m0_components", (64, 2048))  # 1 MiB
    with np.load(path) as f:
        a = f["c0_m0_components"]
    assert a.shape == (64, 2048) and not a.any()
    with pytest.raises(errors.ModelFileError, match="c0_m0_components"):
        load_library(path)  # a readable archive, but the shape is not the header's


def test_a_compressed_bomb_is_refused_from_its_declaration(members, tmp_path):
    # (50000, 2000) float64: 800 MB of zeros in about 800 kB of deflate
    path = _crafted(members, tmp_path, "c0_m0_components", (50000, 2000))
    assert path.stat().st_size < 2 * MB
    _refused_fast(path, "MiB")


def test_a_wrong_shape_below_the_bound_is_refused_before_reading(members, tmp_path):
    _, n = members
    rows = (MAX_ARRAY_BYTES // 2) // (8 * 2 * n) // 64 * 64  # about 128 MiB, right width
    path = _crafted(members, tmp_path, "c0_m0_components", (rows, 2 * n))
    _refused_fast(path, r"c0_m0_components.*shape")


def test_object_members_are_refused_from_their_header(members, tmp_path):
    files, _ = members
    entries = {k: (_deflate(v), zlib.crc32(v), len(v)) for k, v in files.items()}
    bad = _npy_header((3,), "|O") + b"\x80\x04N."  # a pickle follows an object header
    entries["c0_m0_mean.npy"] = (_deflate(bad), zlib.crc32(bad), len(bad))
    path = tmp_path / "obj.npz"
    _write_zip(path, entries)
    with pytest.raises(errors.ModelFileError, match="c0_m0_mean.*not a plain array"):
        load_library(path)


def test_files_larger_than_the_bound_are_refused_unread(tmp_path):
    path = tmp_path / "big.npz"
    with open(path, "wb") as fh:
        fh.truncate(MAX_ARRAY_BYTES + 1)  # sparse: costs no disk
    with pytest.raises(errors.ModelFileError, match="more than a model file"):
        load_library(path)


def test_a_saved_library_still_loads(members, tmp_path):
    files, _ = members
    entries = {k: (_deflate(v), zlib.crc32(v), len(v)) for k, v in files.items()}
    path = tmp_path / "same.npz"
    _write_zip(path, entries)  # the builder's archive of the untouched members
    assert load_library(path).classes_.tolist() == ["a", "b"]
