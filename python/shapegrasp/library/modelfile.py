"""The shapegrasp model file: a ``.npz`` of plain arrays plus a versioned JSON header.

Never pickle: a model file may come from anyone, and ``numpy.load(allow_pickle=False)``
refuses object arrays. The header (UTF-8 JSON stored as a uint8 array named
``__header__``) names the format and version, the library parameters, the classes, and for
each mode of each class the names of its arrays (modes that share their principal directions
and variances, as the exemplar modes of a class do, store them once: ``"shared"`` names the
mode whose arrays they use; ``"class_mode"`` is the class Gaussian when it is not itself one
of the modes). Loading checks the version, that every
named array is present with the shape and dtype the header implies, and that values are
finite; anything else is a :class:`~shapegrasp.errors.ModelFileError`.

A model file is data a user may download from a stranger, so nothing is decompressed on
trust: before any array data is read, every member's declared dtype and shape is taken from
its ``.npy`` header alone (a few hundred bytes of the member's stream) and the total declared
size is bounded by :data:`MAX_ARRAY_BYTES`; each array named by the JSON header is then checked
against the dtype and shape the header implies, again from its declaration, before it is read.
A member declaring gigabytes of compressed zeros is refused at once.

Files are written atomically: to a temporary file in the same folder, then renamed, so an
interrupted write never leaves a half-written library behind.
"""

from __future__ import annotations

import dataclasses
import io
import json
import tokenize
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from .._files import atomic_write
from .._validate import as_path
from ..correspond import copap_options
from ..errors import MissingFileError, ModelFileError
from ..kernel import BANDWIDTH_BOUNDS
from ..model import Mode, ShapeModel

__all__ = ["save_library", "load_library", "FORMAT", "VERSION", "MAX_ARRAY_BYTES"]

FORMAT = "shapegrasp-library"
#: Version 2 (issue 22) names the library's ``model`` and stores each kernel class's
#: ``bandwidth``; version 1 files are read as ``model="paper"`` with their parameters.
VERSION = 2
_READABLE_VERSIONS = (1, 2)

#: What zipfile raises for damaged members besides BadZipFile: corrupt deflate data, and
#: header flags (compression method, encryption) flipped to values it does not support.
_CORRUPT_ZIP = (zlib.error, NotImplementedError)

#: Largest total size (bytes) of the arrays a model file may declare, and of the file itself.
#: A library stores a mean (n, 2), directions (q, 2n) and variances (q,) of float64 per mode:
#: 70 classes of 100-point contours with a mode per exemplar of 1400 shapes take about 5 MB.
#: 256 MiB is fifty times that, and small enough to allocate on any machine.
MAX_ARRAY_BYTES = 256 * 2**20

#: Largest number of members of a model file (three arrays per mode; far beyond any library).
_MAX_MEMBERS = 100_000

#: What reading a damaged archive's member headers can raise (an encrypted-flag bit flipped
#: makes zipfile ask for a password with a RuntimeError).
_UNREADABLE = (
    ValueError,
    SyntaxError,  # a .npy header numpy cannot parse, and its tokenizer's error:
    tokenize.TokenError,
    OSError,
    EOFError,
    KeyError,
    RuntimeError,
    zipfile.BadZipFile,
    *_CORRUPT_ZIP,
)


def _complex_to_xy(z: np.ndarray) -> np.ndarray:
    return np.stack([z.real, z.imag], axis=-1).astype(np.float64)


def save_library(library: Any, path: Any, *, overwrite: bool = False) -> Path:
    """Write a fitted library to `path` (``.npz``); see the module docstring for the format.

    Parameters
    ----------
    library : ShapeLibrary
        A fitted library.
    path : str or os.PathLike
        Destination file.
    overwrite : bool
        Replace an existing file (otherwise FileExistsError).

    Returns
    -------
    path : pathlib.Path
    """
    library._check_fitted()
    arrays: dict[str, np.ndarray] = {}
    classes = []
    for ci, label in enumerate(library.classes_):
        model = library.models_[label]
        shared: dict[tuple[int, int], str] = {}
        main = model._main_mode()
        entry: dict[str, Any] = {
            "label": label,
            "size": model.size_,
            "area": model.area_,
            "n_train": model.n_train_,
        }
        if model.density == "kernel":
            if not np.isfinite(model.bandwidth_):
                model.bandwidth_ = model._own_bandwidth()
            entry["bandwidth"] = float(model.bandwidth_)
            entry["screen_margin"] = float(model.screen_margin_)
        if not any(mode is main for mode in model.modes_):
            entry["class_mode"] = _put_mode(arrays, f"c{ci}_class", main, shared)
        entry["modes"] = [
            _put_mode(arrays, f"c{ci}_m{mi}", mode, shared) for mi, mode in enumerate(model.modes_)
        ]
        classes.append(entry)
    header = {
        "format": FORMAT,
        "version": VERSION,
        "model": library.model,
        "params": _jsonable(_explicit_options(library.params)),
        # the open-world answer (issue 21): None is a closed-world library
        "open_world": {"unknown": library.unknown, "novelty_level": library.novelty_level},
        "classes": classes,
        "extra": _jsonable(getattr(library, "extra_", {})),
    }
    arrays["__header__"] = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)

    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)  # type: ignore[arg-type]  # numpy's stub: allow_pickle

    return atomic_write(path, write, overwrite=overwrite, parents=False)


def _put_mode(
    arrays: dict[str, np.ndarray], key: str, mode: Any, shared: dict[tuple[int, int], str]
) -> dict[str, Any]:
    """Store one mode's arrays under `key` (its directions and variances only once)."""
    arrays[f"{key}_mean"] = _complex_to_xy(mode.mean)
    entry: dict[str, Any] = {
        "arrays": key,
        "residual": float(mode.residual),
        "weight": float(mode.weight),
    }
    ident = (id(mode.components), id(mode.variances))
    if ident in shared:
        entry["shared"] = shared[ident]
    else:
        arrays[f"{key}_components"] = np.asarray(mode.components, dtype=np.float64)
        arrays[f"{key}_variances"] = np.asarray(mode.variances, dtype=np.float64)
        shared[ident] = key
    return entry


def _read_mode(
    arrays: Any,
    m: Any,
    n: int,
    p: Path,
    label: str,
    cache: dict[str, tuple[Any, Any, str]],
    declared: dict[str, tuple[np.dtype[Any], tuple[int, ...]]],
) -> Any:
    """One mode of a header's class entry (shared directions and variances read once).

    `cache` holds the whole file's modes read so far, by key, with their class: a mode's
    own arrays are named once in a file, and only its class's later modes share them (as
    :func:`save_library` writes), so every array is decompressed at most once and the
    declared total bounds what loading takes (a few kB naming one array for every class
    took 600 MiB).
    """
    key = str(m["arrays"])
    src = str(m.get("shared", key))
    if key in cache or (src != key and cache.get(src, (0, 0, label))[2] != label):
        raise ModelFileError(f"{p}: class {label!r} names arrays {src!r} of another mode")
    mean_xy = _get(arrays, f"{key}_mean", (n, 2), p, declared)
    if src not in cache:
        if src != key:
            raise ModelFileError(f"{p}: class {label!r} shares arrays {src!r} not read before")
        var = _get(arrays, f"{src}_variances", None, p, declared)
        q = var.shape[0]
        comps = _get(arrays, f"{src}_components", (q, 2 * n), p, declared)
        cache[src] = (comps, var, label)
    comps, var, _ = cache[src]
    cache.setdefault(key, (comps, var, label))
    residual, weight = _real(m["residual"]), _real(m["weight"])
    if not (residual > 0 and 0 < weight <= 1 and np.all(var > 0)):
        raise ModelFileError(f"{p}: class {label!r} has invalid variances/weight")
    return Mode(mean_xy[:, 0] + 1j * mean_xy[:, 1], comps, var, residual, weight)


def _explicit_options(params: dict[str, Any]) -> dict[str, Any]:
    """`params` with the height cost's options written out field by field.

    A file then computes the same descriptors whatever this library's defaults become,
    and a ``HeightOptions`` object (not JSON) is stored as its fields.
    """
    co = params.get("correspondence_options") or {}
    if co.get("cost") != "height":
        return params
    skip, opt = copap_options(co)
    out: dict[str, Any] = {"cost": "height", **dataclasses.asdict(opt)}
    if skip is not None:
        out["skip_cost"] = skip
    return dict(params, correspondence_options=out)


def _upgrade_params(params: dict[str, Any]) -> dict[str, Any]:
    """Parameters of an older file in today's terms.

    Files written before ``HeightOptions.normalize`` existed computed height descriptors
    in units of the radius, with the defaults of then (``window=10``, ``decay=0.25``):
    say so explicitly.
    """
    co = params.get("correspondence_options")
    if isinstance(co, dict) and co.get("cost") == "height" and "normalize" not in co:
        if "options" not in co:
            old = {"window": 10, "decay": 0.25, **co, "normalize": "radius"}
            params = dict(params, correspondence_options=old)
    return params


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    raise TypeError(f"cannot store {type(obj).__name__} in a model file header")


def _declared(data: bytes, path: Path) -> dict[str, tuple[np.dtype[Any], tuple[int, ...]]]:
    """Every member's declared dtype and shape, from its ``.npy`` header alone.

    Reads only the first bytes of each member's (decompressed) stream, never its data;
    refuses ``.npy`` versions we never write and a total declared size above
    :data:`MAX_ARRAY_BYTES` (object dtypes are recorded: :func:`_get` refuses them by name).
    Keys are the names :func:`numpy.load` gives the members (``.npy`` stripped).
    """
    fmt = np.lib.format
    out: dict[str, tuple[np.dtype[Any], tuple[int, ...]]] = {}
    total = 0
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            infos = zf.infolist()
            if len(infos) > _MAX_MEMBERS:
                raise ModelFileError(f"{path}: {len(infos)} members; not a shapegrasp model file")
            for info in infos:
                name = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
                with zf.open(info) as fh:
                    if fh.read(6) != fmt.MAGIC_PREFIX:
                        # numpy.load returns such a member's raw bytes: bound its size
                        total += max(int(info.file_size), 0)
                        out[name] = (np.dtype(np.void), (int(info.file_size),))
                        continue
                    version = tuple(fh.read(2))
                    if version == (1, 0):
                        shape, _, dtype = fmt.read_array_header_1_0(fh)
                    elif version == (2, 0):
                        shape, _, dtype = fmt.read_array_header_2_0(fh)
                    else:
                        raise ModelFileError(
                            f"{path}: array {name!r} has .npy format version {version}, "
                            "which shapegrasp never writes"
                        )
                # an object member is never read (its pickle never run): refused if named
                if any(int(d) < 0 for d in shape):  # (it made the declared total shrink)
                    raise ModelFileError(f"{path}: array {name!r} declares shape {shape}")
                size = dtype.itemsize
                for d in shape:
                    size *= int(d)
                total += size
                out[name] = (dtype, tuple(int(d) for d in shape))
                if total > MAX_ARRAY_BYTES:
                    raise ModelFileError(
                        f"{path}: its arrays declare more than {MAX_ARRAY_BYTES // 2**20} MiB "
                        f"(array {name!r}: {dtype} {tuple(shape)}); refused before reading "
                        "them: not a shapegrasp model file"
                    )
    except ModelFileError:
        raise
    except _UNREADABLE as exc:
        raise ModelFileError(f"{path}: not a readable .npz model file ({exc})") from None
    return out


def _get(
    arrays: Any,
    name: str,
    shape: tuple[int, ...] | None,
    path: Path,
    declared: dict[str, tuple[np.dtype[Any], tuple[int, ...]]],
) -> np.ndarray:
    """Array `name`, float64 of `shape` (None: any 1-D), checked on its declaration first."""
    if name not in arrays.files or name not in declared:
        raise ModelFileError(f"{path}: array {name!r} named by the header is missing")
    dtype, dshape = declared[name]
    if dtype.hasobject:
        raise ModelFileError(
            f"{path}: array {name!r} is not a plain array (its dtype {dtype} holds Python "
            "objects, which would need pickle)"
        )
    if dtype != np.float64 or (dshape != shape if shape is not None else len(dshape) != 1):
        raise ModelFileError(
            f"{path}: array {name!r} has dtype {dtype} and shape {dshape}, "
            f"expected float64 {shape if shape is not None else '(q,)'}"
        )
    try:
        a = arrays[name]
    except ValueError as exc:  # object arrays need pickle: refused
        raise ModelFileError(f"{path}: array {name!r} is not a plain array ({exc})") from None
    except (zipfile.BadZipFile, OSError, EOFError, *_CORRUPT_ZIP) as exc:
        raise ModelFileError(f"{path}: array {name!r} is unreadable ({exc})") from None
    if a.dtype != np.float64 or (shape is not None and a.shape != shape):
        raise ModelFileError(
            f"{path}: array {name!r} has dtype {a.dtype} and shape {a.shape}, "
            f"expected float64 {shape}"
        )
    if not np.all(np.isfinite(a)):
        raise ModelFileError(f"{path}: array {name!r} contains NaN or infinite values")
    return a


def load_library(path: Any, library_cls: Any) -> Any:
    """Read a library written by :func:`save_library` as an instance of `library_cls`.

    Raises
    ------
    MissingFileError
        If `path` does not exist (also a FileNotFoundError).
    ModelFileError
        If the file is not a shapegrasp library, is truncated or corrupt, has another
        version, contains pickled objects, or its arrays disagree with its header.
    """
    p = as_path(path, "path")
    if not p.is_file():
        raise MissingFileError(f"no model file at {p}")
    if p.stat().st_size > MAX_ARRAY_BYTES:
        raise ModelFileError(
            f"{p}: {p.stat().st_size} bytes is more than a model file may hold "
            f"({MAX_ARRAY_BYTES // 2**20} MiB); not a shapegrasp model file"
        )
    # model files are small: read them whole, so a corrupt one leaves no open handle
    data = p.read_bytes()
    if data[:4] not in (b"PK\x03\x04", b"PK\x05\x06"):  # what numpy.load reads as a zip
        raise ModelFileError(f"{p}: not an .npz archive (not a zip file)")
    declared = _declared(data, p)
    try:
        arrays = np.load(io.BytesIO(data), allow_pickle=False)
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, *_CORRUPT_ZIP) as exc:
        raise ModelFileError(f"{p}: not a readable .npz model file ({exc})") from None
    if not isinstance(arrays, np.lib.npyio.NpzFile):
        raise ModelFileError(f"{p}: not an .npz archive")
    with arrays:
        if "__header__" not in arrays.files:
            raise ModelFileError(f"{p}: no shapegrasp header; not a shapegrasp model file")
        try:
            raw = arrays["__header__"]
            header = json.loads(bytes(np.asarray(raw, dtype=np.uint8)).decode("utf-8"))
        except (
            ValueError,
            UnicodeDecodeError,
            RecursionError,  # absurdly nested JSON
            zipfile.BadZipFile,
            *_CORRUPT_ZIP,
            OSError,
            EOFError,
        ) as exc:
            raise ModelFileError(f"{p}: header is not valid JSON ({exc})") from None
        if not isinstance(header, dict) or header.get("format") != FORMAT:
            raise ModelFileError(f"{p}: not a {FORMAT} file")
        version = header.get("version")
        if isinstance(version, bool) or version not in _READABLE_VERSIONS:
            raise ModelFileError(
                f"{p}: model file version {version!r} is not supported by this shapegrasp "
                f"(reads versions {', '.join(map(str, _READABLE_VERSIONS))}); re-train or upgrade"
            )
        try:
            if not isinstance(header["params"], dict):
                raise ModelFileError(f"{p}: header field 'params' is not a JSON object")
            params = _upgrade_params(dict(header["params"]))
            # a version 1 file predates named models: its parameters are the paper's defaults
            # files written before 2026-12-23 kept no open-world settings: the defaults
            world = header.get("open_world", {})
            if not isinstance(world, dict):
                raise ModelFileError(f"{p}: open_world must be an object")
            open_world = {k: world[k] for k in ("unknown", "novelty_level") if k in world}
            lib = library_cls(model=str(header.get("model", "paper")), **params, **open_world)
            params = lib.params
            n = lib.n_points
            models = {}
            cache: dict[str, tuple[Any, Any, str]] = {}
            for entry in header["classes"]:
                label = entry["label"]
                if not isinstance(label, str):
                    raise ModelFileError(f"{p}: a class label is {label!r}, not a string")
                model = ShapeModel(**params)
                main = None
                if "class_mode" in entry:
                    main = _read_mode(arrays, entry["class_mode"], n, p, label, cache, declared)
                modes = [
                    _read_mode(arrays, m, n, p, label, cache, declared) for m in entry["modes"]
                ]
                if not modes:
                    raise ModelFileError(f"{p}: class {label!r} has no mode")
                model.modes_ = modes
                model.class_mode_ = main if main is not None else model._main_mode()
                model.size_ = _real(entry["size"])
                model.area_ = _real(entry["area"])
                if isinstance(entry["n_train"], bool) or not isinstance(entry["n_train"], int):
                    raise ModelFileError(f"{p}: class {label!r} has n_train {entry['n_train']!r}")
                model.n_train_ = entry["n_train"]
                if model.density == "kernel":
                    lo, hi = BANDWIDTH_BOUNDS
                    model.bandwidth_ = _real(entry["bandwidth"])
                    if not lo <= model.bandwidth_ <= hi:  # (NaN fails too)
                        raise ModelFileError(f"{p}: class {label!r} has an invalid bandwidth")
                    # files written before the margin was learnt: the screen alone
                    model.screen_margin_ = _real(entry.get("screen_margin", 0.0))
                    if not (np.isfinite(model.screen_margin_) and model.screen_margin_ >= 0):
                        raise ModelFileError(f"{p}: class {label!r} has an invalid screen margin")
                if not (np.isfinite(model.size_) and model.size_ > 0 and np.isfinite(model.area_)):
                    raise ModelFileError(f"{p}: class {label!r} has an invalid size or area")
                if label in models:
                    raise ModelFileError(f"{p}: class {label!r} appears twice")
                if label == lib.unknown:  # (fit refuses it: its answers would be ambiguous)
                    raise ModelFileError(f"{p}: a class is named {label!r}, the unknown label")
                models[label] = model
        except ModelFileError:
            raise
        except (KeyError, TypeError, ValueError, AttributeError, OverflowError) as exc:
            raise ModelFileError(
                f"{p}: header is inconsistent ({type(exc).__name__}: {exc})"
            ) from None
    if not models:
        raise ModelFileError(f"{p}: library has no class")
    lib.classes_ = sorted(models)
    lib.models_ = models
    extra = header.get("extra", {})
    if not isinstance(extra, dict):
        raise ModelFileError(f"{p}: header field 'extra' is not a JSON object")
    lib.extra_ = dict(extra)
    # files written before partial posteriors had their own temperature: 1.0 (raw)
    for key in ("temperature", "partial_temperature"):
        value = lib.extra_.get(key, 1.0)
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not np.isfinite(value)
            or value <= 0
        ):
            raise ModelFileError(f"{p}: invalid posterior {key.replace('_', ' ')} {value!r}")
        setattr(lib, key + "_", float(value))
    _check_novelty(lib.extra_, len(models), p)
    return lib


def _real(value: Any) -> float:
    """A header number as float; a string, bool or null is refused (not coerced)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"{value!r} is not a number")
    return float(value)


def _finite_list(value: Any, positive: bool = False) -> bool:
    if not isinstance(value, list) or not value:
        return False
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        return False
    arr = np.asarray(value, dtype=np.float64)
    return bool(np.all(np.isfinite(arr)) and (not positive or np.all(arr > 0)))


def _check_novelty(extra: dict[str, Any], n_classes: int, p: Path) -> None:
    """The open-world calibration of a header's "extra": what :mod:`.novelty` reads."""
    cal = extra.get("novelty")
    if cal is not None:
        ok = (
            isinstance(cal, dict)
            and (
                cal.get("score") == "nearest"
                if "scales" not in cal
                else _finite_list(cal["scales"], positive=True) and len(cal["scales"]) == n_classes
            )
            and _finite_list(cal.get("scores"))
        )
        if not ok:
            raise ModelFileError(f"{p}: invalid open-world calibration ('novelty')")
        cal["scores"] = sorted(float(v) for v in cal["scores"])
    partial = extra.get("partial_novelty")
    if partial is not None:
        if not _finite_list(partial):
            raise ModelFileError(f"{p}: invalid open-world calibration ('partial_novelty')")
        extra["partial_novelty"] = sorted(float(v) for v in partial)
    if extra.get("partial_novelty_rule", "residual") not in ("nearest", "residual"):
        raise ModelFileError(f"{p}: invalid open-world calibration ('partial_novelty_rule')")
