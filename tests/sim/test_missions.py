"""Static MRTA instances: the Sadcher file format, the generator, the replay of routes,
and the exact MILP optimum on hand-made instances with known answers."""

from __future__ import annotations

import json

import numpy as np
import pytest

from socm.core.errors import InputError
from socm.io.generate import generate_instance
from socm.io.mrta import MRTAInstance, read_instance, write_instance
from socm.planners.milp import solve_milp
from socm.sim.missions import replay_routes


def on_a_line(R, Q, T_e, xs, precedence=None) -> dict:
    """An instance whose places lie on a line at ``xs`` (travel time = distance)."""
    locations = [[float(x), 0.0] for x in xs]
    T_t = [[abs(a - b) for b in xs] for a in xs]
    return {"Q": Q, "R": R, "T_e": T_e, "T_t": T_t, "task_locations": locations,
            "precedence_constraints": precedence}


# robot 0 has skill A, robot 1 skill B; the depots at 0, tasks at 10 and 20
SPLIT = on_a_line([[0, 0], [1, 0], [0, 1], [0, 0]], [[1, 0], [0, 1]], [0, 50, 50, 0],
                  [0, 10, 20, 0])


def test_the_optimum_of_hand_made_instances():
    # each robot its own task: 0 -> 20, 50 s, back: 90 (the other is back at 70)
    split = solve_milp(MRTAInstance.from_dict(SPLIT))
    assert (split.status, split.makespan, split.routes) == ("optimal", 90.0, [[1], [2]])
    # both tasks need both skills: the two go together, 10 + 50 + 10 + 50 + 20 = 140
    both = on_a_line([[0, 0], [1, 1], [1, 1], [0, 0]], [[1, 0], [0, 1]], [0, 50, 50, 0],
                     [0, 10, 20, 0])
    together = solve_milp(MRTAInstance.from_dict(both))
    assert together.makespan == 140.0 and together.routes[0] == together.routes[1]
    # task 2 before task 1: robot 0 waits at 10 until 70, works to 120, is back at 130
    ordered = solve_milp(MRTAInstance.from_dict({**SPLIT, "precedence_constraints": [[2, 1]]}))
    assert ordered.makespan == 130.0 and ordered.starts == {1: 70.0, 2: 20.0}
    # a redundant member is not allowed: robot 2 (skill A too) may not join robot 0
    spare = on_a_line([[0, 0], [1, 1], [0, 0]], [[1, 0], [0, 1], [1, 0]], [0, 50, 0],
                      [0, 10, 0])
    team = solve_milp(MRTAInstance.from_dict(spare))
    assert team.makespan == 70.0 and [1] in team.routes and team.routes.count([1]) == 2


@pytest.mark.parametrize("size", [(6, 2, 2), (8, 3, 3)])
def test_milp_schedules_replay_to_their_makespan_and_form_valid_coalitions(size):
    for seed in range(3):
        instance = generate_instance(*size, seed=seed)
        result = solve_milp(instance, time_limit=60)
        assert result.status == "optimal"
        replayed = replay_routes(instance, result.routes)
        assert replayed.makespan == pytest.approx(result.makespan, abs=1e-6)
        for t in range(1, instance.n_tasks + 1):
            team = [k for k, route in enumerate(result.routes) if t in route]
            need = instance.R[t]
            have = instance.Q[team] & need
            assert (have.any(axis=0) == need).all()          # the skills are there
            for i in range(len(team)):                       # and nobody is spare
                others = np.delete(have, i, axis=0).any(axis=0)
                assert (have[i] & ~others).any()


def test_the_optimum_is_no_worse_than_any_serial_schedule():
    instance = generate_instance(6, 2, 2, seed=4)
    best = solve_milp(instance).makespan
    # a team per task, each member adding a skill no earlier one has, tasks in order
    routes = [[] for _ in range(instance.n_robots)]
    for t in range(1, instance.n_tasks + 1):
        covered = np.zeros(instance.Q.shape[1], bool)
        for k in range(instance.n_robots):
            gain = instance.Q[k] & instance.R[t] & ~covered
            if gain.any():
                routes[k].append(t)
                covered |= gain
    assert replay_routes(instance, routes).makespan >= best


def test_the_generator_draws_what_the_benchmark_draws():
    a = generate_instance(10, 3, 3, seed=7, precedence=4)
    b = generate_instance(10, 3, 3, seed=7, precedence=4)
    assert json.dumps(a.to_dict()) == json.dumps(b.to_dict())  # seeded: the same bytes
    assert a.Q.any(axis=1).all() and a.Q.any(axis=0).all()
    assert a.R[1:-1].any(axis=1).all() and not a.R[[0, -1]].any()
    assert ((a.T_e[1:-1] >= 50) & (a.T_e[1:-1] < 100)).all() and a.T_e[0] == a.T_e[-1] == 0
    d = np.linalg.norm(a.locations[:, None] - a.locations[None], axis=2)
    assert np.array_equal(a.T_t, np.round(d)) and (a.locations < 100).all()
    assert len(a.precedence) == 4 and all(x < y for x, y in a.precedence)
    assert a.robots[0] == "robot_0" and a.skills[-1] == "skill_2"


def test_the_file_format_round_trips_and_names_default(tmp_path):
    path = tmp_path / "instance.json"
    instance = generate_instance(5, 2, 3, seed=1, precedence=2)
    write_instance(instance, path)
    again = read_instance(path)
    assert json.dumps(again.to_dict()) == json.dumps(instance.to_dict())
    plain = {k: v for k, v in instance.to_dict().items() if k not in ("robots", "skills")}
    bare = MRTAInstance.from_dict({**plain, "precedence_constraints": None})
    assert bare.robots == ("robot_0", "robot_1") and bare.precedence == ()
    named = MRTAInstance.from_dict({**plain, "robots": ["Ada", "Bo"]})
    assert named.robots == ("Ada", "Bo")


@pytest.mark.parametrize(("change", "code", "loc"), [
    ({"Q": [[1, 0], [0]]}, "invalid_input", ("Q", 1)),
    ({"Q": [[1, 0], [0, True]]}, "wrong_type", ("Q", 1, 1)),
    ({"R": [[0, 0], [2, 0], [0, 1], [0, 0]]}, "out_of_range", ("R", 1, 0)),
    ({"R": [[1, 0], [1, 0], [0, 1], [0, 0]]}, "invalid_input", ("R", 0)),
    ({"R": [[0, 0], [0, 0], [0, 1], [0, 0]]}, "empty", ("R", 1)),
    ({"Q": [[1, 0], [1, 0]]}, "invalid_input", ("Q",)),
    ({"T_e": [0, 50, 0, 0]}, "out_of_range", ("T_e", 2)),
    ({"T_e": [0, 50, 50]}, "invalid_input", ("T_e",)),
    ({"T_t": [[0, -1, 0, 0]] * 4}, "out_of_range", ("T_t", 0, 1)),
    ({"T_t": [[0, 1], [1, 0]]}, "invalid_input", ("T_t",)),
    ({"T_t": "far"}, "wrong_type", ("T_t",)),
    ({"precedence_constraints": [[1, 3]]}, "out_of_range", ("precedence_constraints", 0)),
    ({"precedence_constraints": [[1, 2], [2, 1]]}, "invalid_input",
     ("precedence_constraints",)),
    ({"precedence_constraints": [[1, True]]}, "wrong_type", ("precedence_constraints", 0)),
    ({"robots": ["a", "a"]}, "duplicate_name", ("robots",)),
    ({"robots": ["a\nb", "c"]}, "invalid_name", ("robots", 0)),
    ({"skills": ["weld", "lift,carry"]}, "invalid_name", ("skills", 1)),
    ({"skills": ["a=1", "b"]}, "invalid_name", ("skills", 0)),
    ({"extra": 1}, "unknown_field", ("extra",)),
    ({"T_e": [0, 10**400, 50, 0]}, "out_of_range", ("T_e",)),
    ({"T_e": [0, 1e19, 50, 0]}, "out_of_range", ("T_e", 1)),
])
def test_a_bad_instance_is_one_error_with_a_code_and_a_place(change, code, loc):
    with pytest.raises(InputError) as caught:
        MRTAInstance.from_dict({**SPLIT, **change})
    assert caught.value.code == code and caught.value.loc == loc, caught.value


def test_a_bad_file_names_itself(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({**SPLIT, "T_e": [0, -5, 50, 0]}))
    with pytest.raises(InputError) as caught:
        read_instance(path)
    assert str(path) in str(caught.value) and caught.value.code == "out_of_range"


def test_replay_refuses_routes_that_cannot_be_run():
    instance = MRTAInstance.from_dict(SPLIT)
    assert replay_routes(instance, [[1], [2]]).makespan == 90.0
    for routes, words in (([[1], []], "no robot visits task 2"), ([[1, 1], [2]], "each once"),
                          ([[1, 2], [2, 1]], "circle"), ([[2], [1]], "lack a skill"),
                          ([None, [1, 2]], "a list of tasks"), ([["1"], [2]], "numbers")):
        with pytest.raises(InputError, match=words):
            replay_routes(instance, routes)
