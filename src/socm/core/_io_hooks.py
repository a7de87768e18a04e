"""Where core meets files.

Reading scenario files and reading and writing model files are
:mod:`socm.io`'s part, and core never imports io. Core objects still take
paths (``SOCM.fit("mine.yaml")``, ``model.save(path)``, ``SOCM.load(path)``)
by calling the functions io installs when it is imported: the model-file ones
here, the scenario reader beside the type it returns
(``socm.core.scenario.read_file``, since that module imports this one).
``import socm`` imports io.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar, Self, TypeVar

from numpy.typing import NDArray

from .errors import InputError

_Hook = TypeVar("_Hook")

#: ``save_model(model, path) -> None``
save_model: Callable[[Persistent, Path], None] | None = None
#: ``load_model(path, kind) -> model`` (``kind``: the class wanted, or None for any)
load_model: Callable[[Path, type[Persistent] | None], Persistent] | None = None


def need(hook: _Hook | None) -> _Hook:
    if hook is None:
        raise InputError("reading and writing files needs socm.io (import socm)")
    return hook


class Persistent:
    """``save`` and ``load`` for a model class, through :mod:`socm.io`'s model files, and
    what those files need of the class (``socm.io.modelfile``): its format name, its
    seed, a fitted check and its members as arrays. (``from_arrays``, the reverse,
    is each class's own: it returns that class.)"""

    #: The model-file format the class writes (``socm.io.modelfile``).
    file_format: ClassVar[str]
    #: Only a model seeded with an integer (or None) can be saved.
    random_state: object

    def _check_fitted(self) -> None:
        """Raise :class:`~socm.NotFittedError` unless the model is fitted."""
        raise NotImplementedError

    def to_arrays(self) -> dict[str, NDArray[Any]]:
        """The model-file members the class writes (``socm.io`` adds format and version)."""
        raise NotImplementedError

    def save(self, path: str | Path) -> None:
        """Write the model to one ``.npz`` file of plain arrays (never pickle); same
        model, same bytes."""
        need(save_model)(self, Path(path))

    @classmethod
    def load(cls, path: str | Path) -> Self:
        """Read a model of this class written by :meth:`save`; a file that holds another
        kind is one clear error (``socm.load_model`` reads any)."""
        model = need(load_model)(Path(path), cls)
        assert isinstance(model, cls)  # load_model refuses a file of another kind
        return model
