"""What every figure shares: its creation on the Agg canvas, its resolution, a layout
fixed once, and :func:`save_figure`, which writes the same bytes for the same figure."""

from __future__ import annotations

import functools
import warnings
import weakref
from collections.abc import Callable
from pathlib import Path
from typing import ParamSpec

from matplotlib.backends.backend_agg import FigureCanvasAgg, RendererAgg
from matplotlib.figure import Figure
from matplotlib.layout_engine import PlaceHolderLayoutEngine

DPI = 120

P = ParamSpec("P")

#: The characters of a built figure's text that its font lacks, for save_figure to say.
_MISSING_GLYPHS: weakref.WeakKeyDictionary[Figure, set[str]] = weakref.WeakKeyDictionary()


def new_figure(size: tuple[float, float]) -> Figure:
    """A ``size`` (inches) figure at :data:`DPI` with constrained layout.

    The Agg canvas gives the renderer that text is measured with before drawing.
    """
    fig = Figure(figsize=size, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def renderer_of(fig: Figure) -> RendererAgg:
    """The renderer of a figure of :func:`new_figure`, to measure text and artists with."""
    canvas = fig.canvas
    if not isinstance(canvas, FigureCanvasAgg):
        raise TypeError(f"expected a figure on the Agg canvas (new_figure), got {canvas!r}")
    return canvas.get_renderer()


def freeze_layout(fig: Figure) -> Figure:
    """Run the layout engine once and keep its result.

    Constrained layout with equal-aspect axes does not converge: every draw
    moves the axes slightly, so two saves of one figure would differ. After
    this, drawing is a pure function of the figure's contents.
    """
    engine = fig.get_layout_engine()
    if engine is not None and not isinstance(engine, PlaceHolderLayoutEngine):
        fig.draw_without_rendering()
        fig.set_layout_engine("none")
    return fig


def glyphs_said_on_save(build: Callable[P, Figure]) -> Callable[P, Figure]:
    """Building a figure measures its text, and matplotlib warns there once per
    character its font lacks: keep those on the figure, for :func:`save_figure` to
    say once."""

    @functools.wraps(build)
    def quiet(*args: P.args, **kwargs: P.kwargs) -> Figure:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            fig = build(*args, **kwargs)
        _MISSING_GLYPHS[fig] = _pass_on_all_but_glyphs(caught)
        return fig

    return quiet


def _pass_on_all_but_glyphs(caught: list[warnings.WarningMessage]) -> set[str]:
    """Warn again every caught warning but the missing-glyph ones; return those."""
    missing = set()
    for w in caught:
        if issubclass(w.category, UserWarning) and str(w.message).startswith("Glyph "):
            missing.add(str(w.message).split(" (")[0])
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return missing


def save_figure(fig: Figure, path: str | Path, dpi: int = DPI) -> Path:
    """Write ``fig`` as a PNG; the same figure always gives the same bytes.

    The PNG carries no "Software" (version) text chunk, and a figure with an
    active layout engine has its layout fixed first (see :func:`freeze_layout`),
    so the file depends only on what is drawn.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        freeze_layout(fig)
        fig.savefig(path, format="png", dpi=dpi, metadata={"Software": None})
    missing = _pass_on_all_but_glyphs(caught) | _MISSING_GLYPHS.get(fig, set())
    if missing:
        warnings.warn(f"{len(missing)} characters of the names have no glyph in the figure's "
                      "font and are drawn as boxes", UserWarning, stacklevel=2)
    return path
