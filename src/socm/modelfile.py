"""Model files: one ``.npz`` archive of plain arrays, never pickle.

Members: ``format`` (``"socm-model"``, or ``"socm-ensemble"``), ``version``,
``weights`` (rows, cols, dim; an ensemble stacks its maps first),
``qe_history``, ``params`` (JSON of the hyperparameters), ``scenario`` (JSON
of the scenario), and for an ensemble ``seeds`` and ``samples`` (bootstrap
task indices per map, or an empty array). Strings are stored as NumPy
unicode arrays, which load with ``allow_pickle=False``.
"""

from __future__ import annotations

import json
import warnings
import zipfile
import zlib
from pathlib import Path

import numpy as np

from .errors import InputError, ModelFileError, ScenarioError
from .outputs import atomic_path
from .scenario import ScenarioWarning, validate_scenario

__all__ = ["FORMAT", "VERSION", "ModelFile", "load_as", "load_model", "save_model"]

FORMAT = "socm-model"
ENSEMBLE_FORMAT = "socm-ensemble"
VERSION = 1
_ZIP_MAGIC = b"PK\x03\x04"
_MEMBERS = ("format", "version", "weights", "qe_history", "params", "scenario")


class ModelFile:
    """``save`` and ``load`` for a model class (:class:`~socm.SOCM`, :class:`~socm.Ensemble`)."""

    def save(self, path: str | Path) -> None:
        """Write the model to one ``.npz`` file of plain arrays (no pickle)."""
        save_model(self, path)

    @classmethod
    def load(cls, path: str | Path):
        """Read a model of this class written by :meth:`save`; a file that holds the
        other kind is one clear error (:func:`load_model` reads either)."""
        return load_as(path, cls)


def _arrays(model) -> dict[str, np.ndarray]:
    from .ensemble import Ensemble

    head = {"format": np.array(ENSEMBLE_FORMAT if isinstance(model, Ensemble) else FORMAT),
            "version": np.array(VERSION)}
    tail = {"params": np.array(json.dumps(model.get_params(), sort_keys=True)),
            "scenario": np.array(model.scenario_.to_json())}
    if not isinstance(model, Ensemble):
        return {**head, "weights": model.map_.weights_, "qe_history": model.map_.qe_history_,
                **tail}
    samples = np.stack(model.samples_) if model.bootstrap else np.zeros((0,), np.int64)
    return {**head, "weights": np.stack([m.map_.weights_ for m in model.members_]),
            "qe_history": np.stack([m.map_.qe_history_ for m in model.members_]), **tail,
            "seeds": np.array(model.seeds_, dtype=np.int64), "samples": samples}


def save_model(model, path: str | Path) -> None:
    """Write a fitted :class:`~socm.SOCM` or :class:`~socm.Ensemble`; same model, same
    bytes."""
    model._check_fitted()
    if model.random_state is not None and not isinstance(model.random_state, int):
        raise InputError("only models seeded with an integer (or None) can be saved")
    arrays = _arrays(model)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)


def _read_members(path: Path) -> dict[str, np.ndarray]:
    try:
        with open(path, "rb") as fh:
            magic = fh.read(4)
        if magic != _ZIP_MAGIC:  # not even a zip archive: say so, not numpy's pickle advice
            raise ModelFileError(f"{path}: not a socm model file (not an .npz archive)")
        with np.load(path, allow_pickle=False) as data:
            if "format" in data.files:
                _check_header(path, data.zip, "format")
            kind = str(data["format"]) if "format" in data.files else None
            if kind not in (FORMAT, ENSEMBLE_FORMAT):
                raise ModelFileError(f"{path}: not a socm model file (it has no socm "
                                     "'format' member)")
            wanted = _MEMBERS + (("seeds", "samples") if kind == ENSEMBLE_FORMAT else ())
            missing = [m for m in wanted if m not in data.files]
            if missing:
                raise ModelFileError(f"{path}: damaged socm model file (missing "
                                     f"{', '.join(missing)})")
            for m in wanted[1:]:  # before anything is allocated ("format" is checked)
                _check_header(path, data.zip, m)
            return {m: data[m] for m in wanted}
    except ModelFileError:
        raise
    except FileNotFoundError:
        raise ModelFileError(f"{path}: no such model file") from None
    except MemoryError:
        raise ModelFileError(f"{path}: too large to load as a socm model file") from None
    except (OSError, ValueError, EOFError, NotImplementedError, zipfile.BadZipFile, KeyError,
            zlib.error) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else exc.__class__.__name__
        raise ModelFileError(f"{path}: not a readable socm model file ({reason})") from None


def _check_header(path: Path, archive: zipfile.ZipFile, member: str) -> None:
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


def load_model(path: str | Path):
    """Read a :class:`~socm.SOCM` or an :class:`~socm.Ensemble` written by
    :func:`save_model`, whichever the file holds; a wrong file is one clear error."""
    from .model import SOCM

    path = Path(path)
    m = _read_members(path)
    try:
        version = int(m["version"])
    except (TypeError, ValueError):
        raise ModelFileError(f"{path}: damaged socm model file (version "
                             f"{m['version']!r} is not an integer)") from None
    if version != VERSION:
        raise ModelFileError(f"{path}: model file version {version} is not supported by this "
                             f"socm (reads version {VERSION}); retrain with 'socm train'")
    try:
        params = json.loads(str(m["params"]))
        if not isinstance(params, dict):
            raise ModelFileError(f"{path}: damaged socm model file (params is not a mapping)")
        with warnings.catch_warnings():  # warned about when the model was trained
            warnings.simplefilter("ignore", ScenarioWarning)
            scenario = validate_scenario(json.loads(str(m["scenario"])), f"{path}:scenario")
        weights = np.asarray(m["weights"], dtype=np.float64)
        qe_history = np.asarray(m["qe_history"], dtype=np.float64)
        if str(m["format"]) == ENSEMBLE_FORMAT:
            return _ensemble(path, m, params, scenario, weights, qe_history)
        _check_weights(path, weights, scenario, params)
        return SOCM.from_weights(scenario, weights, qe_history, **params)
    except ModelFileError:
        raise
    except (json.JSONDecodeError, TypeError, ValueError, KeyError, ScenarioError) as exc:
        # e.g. an unknown parameter or domain mode, or non-numeric arrays
        raise ModelFileError(f"{path}: damaged socm model file ({exc})") from None


def load_as(path: str | Path, kind: type):
    """:func:`load_model`, refusing a file that holds the other kind of model."""
    model = load_model(path)
    if not isinstance(model, kind):
        held, reader = (("an ensemble of maps", "Ensemble") if kind.__name__ == "SOCM"
                        else ("a single map", "SOCM"))
        raise ModelFileError(f"{path}: holds {held}; read it with socm.{reader}.load or "
                             "socm.load_model")
    return model


def _check_weights(path: Path, weights: np.ndarray, scenario, params: dict) -> None:
    dim = len(scenario.tasks) + len(scenario.features)
    if weights.ndim != 3 or weights.shape[2] != dim or 0 in weights.shape:
        raise ModelFileError(f"{path}: damaged socm model file (weights of shape "
                             f"{weights.shape} are not a lattice of the scenario's {dim} "
                             "dimensions)")
    if not np.isfinite(weights).all():
        raise ModelFileError(f"{path}: damaged socm model file (weights that are not "
                             "finite numbers)")
    for axis, name in enumerate(("rows", "cols")):
        if params.get(name) is not None and params[name] != weights.shape[axis]:
            raise ModelFileError(f"{path}: damaged socm model file ({name} = {params[name]}, "
                                 f"but the weights have {weights.shape[axis]})")


def _ensemble(path: Path, m: dict, params: dict, scenario, weights, qe_history):
    from .ensemble import Ensemble
    from .model import SOCM

    seeds = [int(s) for s in np.asarray(m["seeds"], dtype=np.int64)]
    if weights.ndim != 4 or len(weights) != len(seeds) or len(qe_history) != len(seeds):
        raise ModelFileError(f"{path}: damaged socm ensemble file (weights, QE histories "
                             "and seeds do not match)")
    member = params["params"]
    ensemble = Ensemble(n_maps=params["n_maps"], bootstrap=params["bootstrap"],
                        keep=params["keep"], random_state=params["random_state"], **member)
    for w in weights:
        _check_weights(path, w, scenario, member)
    ensemble.members_ = [SOCM.from_weights(scenario, w, q, **member, random_state=s)
                         for w, q, s in zip(weights, qe_history, seeds, strict=True)]
    ensemble.seeds_ = seeds
    samples = np.asarray(m["samples"], dtype=np.int64)
    ensemble.samples_ = list(samples) if ensemble.bootstrap else [None] * len(seeds)
    return ensemble
