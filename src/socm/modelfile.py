"""Model files: one ``.npz`` archive of plain arrays, never pickle.

Members: ``format`` (the string ``"socm-model"``), ``version``, ``weights``
(rows, cols, dim), ``qe_history``, ``params`` (JSON of the hyperparameters)
and ``scenario`` (JSON of the scenario). Strings are stored as NumPy unicode
arrays, which load with ``allow_pickle=False``.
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

__all__ = ["FORMAT", "VERSION", "load_model", "save_model"]

FORMAT = "socm-model"
VERSION = 1
_ZIP_MAGIC = b"PK\x03\x04"
_MEMBERS = ("format", "version", "weights", "qe_history", "params", "scenario")


def _arrays(model) -> dict[str, np.ndarray]:
    return {
        "format": np.array(FORMAT),
        "version": np.array(VERSION),
        "weights": model.map_.weights_,
        "qe_history": model.map_.qe_history_,
        "params": np.array(json.dumps(model.get_params(), sort_keys=True)),
        "scenario": np.array(model.scenario_.to_json()),
    }


def save_model(model, path: str | Path) -> None:
    """Write a fitted :class:`~socm.SOCM`; same model, same bytes."""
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
            missing = [m for m in _MEMBERS if m not in data.files]
            if "format" in missing or (not missing and str(data["format"]) != FORMAT):
                raise ModelFileError(f"{path}: not a socm model file (it has no socm "
                                     "'format' member)")
            if missing:
                raise ModelFileError(f"{path}: damaged socm model file (missing "
                                     f"{', '.join(missing)})")
            return {m: data[m] for m in _MEMBERS}
    except ModelFileError:
        raise
    except FileNotFoundError:
        raise ModelFileError(f"{path}: no such model file") from None
    except (OSError, ValueError, EOFError, NotImplementedError, zipfile.BadZipFile, KeyError,
            zlib.error) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else exc.__class__.__name__
        raise ModelFileError(f"{path}: not a readable socm model file ({reason})") from None


def load_model(path: str | Path):
    """Read a model written by :func:`save_model`; a wrong file is one clear error."""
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
        with warnings.catch_warnings():  # warned about when the model was trained
            warnings.simplefilter("ignore", ScenarioWarning)
            scenario = validate_scenario(json.loads(str(m["scenario"])), f"{path}:scenario")
        model = SOCM(**params)
        weights = np.asarray(m["weights"], dtype=np.float64)
        qe_history = np.asarray(m["qe_history"], dtype=np.float64)
    except (json.JSONDecodeError, TypeError, ValueError, ScenarioError) as exc:
        raise ModelFileError(f"{path}: damaged socm model file ({exc})") from None
    dim = len(scenario.tasks) + len(scenario.features)
    if weights.ndim != 3 or weights.shape[2] != dim or not np.isfinite(weights).all():
        raise ModelFileError(f"{path}: damaged socm model file (weights of shape "
                             f"{weights.shape} do not fit the scenario's {dim} dimensions)")
    som = model.make_map(scenario)
    som.weights_ = weights
    som.qe_history_ = qe_history
    som.n_features_in_ = dim
    model.scenario_ = scenario
    model.map_ = som
    try:
        return model._build()
    except ValueError as exc:  # e.g. an unknown domain mode in params
        raise ModelFileError(f"{path}: damaged socm model file ({exc})") from None
