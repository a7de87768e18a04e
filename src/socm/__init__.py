"""socm: task allocation for heterogeneous robots with a Self-Organizing Contextual Map.

The pipeline runs one way: a :class:`Scenario` (tasks, robots, features) is
encoded into vectors, a :class:`SelfOrganizingMap` learns them, the
:class:`SOCM` labels every unit with its task (the contextual map) and hands it
to a robot (the nested domains), and queries are allocated to the robot whose
domain holds their best-matching unit.
"""

from .allocation import Allocation, BatchAllocation
from .dispatch import Dispatch
from .ensemble import Ensemble, EnsembleAllocation
from .errors import InputError, ModelFileError, ScenarioError
from .model import SOCM
from .scenario import Feature, Robot, Scenario, ScenarioWarning, Task, load_scenario
from .som import NotFittedError, SelfOrganizingMap, lattice_shape

__all__ = [
    "SOCM",
    "Allocation",
    "BatchAllocation",
    "Dispatch",
    "Ensemble",
    "EnsembleAllocation",
    "Feature",
    "InputError",
    "ModelFileError",
    "NotFittedError",
    "Robot",
    "Scenario",
    "ScenarioError",
    "ScenarioWarning",
    "SelfOrganizingMap",
    "Task",
    "lattice_shape",
    "load_scenario",
]
__version__ = "0.1.0"
