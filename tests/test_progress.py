"""smartbeam.progress: the bar's count, rate and time left on a fake clock."""

from __future__ import annotations

import io

from smartbeam.progress import Progress, ProgressBar


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_bar_counts_rates_and_time_left():
    clk, out = Clock(), io.StringIO()
    bar = ProgressBar(200, "beams", out, clock=clk, min_interval_s=0.0)
    clk.t += 10.0
    bar.update(50)                 # 50 in 10 s: 5 per second, 150 left: 30 s
    line = out.getvalue().splitlines()[-1]
    assert "50/200" in line and "5/s" in line and "left 0:30" in line
    assert "#" * 6 + "." * 18 in line          # a quarter of the 24-wide bar


def test_resumed_units_do_not_count_as_speed():
    clk, out = Clock(), io.StringIO()
    bar = ProgressBar(100, "", out, start=90, clock=clk, min_interval_s=0.0)
    clk.t += 4.0
    bar.update(2)                  # 2 in 4 s: 0.5/s, 8 left: 16 s
    line = out.getvalue().splitlines()[-1]
    assert "92/100" in line and "0.5/s" in line and "left 0:16" in line


def test_a_log_stream_gets_sparse_lines_and_the_final_state():
    clk, out = Clock(), io.StringIO()   # not a terminal: at most one line per 5 s
    bar = ProgressBar(10, "x", out, clock=clk, min_interval_s=0.0)
    for _ in range(9):
        clk.t += 0.1
        bar.update()
    assert len(out.getvalue().splitlines()) == 1
    bar.update()
    assert out.getvalue().splitlines()[-1].startswith("x [" + "#" * 24 + "] 10/10")


def test_silent_without_a_stream():
    bar = ProgressBar(3)
    bar.update(3)
    bar.close()
    Progress(None)("nothing")
    assert bar.done == 3
