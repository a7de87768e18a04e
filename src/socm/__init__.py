"""socm: task allocation for heterogeneous robots with a Self-Organizing Contextual Map.

The pipeline runs one way: a :class:`Scenario` (tasks, robots, features) is
encoded into vectors, a :class:`SelfOrganizingMap` learns them, the
:class:`SOCM` labels every unit with its task (the contextual map) and hands it
to a robot (the nested domains). A query goes to the robot whose domain holds
its best-matching unit (the paper's rule, ``method="domain"``) or, by default,
to the robot that best covers what it asks, with the map recalling what it
leaves out (``method="associative"``).
"""

from .allocation import Allocation, BatchAllocation
from .dispatch import Dispatch
from .ensemble import Ensemble, EnsembleAllocation
from .errors import InputError, ModelFileError, ScenarioError
from .model import SOCM
from .modelfile import load_model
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
    "load_model",
    "load_scenario",
]
__version__ = "0.1.0"
