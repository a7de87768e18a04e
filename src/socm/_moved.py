"""Module paths of socm 0.1, which kept every module at the top level.

``import socm.model`` and the rest keep working for this release: each old
name is the new module, with a DeprecationWarning saying where it lives now.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import warnings

#: socm 0.1 module -> where it is now.
MOVED = {
    "socm.allocation": "socm.core.allocation",
    "socm.contextual": "socm.core.contextual",
    "socm.encoding": "socm.core.encoding",
    "socm.ensemble": "socm.core.ensemble",
    "socm.errors": "socm.core.errors",
    "socm.model": "socm.core.model",
    "socm.scenario": "socm.core.scenario",
    "socm.som": "socm.core.som",
    "socm.teams": "socm.core.teams",
    "socm._kernels": "socm.core._kernels",
    "socm.dispatch": "socm.core.dispatch",
    "socm.modelfile": "socm.io.modelfile",
    "socm.outputs": "socm.io.outputs",
    "socm.baselines": "socm.research.baselines",
    "socm.evaluation": "socm.research.bench",
    "socm.generate": "socm.io.generate",
    "socm.plotting": "socm.plots",
    "socm.reproduce": "socm.research.reproduce",
    "socm.timing": "socm.research.timing",
}


class _Finder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def find_spec(self, name, path=None, target=None):
        if name not in MOVED:
            return None
        return importlib.util.spec_from_loader(name, self)

    def create_module(self, spec):
        warnings.warn(f"{spec.name} is now {MOVED[spec.name]}; the old name goes away in the "
                      "next release", DeprecationWarning, stacklevel=2)
        return importlib.import_module(MOVED[spec.name])

    def exec_module(self, module):
        """Nothing to run: the module is the new one, already imported."""


def install() -> None:
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.append(_Finder())
