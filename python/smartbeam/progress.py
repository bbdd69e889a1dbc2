"""Progress on the terminal for long work: timestamped lines, and a bar with count, rate and time left.

Both write to a text stream (stderr on the command line; None: silent) and hold no global state.  The bar
redraws one line in place (a carriage return) when the stream is a terminal and prints a plain line at most
every ``min_interval_s`` otherwise (a log file, CI), so that its output stays readable in both.
"""

from __future__ import annotations

import time


class Progress:
    """Progress lines on a stream, each stamped with the seconds since the start; call it with the message.

    Parameters
    ----------
    stream : file-like, optional
        A text stream (stderr on the command line); None: silent.
    """

    def __init__(self, stream=None):
        self.stream = stream
        self.t0 = time.perf_counter()

    def __call__(self, msg: str) -> None:
        if self.stream is not None:
            print(f"[{time.perf_counter() - self.t0:6.2f} s] {msg}", file=self.stream, flush=True)


def _hms(s: float) -> str:
    s = max(0, int(round(s)))
    return f"{s // 3600:d}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60:d}:{s % 60:02d}"


class ProgressBar:
    """``done / total``, the rate and the time left, for work counted in units (beams, design points).

    ``update(n)`` adds ``n`` finished units; ``close()`` draws the final state.  The rate is over the units
    done in this run (``start`` of them were done before, e.g. restored from checkpoints), so a resumed run
    does not claim the restored units as its speed.

    Parameters
    ----------
    total : int
        The units to do.
    label : str, optional
        Printed before the bar.
    stream : file-like, optional
        A text stream; None: silent.
    start : int, optional
        Units already done before this run.
    unit : str, optional
        The units' name (``"beams"``).
    min_interval_s : float, optional
        The least time between two lines on a terminal [s] (at least 5 s on anything else).
    clock : callable, optional
        The time source [s] (tests pass their own).
    """

    def __init__(self, total: int, label: str = "", stream=None, start: int = 0, unit: str = "",
                 min_interval_s: float = 0.2, clock=time.perf_counter):
        self.total = int(total)
        self.done = int(start)
        self.start = int(start)
        self.label = label
        self.unit = unit
        self.stream = stream
        self.clock = clock
        self.t0 = clock()
        self.min_interval_s = float(min_interval_s) if self._tty() else max(5.0, float(min_interval_s))
        self._last = -1e300

    def _tty(self) -> bool:
        try:
            return bool(self.stream is not None and self.stream.isatty())
        except (AttributeError, ValueError):
            return False

    def text(self) -> str:
        """The bar's line: ``label [#####.....] done/total  rate unit/s  left m:ss``.

        Returns
        -------
        str
            The line, without a newline.
        """
        el = self.clock() - self.t0
        frac = self.done / self.total if self.total else 1.0
        width = 24
        fill = int(round(width * frac))
        ran = self.done - self.start
        rate = ran / el if el > 0 and ran > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else float("nan")
        eta = _hms(left) if left == left else "?"
        u = f" {self.unit}" if self.unit else ""
        return (f"{self.label + ' ' if self.label else ''}[{'#' * fill}{'.' * (width - fill)}] "
                f"{self.done}/{self.total}{u}  {rate:.3g}{u}/s  elapsed {_hms(el)}  left {eta}")

    def update(self, n: int = 1) -> None:
        """Count finished units, and redraw if it is time to.

        Parameters
        ----------
        n : int, optional
            The units finished since the last call.
        """
        self.done = min(self.total, self.done + int(n))
        now = self.clock()
        if self.stream is None or (now - self._last < self.min_interval_s and self.done < self.total):
            return
        self._last = now
        if self._tty():
            print("\r" + self.text(), end="", file=self.stream, flush=True)
        else:
            print(self.text(), file=self.stream, flush=True)

    def close(self) -> None:
        """Draw the final state (and end the terminal's line)."""
        if self.stream is None:
            return
        if self._tty():
            print("\r" + self.text(), file=self.stream, flush=True)
        elif self.done != self.total or self._last < 0:
            print(self.text(), file=self.stream, flush=True)
