"""Missions in simulated time: the event loop, missions and their generators, the
planners' simulator adapter, ``simulate`` and ``socm simulate bench``.

- :mod:`~socm.sim.mission`: robots, tasks, places, failures, arrivals, batteries;
- :mod:`~socm.sim.engine`: the event loop's state, on the fleet core;
- :mod:`~socm.sim.view`: the simulator as a planner sees it, and plans carried out;
- :mod:`~socm.sim.simulate`: a run, and its figures;
- :mod:`~socm.sim.missions`: missions of the benchmark's kind, and route replay;
- :mod:`~socm.sim.bench`: every planner against the MILP optimum, over time, at scale.
"""

from .mission import Battery, Mission, SimRobot, SimTask
from .simulate import Result, simulate

__all__ = ["Battery", "Mission", "Result", "SimRobot", "SimTask", "simulate"]
