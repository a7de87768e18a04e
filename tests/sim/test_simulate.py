"""The mission simulator: it drives the fleet core in simulated time; the MILP's
schedule run through it ends at the MILP's makespan; every allocator's schedule is
one a fleet could run."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_missions import SPLIT, on_a_line

from socm.core.errors import InputError
from socm.io.generate import generate_instance
from socm.io.mrta import MRTAInstance
from socm.planners import PLANNERS as ALLOCATORS
from socm.planners.milp import solve_milp
from socm.sim.simulate import Mission, simulate


def check_schedule(instance: MRTAInstance, result) -> None:
    """Coalitions cover their tasks, no robot is in two tasks at once, precedence holds."""
    by_task = {s["task"]: s for s in result.schedule}
    assert len(by_task) == instance.n_tasks
    for t in range(1, instance.n_tasks + 1):
        entry = by_task[f"task_{t}"]
        team = [instance.robots.index(n) for n in entry["robots"]]
        assert (instance.Q[team].any(axis=0) >= instance.R[t]).all()
        assert entry["end"] - entry["start"] == pytest.approx(instance.T_e[t])
    for name in instance.robots:
        spans = sorted((s["start"], s["end"]) for s in result.schedule if name in s["robots"])
        assert all(a[1] <= b[0] + 1e-9 for a, b in zip(spans, spans[1:], strict=False))
    for a, b in instance.precedence:
        assert by_task[f"task_{b}"]["start"] >= by_task[f"task_{a}"]["end"] - 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("size", [(6, 2, 2), (8, 3, 3)])
def test_the_milp_schedule_runs_in_the_simulator_to_the_milp_makespan(size):
    for seed in range(3):
        instance = generate_instance(*size, seed=seed, precedence=2)
        best = solve_milp(instance)
        run = simulate(Mission.from_instance(instance), "milp")
        assert run.status == "optimal" and run.completed == instance.n_tasks
        assert run.makespan == pytest.approx(best.makespan, abs=1e-6)
        check_schedule(instance, run)


@pytest.mark.parametrize("allocator", ["socm", "greedy", "ssi"])
def test_online_allocators_finish_every_task_no_sooner_than_the_optimum(allocator):
    for seed in range(3):
        instance = generate_instance(8, 3, 3, seed=seed, precedence=2)
        run = simulate(Mission.from_instance(instance), allocator)
        assert run.completed == 8 and run.failed == 0
        assert run.makespan >= solve_milp(instance).makespan - 1e-6
        assert 0 < run.utilisation <= 1 and run.wait_p95 >= 0 and run.travel > 0
        check_schedule(instance, run)


def test_a_hand_made_mission_runs_as_worked_out():
    mission = Mission.from_instance(MRTAInstance.from_dict(SPLIT))
    for allocator in ALLOCATORS:
        run = simulate(mission, allocator)
        # robot 0 to task 1 (10 s), robot 1 to task 2 (20 s), 50 s each, back: 70 and 90
        assert run.makespan == 90.0, allocator
        assert [(s["task"], s["robots"], s["start"]) for s in run.schedule] == [
            ("task_1", ["robot_0"], 10.0), ("task_2", ["robot_1"], 20.0)]
        assert run.wait_mean == 15.0 and run.travel == 60.0  # 10 + 20 out, 10 + 20 back
    ordered = Mission.from_instance(MRTAInstance.from_dict(
        {**SPLIT, "precedence_constraints": [[2, 1]]}))
    # task 1 is released when task 2 ends (70); online, robot 0 only then sets out: it
    # starts at 80 and is back at 140; the planner sends it ahead, and it starts at 70
    run = simulate(ordered, "greedy")
    assert run.makespan == 140.0 and run.schedule[1]["start"] == 80.0
    planned = simulate(ordered, "milp")
    assert planned.makespan == 130.0 and planned.schedule[1]["start"] == 70.0


def test_same_mission_and_seed_same_bytes_and_bad_choices_refused():
    mission = Mission.from_instance(generate_instance(6, 2, 2, seed=3))
    one, two = (simulate(mission, "socm", seed=1).to_dict() for _ in range(2))
    for run in (one, two):
        run.pop("compute_seconds")
        run.pop("compute_per_decision")
    assert json.dumps(one) == json.dumps(two)
    with pytest.raises(InputError) as err:
        simulate(mission, "cbba-typo")
    assert err.value.code == "invalid_choice"
    assert np.isfinite(simulate(mission, "greedy").makespan)


def _strict(text: str) -> dict:
    def refuse(name):
        raise AssertionError(f"not JSON: {name}")
    return json.loads(text, parse_constant=refuse)


@pytest.mark.slow
def test_socm_simulate_prints_one_json_object_and_refuses_bad_input(capsys, tmp_path):
    from cli_helpers import error_line, run

    from socm.io.mrta import write_instance

    path = tmp_path / "instance.json"
    write_instance(generate_instance(6, 2, 2, seed=2), path)
    code, out, _ = run(capsys, "simulate", path, "--allocator", "milp", "--json")
    answer = _strict(out)
    assert code == 0 and answer["status"] == "optimal" and answer["completed"] == 6
    assert {"allocator", "makespan", "completed", "failed", "wait_mean", "wait_p95",
            "compute_seconds"} <= set(answer)
    assert answer["makespan"] == pytest.approx(solve_milp(generate_instance(
        6, 2, 2, seed=2)).makespan)
    code, out, _ = run(capsys, "simulate", path, "--json")
    assert code == 0 and _strict(out)["allocator"] == "socm"
    code, out, err = run(capsys, "simulate", path, "--planner", "auction")
    assert code == 2 and out == "" and "--planner" in error_line(err)
    code, out, _ = run(capsys, "simulate", path, "--fail", "robot_1@60", "--json")
    answer = _strict(out)
    assert code == 0 and answer["completed"] + answer["failed"] == 6
    assert answer["failures"]["lost"] <= answer["failed"]
    for item, words in (("robot_9@60", "no robot"), ("robot_1@soon", "ROBOT@SECONDS"),
                        ("robot_1@-5", ">= 0")):
        code, out, err = run(capsys, "simulate", path, "--fail", item)
        assert code == 2 and out == "" and words in error_line(err)
    out_dir = tmp_path / "run"
    code, out, _ = run(capsys, "simulate", path, "--fail", "robot_1@60", "-o", out_dir)
    assert code == 0 and sorted(p.name for p in out_dir.iterdir()) == [
        "gantt.png", "routes.png", "run.json"]
    saved = _strict((out_dir / "run.json").read_text())
    assert saved["failures"]["robots"] == ["robot_1"] and len(saved["schedule"]) == \
        saved["completed"]
    assert (out_dir / "gantt.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({**SPLIT, "T_t": [[0, 1]]}))
    code, out, err = run(capsys, "simulate", bad)
    assert code == 2 and out == "" and "T_t" in error_line(err)


def test_a_failed_robot_s_task_goes_to_another_robot_and_nothing_is_lost():
    # robots 0 and 1 have skill A, robot 2 skill B; task 1 (A) at 10, task 2 (B) at 20
    data = on_a_line([[0, 0], [1, 0], [0, 1], [0, 0]], [[1, 0], [1, 0], [0, 1]],
                     [0, 50, 50, 0], [0, 10, 20, 0])
    mission = Mission.from_instance(MRTAInstance.from_dict(data))
    for allocator in ("socm", "greedy", "ssi"):
        # robot 0 works task 1 from 10 and fails at 30: robot 1 sets out at once, starts
        # at 40, ends at 90 and is back at 100 (robot 2: task 2 from 20 to 70, back at 90)
        run = simulate(mission.failing([(30, "robot_0")]), allocator)
        assert (run.completed, run.failed, run.lost) == (2, 0, 0)
        assert run.reassign_seconds == [0.0] and run.makespan == 100.0
        assert [(s["task"], s["robots"], s["start"]) for s in run.schedule] == [
            ("task_2", ["robot_2"], 20.0), ("task_1", ["robot_1"], 40.0)]
    # the only robot with skill B fails while on task 2: it is lost, and said to be
    stranded = simulate(mission.failing([(30, "robot_2")]), "socm")
    assert (stranded.completed, stranded.failed, stranded.lost) == (1, 1, 1)
    with pytest.raises(InputError) as err:
        mission.failing([(5, "robot_9")])
    assert err.value.code == "not_found"


def test_random_failures_lose_no_task_some_robot_can_still_do():
    instance = generate_instance(10, 4, 3, seed=5)
    mission = Mission.from_instance(instance)
    rng = np.random.default_rng(0)
    for allocator in ("socm", "greedy", "ssi"):
        victims = rng.choice(instance.robots, 2, replace=False)
        run = simulate(mission.failing([(100.0, victims[0]), (250.0, victims[1])]), allocator)
        alive = [k for k, n in enumerate(instance.robots) if n not in victims]
        doable = [t for t in range(1, 11) if (instance.Q[alive].any(axis=0) >= instance.R[t]
                                              ).all()]
        done = {s["task"] for s in run.schedule}
        assert {f"task_{t}" for t in doable} <= done  # everything the others can do is done
        assert run.completed + run.failed == 10 and len(run.reassign_seconds) <= 2


def test_a_poisson_mission_with_failures_completes_every_task_it_can():
    from socm.sim.missions import generate_mission

    mission = generate_mission(200, 20, 4, rate=0.2, seed=1)
    again = generate_mission(200, 20, 4, rate=0.2, seed=1)
    assert [t.arrival for t in mission.tasks] == [t.arrival for t in again.tasks]
    assert mission.tasks[-1].arrival > mission.tasks[0].arrival  # a stream, not a batch
    failing = mission.failing([(300.0, "robot_3"), (600.0, "robot_11")])
    for allocator in ("socm", "greedy", "ssi"):
        run = simulate(failing, allocator)
        assert run.completed == 200 and run.failed == 0 and run.lost == 0
        starts = {s["task"]: s["start"] for s in run.schedule}
        assert all(starts[t.id] >= t.arrival for t in mission.tasks)  # none before it came


@pytest.mark.slow
def test_failures_and_big_teams_at_the_edges():
    # every robot can do every task: after a failure the planner's lost work is won again
    mission = Mission.from_instance(generate_instance(6, 4, 1, seed=1))
    for allocator in ALLOCATORS:
        run = simulate(mission.failing([(19.0, "robot_3")]), allocator)
        assert (run.completed, run.lost) == (6, 0) and len(run.reassign_seconds) == 1
    # a failure after the robot is back home changes nothing
    calm = simulate(mission, "socm")
    late = simulate(mission.failing([(1e6, "robot_3")]), "socm")
    assert (late.makespan, late.travel) == (calm.makespan, calm.travel)
    # a failure at the very instant a task ends: the work counts, nothing is redone
    split = Mission.from_instance(MRTAInstance.from_dict(SPLIT))
    ends = simulate(split.failing([(60.0, "robot_0")]), "socm")  # task 1: 10 to 60
    assert ends.completed == 2 and ends.reassign_seconds == [] and ends.makespan == 90.0
    # a task four robots must do together (no cap on a coalition's size)
    four = {"Q": np.eye(4, dtype=int).tolist(),
            "R": [[0, 0, 0, 0], [1, 1, 1, 1], [1, 0, 0, 0], [0, 0, 0, 0]],
            "T_e": [0, 50, 50, 0],
            "T_t": [[0, 10, 20, 0], [10, 0, 10, 10], [20, 10, 0, 20], [0, 10, 20, 0]]}
    for allocator in ALLOCATORS:
        run = simulate(Mission.from_instance(MRTAInstance.from_dict(four)), allocator)
        assert run.completed == 2 and run.makespan == 140.0, allocator


def test_minimal_teams_of_robot_types_have_no_spare_member():
    from socm.planners._teams import minimal_teams

    need = {"a": 1.0, "b": 1.0}
    assert minimal_teams(need, [{"a": 1.0}, {"b": 1.0}, {"a": 1.0, "b": 1.0}, {"c": 1.0}]) \
        == [(2,), (0, 1)]
    # robot type 1 adds nothing type 0 lacks: no team holds both
    assert minimal_teams(need, [{"a": 1.0, "b": 1.0}, {"b": 1.0}]) == [(0,)]
    assert minimal_teams(need, [{"a": 0.5, "b": 1.0}]) == []  # a weight short of need
    assert minimal_teams({"a": 1.0, "b": 1.0, "c": 1.0},
                         [{"a": 1, "b": 1}, {"b": 1, "c": 1}, {"c": 1}, {"a": 1}]) == [
        (0, 1), (0, 2), (1, 3)]


def _eta(engine, name: str, place: int) -> float:
    """When a robot could be at ``place``: once at its own place, then the travel."""
    i = engine.index[name]
    return max(engine.now, engine.ready[i]) + engine.mission.travel_time(engine.place[i], place)


def _reference_key(engine, by_coverage: bool):
    """The best (task, team) key by brute force over every team of free robots."""
    from itertools import combinations

    free = [n for n in engine.names if engine.free[engine.index[n]]]
    best = None
    for task in engine.fleet.queue():
        spec = engine.spec[task.id]
        need = set(spec.requires)
        has = {n: {f for f in need if engine.fleet.robots[n].capabilities.get(f, 0) >= 1}
               for n in free}
        for size in range(1, len(need) + 1):
            teams = [t for t in combinations(free, size) if set().union(*(has[n] for n in t))
                     == need]
            if teams:
                break
        else:
            continue
        if by_coverage:  # the best coverage profile first
            def profile(t, has=has, need=need):
                return sorted(-len(has[n]) / len(need) for n in t)
            top = min(profile(t) for t in teams)
            teams = [t for t in teams if profile(t) == top]
        when = min(max(_eta(engine, n, spec.place) for n in t) for t in teams)
        key = (when, size, task.number) if by_coverage else (size, when, task.number)
        best = key if best is None or key < best else best
    return best


@pytest.mark.parametrize("allocator", ["socm-free", "greedy"])
def test_online_decisions_are_the_best_a_search_over_every_team_finds(allocator, monkeypatch):
    from socm.planners.online import SocmPlanner
    from socm.sim.engine import Engine
    from socm.sim.missions import generate_mission

    class SocmFree(SocmPlanner):  # socm's rule over free robots only (holds: below)
        ahead = False

    monkeypatch.setitem(ALLOCATORS, "socm-free", SocmFree)

    seen = []
    real = Engine.assign

    def checked(engine, fleet_task, robots):
        spec = engine.spec[fleet_task]
        when = max(_eta(engine, n, spec.place) for n in robots)
        number = engine.fleet.task(fleet_task).number
        key = (when, len(robots), number) if allocator == "socm-free" else \
            (len(robots), when, number)
        expected = _reference_key(engine, allocator == "socm-free")
        assert key[:2] == pytest.approx(expected[:2]) and key[2] == expected[2]
        seen.append(key)
        return real(engine, fleet_task, robots)

    monkeypatch.setattr(Engine, "assign", checked)
    for seed in range(3):
        mission = generate_mission(40, 7, 3, rate=0.05, seed=seed)
        run = simulate(mission.failing([(300.0, "robot_2")]), allocator)
        assert run.completed == 40
    assert len(seen) >= 120


def test_socm_holds_a_task_for_a_busy_robot_that_will_be_there_sooner():
    from socm.sim.simulate import SimRobot, SimTask

    # robot 0 at 0 does task 1 there (0 to 50); task 2 is 5 away: robot 0, free at 50,
    # is there at 55, robot 1 (free, 95 away) at 95
    robots = (SimRobot("robot_0", {"a": 1.0}, 0), SimRobot("robot_1", {"a": 1.0}, 3))
    tasks = (SimTask("task_1", 1, 50.0, {"a": 1.0}), SimTask("task_2", 2, 50.0, {"a": 1.0}))
    mission = Mission(robots, tasks, ("a",), coords=np.array([[0.0, 0], [0, 0], [5, 0],
                                                              [100, 0]]))
    held = simulate(mission, "socm")
    assert [(s["task"], s["robots"], s["start"]) for s in held.schedule] == [
        ("task_1", ["robot_0"], 0.0), ("task_2", ["robot_0"], 55.0)]
    assert held.makespan == 105.0 and held.travel == 5.0
    now = simulate(mission, "greedy")  # greedy sends the free robot
    assert now.schedule[1]["robots"] == ["robot_1"] and now.makespan == 145.0
    # the robot it was held for fails at 20: robot 1 sets out then, for task 2 (there at
    # 115, the sooner), and task 1 is held for it (at 165 + 5)
    failed = simulate(mission.failing([(20.0, "robot_0")]), "socm")
    assert [(s["task"], s["robots"], s["start"]) for s in failed.schedule] == [
        ("task_2", ["robot_1"], 115.0), ("task_1", ["robot_1"], 170.0)]
    assert (failed.completed, failed.lost, failed.makespan) == (2, 0, 220.0)


@pytest.mark.parametrize("allocator", ["socm", "ssi", "cbba"])
def test_tasks_of_no_duration_are_visits(allocator):
    from socm.sim.simulate import SimRobot, SimTask

    robots = (SimRobot("robot_0", {"a": 1.0}, 0), SimRobot("robot_1", {"a": 1.0}, 3))
    tasks = (SimTask("task_1", 1, 0.0, {"a": 1.0}), SimTask("task_2", 2, 0.0, {"a": 1.0}))
    mission = Mission(robots, tasks, ("a",), coords=np.array([[0.0, 0], [0, 0], [5, 0],
                                                              [100, 0]]))
    r = simulate(mission, allocator)  # robot 0 does both on its way: there at 0, then 5
    assert [(s["robots"], s["start"]) for s in r.schedule] == [(["robot_0"], 0.0),
                                                               (["robot_0"], 5.0)]
    assert (r.completed, r.makespan, r.travel) == (2, 5.0, 5.0)


def test_a_battery_sends_robots_to_charge_by_the_rule():
    from socm.sim.simulate import Battery

    split = Mission.from_instance(MRTAInstance.from_dict(SPLIT))
    # robot 1 ends task 2 at 70 with 1 - 0.2 - 0.5 = 0.3 of a charge: enough
    calm = simulate(split.charging(Battery(100, 100, 50, reserve=0.2)), "socm")
    assert (calm.makespan, calm.charges) == (90.0, 0)
    # below a reserve of 0.35: to the charger (20 s, 0.1 left), 45 s to charge, at 135
    low = simulate(split.charging(Battery(100, 100, 50, reserve=0.35)), "socm")
    assert (low.makespan, low.charges, low.travel) == (135.0, 1, 60.0)  # 30 + 20 + 10
    # one robot, two tasks: after task 1 (at 10, 0.4 left) task 2 needs 0.1 + 0.5 + 0.2:
    # it charges first (back 10 s, 35 s to charge), starts task 2 at 125, back at 195
    one = on_a_line([[0], [1], [1], [0]], [[1]], [0, 50, 50, 0], [0, 10, 20, 0])
    detour = simulate(Mission.from_instance(MRTAInstance.from_dict(one)).charging(
        Battery(100, 100, 50, reserve=0.0)), "greedy")
    assert [(s["task"], s["start"]) for s in detour.schedule] == [("task_1", 10.0),
                                                                   ("task_2", 125.0)]
    assert (detour.makespan, detour.charges) == (195.0, 1)
    for bad in ({"range": 0}, {"work": -1}, {"reserve": 1.0}, {"charge": float("inf")},
                {"range": 1e-310}, {"charge": 1e308}, {"work": True}):
        with pytest.raises(InputError) as err:
            Battery(**{"range": 1, "work": 1, "charge": 1, **bad})
        assert err.value.code == "out_of_range" and err.value.loc[0] == "battery"
    with pytest.raises(InputError) as err:
        split.charging(Battery(1, 1, 1, charger=9))
    assert err.value.loc == ("battery", "charger")


def test_a_robot_sent_ahead_charges_first_when_the_rule_says_so():
    from socm.sim.simulate import Battery, SimRobot, SimTask

    # a robot at the charger, tasks 40 east and 40 west: after the first (0.55 left) the
    # second needs 0.8 + 0.4 + 0.05; by the charger (at 130, 8.5 s to charge) it starts at
    # 178.5, whether it set out when told (online) or was sent ahead by its plan
    tasks = (SimTask("task_1", 1, 50.0, {"a": 1.0}), SimTask("task_2", 2, 50.0, {"a": 1.0}))
    mission = Mission((SimRobot("robot_0", {"a": 1.0}),), tasks, ("a",),
                      coords=np.array([[0.0, 0], [40, 0], [-40, 0]]),
                      battery=Battery(100, 1000, 10))
    for allocator in ("socm", "greedy", "ssi", "cbba"):
        run = simulate(mission, allocator)
        assert (run.makespan, run.charges, run.travel) == (228.5, 1, 120.0), allocator


def test_a_long_mission_on_batteries_completes_and_charges():
    from socm.sim.missions import generate_mission
    from socm.sim.simulate import Battery

    mission = generate_mission(150, 12, 3, rate=0.1, seed=4).charging(Battery(600, 400, 120))
    for allocator in ("socm", "greedy", "ssi"):
        run = simulate(mission, allocator)
        assert run.completed == 150 and run.charges > 10, allocator
    # without the rule's reserve the same robots charge only when they must
    eager = simulate(mission, "socm").charges
    lazy = simulate(mission.charging(Battery(600, 400, 120, reserve=0.0)), "socm").charges
    assert lazy < eager


def test_arrivals_from_a_rate_or_a_file_and_failures_at_a_rate(tmp_path):
    from socm.io.mrta import read_arrivals

    mission = Mission.from_instance(generate_instance(6, 2, 2, seed=3))
    stream = mission.arriving_at_rate(0.01, seed=1)
    arrivals = [t.arrival for t in stream.tasks]
    assert arrivals == sorted(arrivals) and arrivals[0] > 0
    assert arrivals == [t.arrival for t in mission.arriving_at_rate(0.01, seed=1).tasks]
    run = simulate(stream, "socm")
    starts = {s["task"]: s["start"] for s in run.schedule}
    assert run.completed == 6 and all(starts[t.id] >= t.arrival for t in stream.tasks)
    with pytest.raises(InputError) as err:
        simulate(stream, "milp")
    assert err.value.code == "invalid_choice"
    path = tmp_path / "arrivals.yaml"
    path.write_text("task_2: 40\ntask_5: 7.5\n")
    assert read_arrivals(path, 6) == [0, 40, 0, 0, 7.5, 0]
    path.write_text("[1, 2, 3, 4, 5, 6]\n")
    assert read_arrivals(path, 6) == [1, 2, 3, 4, 5, 6]
    for text, code, where in (("[1, 2]", "invalid_input", ()),
                              ("task_7: 1", "not_found", ("task_7",)),
                              ("task_1: -1", "out_of_range", ("task_1",)),
                              ("task_1: true", "out_of_range", ("task_1",)),
                              ("just text", "wrong_type", ())):
        path.write_text(text)
        with pytest.raises(InputError) as err:
            read_arrivals(path, 6)
        assert (err.value.code, err.value.loc, err.value.source) == (code, where, str(path))
    huge = "9" * 5000
    for name, text in (("big.json", f"[1, 2, 3, 4, 5, {huge}]"),
                       ("big.yaml", f"task_1: {huge}")):
        (tmp_path / name).write_text(text)
        with pytest.raises(InputError) as err:
            read_arrivals(tmp_path / name, 6)
        assert err.value.code == "too_large" and "5,000 digits" in str(err.value)
    path.write_text(json.dumps({"task_\u001b[31mred": 1}))
    with pytest.raises(InputError) as err:
        read_arrivals(path, 6)
    assert err.value.code == "not_found" and "\x1b" not in str(err.value)
    failing = mission.failing_at_rate(1e-3, seed=2)
    assert len(failing.failures) == 2 and failing.failures == \
        mission.failing_at_rate(1e-3, seed=2).failures
    doomed = simulate(mission.failing_at_rate(1e6), "greedy")  # everyone fails at once
    assert doomed.completed == 0 and doomed.failed == 6 and len(doomed.down) == 2


def test_progress_is_told_of_every_task_done():
    mission = Mission.from_instance(generate_instance(6, 2, 2, seed=3))
    told = []
    simulate(mission, "socm", progress=lambda done, total: told.append((done, total)))
    assert told == [(k, 6) for k in range(1, 7)]


def test_socm_simulate_takes_arrivals_failures_and_batteries(capsys, tmp_path):
    from cli_helpers import error_line, run

    from socm.io.mrta import write_instance

    path = tmp_path / "instance.json"
    write_instance(generate_instance(8, 3, 3, seed=1), path)
    code, out, _ = run(capsys, "simulate", path, "--rate", "0.05", "--fail-rate", "1e-4",
                       "--battery", "500,300,100", "--json")
    answer = _strict(out)
    assert code == 0 and answer["charges"] >= 1 and answer["completed"] + \
        answer["failed"] == 8
    arrivals = tmp_path / "arrivals.json"
    arrivals.write_text(json.dumps({"task_3": 500}))
    code, out, _ = run(capsys, "simulate", path, "--arrivals", arrivals, "--json")
    assert code == 0 and _strict(out)["wait_mean"] >= 0
    for args, where in ((["--arrivals", arrivals, "--rate", "1"], "--arrivals"),
                        (["--planner", "milp", "--rate", "1"], "--planner"),
                        (["--quick"], "--quick"),
                        (["--battery", "1,2"], "--battery"),
                        (["--battery", "1,0,3"], "--battery"),
                        (["--rate", "-1"], "--rate")):
        code, out, err = run(capsys, "simulate", path, *args)
        assert code == 2 and out == "" and where in error_line(err)
    arrivals.write_text(json.dumps({"task_30": 5}))
    code, out, err = run(capsys, "simulate", path, "--arrivals", arrivals)
    assert code == 2 and out == "" and "task_30" in error_line(err)


def test_a_task_arriving_as_its_predecessor_ends_is_released_once():
    # task 2 follows task 1, which ends at 60, and arrives at 60 itself
    line = on_a_line([[0], [1], [1], [0]], [[1]], [0, 50, 50, 0], [0, 10, 10, 0],
                     precedence=[[1, 2]])
    mission = Mission.from_instance(MRTAInstance.from_dict(line)).arriving([0.0, 60.0])
    for allocator in ("socm", "greedy", "ssi", "cbba"):
        run = simulate(mission, allocator)
        assert [(s["task"], s["start"]) for s in run.schedule] == [("task_1", 10.0),
                                                                   ("task_2", 60.0)]


@pytest.mark.slow
def test_socm_simulate_bench_writes_its_tables_and_plots(capsys, tmp_path):
    from cli_helpers import error_line, run

    out_dir = tmp_path / "bench"
    code, out, _ = run(capsys, "simulate", "bench", "--quick", "-o", out_dir, "--json")
    result = _strict(out)
    assert code == 0 and sorted(p.name for p in out_dir.iterdir()) == [
        "simulate.json", "simulate.md", "simulate_dynamic.png", "simulate_static.png"]
    assert _strict((out_dir / "simulate.json").read_text())["static"] == result["static"]
    allocators = {row["allocator"] for row in result["static"]}
    assert allocators == set(ALLOCATORS)
    for row in result["static"]:
        assert row["gap_mean"] >= -1e-9 and row["gap_max"] >= row["gap_mean"] - 1e-12
        if row["allocator"] == "milp":
            assert row["proven"] == row["instances"] == 3 and row["gap_max"] == 0
    for row in result["dynamic"]["runs"]:
        assert (row["completed"], row["lost"]) == (result["dynamic"]["tasks"], 0)
    assert {row["allocator"] for row in result["scale"]["runs"]} == {"socm", "greedy"}
    text = (out_dir / "simulate.md").read_text()
    assert "| 8/3/3 | `milp` | 0.0% | 0.0% | 3 of 3 (proven optimal: 3 of 3)" in text
    assert "**3 instances per size are too few to rank the allocators**" in text
    code, out, err = run(capsys, "simulate", "bench", "--fail", "robot_0@1")
    assert code == 2 and out == "" and "--fail" in error_line(err)
