"""Modules loaded on first use, so ``import socm`` stays light.

The compiled kernels import numba, and numba imports SciPy: both load the
first time a map is trained or queried, not when socm is imported.

A :class:`LazyModule` has no types of its own, so a module that uses one names the
real module for the type checker::

    if TYPE_CHECKING:
        from ._kernels import keys as _key_kernels
    else:
        _key_kernels = lazy_module("socm.core._kernels.keys")
"""

from __future__ import annotations

import importlib
import threading
from types import ModuleType
from typing import Any


class LazyModule:
    """Stands for module ``name`` and imports it when an attribute is first read.

    The import runs under a lock (``importlib``'s own locks make it safe, the
    lock only keeps the fast path simple), so threads training ensemble
    members at once all see the whole module. (The standard library's
    ``LazyLoader`` is not thread-safe before Python 3.12.)
    """

    def __init__(self, name: str) -> None:
        self._name = name
        self._module: ModuleType | None = None
        self._lock = threading.Lock()

    def __getattr__(self, attr: str) -> Any:
        module = self._module
        if module is None:
            with self._lock:
                if self._module is None:
                    self._module = importlib.import_module(self._name)
                module = self._module
        return getattr(module, attr)


def lazy_module(name: str) -> LazyModule:
    return LazyModule(name)
