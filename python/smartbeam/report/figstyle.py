"""How the report draws: one figure style, fixed margins, and line data thinned to what a pixel can show.

A report figure is drawn once, straight into a PNG.  What makes matplotlib slow there is not the curves but the
layout machinery: ``tight_layout`` draws the figure once more to measure its texts, a log axis creates a tick
object for every minor tick, and an automatically placed title measures the axis below it.  So the report's
figures use fixed margins (:func:`figure`), major ticks only on log axes (:func:`finish_axes`), titles at a
fixed height (:func:`style`), and records of 20 000 samples are reduced to their min/max envelope per pixel column
(:func:`envelope`), which draws the same picture.  A figure costs ~0.15 s instead of ~0.8 s.  What is left is
matplotlib's cost per artist: a tick object (two tick lines, a grid line, two labels) per tick location, a
glyph rendered per character, a legend's layout; so the report draws only the ticks in view
(:func:`lean_ticks`), unhinted text (:func:`style`) and a legend where it says something new.
"""

from __future__ import annotations

import functools

import numpy as np

DPI = 100
# PNG compression level 1 of 9 (Pillow's): a fraction of the encoding time of the default 6 for files ~20 % larger.
PNG_KWARGS = {"compress_level": 1}


def style():
    """The rcParams of every report figure, in force from its creation (:func:`figure`) to its PNG (:func:`save`):
    a context manager."""
    import matplotlib as mpl

    return mpl.rc_context({
        # FreeType's auto-hinter is 14 % of the figures' time (tools/bench_study.py); at 100 dpi and 8-12 pt the
        # unhinted glyphs read the same.
        "text.hinting": "none",
        # A title at a fixed height: an automatic one measures the tick labels under it at every draw.
        "axes.titley": 1.0,
    })


def figure(nrows: int, ncols: int, figsize, *, left=0.07, right=0.985, bottom=0.08, top=0.9, wspace=0.2,
           hspace=0.25, **kw):
    """(fig, axes) with fixed margins (fractions of the figure): no layout engine, no extra draw.

    A bare ``matplotlib.figure.Figure`` on an Agg canvas, not pyplot's: a report figure is drawn once into a
    file, so it needs no figure manager, and pyplot's import (0.3 s of every run) is not made."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    with style():
        fig = Figure(figsize=figsize, dpi=DPI)
        FigureCanvasAgg(fig)
        axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    fig.subplots_adjust(left=left, right=right, bottom=bottom, top=top, wspace=wspace, hspace=hspace)
    return fig, axes


def finish_axes(ax, title=None, *, fontsize=10, legend_loc=None, legend_fontsize=8):
    """Major grid; no minor ticks and plain labels on a log axis; the title (at the height :func:`style` fixes
    for a :func:`figure`'s axes); a legend at a fixed place (``loc="best"`` searches the data of every line)."""
    from matplotlib.ticker import FuncFormatter, NullLocator

    for axis, scale in ((ax.xaxis, ax.get_xscale()), (ax.yaxis, ax.get_yscale())):
        if scale == "log":
            axis.set_minor_locator(NullLocator())
            # plain numbers (0.01, 1, 100): the default 10^n labels go through mathtext's parser at every draw
            axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.grid(alpha=0.3)
    if title is not None:
        ax.set_title(title, fontsize=fontsize, pad=4)
    if legend_loc is not None:
        ax.legend(fontsize=legend_fontsize, loc=legend_loc)


def mode_lines(ax, modes, *, flexural="0.8", other="tab:red", lw=0.7) -> None:
    """A vertical line at each (frequency, kind) of ``modes``, grey for "flexural", red for any other kind: one
    LineCollection per colour (an ``axvline`` per mode is a Line2D each, drawn one by one)."""
    by_colour: dict = {}
    for fm, kind in modes:
        by_colour.setdefault(flexural if kind == "flexural" else other, []).append(fm)
    for colour, xs in by_colour.items():
        ax.vlines(xs, 0.0, 1.0, transform=ax.get_xaxis_transform(), colors=colour, lw=lw, zorder=0)


def save(fig, path) -> None:
    """Write ``fig`` as an RGB PNG at its dpi (:data:`DPI` for a :func:`figure`) atomically, drawn under
    :func:`style` with :func:`lean_ticks`.

    RGB, not the RGBA of matplotlib's own PNG writer: a report figure is opaque (a white face), and a quarter
    less data is a third less encoding time.  ``fig`` needs an Agg canvas (every :func:`figure` has one); the
    file is a PNG whatever ``path``'s suffix."""
    import io

    from PIL import Image

    from ..fileio import atomic_write_bytes

    for ax in fig.axes:
        lean_ticks(ax)
    with style():
        fig.canvas.draw()
    w, h = fig.canvas.get_width_height(physical=True)
    img = Image.frombuffer("RGBA", (w, h), fig.canvas.buffer_rgba(), "raw", "RGBA", 0, 1).convert("RGB")
    buf = io.BytesIO()
    img.save(buf, format="png", dpi=(fig.dpi, fig.dpi), **PNG_KWARGS)
    atomic_write_bytes(path, buf.getvalue())


MAX_BINS = 6    # at most 7 major ticks on a linear axis (matplotlib's automatic choice goes to 10)


def lean_ticks(ax) -> None:
    """Only the major ticks inside the view, at most :data:`MAX_BINS` + 1 on a linear axis of matplotlib's
    automatic choice, and no more than that choice makes for the axis's length and label size (a narrow panel's
    3 or 4: a fixed 6 bins ran its labels into each other); a locator set by hand (``set_xticks``) keeps its
    ticks.

    matplotlib makes a tick object (two tick lines, a grid line, two labels) for every location its locator
    returns, and the default locators return one beyond each end of the view: tick objects are a third of a
    figure's time."""
    from matplotlib.ticker import AutoLocator, MaxNLocator

    in_view = _in_view_locator()
    for axis in (ax.xaxis, ax.yaxis):
        loc = axis.get_major_locator()
        if isinstance(loc, in_view):
            continue
        if type(loc) is AutoLocator:
            # AutoLocator's nbins="auto" is the axis's tick space clipped to [1, 9]: here to [1, MAX_BINS]
            nbins = max(1, min(MAX_BINS, axis.get_tick_space()))
            loc = MaxNLocator(nbins=nbins, steps=[1, 2, 2.5, 5, 10])
        axis.set_major_locator(in_view(loc))


@functools.cache
def _in_view_locator():
    """The locator class of :func:`lean_ticks`, made on first use: matplotlib is imported only by a run that
    draws."""
    from matplotlib.ticker import Locator

    class InView(Locator):
        """The locations of ``base`` inside the axis's view interval (to 1e-9 of its span)."""

        def __init__(self, base):
            self.base = base

        def set_axis(self, axis):
            super().set_axis(axis)
            self.base.set_axis(axis)

        def __call__(self):
            lo, hi = sorted(self.axis.get_view_interval())
            tol = 1e-9 * (hi - lo)
            return [t for t in self.base() if lo - tol <= t <= hi + tol]

        def tick_values(self, vmin, vmax):
            return self.base.tick_values(vmin, vmax)

        def view_limits(self, vmin, vmax):
            return self.base.view_limits(vmin, vmax)

        def nonsingular(self, v0, v1):
            # autoscaling asks the major locator (a log axis over one value: LogLocator's decade, not +/- 5 %)
            return self.base.nonsingular(v0, v1)

    return InView


def envelope(x: np.ndarray, y: np.ndarray, log: bool = False, bins: int = 1200):
    """(x, y) thinned to the min and the max of y in each of ``bins`` equal columns of the axis (logarithmic
    when ``log``), drawn at the column's first and middle sample: the line covers the same pixel columns and
    rows as the full record's (a column is narrower than a pixel).  x must be increasing; short records are
    returned as they are."""
    x, y = np.asarray(x), np.asarray(y)
    if x.size <= 4 * bins:
        return x, y
    u = np.log(x) if log else x
    starts = np.unique(np.concatenate([[0], np.searchsorted(u, np.linspace(u[0], u[-1], bins + 1)[1:-1])]))
    ends = np.append(starts[1:], x.size)
    lo, hi = np.minimum.reduceat(y, starts), np.maximum.reduceat(y, starts)
    # which of the two comes first in its column, so that a monotonic stretch stays monotonic
    first_is_min = np.array([np.argmin(y[a:b]) <= np.argmax(y[a:b]) for a, b in zip(starts, ends)]) \
        if starts.size < 64 else _first_is_min(y, starts, ends, lo)
    xs = np.stack([x[starts], x[(starts + ends - 1) // 2]], axis=1).ravel()
    ys = np.where(first_is_min[:, None], np.stack([lo, hi], axis=1), np.stack([hi, lo], axis=1)).ravel()
    return xs, ys


def _first_is_min(y, starts, ends, lo):
    """Per column: whether its minimum comes before its maximum (vectorised over columns)."""
    col = np.repeat(np.arange(starts.size), ends - starts)
    idx = np.arange(y.size)
    big = y.size + 1
    i_min = np.minimum.reduceat(np.where(y == lo[col], idx, big), starts)
    hi = np.maximum.reduceat(y, starts)
    i_max = np.minimum.reduceat(np.where(y == hi[col], idx, big), starts)
    return i_min <= i_max
