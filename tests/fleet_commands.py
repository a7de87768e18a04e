"""Random command sequences for a fleet on the paper's model (hypothesis strategies and
the one function that runs a command), shared by the property tests that hold one fleet
to another: the incremental planner to a scan of the queue, a snapshot and its tail to
the whole log."""

from __future__ import annotations

from hypothesis import strategies as st

from socm.fleet import Event, Fleet, FleetError

FEATURES = ["Infrared", "Camera", "Pan-tilt", "Battery >3h", "Land", "Ultrasonic", "Arm",
            "Mobile", "Deploy O2", "Fast", "Aquatic"]
TASKS = ["Door", "PU", "Fire-D", "Stairs"]

#: Robots' capability sets.
ROBOTS = st.lists(st.lists(st.sampled_from(FEATURES), min_size=1, max_size=5, unique=True),
                  min_size=1, max_size=6)
#: One command: a submission (learned tasks, requirements a robot may lack, policies,
#: priorities, a later start, request ids), task progress, a report (status, battery,
#: a move, capabilities), a new robot.
COMMAND = st.one_of(
    st.tuples(st.just("submit"), st.sampled_from(TASKS + ["Arm+Aquatic", "Camera"]),
              st.sampled_from(["allocate", "refuse", "coalition"]), st.integers(0, 2),
              st.one_of(st.none(), st.integers(0, 40)),
              st.one_of(st.none(), st.text("abc", min_size=1, max_size=3))),
    st.tuples(st.sampled_from(["complete", "fail", "cancel", "start"]), st.integers(0, 40)),
    st.tuples(st.just("report"), st.integers(0, 5),
              st.sampled_from(["idle", "offline", "charging", "error"]),
              st.one_of(st.none(), st.floats(0, 1)), st.booleans()),
    st.tuples(st.just("capabilities"), st.integers(0, 5),
              st.lists(st.sampled_from(FEATURES), min_size=1, max_size=4, unique=True)),
    st.tuples(st.just("register"), st.lists(st.sampled_from(FEATURES), min_size=1,
                                             max_size=4, unique=True)),
)


def run(fleet: Fleet, cmd: tuple, now: float) -> list[Event]:
    """Carry out ``cmd`` (one of :data:`COMMAND`) at ``now``: its events. A task or robot
    it names is picked among those there are; one the fleet refuses changes nothing."""
    kind, names = cmd[0], sorted(fleet.robots)
    try:
        if kind == "submit":
            _, task, policy, priority, start, request = cmd
            query = {"requires": task.split("+")} if "+" in task or task == "Camera" \
                else task
            return fleet.submit(query, now, policy=policy, priority=priority,
                                earliest_start=None if start is None else float(start),
                                request_id=request)[1]
        if kind == "register":
            return fleet.register_robot(f"R{len(names)}", cmd[1], now,
                                        location={"x": float(len(names)), "y": 0.0})
        if kind == "report":
            _, i, status, battery, moved = cmd
            return fleet.report(names[i % len(names)], now, status=status, battery=battery,
                                location={"x": now, "y": 1.0} if moved else None)
        if kind == "capabilities":
            return fleet.report(names[cmd[1] % len(names)], now, capabilities=cmd[2])
    except FleetError:  # (a request id reused for another submission: a conflict)
        return []
    held = sorted((t.id for t in fleet.tasks.values()
                   if t.status in ("dispatched", "underway")), key=lambda i: int(i[5:]))
    if kind == "cancel":
        held += sorted(t.id for t in fleet.queue())
    if not held:
        return []
    task_id = held[cmd[1] % len(held)]
    if kind == "start":
        return fleet.start(task_id, now) if fleet.tasks[task_id].status == "dispatched" else []
    events: list[Event] = getattr(fleet, kind)(task_id, now)
    return events
