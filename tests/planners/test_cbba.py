"""Tests of socm.planners.cbba: hand-worked cases, the paper's sequential-greedy
equivalence, and properties of random instances."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from socm.planners.cbba import CBBAResult, cbba

D = 0.95  # the default discount


def on_a_line(*positions: float) -> np.ndarray:
    """Travel times between places at these positions on a line (speed 1)."""
    x = np.asarray(positions, dtype=float)
    return np.abs(x[:, None] - x)


def chain(n: int) -> np.ndarray:
    """The line communication graph 0 - 1 - ... - n-1."""
    g = np.zeros((n, n), dtype=bool)
    g[np.arange(n - 1), np.arange(1, n)] = g[np.arange(1, n), np.arange(n - 1)] = True
    return g


def timeline(path, place, duration, group, start_place, start_time, travel):
    """Start and finish of each item, written out step by step."""
    starts, finishes = [], []
    here, t, last = start_place, start_time, None
    for j in path:
        if last is not None and group[j] == group[last]:
            starts.append(starts[-1])  # the same visit: no trip, no second duration
        else:
            starts.append(t + travel[here, place[j]])
            t = starts[-1] + duration[j]
            here = place[j]
        finishes.append(t)
        last = j
    return starts, finishes


def assert_consistent(r: CBBAResult, kw: dict) -> None:
    """Conflict-free, winners match the paths, the mask holds, arrivals are right."""
    capable = np.asarray(kw["capable"], dtype=bool)
    n_agents, n_items = capable.shape
    owner = np.full(n_items, -1)
    for i, path in enumerate(r.paths):
        for j in path:
            assert owner[j] == -1, f"item {j} in two paths"
            owner[j] = i
            assert capable[i, j], f"agent {i} is not capable of item {j}"
    np.testing.assert_array_equal(r.winners, owner)
    assert (r.bids[owner >= 0] > 0).all() and (r.bids[owner < 0] == 0).all()
    if kw.get("max_bundle") is not None:
        assert max(map(len, r.paths), default=0) <= kw["max_bundle"]
    for i, path in enumerate(r.paths):
        starts, _ = timeline(path, kw["item_place"], kw["item_duration"], kw["item_group"],
                             kw["agent_place"][i], kw["agent_time"][i], np.asarray(kw["travel"]))
        np.testing.assert_allclose(r.arrivals[i], starts, rtol=0, atol=1e-12)


def random_instance(rng, n_agents, n_tasks, n_places, *, roles=3, metric=True, p=0.7):
    """Tasks at random places with 1..roles roles (items) each; durations and travel floats."""
    points = rng.uniform(0, 10, (n_places, 2))
    travel = (np.linalg.norm(points[:, None] - points, axis=2) if metric
              else rng.uniform(0, 10, (n_places, n_places)))
    task = np.repeat(np.arange(n_tasks), rng.integers(1, roles + 1, n_tasks))
    place, duration = rng.integers(0, n_places, n_tasks), rng.uniform(0.5, 3, n_tasks)
    return dict(capable=rng.random((n_agents, len(task))) < p, item_place=place[task],
                item_duration=duration[task], item_group=task,
                agent_place=rng.integers(0, n_places, n_agents),
                agent_time=rng.uniform(0, 5, n_agents), travel=travel)


# -- hand-worked cases -------------------------------------------------------------------
def test_one_agent_visits_the_nearer_item_first():
    # places 0, 1, 2 on a line; the agent at 0 at time 0; item 0 at 2, item 1 at 1
    r = cbba([[True, True]], [2, 1], [1.0, 1.0], [0, 1], [0], [0.0], on_a_line(0, 1, 2),
             time_scale=1.0)
    assert r.paths == [[1, 0]]
    assert r.arrivals == [[1.0, 3.0]]  # 1 to reach item 1, its 1 of work, 1 on to item 0
    np.testing.assert_array_equal(r.winners, [0, 0])
    # item 1 first (finish 2 beats 3); then item 0 at the end (finish 4) beats in front
    # (finish 3 but item 1 then finishes at 5: 0.95^3 + 0.95^5 - 0.95^2 < 0.95^4)
    np.testing.assert_allclose(r.bids, [D**4, D**2], rtol=1e-12)
    assert r.converged and r.rounds == 2  # a round to bid, a quiet one to confirm


def test_two_agents_at_opposite_ends_each_win_the_near_item():
    # places 0..3 on a line; agents at 0 and 3; item 0 at 2 (near agent 1), item 1 at 1
    r = cbba(np.ones((2, 2), dtype=bool), [2, 1], [1.0, 1.0], [0, 1], [0, 3], [0.0, 0.0],
             on_a_line(0, 1, 2, 3), time_scale=1.0)
    assert r.paths == [[1], [0]]
    assert r.arrivals == [[1.0], [1.0]]
    np.testing.assert_array_equal(r.winners, [1, 0])
    np.testing.assert_allclose(r.bids, [D**2, D**2], rtol=1e-12)


def test_an_item_nobody_can_do_has_no_winner():
    capable = [[True, False, True], [True, False, False]]
    r = cbba(capable, [1, 1, 2], [1.0, 1.0, 1.0], [0, 1, 2], [0, 0], [0.0, 0.0],
             on_a_line(0, 1, 2))
    assert r.winners[1] == -1 and r.bids[1] == 0
    assert all(1 not in path for path in r.paths)
    assert (r.winners[[0, 2]] >= 0).all()


def test_the_capability_mask_decides_between_equal_agents():
    # both agents at place 0; only agent 1 may take item 0, only agent 0 item 1
    r = cbba([[False, True], [True, False]], [1, 1], [2.0, 2.0], [0, 1], [0, 0], [0.0, 0.0],
             on_a_line(0, 1))
    np.testing.assert_array_equal(r.winners, [1, 0])


def test_roles_of_one_group_cost_one_trip_and_one_duration():
    # items 0, 1: two roles of one task at place 1 (duration 2); item 2 alone at place 3
    travel = on_a_line(0, 1, 2, 3)
    r = cbba([[True, True, True]], [1, 1, 3], [2.0, 2.0, 1.0], [7, 7, 8], [0], [0.0], travel,
             time_scale=1.0)
    assert sorted(r.paths[0][:2]) == [0, 1] and r.paths[0][2] == 2
    assert r.arrivals == [[1.0, 1.0, 5.0]]  # both roles start at 1; leave at 3, 2 on to 3
    # a second role is worth its full score but bids no more than the first (bid warping)
    np.testing.assert_allclose(sorted(r.bids[:2]), [D**3, D**3], rtol=1e-12)
    # the same items as two tasks at the same place: the second waits for the first
    r = cbba([[True, True, True]], [1, 1, 3], [2.0, 2.0, 1.0], [7, 9, 8], [0], [0.0], travel,
             time_scale=1.0)
    assert r.arrivals == [[1.0, 3.0, 7.0]]


def test_items_of_no_duration_are_visits():
    r = cbba([[True, True]], [2, 1], [0.0, 0.0], [0, 1], [0], [0.0], on_a_line(0, 1, 2))
    assert r.paths == [[1, 0]] and r.arrivals == [[1.0, 2.0]]  # the near one, then on
    # nothing takes time at all: the default scale cannot come from durations or travel
    r = cbba([[True]], [0], [0.0], [0], [0], [0.0], on_a_line(0))
    assert r.paths == [[0]] and r.arrivals == [[0.0]] and r.bids[0] > 0


def test_roles_of_one_task_can_go_to_different_agents_unsynchronised():
    # one role each: agent 1 arrives later than agent 0, and CBBA leaves it so
    r = cbba([[True, False], [False, True]], [1, 1], [1.0, 1.0], [4, 4], [0, 2], [0.0, 3.0],
             on_a_line(0, 1, 3))
    assert r.paths == [[0], [1]]
    assert r.arrivals == [[1.0], [5.0]]


def test_max_bundle_is_respected():
    r = cbba(np.ones((1, 3), dtype=bool), [1, 2, 3], [1.0, 1.0, 1.0], [0, 1, 2], [0], [0.0],
             on_a_line(0, 1, 2, 3), max_bundle=2)
    assert r.paths == [[0, 1]]
    np.testing.assert_array_equal(r.winners, [0, 0, -1])
    rng = np.random.default_rng(3)
    for _ in range(20):
        kw = random_instance(rng, 4, 6, 5) | {"max_bundle": 2}
        r = cbba(**kw)
        assert_consistent(r, kw)
        assert r.converged
    assert cbba(**(kw | {"max_bundle": 0})).paths == [[]] * 4


def test_an_empty_problem():
    r = cbba(np.zeros((2, 0), dtype=bool), [], [], [], [0, 0], [0.0, 1.0], [[0.0]])
    assert r.paths == [[], []] and r.arrivals == [[], []] and r.rounds == 0
    assert r.winners.shape == (0,) and r.converged


# -- the communication graph ---------------------------------------------------------------
def test_a_line_graph_reaches_the_fully_connected_assignment():
    # four agents spread along a line, an item just past each: each agent's own item is
    # its best by far, so every graph must end with agent i holding item i
    travel = on_a_line(0, 1, 10, 11, 20, 21, 30, 31)
    kw = dict(capable=np.ones((4, 4), dtype=bool), item_place=[1, 3, 5, 7],
              item_duration=[1.0] * 4, item_group=[0, 1, 2, 3], agent_place=[0, 2, 4, 6],
              agent_time=[0.0] * 4, travel=travel)
    full, line = cbba(**kw), cbba(**kw, neighbours=chain(4))
    assert full.paths == line.paths == [[0], [1], [2], [3]]
    assert full.arrivals == line.arrivals == [[1.0]] * 4
    # fully connected: a round of bids, a quiet round (the diameter) to confirm. On the
    # line, agent 0's round-1 claim on item 3 (it claims all four) stands until agent 3's
    # bid has come three hops, in round 3; then three quiet rounds (the diameter)
    assert full.converged and full.rounds == 2
    assert line.converged and line.rounds == 3 + 3


def test_the_graph_does_not_change_the_assignment():
    # with distinct bids CBBA converges to the same assignment on any connected graph
    rng = np.random.default_rng(11)
    for trial in range(40):
        kw = random_instance(rng, 5, 5, 6, metric=trial % 2 == 0)
        kw["max_bundle"] = [None, 2][trial % 2]
        full = cbba(**kw)
        star = np.zeros((5, 5), dtype=bool)
        star[0, 1:] = star[1:, 0] = True
        for graph in (chain(5), star):
            other = cbba(**kw, neighbours=graph)
            assert other.converged
            assert other.paths == full.paths
            np.testing.assert_allclose(other.bids, full.bids, rtol=0, atol=0)


def sequential_greedy(kw, discount, time_scale):
    """The centralised sequential greedy assignment, brute force: repeatedly give the
    (agent, item) of the largest bid, at the position of the largest gain in path score, a
    bid being that gain capped at the agent's previous bid (ties: the lower agent, then
    the larger gain, then the lower item). CBBA converges to this (paper, Section IV)."""
    capable = np.asarray(kw["capable"])
    n_agents, n_items = capable.shape
    t0 = min(kw["agent_time"])

    def score(i, path):
        _, finishes = timeline(path, kw["item_place"], kw["item_duration"], kw["item_group"],
                               kw["agent_place"][i], kw["agent_time"][i], kw["travel"])
        return sum(discount ** ((f - t0) / time_scale) for f in finishes)

    paths, caps, taken = [[] for _ in range(n_agents)], [np.inf] * n_agents, set()
    while True:
        best = None
        for i in range(n_agents):
            if kw.get("max_bundle") is not None and len(paths[i]) >= kw["max_bundle"]:
                continue
            base = score(i, paths[i])
            for j in range(n_items):
                if j in taken or not capable[i, j]:
                    continue
                tries = [paths[i][:n] + [j] + paths[i][n:] for n in range(len(paths[i]) + 1)]
                gains = [score(i, new) - base for new in tries]
                n = int(np.argmax(gains))
                key = (min(gains[n], caps[i]), -i, gains[n], -j)
                if best is None or key > best[0]:
                    best = (key, i, tries[n], j)
        if best is None:
            return paths
        (bid, *_), i, paths[i], j = best
        caps[i] = bid
        taken.add(j)


def test_cbba_agrees_with_sequential_greedy():
    rng = np.random.default_rng(5)
    for trial in range(30):
        kw = random_instance(rng, 4, 5, 5, roles=1, metric=trial % 3 > 0)
        kw["max_bundle"] = [None, 2, 3][trial % 3]
        r = cbba(**kw, time_scale=2.5, neighbours=chain(4) if trial % 2 else None)
        assert r.converged
        assert r.paths == sequential_greedy(kw, D, 2.5)


# -- general properties -------------------------------------------------------------------
def test_the_same_inputs_give_the_same_result():
    kw = random_instance(np.random.default_rng(1), 6, 8, 6)
    a, b = cbba(**kw, neighbours=chain(6)), cbba(**kw, neighbours=chain(6))
    assert a.paths == b.paths and a.arrivals == b.arrivals and a.rounds == b.rounds
    np.testing.assert_array_equal(a.winners, b.winners)
    np.testing.assert_array_equal(a.bids, b.bids)


def test_shifting_the_clock_shifts_the_arrivals_only():
    kw = random_instance(np.random.default_rng(2), 4, 6, 5)
    a = cbba(**kw, time_scale=2.0)
    b = cbba(**(kw | {"agent_time": kw["agent_time"] + 1000.0}), time_scale=2.0)
    assert a.paths == b.paths
    for x, y in zip(a.arrivals, b.arrivals, strict=True):
        np.testing.assert_allclose(np.add(x, 1000.0), y, rtol=0, atol=1e-9)


def test_the_default_time_scale_is_mean_duration_plus_mean_travel():
    kw = random_instance(np.random.default_rng(4), 3, 4, 4)
    used = np.unique(np.concatenate((kw["item_place"], kw["agent_place"])))
    hops = kw["travel"][np.ix_(used, used)][~np.eye(len(used), dtype=bool)]
    scale = kw["item_duration"].mean() + hops.mean()
    np.testing.assert_array_equal(cbba(**kw).bids, cbba(**kw, time_scale=scale).bids)


def test_random_instances_are_conflict_free():
    rng = np.random.default_rng(0)
    for trial in range(60):
        kw = random_instance(rng, 1 + trial % 6, 1 + trial % 7, 1 + trial % 5,
                             metric=trial % 2 == 0)
        r = cbba(**kw)
        assert_consistent(r, kw)
        assert r.converged
        np.testing.assert_array_equal(r.winners >= 0, kw["capable"].any(axis=0))


def test_out_of_rounds_still_gives_a_conflict_free_assignment():
    kw = random_instance(np.random.default_rng(6), 5, 8, 5, p=1.0)
    # after one round on a line, agents two hops apart have not heard of each other's bids
    r = cbba(**kw, max_rounds=1, neighbours=chain(5))
    assert not r.converged and r.rounds == 1
    assert_consistent(r, kw)


@st.composite
def instances(draw):
    n_agents = draw(st.integers(1, 5))
    n_places = draw(st.integers(1, 4))
    n_tasks = draw(st.integers(0, 4))
    task = draw(st.lists(st.integers(0, max(n_tasks - 1, 0)), min_size=n_tasks,
                         max_size=2 * n_tasks)) if n_tasks else []
    task = np.asarray(sorted(task), dtype=np.int64)
    place = np.asarray(draw(st.lists(st.integers(0, n_places - 1), min_size=n_tasks,
                                     max_size=n_tasks)), dtype=np.int64)
    duration = np.asarray(draw(st.lists(st.sampled_from([0.5, 1.0, 2.0]), min_size=n_tasks,
                                        max_size=n_tasks)))
    travel = np.asarray(draw(st.lists(st.sampled_from([0.0, 1.0, 1.5, 4.0]),
                                      min_size=n_places**2, max_size=n_places**2)))
    capable = draw(st.lists(st.booleans(), min_size=n_agents * len(task),
                            max_size=n_agents * len(task)))
    parents = [draw(st.integers(0, i - 1)) for i in range(1, n_agents)]
    graph = np.zeros((n_agents, n_agents), dtype=bool)
    for i, parent in enumerate(parents, start=1):  # a random tree: connected
        graph[i, parent] = graph[parent, i] = True
    return dict(capable=np.reshape(capable, (n_agents, len(task))).astype(bool),
                item_place=place[task] if len(task) else task,
                item_duration=duration[task] if len(task) else np.zeros(0),
                item_group=task,
                agent_place=np.asarray(draw(st.lists(st.integers(0, n_places - 1),
                                                     min_size=n_agents, max_size=n_agents))),
                agent_time=np.asarray(draw(st.lists(st.sampled_from([0.0, 0.5, 3.0]),
                                                    min_size=n_agents, max_size=n_agents))),
                travel=travel.reshape(n_places, n_places),
                neighbours=graph if draw(st.booleans()) else None,
                max_bundle=draw(st.one_of(st.none(), st.integers(1, 3))))


@pytest.mark.slow
@settings(max_examples=200, deadline=None)
@given(instances())
def test_property_conflict_free_masked_and_complete(kw):
    r = cbba(**kw)
    assert r.converged
    assert_consistent(r, kw)
    if kw["max_bundle"] is None:  # with room to spare, every item someone can do is done
        np.testing.assert_array_equal(r.winners >= 0, kw["capable"].any(axis=0))


# -- bad arguments -------------------------------------------------------------------------
GOOD = dict(capable=np.ones((2, 2), dtype=bool), item_place=[1, 2], item_duration=[1.0, 1.0],
            item_group=[0, 1], agent_place=[0, 2], agent_time=[0.0, 0.0],
            travel=on_a_line(0, 1, 2))


@pytest.mark.parametrize(("change", "name"), [
    ({"capable": np.ones(2, dtype=bool)}, "capable"),
    ({"capable": [[1, 2], [0, 1]]}, "capable"),
    ({"item_place": [1]}, "item_place"),
    ({"item_place": [1, 3]}, "item_place"),
    ({"item_place": [1.0, 2.0]}, "item_place"),
    ({"item_duration": [1.0, -1.0]}, "item_duration"),
    ({"item_duration": [1.0, np.nan]}, "item_duration"),
    ({"item_group": [0, 1, 2]}, "item_group"),
    ({"item_group": [0, 0]}, "item_group"),  # one group at two places
    ({"agent_place": [0]}, "agent_place"),
    ({"agent_place": [0, -1]}, "agent_place"),
    ({"agent_time": [0.0, np.inf]}, "agent_time"),
    ({"travel": np.ones((3, 2))}, "travel"),
    ({"travel": -on_a_line(0, 1, 2)}, "travel"),
    ({"max_bundle": -1}, "max_bundle"),
    ({"neighbours": np.ones((3, 3), dtype=bool)}, "neighbours"),
    ({"neighbours": np.zeros((2, 2), dtype=bool)}, "neighbours"),  # disconnected
    ({"neighbours": [[0, 1], [0, 0]]}, "neighbours"),  # not symmetric
    ({"discount": 1.0}, "discount"),
    ({"time_scale": 0.0}, "time_scale"),
    ({"max_rounds": 0}, "max_rounds"),
])
def test_bad_arguments_raise_value_error(change, name):
    with pytest.raises(ValueError, match=f"^{name}:"):
        cbba(**(GOOD | change))


def test_a_disconnected_graph_is_refused():
    g = chain(4)
    g[1, 2] = g[2, 1] = False  # {0, 1} and {2, 3} could never deconflict
    kw = random_instance(np.random.default_rng(0), 4, 3, 3)
    with pytest.raises(ValueError, match="connected"):
        cbba(**kw, neighbours=g)
