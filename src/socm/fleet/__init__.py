"""The fleet core: robots that report in, tasks that arrive, one state machine.

Framework-free and clock-free: every command takes ``now``, returns the
events it caused and applies them; :meth:`Fleet.apply` is the only state
transition, so replaying a fleet's events rebuilds it exactly. After the
events that can change a decision the fleet asks its planner
(:mod:`socm.planners`) and carries out the plan (:mod:`socm.fleet.dispatch`).
The service (``socm.service``) persists the events; the mission simulator
(``socm.sim``) drives the same fleet in simulated time.

- :mod:`~socm.fleet.events`: the kinds of event and their payloads;
- :mod:`~socm.fleet.state`: a robot's and a task's state;
- :mod:`~socm.fleet.fleet`: the state machine and its commands;
- :mod:`~socm.fleet.dispatch`: the planners' caller (the live view, plans as events);
- :mod:`~socm.fleet.retention`: how much history is held in memory.
"""

from .events import Event, EventType
from .fleet import Fleet, FleetError
from .state import (
    OPEN,
    ROBOT_STATUSES,
    TASK_STATUSES,
    OperatorState,
    RobotState,
    RobotStatus,
    TaskState,
    TaskStatus,
)

__all__ = ["OPEN", "ROBOT_STATUSES", "TASK_STATUSES", "Event", "EventType", "Fleet",
           "FleetError", "OperatorState", "RobotState", "RobotStatus", "TaskState",
           "TaskStatus"]
