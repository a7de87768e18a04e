"""Model files: one ``.npz`` archive of plain arrays, never pickle.

Members: ``format`` (which class wrote it), ``version``, then the class's own
members (:meth:`SOCM.to_arrays`, :meth:`Ensemble.to_arrays`): ``weights``
(rows, cols, dim; an ensemble stacks its maps first), ``qe_history``,
``params`` (JSON of the hyperparameters), ``scenario`` (JSON of the scenario,
with the fleet the model was last given), and for an ensemble ``seeds`` and
``samples`` (bootstrap task indices per map, or an empty array). Strings are
stored as NumPy unicode arrays, which load with ``allow_pickle=False``.
:data:`FORMATS` maps each format to the class that reads it.
"""

from __future__ import annotations

import io
import json
import warnings
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..core import _io_hooks
from ..core._io_hooks import Persistent
from ..core.ensemble import Ensemble
from ..core.errors import InputError, ModelFileError
from ..core.model import SOCM
from ..core.scenario import ScenarioWarning, validate_scenario
from .data import parse_json
from .outputs import atomic_path

__all__ = ["FORMATS", "MAX_MODEL_BYTES", "VERSION", "load_model", "read_model_bytes",
           "save_model"]

#: Format name -> the class that writes and reads it.
FORMATS: dict[str, type[SOCM] | type[Ensemble]] = {cls.file_format: cls for cls in (SOCM, Ensemble)}
VERSION = 1
_ZIP_MAGIC = b"PK\x03\x04"
_MEMBERS = ("format", "version", "weights", "qe_history", "params", "scenario")
_EXTRA = {"socm-ensemble": ("seeds", "samples")}
#: Largest a model may be once unpacked (all members together): a small compressed
#: file could otherwise unpack to terabytes. The largest bench model is 0.4 GiB.
MAX_MODEL_BYTES = 2 * 1024**3


def save_model(model: Persistent, path: str | Path) -> None:
    """Write a fitted :class:`~socm.SOCM` or :class:`~socm.Ensemble`; same model, same
    bytes."""
    model._check_fitted()
    if model.random_state is not None and not isinstance(model.random_state, int):
        raise InputError("only models seeded with an integer (or None) can be saved",
                         code="invalid_input")
    # (Any: given a typed dict, mypy matches **arrays against savez's allow_pickle flag too)
    arrays: dict[str, Any] = {"format": np.array(model.file_format),
                              "version": np.array(VERSION)}
    for name, array in model.to_arrays().items():
        # np.save writes an array that is Fortran- but not C-ordered (a 1 x N lattice
        # seen through the training layout) in Fortran order: other bytes. C order it.
        arrays[name] = (np.ascontiguousarray(array) if array.flags.f_contiguous
                        and not array.flags.c_contiguous else array)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)


def _read_members(source: Path | io.BytesIO, label: str) -> dict[str, NDArray[Any]]:
    try:
        if isinstance(source, Path):
            with open(source, "rb") as fh:
                magic = fh.read(4)
        else:
            magic = source.getvalue()[:4]
        if magic != _ZIP_MAGIC:  # not even a zip archive: say so, not numpy's pickle advice
            raise ModelFileError(f"{label}: not a socm model file (not an .npz archive)")
        with np.load(source, allow_pickle=False) as data:
            unpacked = sum(info.file_size for info in data.zip.infolist())
            if unpacked > MAX_MODEL_BYTES:
                raise ModelFileError(f"{label}: unpacks to {unpacked:,} bytes, more than the "
                                     f"{MAX_MODEL_BYTES:,} a socm model file may hold",
                                     code="too_large")
            if "format" in data.files:
                _check_header(label, data.zip, "format")
            fmt = data["format"] if "format" in data.files else None
            kind = str(fmt) if fmt is not None and fmt.shape == () else None
            if kind not in FORMATS:
                raise ModelFileError(f"{label}: not a socm model file (it has no socm "
                                     "'format' member)")
            wanted = _MEMBERS + _EXTRA.get(kind, ())
            missing = [m for m in wanted if m not in data.files]
            if missing:
                raise ModelFileError(f"{label}: damaged socm model file (missing "
                                     f"{', '.join(missing)})")
            for m in wanted[1:]:  # before anything is allocated ("format" is checked)
                _check_header(label, data.zip, m)
            return {m: data[m] for m in wanted}
    except ModelFileError:
        raise
    except FileNotFoundError:
        raise ModelFileError(f"{label}: no such model file") from None
    except MemoryError:
        raise ModelFileError(f"{label}: too large to load as a socm model file") from None
    except (OSError, ValueError, EOFError, NotImplementedError, zipfile.BadZipFile, KeyError,
            zlib.error) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else exc.__class__.__name__
        raise ModelFileError(f"{label}: not a readable socm model file ({reason})") from None


def _check_header(path: str, archive: zipfile.ZipFile, member: str) -> None:
    """Refuse a member whose header claims more data than the archive holds for it,
    before anything is allocated for it (a crafted header could ask for terabytes)."""
    info = archive.getinfo(f"{member}.npy")
    with archive.open(info) as fh:
        version = np.lib.format.read_magic(fh)
        if version not in ((1, 0), (2, 0)):
            raise ModelFileError(f"{path}: damaged socm model file ({member}: .npy format "
                                 f"{version} is not read here)")
        shape, _, dtype = (np.lib.format.read_array_header_1_0(fh) if version == (1, 0)
                           else np.lib.format.read_array_header_2_0(fh))
        if dtype.hasobject:
            raise ModelFileError(f"{path}: not a readable socm model file ({member} holds "
                                 "Python objects, which socm never unpickles)")
        declared = int(np.prod(shape, dtype=object)) * dtype.itemsize
        if declared != info.file_size - fh.tell():
            raise ModelFileError(f"{path}: damaged socm model file ({member}: its header "
                                 f"claims shape {shape}, which is not what it holds)")


def load_model(path: str | Path, kind: type[Persistent] | None = None) -> SOCM | Ensemble:
    """Read a :class:`~socm.SOCM` or an :class:`~socm.Ensemble` written by
    :func:`save_model`, whichever the file holds (``kind``: refuse any other);
    a wrong file is one clear error, every field checked."""
    path = Path(path)
    return _load(_read_members(path, str(path)), str(path), kind)


def read_model_bytes(data: bytes, label: str = "the model",
                     kind: type[Persistent] | None = None) -> SOCM | Ensemble:
    """:func:`load_model` for a model file's bytes (an upload, a database row);
    errors name ``label``."""
    return _load(_read_members(io.BytesIO(data), label), label, kind)


def _load(m: Mapping[str, NDArray[Any]], path: str, kind: type[Persistent] | None
          ) -> SOCM | Ensemble:
    version = m["version"]
    if version.shape != () or not np.issubdtype(version.dtype, np.integer):
        raise ModelFileError(f"{path}: damaged socm model file (version {version!r} is not "
                             "an integer)")
    if int(version) != VERSION:
        raise ModelFileError(f"{path}: model file version {int(version)} is not supported by "
                             f"this socm (reads version {VERSION}); retrain with 'socm train'",
                             code="unsupported_version")
    cls = FORMATS[str(m["format"])]
    if kind is not None and cls is not kind:
        held, reader = (("an ensemble of maps", "Ensemble") if cls is Ensemble
                        else ("a single map", "SOCM"))
        raise ModelFileError(f"{path}: holds {held}; read it with socm.{reader}.load or "
                             "socm.load_model", code="wrong_model_kind")
    try:
        for name in ("params", "scenario"):
            if m[name].shape != () or m[name].dtype.kind != "U":
                raise ModelFileError(f"{name} is not a string")
        params = _member_json(m, "params")
        with warnings.catch_warnings():  # warned about when the model was trained
            warnings.simplefilter("ignore", ScenarioWarning)
            scenario = validate_scenario(_member_json(m, "scenario"), "scenario")
        for name in _MEMBERS[2:4] + _EXTRA.get(cls.file_format, ()):
            if m[name].dtype.kind not in "biuf":
                raise ModelFileError(f"{name} holds {m[name].dtype} values, not real numbers")
        return cls.from_arrays(m, scenario, params)
    except InputError as exc:  # a ModelFileError, or the stored scenario's own problem
        raise ModelFileError(f"{path}: damaged socm model file ({exc})",
                             code=exc.code if isinstance(exc, ModelFileError)
                             else "invalid_model_file") from None


def _member_json(m: Mapping[str, NDArray[Any]], name: str) -> Any:
    """A JSON member, read as every other file's JSON is (bounded depth, values and
    digits; no repeated key): a crafted file is one error, never an internal one."""
    try:
        return parse_json(str(m[name]))
    except json.JSONDecodeError as exc:
        raise ModelFileError(f"{name}: not JSON ({exc})", code="invalid_model_file") from None
    except InputError as exc:
        raise ModelFileError(f"{name}: {exc.message}", code=exc.code) from None


_io_hooks.save_model = save_model
_io_hooks.load_model = load_model
