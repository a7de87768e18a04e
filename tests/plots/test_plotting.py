"""Tests of socm.plots: what is drawn, where, and deterministic PNG output."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from matplotlib.collections import LineCollection, PathCollection
from matplotlib.figure import Figure
from matplotlib.text import Text

import socm
from socm import plots as plotting
from socm.io.generate import generate_scenario
from socm.plots import lattice


@pytest.fixture(scope="module")
def model(paper) -> socm.SOCM:
    return paper  # the shared paper model (conftest.py), by the name used here


def long_named(tasks: int, robots: int, seed: int = 0) -> socm.Scenario:
    """A generated scenario with 30-character task ids and 40-character robot names."""
    data = generate_scenario(tasks, 12, robots, seed=seed).model_dump(mode="json",
                                                                     exclude_none=True)
    for i, task in enumerate(data["tasks"]):
        task["id"] = f"inspection-of-site-{i:04d}-".ljust(30, "x")
    for i, robot in enumerate(data["robots"]):
        robot["name"] = f"autonomous-ground-vehicle-{i:03d}-".ljust(40, "y")
    return socm.Scenario.model_validate(data)


def fit(scenario: socm.Scenario, rows: int, cols: int) -> socm.SOCM:
    return socm.SOCM(random_state=0, iterations=200, rows=rows, cols=cols).fit(scenario)


@pytest.fixture(scope="module")
def big() -> socm.SOCM:
    """A 100 x 100 map of 500 tasks with long ids and 40 robots with long names."""
    return fit(long_named(500, 40), 100, 100)


@pytest.fixture(scope="module")
def big_domains(big) -> Figure:
    return plotting.domains_figure(big, query_bmu=(50, 50))


def _ax(fig: Figure):
    (ax,) = fig.axes
    return ax


def _texts(fig: Figure) -> list[tuple[str, float, float]]:
    return [(t.get_text(), *t.get_position()) for t in _ax(fig).texts]


def _by_gid(fig: Figure, gid: str):
    ax = _ax(fig)
    found = [a for a in [*ax.lines, *ax.collections] if a.get_gid() == gid]
    assert len(found) == 1, gid
    return found[0]


def _segments(grid: np.ndarray) -> set:
    return set(plotting.border_segments(grid))


def _extents(fig: Figure, artists) -> list:
    """Window extents of ``artists`` as ``fig`` draws them."""
    fig.draw_without_rendering()  # places legends and tick labels
    renderer = fig.canvas.get_renderer()
    return [a.get_window_extent(renderer) for a in artists]


def _texts_outside(fig: Figure) -> list[str]:
    """Every drawn text of ``fig`` that is not wholly inside the figure."""
    texts = [t for t in fig.findobj(Text) if t.get_visible() and t.get_text()]
    box = fig.bbox
    return [t.get_text() for t, e in zip(texts, _extents(fig, texts), strict=True)
            if e.x0 < box.x0 or e.y0 < box.y0 or e.x1 > box.x1 or e.y1 > box.y1]


def _legend(fig: Figure, gid: str):
    found = [leg for leg in fig.legends if leg.get_gid() == gid]
    assert len(found) == 1, gid
    return found[0]


def _key(fig: Figure) -> dict[str, str]:
    """The task key's ``{code: task id}``, empty without a key."""
    keys = [leg for leg in fig.legends if leg.get_gid() == "task-key"]
    entries = [t.get_text().split(": ", 1) for leg in keys for t in leg.get_texts()]
    return dict(entries)


def _assert_tasks_named(fig: Figure, model: socm.SOCM) -> None:
    """Every task on the map is written on it, as its id or as a code the key explains."""
    ids = model.scenario_.task_ids
    key = _key(fig)
    written = {t.get_text() for t in _ax(fig).texts}
    assert written <= set(ids) | set(key)  # nothing else is written on the map
    assert all(key[code] == ids[int(code) - 1] for code in key)
    shown = {ids[t] for t in np.unique(model.labels_)}
    assert shown <= written | set(key.values())


def _assert_apart(fig: Figure, artists) -> None:
    """No two of ``artists`` overlap as drawn."""
    boxes = np.array([e.extents for e in _extents(fig, artists)])
    x0, y0, x1, y1 = (boxes[:, [k]] for k in range(4))
    overlap = (x0 < x1.T) & (x1 > x0.T) & (y0 < y1.T) & (y1 > y0.T)
    np.fill_diagonal(overlap, False)
    assert not overlap.any()


# -- feature map (Fig. 2) ---------------------------------------------------------------
def test_feature_map_writes_every_task_at_its_bmu(model):
    ids = model.scenario_.task_ids
    fig = plotting.feature_map_figure(model.task_bmus_, model.lattice_shape, ids, "after N")
    texts = _texts(fig)
    assert sorted(t for t, _, _ in texts) == sorted(ids)
    cols = model.lattice_shape[1]
    for task, bmu in zip(ids, model.task_bmus_, strict=True):
        (x, y) = next((x, y) for t, x, y in texts if t == task)
        row, col = divmod(int(bmu), cols)
        assert x == col
        assert abs(y - row) < 0.5
    assert _ax(fig).get_title() == "after N"
    # one grey unit per lattice cell
    (units,) = [c for c in _ax(fig).collections if isinstance(c, PathCollection)]
    assert len(units.get_offsets()) == 64


def test_feature_map_stacks_tasks_sharing_a_unit():
    fig = plotting.feature_map_figure([5, 5, 5, 0], (3, 3), ["A", "B", "C", "D"], None)
    pos = {t: (x, y) for t, x, y in _texts(fig)}
    assert pos["D"] == (0, 0)
    stacked = [pos[t] for t in "ABC"]
    assert all(x == 2 for x, _ in stacked)  # flat 5 -> row 1, col 2
    ys = [y for _, y in stacked]
    assert len(set(ys)) == 3 and all(abs(y - 1) < 0.5 for y in ys)
    assert np.isclose(np.mean(ys), 1.0)


def test_feature_map_after_one_iteration():
    early = socm.SOCM(random_state=0, iterations=1, qe_interval=1).fit("paper")
    fig = plotting.feature_map_figure(early.task_bmus_, early.lattice_shape,
                                      early.scenario_.task_ids, "after 1 iteration")
    assert len(_ax(fig).texts) == len(early.scenario_.tasks)


def test_feature_map_rejects_bad_input():
    with pytest.raises(ValueError, match="BMUs"):
        plotting.feature_map_figure([0, 1], (2, 2), ["A"], None)
    with pytest.raises(ValueError, match="flat indices"):
        plotting.feature_map_figure([4], (2, 2), ["A"], None)


def test_lattice_orientation_row_zero_on_top(model):
    ax = _ax(plotting.contextual_map_figure(model))
    assert ax.get_xlim() == (-0.5, 7.5)
    assert ax.get_ylim() == (7.5, -0.5)  # inverted y: row 0 at the top
    assert ax.yaxis_inverted()


# -- quantization error (Fig. 3) --------------------------------------------------------
def test_qe_figure_line_data(model):
    qe = model.map_.qe_history_
    fig = plotting.qe_figure(qe, model.map_.qe_interval, model.iterations)
    (line,) = _ax(fig).lines
    np.testing.assert_array_equal(line.get_xdata(), np.arange(50, 2001, 50))
    np.testing.assert_array_equal(line.get_ydata(), qe)


def test_qe_figure_last_point_is_at_iterations():
    fig = plotting.qe_figure([3.0, 2.0, 1.0], 40, 100)
    (line,) = _ax(fig).lines
    np.testing.assert_array_equal(line.get_xdata(), [40, 80, 100])


# -- contextual map (Fig. 4) ------------------------------------------------------------
def test_contextual_map_texts_are_the_unit_labels(model):
    fig = plotting.contextual_map_figure(model)
    ids = model.scenario_.task_ids
    drawn = {(round(y), round(x)): t for t, x, y in _texts(fig)}
    assert len(_ax(fig).texts) == 64 and len(drawn) == 64
    for flat, label in enumerate(model.labels_):
        assert drawn[divmod(flat, 8)] == ids[label]
    assert Counter(drawn.values()) == Counter(ids[i] for i in model.labels_)


def test_contextual_map_background_colours_follow_labels(model):
    fig = plotting.contextual_map_figure(model)
    (image,) = _ax(fig).images
    rgba = np.asarray(image.get_array()).reshape(64, -1)
    labels = model.labels_
    for a in range(64):
        for b in range(64):
            assert np.array_equal(rgba[a], rgba[b]) == (labels[a] == labels[b])


def test_contextual_map_cluster_borders(model):
    fig = plotting.contextual_map_figure(model, title="Fig. 4")
    borders = _by_gid(fig, "cluster-borders")
    assert isinstance(borders, LineCollection)
    drawn = {tuple(map(tuple, np.round(s, 6))) for s in borders.get_segments()}
    assert drawn == _segments(model.labels_.reshape(8, 8))
    assert _ax(fig).get_title() == "Fig. 4"


def test_border_segments_of_a_small_grid():
    grid = np.array([[0, 0], [0, 1]])
    assert _segments(grid) == {((0.5, 0.5), (0.5, 1.5)), ((0.5, 0.5), (1.5, 0.5))}
    assert plotting.border_segments(np.zeros((3, 3))) == []


# -- nested domains (Figs. 5-8) ---------------------------------------------------------
def test_domains_legend_lists_robot_names(model):
    fig = plotting.domains_figure(model)
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()] == model.scenario_.robot_names
    assert _ax(fig).get_title() == "Nested robot domains"


def test_domains_markers_cover_each_robots_units(model):
    fig = plotting.domains_figure(model)
    owners = model.domains_.reshape(8, 8)
    shapes = set()
    for k in range(len(model.scenario_.robots)):
        points = _by_gid(fig, f"robot-{k}")
        got = {(int(y), int(x)) for x, y in points.get_offsets()}
        assert got == {(int(r), int(c)) for r, c in zip(*np.nonzero(owners == k), strict=True)}
        shapes.add(lattice.ROBOT_MARKERS[k])
        colour = tuple(points.get_edgecolor()[0])
        assert colour not in {tuple(_by_gid(fig, f"robot-{j}").get_edgecolor()[0])
                              for j in range(k)}
    assert shapes == {"o", "s", "^"}
    assert sum(len(_by_gid(fig, f"robot-{k}").get_offsets()) for k in range(3)) == 64


def test_domains_borders_and_contextual_labels(model):
    fig = plotting.domains_figure(model)
    borders = _by_gid(fig, "domain-borders")
    drawn = {tuple(map(tuple, np.round(s, 6))) for s in borders.get_segments()}
    assert drawn == _segments(model.domains_.reshape(8, 8))
    assert max(borders.get_linewidths()) > max(_by_gid(fig, "cluster-borders").get_linewidths())
    assert sorted(t for t, _, _ in _texts(fig)) == sorted(
        model.scenario_.task_ids[i] for i in model.labels_)


@pytest.mark.parametrize("query", [
    {"task": "Door"},
    {"symbol": "Stairs"},
    {"requires": ["Fast", "Battery >3h", "Aquatic"]},
])
def test_red_x_at_query_bmu(model, query):
    allocation = model.allocate(**query)
    row, col = allocation.bmu
    fig = plotting.domains_figure(model, query_bmu=allocation.bmu)
    marker = _by_gid(fig, "query-bmu")
    assert marker.get_color() == "red"
    assert marker.get_marker() == "x"
    np.testing.assert_array_equal(marker.get_xdata(), [col])
    np.testing.assert_array_equal(marker.get_ydata(), [row])


def test_no_red_x_without_query(model):
    for fig in (plotting.domains_figure(model), plotting.contextual_map_figure(model)):
        assert not [a for a in _ax(fig).lines if a.get_gid() == "query-bmu"]


def test_contextual_map_with_query(model):
    fig = plotting.contextual_map_figure(model, query_bmu=(2, 5))
    marker = _by_gid(fig, "query-bmu")
    assert (list(marker.get_xdata()), list(marker.get_ydata())) == ([5], [2])


def test_query_outside_lattice_is_rejected(model):
    with pytest.raises(ValueError, match="outside"):
        plotting.domains_figure(model, query_bmu=(8, 0))


# -- any lattice, any names --------------------------------------------------------------
def test_paper_figures_keep_their_size_and_have_no_key(model):
    for fig in (plotting.domains_figure(model), plotting.contextual_map_figure(model),
                plotting.feature_map_figure(model.task_bmus_, model.lattice_shape,
                                            model.scenario_.task_ids)):
        assert tuple(fig.get_size_inches()) == lattice.FIGSIZE
        assert _key(fig) == {}
        assert _texts_outside(fig) == []


@pytest.mark.slow
def test_big_map_names_each_task_once_not_each_unit(big, big_domains):
    fig, ax = big_domains, _ax(big_domains)
    assert len(ax.texts) < 0.05 * 100 * 100
    _assert_tasks_named(fig, big)
    ids, grid = big.scenario_.task_ids, big.labels_.reshape(100, 100)
    key = _key(fig)
    for text in ax.texts:
        task = ids.index(key.get(text.get_text(), text.get_text()))
        x, y = text.get_position()  # on a unit of its task, up to a unit aside
        assert task in grid[round(y), max(0, int(np.floor(x)) - 1):int(np.ceil(x)) + 2]
        assert text.get_fontsize() >= lattice.MIN_FONTSIZE
    assert len({t.get_text() for t in ax.texts}) == len(ax.texts)  # each task once
    _assert_apart(fig, ax.texts)


@pytest.mark.slow
def test_big_map_fits_in_the_figure_with_legend_and_key(big, big_domains):
    fig, ax = big_domains, _ax(big_domains)
    assert _texts_outside(fig) == []
    robots, key = _legend(fig, "robot-legend"), _legend(fig, "task-key")
    assert [t.get_text() for t in robots.get_texts()] == big.scenario_.robot_names
    _assert_apart(fig, [ax, robots, key])
    # the map keeps units of at least MIN_UNIT_INCHES: the figure grows instead
    (box,) = _extents(fig, [ax])
    assert min(box.width, box.height) / 100 >= 0.99 * lattice.MIN_UNIT_INCHES * fig.dpi


def test_forty_long_robot_names_wrap_and_stay_distinct():
    m = fit(long_named(10, 40), 8, 8)
    fig = plotting.domains_figure(m, title="Forty robots")
    assert _texts_outside(fig) == []
    legend = _legend(fig, "robot-legend")
    names = [t.get_text() for t in legend.get_texts()]
    assert names == m.scenario_.robot_names
    columns = {round(e.x0) for e in _extents(fig, legend.get_texts())}
    assert 1 < len(columns) < 40  # wrapped into columns, not one row or one column
    _assert_apart(fig, [_ax(fig), legend, _legend(fig, "task-key")])
    styles = {(h.get_marker(), h.get_markeredgecolor()) for h in legend.legend_handles}
    assert len(styles) == 40


def test_long_ids_on_a_small_map_are_named_or_keyed():
    m = fit(long_named(10, 3), 8, 8)
    fig = plotting.contextual_map_figure(m)
    assert _texts_outside(fig) == []
    _assert_tasks_named(fig, m)
    assert 0 < len(_ax(fig).texts) <= len(np.unique(m.labels_))
    _assert_apart(fig, _ax(fig).texts)


@pytest.mark.slow
@pytest.mark.parametrize("shape", [(1, 50), (50, 1), (3, 40)])
def test_strip_lattices(shape):
    rows, cols = shape
    m = fit(long_named(10, 3), rows, cols)
    figures = [plotting.domains_figure(m, query_bmu=(rows - 1, cols - 1)),
               plotting.contextual_map_figure(m),
               plotting.feature_map_figure(m.task_bmus_, m.lattice_shape,
                                           m.scenario_.task_ids)]
    for fig in figures:
        ax = _ax(fig)
        assert ax.get_xlim() == (-0.5, cols - 0.5) and ax.get_ylim() == (rows - 0.5, -0.5)
        assert _texts_outside(fig) == []
        _assert_apart(fig, [ax, *fig.legends])
        (box,) = _extents(fig, [ax])
        assert np.isclose(box.width / box.height, cols / rows, rtol=0.02)  # square units
    for fig in figures[:2]:
        _assert_tasks_named(fig, m)
    # the figure takes the lattice's shape rather than a 6 x 6 in square
    width, height = figures[1].get_size_inches()
    assert (width > 2 * height) if cols > rows else (height > width)


@pytest.mark.slow
def test_big_feature_map_shades_bmus_and_keys_the_tasks(big):
    fig = plotting.feature_map_figure(big.task_bmus_, big.lattice_shape, big.scenario_.task_ids)
    ax = _ax(fig)
    assert _texts_outside(fig) == []
    units, bmus = (c for c in ax.collections if isinstance(c, PathCollection))
    assert len(units.get_offsets()) == 100 * 100
    cols = big.lattice_shape[1]
    assert {(int(y), int(x)) for x, y in bmus.get_offsets()} == {
        divmod(int(b), cols) for b in big.task_bmus_}
    key = _key(fig)
    written = {code for t in ax.texts for line in t.get_text().split("\n")
               for code in line.split(",")}
    assert written <= set(key)
    assert set(key.values()) == set(big.scenario_.task_ids)
    _assert_apart(fig, ax.texts)


@pytest.mark.slow
def test_ticks_thin_out_on_a_big_lattice(big_domains):
    ticks = _ax(big_domains).get_xticks()
    assert ticks[0] == 0 and 5 <= len(ticks) <= 25
    assert len(set(np.diff(ticks))) == 1


# -- saving -----------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("make", [
    lambda m: plotting.domains_figure(m, query_bmu=(3, 0)),
    lambda m: plotting.qe_figure(m.map_.qe_history_, m.map_.qe_interval, m.iterations),
    lambda m: plotting.domains_figure(fit(long_named(12, 20, seed=1), 12, 30), (0, 0)),
])
def test_save_figure_is_deterministic(model, make, tmp_path):
    fig = make(model)
    first = plotting.save_figure(fig, tmp_path / "a.png")
    second = plotting.save_figure(fig, tmp_path / "b.png")
    again = plotting.save_figure(make(model), tmp_path / "c.png")
    data = first.read_bytes()
    assert data.startswith(b"\x89PNG\r\n\x1a\n")
    assert data == second.read_bytes() == again.read_bytes()
    assert b"Software" not in data
    assert b"Matplotlib" not in data


def test_figures_are_six_inches_at_120_dpi(model):
    fig = plotting.domains_figure(model)
    assert tuple(fig.get_size_inches()) == (6.0, 6.0)
    assert fig.dpi == 120


# -- the list of figure writers ----------------------------------------------------------
def test_every_figure_socm_writes_is_listed_once():
    files = [w.file for writers in plotting.FIGURES for w in writers]
    assert len(files) == len(set(files)) == 14
    assert all(name.endswith(".png") for name in files)


def test_write_figures_skips_a_figure_with_nothing_to_draw(model, tmp_path):
    writers = (plotting.FigureWriter("none.png", lambda m: None),
               plotting.FigureWriter("qe.png", lambda m: plotting.qe_figure(
                   m.map_.qe_history_, m.map_.qe_interval, m.iterations)))
    assert plotting.write_figures(writers, model, tmp_path) == [tmp_path / "qe.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["qe.png"]
