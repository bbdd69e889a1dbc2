"""smartbeam.report.figstyle.lean_ticks against matplotlib's own tick choice: never more ticks than matplotlib
would draw on a panel (labels that fit its automatic count fit), the view limits the axis's own locator gives
(a log axis over a single value), labels set by hand at their locations, shared axes wrapped once.  No study
run: figures of a few points, ~0.5 s."""

from itertools import pairwise

from smartbeam.report import figstyle as fs


def _in_view(axis):
    lo, hi = sorted(axis.get_view_interval())
    return [t for t in axis.get_majorticklocs() if lo <= t <= hi]


def test_lean_ticks_never_draws_more_ticks_than_matplotlib_on_a_narrow_panel():
    # three panels on a 6-inch figure: matplotlib's automatic count for their x axes (from the axis's length and
    # label size) is 3-4, below MAX_BINS; a fixed 6 bins made 7 labels such as "0.0025" run into each other
    fig, axes = fs.figure(1, 3, (6, 3))
    ref, ref_axes = fs.figure(1, 3, (6, 3))
    for ax in (*axes.flat, *ref_axes.flat):
        ax.plot([0.0, 0.0123], [0.0, 1234.5])
    ref.canvas.draw()
    for ax in axes.flat:
        fs.lean_ticks(ax)
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    for ax, ra in zip(axes.flat, ref_axes.flat):
        for axis, raxis in ((ax.xaxis, ra.xaxis), (ax.yaxis, ra.yaxis)):
            assert 2 <= len(_in_view(axis)) <= min(len(_in_view(raxis)), fs.MAX_BINS + 1)
        boxes = [t.get_window_extent(r) for t in ax.get_xticklabels() if t.get_text()]
        assert not any(a.overlaps(b) for a, b in pairwise(boxes))


def test_lean_ticks_keeps_the_view_and_the_labels_of_the_axis_s_own_locator():
    fig, axes = fs.figure(1, 3, (9, 3))
    ref, ref_axes = fs.figure(1, 3, (9, 3))
    for a in (axes, ref_axes):
        a[0, 0].semilogy([0.0, 1.0], [5.0, 5.0])          # a log axis over one value: LogLocator's decade view
        a[0, 1].loglog([1.0, 1e3], [1.0, 1e-5])
        a[0, 2].plot([0.0, 4.0], [0.0, 1.0])
        a[0, 2].set_xticks([0, 1, 2, 3], ["a", "b", "c", "d"])
        a[0, 2].set_xlim(0.5, 3.5)                       # the first fixed tick outside the view
        for ax in a.flat:
            fs.finish_axes(ax)
    for ax in axes.flat:
        fs.lean_ticks(ax)
    fig.canvas.draw()
    ref.canvas.draw()
    for ax, ra in zip(axes.flat, ref_axes.flat):
        assert ax.get_xlim() == ra.get_xlim() and ax.get_ylim() == ra.get_ylim()
        for axis, raxis in ((ax.xaxis, ra.xaxis), (ax.yaxis, ra.yaxis)):
            assert _in_view(axis) == _in_view(raxis)
    lo, hi = axes[0, 2].get_xlim()
    assert [(t.get_loc(), t.label1.get_text()) for t in axes[0, 2].xaxis.get_major_ticks() if lo <= t.get_loc() <= hi] \
        == [(1, "b"), (2, "c"), (3, "d")]


def test_lean_ticks_wraps_a_shared_axis_once():
    _, axes = fs.figure(2, 2, (6, 4), sharex=True)
    for ax in axes.flat:
        ax.plot([0.0, 1.0], [0.0, 1.0])
        fs.lean_ticks(ax)
    fs.lean_ticks(axes[0, 0])
    loc = axes[0, 0].xaxis.get_major_locator()
    assert all(ax.xaxis.get_major_locator() is loc for ax in axes.flat)
    assert not isinstance(loc.base, type(loc))
