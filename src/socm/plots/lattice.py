"""The paper's figures of the map (Figs. 2-8): the feature map, the quantization error,
the contextual map and the robots' domains, with a query's BMU and what a cue recalled.

Lattice figures are 6 x 6 in for the paper's 8 x 8 map, with a task id on
every unit. For big lattices, long ids or many robots they grow, and take the
lattice's shape, rather than shrink the text: each task is then written once,
as a short code when its id is too long, and a key lists the codes.

The lattice is drawn as it is indexed: unit ``(row, col)`` sits at
``x = col``, ``y = row``, with the y-axis inverted so row 0 is at the top.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, Protocol

import matplotlib
import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.colors import to_rgba
from matplotlib.legend import Legend
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.patheffects import withStroke
from matplotlib.text import Text
from scipy import ndimage

from ._common import freeze_layout, glyphs_said_on_save, new_figure, renderer_of

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.transforms import Bbox

    from ..core.model import SOCM

__all__ = ["PaperRun", "border_segments", "contextual_map_figure", "domains_figure",
           "feature_map_figure", "qe_figure"]

FIGSIZE = (6.0, 6.0)
# Markers and text are sized for units of MAP_INCHES / max(rows, cols) (the constrained layout of
# the paper's 6 x 6 in figures gives their 8 x 8 map a little less, about 4.8 in).
MAP_INCHES = 0.85 * min(FIGSIZE)
MIN_UNIT_INCHES = 0.08  # a bigger lattice grows the figure instead: a 100 x 100 map is 8 in wide
MIN_FONTSIZE = 5.0  # about 8 pixels at DPI
# Every unit carries its task id only if the widest id fills at most this share of a unit, and
# there are at most FULL_LABEL_MAX_UNITS units: each text costs milliseconds to lay out and draw.
FULL_LABEL_FILL = 0.9
FULL_LABEL_MAX_UNITS = 1024
LABEL_SPAN = 3  # units an id written once per cluster may span, even beyond the cluster
KEY_FONTSIZE = 7.0
TICK_SPACING = 18.0  # points between lattice ticks, at least
LINE_UNIT = 24.0  # units narrower than this (points) get proportionally thinner lines
QUERY_MIN_POINTS = 14.0  # the query's X stays findable on a big lattice
LAYOUT_SLACK = 0.3  # inches, per direction, for constrained layout's paddings
ROBOT_MARKERS = ("o", "s", "^", "D", "v", "P", "*", "h", "<", ">", "p", "X")
UNIT_COLOR = "#d9d9d9"
BMU_COLOR = "#a6a6a6"
CLUSTER_BORDER = {"colors": "#555555", "linewidths": 1.0}
DOMAIN_BORDER = {"colors": "black", "linewidths": 3.5}


class PaperRun(Protocol):
    """What the paper's figures are drawn from
    (:class:`socm.research.reproduce.Reproduction`)."""

    @property
    def model(self) -> SOCM:
        """The fitted map."""

    @property
    def first_bmus(self) -> np.ndarray:
        """Every task's flat BMU after the first learning iteration (Fig. 2a)."""

    @property
    def tests(self) -> Sequence[Mapping[str, Any]]:
        """The generalization tests (Figs. 6-8): each with its ``name``, the query's
        ``bmu`` ``[row, col]`` and the ``robot`` allocated."""

    @property
    def captions(self) -> Mapping[str, str]:
        """What each test asks, by its name."""


# -- helpers ---------------------------------------------------------------------------
def _floor_size(shape: tuple[int, int]) -> tuple[float, float]:
    """The paper's 6 x 6 in figure, less the map a non-square lattice lacks on its short side."""
    rows, cols = shape
    longest = max(shape)
    return (FIGSIZE[0] - MAP_INCHES * (1 - cols / longest),
            FIGSIZE[1] - MAP_INCHES * (1 - rows / longest))


def _new_figure(shape: tuple[int, int]) -> Figure:
    """A lattice figure at its smallest size; ``_finish`` grows it to fit its contents."""
    return new_figure(_floor_size(shape))


def _lattice_axes(fig: Figure, shape: tuple[int, int], title: str | None) -> Axes:
    """Axes showing a ``rows x cols`` lattice, row 0 at the top."""
    rows, cols = shape
    ax = fig.add_subplot()
    ax.set_xlim(-0.5, cols - 0.5)
    ax.set_ylim(rows - 0.5, -0.5)  # inverted: row 0 at the top
    ax.set_aspect("equal")
    step = _tick_step(_unit_points(shape))
    ax.set_xticks(range(0, cols, step))
    ax.set_yticks(range(0, rows, step))
    ax.set_xlabel("column")
    ax.set_ylabel("row")
    ax.tick_params(length=0)
    for spine in ax.spines.values():
        spine.set_visible(False)
    if title:
        ax.set_title(title)
    return ax


def _tick_step(unit: float) -> int:
    """1, 2, 5, 10, 20, ...: the first that keeps ticks ``TICK_SPACING`` points apart."""
    steps = (m * 10**e for e in range(9) for m in (1, 2, 5))
    return next(step for step in steps if step * unit >= TICK_SPACING)


def _unit_points(shape: tuple[int, int]) -> float:
    """Nominal side of one unit in points, for sizing markers and text."""
    return max(72.0 * MAP_INCHES / max(shape), 72.0 * MIN_UNIT_INCHES)


def _label_fontsize(shape: tuple[int, int]) -> float:
    """Font of task ids written on every unit."""
    return float(np.clip(_unit_points(shape) / 5.0, MIN_FONTSIZE, 10.0))


def _cluster_fontsize(unit: float) -> float:
    """Font of labels written once per cluster: these may span a few units."""
    return float(np.clip(unit, MIN_FONTSIZE, 9.0))


def _line_scale(shape: tuple[int, int]) -> float:
    """Factor on line widths, so borders and marker edges do not fill small units."""
    return min(1.0, _unit_points(shape) / LINE_UNIT)


def _text_size(fig: Figure, text: str, fontsize: float) -> tuple[float, float]:
    """Width and height of ``text`` in points, as ``fig``'s renderer will draw it."""
    extent = Text(text=text, fontsize=fontsize, figure=fig).get_window_extent(renderer_of(fig))
    return extent.width * 72.0 / fig.dpi, extent.height * 72.0 / fig.dpi


def _figure_of(ax: Axes) -> Figure:
    """The figure ``ax`` is drawn in."""
    fig = ax.get_figure(root=True)
    if fig is None:
        raise ValueError("the axes are in no figure")
    return fig


def _code(task: int) -> str:
    """The short code of a task too long to write on the map: its number in the scenario."""
    return str(task + 1)


def _task_colors(n: int) -> np.ndarray:
    """``n`` qualitative RGBA colours (tab10, tab20, then an evenly sampled turbo)."""
    if n <= 10:
        cmap = matplotlib.colormaps["tab10"]
    elif n <= 20:
        cmap = matplotlib.colormaps["tab20"]
    else:
        return matplotlib.colormaps["turbo"](np.linspace(0.05, 0.95, n))
    return np.array([cmap(i) for i in range(n)])


def _robot_styles(n: int) -> list[tuple[str, tuple[float, float, float, float]]]:
    """Marker and colour of each robot.

    Colours cycle every 8 robots (Dark2) and the markers shift by one each cycle,
    so no two of the first 96 robots look alike.
    """
    cmap = matplotlib.colormaps["Dark2"]
    return [(ROBOT_MARKERS[(k % cmap.N + k // cmap.N) % len(ROBOT_MARKERS)], cmap(k % cmap.N))
            for k in range(n)]


def _lighten(colors: np.ndarray, amount: float) -> np.ndarray:
    """Blend RGBA colours towards white by ``amount`` in [0, 1]."""
    out = np.array(colors, dtype=float)
    out[..., :3] = out[..., :3] + (1.0 - out[..., :3]) * amount
    return out


def border_segments(grid: np.ndarray) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """Line segments ``((x0, y0), (x1, y1))`` between side-adjacent units with different values.

    ``grid`` has shape ``(rows, cols)``; a vertical segment at ``x = c + 0.5``
    separates units ``(r, c)`` and ``(r, c + 1)``, a horizontal one at
    ``y = r + 0.5`` separates ``(r, c)`` and ``(r + 1, c)``.
    """
    segments = []
    for r, c in zip(*np.nonzero(grid[:, 1:] != grid[:, :-1]), strict=True):
        segments.append(((c + 0.5, r - 0.5), (c + 0.5, r + 0.5)))
    for r, c in zip(*np.nonzero(grid[1:, :] != grid[:-1, :]), strict=True):
        segments.append(((c - 0.5, r + 0.5), (c + 0.5, r + 0.5)))
    return [((float(a), float(b)), (float(x), float(y))) for (a, b), (x, y) in segments]


def _draw_borders(ax: Axes, grid: np.ndarray, gid: str, style: dict) -> LineCollection:
    scale = _line_scale(grid.shape)
    lines = LineCollection(border_segments(grid), capstyle="round", zorder=3,
                           colors=style["colors"], linewidths=style["linewidths"] * scale)
    lines.set_gid(gid)
    ax.add_collection(lines)
    return lines


def _regions(grid: np.ndarray) -> tuple[np.ndarray, int]:
    """Number every connected region of side-adjacent equal values: ``(numbers, count)``."""
    numbers = np.empty(grid.shape, dtype=np.int64)
    count = 0
    for value in np.unique(grid):
        found, n = ndimage.label(grid == value)
        inside = found > 0
        numbers[inside] = found[inside] - 1 + count
        count += n
    return numbers, count


def _anchors(grid: np.ndarray) -> list[tuple[int, float, float, int]]:
    """Where to label each value of ``grid``: ``(value, x, y, room)``, biggest region first.

    A value is labelled once, on its largest region, at the unit farthest from the
    region's edge (nearest its centroid on ties). ``x`` is the middle of the region's
    horizontal run through that unit and ``room`` the run's length, in units.
    """
    cols = grid.shape[1]
    regions, count = _regions(grid)
    flat = regions.ravel()
    sizes = np.bincount(flat, minlength=count)
    r, c = np.divmod(np.arange(flat.size), cols)
    padded = np.pad(regions, 1, constant_values=-1)  # -1: off the lattice, an edge too
    inner = padded[1:-1, 1:-1]
    edge = ((padded[:-2, 1:-1] != inner) | (padded[2:, 1:-1] != inner)
            | (padded[1:-1, :-2] != inner) | (padded[1:-1, 2:] != inner))
    depth = ndimage.distance_transform_edt(~edge).ravel()
    off = ((r - np.bincount(flat, r, count)[flat] / sizes[flat]) ** 2
           + (c - np.bincount(flat, c, count)[flat] / sizes[flat]) ** 2)
    order = np.lexsort((off, -depth, flat))  # stable: the lowest index wins full ties
    centres = order[np.r_[0, np.flatnonzero(np.diff(flat[order])) + 1]]  # one per region
    # horizontal runs: a run starts at each row's start and wherever the region changes
    changes = np.ones(grid.shape, dtype=bool)
    changes[:, 1:] = regions[:, 1:] != regions[:, :-1]
    starts = changes.ravel()
    run = np.cumsum(starts) - 1
    length = np.bincount(run)[run]
    start_col = np.maximum.accumulate(np.where(starts, np.arange(flat.size), 0)) % cols
    by_size = np.argsort(-sizes, kind="stable")
    values = grid.ravel()[centres[by_size]]
    _, largest = np.unique(values, return_index=True)  # each value's largest region
    out = []
    for region in by_size[np.sort(largest)]:
        u = centres[region]
        out.append((int(grid.flat[u]), float(start_col[u] + (length[u] - 1) / 2), float(r[u]),
                    int(length[u])))
    return out


def _write_labels(ax: Axes, labels: Sequence[tuple[float, float, tuple[str, ...]]],
                  shape: tuple[int, int], unit: float, fontsize: float) -> dict[int, str]:
    """Write each label ``(x, y, texts)`` as the first of its texts that overlaps no label before.

    ``x`` and ``y`` are in units; a label is moved, if needed, to lie inside the
    lattice, and left out if all its texts overlap. A white halo keeps labels,
    which may span units, legible across borders and markers.

    Returns
    -------
    dict
        The text written for the index of each label written.
    """
    rows, cols = shape
    fig = _figure_of(ax)
    size = functools.cache(lambda text: _text_size(fig, text, fontsize))
    boxes = np.empty((len(labels), 4))  # x, y, half width, half height of the labels written
    written: dict[int, str] = {}
    for i, (x0, y0, texts) in enumerate(labels):
        for text in texts:
            w, h = size(text)
            hw, hh = (w / 2 + 1.0) / unit, h / 2 / unit  # 1 pt apart at least, side by side
            x, y = _inside(x0, hw, cols), _inside(y0, hh, rows)
            b = boxes[:len(written)]
            if not np.any((np.abs(b[:, 0] - x) < b[:, 2] + hw)
                          & (np.abs(b[:, 1] - y) < b[:, 3] + hh)):
                boxes[len(written)] = x, y, hw, hh
                written[i] = text
                ax.text(x, y, text, ha="center", va="center", fontsize=fontsize, zorder=5,
                        path_effects=[withStroke(linewidth=2.0, foreground="white")])
                break
    return written


def _inside(v: float, half: float, n: int) -> float:
    """Centre ``v`` moved so ``v +- half`` lies in ``[-0.5, n - 0.5]``, or centred if too long."""
    if 2 * half >= n:
        return (n - 1) / 2
    return min(max(v, half - 0.5), n - 0.5 - half)


def _draw_contextual_map(ax: Axes, model: SOCM, lighten: float) -> tuple[float, list[Patch]]:
    """Unit backgrounds coloured by task label, task ids or codes on the units, cluster borders.

    Every unit carries its task id when all ids fit a unit (the paper's figures);
    otherwise each task is written once, on its largest cluster's most central
    unit, as its id if that is short or fits the cluster, else as a code (see
    ``_code``).

    Returns
    -------
    unit : float
        The smallest unit side (points) at which the labels stay legible.
    key : list of Patch
        Colour and ``"code: id"`` of each task on the map not written as its id.
    """
    rows, cols = model.lattice_shape
    labels = np.asarray(model.labels_).reshape(rows, cols)
    task_ids = model.scenario_.task_ids
    colors = _lighten(_task_colors(len(task_ids)), lighten)
    ax.imshow(colors[labels], extent=(-0.5, cols - 0.5, rows - 0.5, -0.5),
              interpolation="nearest", zorder=0)
    _draw_borders(ax, labels, "cluster-borders", CLUSTER_BORDER)
    fig = _figure_of(ax)
    unit = _unit_points((rows, cols))
    size = _label_fontsize((rows, cols))
    shown = np.unique(labels)
    widest = max(_text_size(fig, task_ids[t], size)[0] for t in shown)
    if rows * cols <= FULL_LABEL_MAX_UNITS and widest <= FULL_LABEL_FILL * unit:
        for r in range(rows):
            for c in range(cols):
                ax.text(c, r, task_ids[labels[r, c]], ha="center", va="center",
                        fontsize=size, zorder=5)
        return widest / FULL_LABEL_FILL, []
    size = _cluster_fontsize(unit)
    anchors = _anchors(labels)
    candidates = []  # the id if short or it fits the cluster, else (or if it overlaps) the code
    for t, x, y, room in anchors:
        room_points = FULL_LABEL_FILL * max(room, LABEL_SPAN) * unit
        fits = _text_size(fig, task_ids[t], size)[0] <= room_points
        candidates.append((x, y, (task_ids[t], _code(t)) if fits else (_code(t),)))
    written = _write_labels(ax, candidates, (rows, cols), unit, size)
    named = {anchors[i][0] for i, text in written.items() if text == task_ids[anchors[i][0]]}
    key = [Patch(color=colors[t], label=f"{_code(t)}: {task_ids[t]}")
           for t in shown if t not in named]
    return unit, key


def _draw_query(ax: Axes, shape: tuple[int, int], query_bmu: tuple[int, int] | None) -> None:
    """A big red X on the query's BMU ``(row, col)``, under the unit's label (which keeps
    its halo), so the label stays readable."""
    if query_bmu is None:
        return
    r, c = (int(v) for v in query_bmu)
    if not (0 <= r < shape[0] and 0 <= c < shape[1]):
        raise ValueError(f"query_bmu {query_bmu} is outside the {shape[0]} x {shape[1]} lattice")
    unit = _unit_points(shape)
    (marker,) = ax.plot([c], [r], linestyle="none", marker="x", color="red",
                        markersize=max(0.9 * unit, QUERY_MIN_POINTS),
                        markeredgewidth=max(2.0, unit / 10), alpha=0.85, zorder=4)
    marker.set_gid("query-bmu")


def _loose_legend(fig: Figure, handles: list, **kwargs) -> Legend:
    """A legend not added to ``fig``, to measure."""
    return Legend(fig, handles, [h.get_label() for h in handles], **kwargs)


def _add_key(fig: Figure, key: list[Patch], tall: float) -> Bbox:
    """The task key at the right, in as many columns as keep it ``tall`` pixels at most."""
    style: dict[str, Any] = {"loc": "outside right upper", "fontsize": KEY_FONTSIZE,
                             "title": "unit labels", "title_fontsize": KEY_FONTSIZE,
                             "alignment": "left", "frameon": False, "handlelength": 1.0}
    renderer = renderer_of(fig)
    # entries are evenly spaced: columns of one and two entries give the pitch
    one, two = (_loose_legend(fig, key[:n], **style).get_window_extent(renderer).height
                for n in (1, 2))
    per_column = max(1, int((tall - one) // (two - one)) + 1) if len(key) > 1 else 1
    legend = fig.legend(handles=key, ncols=-(-len(key) // per_column), **style)
    legend.set_gid("task-key")
    return legend.get_window_extent(renderer)


def _add_robot_legend(fig: Figure, robots: list[Line2D], wide: float, tall: float) -> Bbox:
    """The robot legend at the bottom, in as many columns as fit ``wide`` pixels.

    It gets more columns, and the figure grows wider, if that keeps it from
    being taller than ``tall`` pixels.
    """
    style: dict[str, Any] = {"loc": "outside lower center", "frameon": False}
    renderer = renderer_of(fig)
    # one column gives the widest entry and the pitch of the entries
    probe = _loose_legend(fig, robots, ncols=1, **style)
    column = probe.get_window_extent(renderer)
    gap = probe.columnspacing * probe.prop.get_size_in_points() * fig.dpi / 72.0
    fit = (wide + gap) // (column.width + gap)
    short = -(-len(robots) // max(1, int(tall // (column.height / len(robots)))))
    legend = fig.legend(handles=robots, ncols=int(np.clip(max(fit, short), 1, len(robots))),
                        **style)
    legend.set_gid("robot-legend")
    return legend.get_window_extent(renderer)


def _finish(fig: Figure, ax: Axes, shape: tuple[int, int], unit: float,
            robots: list[Line2D] | None = None, key: list[Patch] | None = None) -> Figure:
    """Add the task key beside the map and the robot legend under it; size and lay out ``fig``.

    The figure grows from its floor size (``_floor_size``) until the map gets
    ``unit`` points per lattice unit and the key and legend, wrapped into
    columns, fit beside and under it. Everything is measured before layout: the
    axes' ticks, labels and title and the legends have the same size wherever
    constrained layout puts them.
    """
    renderer = renderer_of(fig)
    dpi = fig.dpi
    rows, cols = shape
    map_w, map_h = cols * unit / 72.0, rows * unit / 72.0
    # the map with its ticks, labels and title, in inches
    ax.apply_aspect()
    box = ax.get_window_extent(renderer)
    xaxis, yaxis = ax.xaxis.get_tightbbox(renderer), ax.yaxis.get_tightbbox(renderer)
    if xaxis is None or yaxis is None:  # (lattice axes draw both)
        raise ValueError("the lattice axes lack an axis")
    title = ax.title.get_window_extent(renderer)
    overhang = max(0.0, title.width / dpi - map_w) / 2  # a wide title sticks out on both sides
    body_w = (max((box.x0 - min(xaxis.x0, yaxis.x0)) / dpi, overhang) + map_w
              + max(max(0.0, xaxis.x1 - box.x1) / dpi, overhang))
    body_h = (max(title.y1, yaxis.y1) - box.y1 + box.y0 - xaxis.y0) / dpi + map_h
    width, height = _floor_size(shape)
    key_w = key_h = legend_h = 0.0
    if key:
        extent = _add_key(fig, key, max(body_h, MAP_INCHES) * dpi)
        key_w, key_h = extent.width / dpi, extent.height / dpi
    width = max(width, body_w + key_w + LAYOUT_SLACK)
    if robots:
        extent = _add_robot_legend(fig, robots, (width - LAYOUT_SLACK) * dpi, body_h * dpi)
        width = max(width, extent.width / dpi + LAYOUT_SLACK)
        legend_h = extent.height / dpi
    height = max(height, max(body_h, key_h) + legend_h + LAYOUT_SLACK)
    fig.set_size_inches(width, height)
    if (width, height) != FIGSIZE:
        # Constrained layout measures the room the axes' labels need from the box
        # it gave the axes, but the labels sit around the map, which equal aspect
        # shrinks inside that box: unless the box has the map's shape, the room
        # comes out short and labels can be cut off. So start from the map's box.
        # (The paper's square figures start close enough, and so keep their look.)
        ax.apply_aspect()
        ax.set_position(ax.get_position(original=False))
        ax.set_in_layout(True)  # which set_position turns off
    return freeze_layout(fig)


# -- figures ---------------------------------------------------------------------------
@glyphs_said_on_save
def feature_map_figure(task_bmus: Sequence[int] | np.ndarray, lattice_shape: tuple[int, int],
                       task_ids: Sequence[str], title: str | None = "Feature map") -> Figure:
    """The feature map: every task id written at its best-matching unit (Fig. 2).

    Parameters
    ----------
    task_bmus : sequence of int
        Flat (row-major) BMU of every task, e.g. ``SOCM.task_bmus_``.
    lattice_shape : (rows, cols)
    task_ids : sequence of str
        One abbreviation per task, in the order of ``task_bmus``.
    title : str or None

    Returns
    -------
    Figure
        Grey units; tasks sharing a unit are stacked on it. When the units are
        too small for that, BMUs are shaded darker and each gets one label: its
        tasks' ids, or if too long their codes (numbers in the scenario), which a
        key beside the map lists with the ids; a label that would overlap
        another is left out.
    """
    rows, cols = (int(v) for v in lattice_shape)
    shape = (rows, cols)
    bmus = np.asarray(task_bmus, dtype=np.int64).ravel()
    if len(bmus) != len(task_ids):
        raise ValueError(f"got {len(bmus)} BMUs for {len(task_ids)} task ids")
    if bmus.size and (bmus.min() < 0 or bmus.max() >= rows * cols):
        raise ValueError(f"task_bmus must be flat indices in [0, {rows * cols})")
    fig = _new_figure(shape)
    ax = _lattice_axes(fig, shape, title)
    r, c = np.indices(shape)
    unit = _unit_points(shape)
    ax.scatter(c.ravel(), r.ravel(), s=(0.85 * unit) ** 2, color=UNIT_COLOR, zorder=1)
    size = _label_fontsize(shape)
    stacks: list[tuple[int, list[int]]] = [(int(bmu), np.flatnonzero(bmus == bmu).tolist())
                                           for bmu in np.unique(bmus)]
    widest = max((_text_size(fig, name, size)[0] for name in task_ids), default=0.0)
    # stacks of ids where the ids fit a unit and a lone id (0.25 unit high) is legible
    if widest <= FULL_LABEL_FILL * unit and 0.85 * 0.25 * unit >= MIN_FONTSIZE:
        for bmu, tasks in stacks:
            row, col = divmod(bmu, cols)
            step = min(0.25, 0.9 / len(tasks))  # stacked labels share the unit's height
            fontsize = min(size, 0.85 * step * unit)
            for k, task in enumerate(tasks):
                y = row + (k - (len(tasks) - 1) / 2) * step
                ax.text(col, y, task_ids[task], ha="center", va="center", fontsize=fontsize,
                        zorder=5)
        return _finish(fig, ax, shape, widest / FULL_LABEL_FILL)
    # Too small for stacks: one label per BMU, with its tasks' ids one to a line if
    # they are short (and overlap no label), else their codes five to a line; BMUs
    # are shaded, as a label that would still overlap is left out.
    size = _cluster_fontsize(unit)
    ax.scatter([b % cols for b, _ in stacks], [b // cols for b, _ in stacks],
               s=(0.85 * unit) ** 2, color=BMU_COLOR, zorder=1)
    ids = ["\n".join(task_ids[t] for t in tasks) for _, tasks in stacks]
    labels = []
    for (b, tasks), text in zip(stacks, ids, strict=True):
        codes = "\n".join(",".join(_code(t) for t in tasks[i:i + 5])
                          for i in range(0, len(tasks), 5))
        fits = _text_size(fig, text, size)[0] <= FULL_LABEL_FILL * LABEL_SPAN * unit
        labels.append((b % cols, b // cols, (text, codes) if fits else (codes,)))
    written = _write_labels(ax, labels, shape, unit, size)
    named = {int(t) for i, text in written.items() if text == ids[i] for t in stacks[i][1]}
    key = [Patch(color="none", label=f"{_code(t)}: {name}")
           for t, name in enumerate(task_ids) if t not in named]
    return _finish(fig, ax, shape, unit, key=key)


def qe_figure(qe_history: Sequence[float] | np.ndarray, qe_interval: int,
              iterations: int) -> Figure:
    """Quantization error against learning iteration (Fig. 3).

    Parameters
    ----------
    qe_history : sequence of float
        QE recorded after iterations ``qe_interval, 2 qe_interval, ...``; the
        last value is after ``iterations`` (``SelfOrganizingMap.qe_history_``).
    qe_interval, iterations : int

    Returns
    -------
    Figure
    """
    qe = np.asarray(qe_history, dtype=float).ravel()
    x = np.minimum(qe_interval * np.arange(1, len(qe) + 1), iterations)
    fig = new_figure((6.0, 4.0))
    ax = fig.add_subplot()
    ax.plot(x, qe, marker=".", color="tab:blue")
    ax.set_xlabel("iteration")
    ax.set_ylabel("quantization error")
    ax.set_title("Quantization error")
    ax.set_xlim(0, iterations)
    ax.grid(alpha=0.3)
    return freeze_layout(fig)


@glyphs_said_on_save
def contextual_map_figure(model: SOCM, query_bmu: tuple[int, int] | None = None,
                          title: str | None = None) -> Figure:
    """The contextual map: every unit labelled with its nearest task (Fig. 4).

    Parameters
    ----------
    model : SOCM
        A fitted model.
    query_bmu : (row, col) or None
        Marked with a red X when given.
    title : str or None
        Defaults to ``"Contextual map"``.

    Returns
    -------
    Figure
        Units coloured by task, task ids written on them, thin cluster borders.
        When the ids do not fit every unit, each task is written once, on its
        cluster's most central unit, as a code if its id is too long there;
        a key beside the map lists the codes.
    """
    shape = model.lattice_shape
    fig = _new_figure(shape)
    ax = _lattice_axes(fig, shape, "Contextual map" if title is None else title)
    unit, key = _draw_contextual_map(ax, model, lighten=0.35)
    _draw_query(ax, shape, query_bmu)
    return _finish(fig, ax, shape, unit, key=key)


@glyphs_said_on_save
def domains_figure(model: SOCM, query_bmu: tuple[int, int] | None = None,
                   title: str | None = None, recall: Mapping[int, float] | None = None) -> Figure:
    """The contextual map with the robots' nested domains (Fig. 5; Figs. 6-8 with a query).

    Parameters
    ----------
    model : SOCM
        A fitted model.
    query_bmu : (row, col) or None
        The BMU of an allocated query (``Allocation.bmu``), marked with a red X.
    title : str or None
        Defaults to ``"Nested robot domains"``.
    recall : dict of task index -> probability, optional
        What a cue recalled (``Allocation.candidates``): every unit labelled with
        one of these tasks is framed in red, the more probable the bolder.

    Returns
    -------
    Figure
        The lightened contextual map, one marker per robot on each unit it
        owns, thick borders between domains and a legend of robot names,
        wrapped into as many columns as fit the figure's width.
    """
    shape = model.lattice_shape
    fig = _new_figure(shape)
    ax = _lattice_axes(fig, shape, "Nested robot domains" if title is None else title)
    unit, key = _draw_contextual_map(ax, model, lighten=0.65)
    owners = np.asarray(model.domains_).reshape(shape)
    names = model.scenario_.robot_names
    side = _unit_points(shape)
    handles = []
    for k, (name, (marker, color)) in enumerate(zip(names, _robot_styles(len(names)),
                                                    strict=True)):
        r, c = np.nonzero(owners == k)
        points = ax.scatter(c, r, s=(0.7 * side) ** 2, marker=marker,
                            color=to_rgba(color, 0.45), edgecolors=color,
                            linewidths=1.5 * _line_scale(shape), zorder=2, label=name)
        points.set_gid(f"robot-{k}")
        handles.append(Line2D([], [], linestyle="none", marker=marker, markersize=12,
                              color=to_rgba(color, 0.45), markeredgecolor=color, label=name))
    _draw_borders(ax, owners, "domain-borders", DOMAIN_BORDER)
    if recall:
        _draw_recall(ax, model, recall)
    _draw_query(ax, shape, query_bmu)
    return _finish(fig, ax, shape, unit, robots=handles, key=key)


def _draw_recall(ax: Axes, model: SOCM, recall: Mapping[int, float]) -> None:
    """Red frames on the units of the tasks a cue recalled, opacity by probability."""
    shape = model.lattice_shape
    labels = np.asarray(model.labels_)
    top = max(recall.values())
    units = np.flatnonzero(np.isin(labels, list(recall)))
    r, c = np.divmod(units, shape[1])
    alpha = np.array([0.25 + 0.75 * recall[int(labels[u])] / top for u in units])
    frames = ax.scatter(c, r, s=(0.92 * _unit_points(shape)) ** 2, marker="s",
                        facecolors="none", linewidths=2.5 * _line_scale(shape), zorder=4,
                        edgecolors=[to_rgba("red", a) for a in alpha])
    frames.set_gid("cue-recall")

