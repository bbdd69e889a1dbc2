"""Measured frequency responses: the data type and its readers (UFF58, the FRF CSV, time records -> H1).

Channels (SI units; the signs are the model's, :mod:`smartbeam.model.assembly`)::

    "phi_s/phi_a"   sensor voltage per actuator voltage [V/V]
    "w_tip/F"       tip displacement (+z) per tip force (+z) [m/N]
    "phi_s/F"       sensor voltage per tip force [V/N] (the hammer's second channel; optional)

Each channel is complex, H(j 2 pi f) with the e^{+j omega t} convention (a lag is a negative phase).

Formats
    * UFF dataset 58 (``pyuff``): one record per channel, ``id1`` names the channel, complex ordinate, the
      frequency as abscissa [Hz].
    * FRF CSV, one row per frequency: ``f_hz, phi_s/phi_a re, phi_s/phi_a im, w_tip/F re, w_tip/F im``; an optional
      header row naming the columns (any subset of those, plus ``phi_s/F re, phi_s/F im``); ``#`` comments.
      Without a header the five columns are positional and a channel may be left empty on every row.
    * Time-record CSV with a header naming ``t_s`` and input/output columns (``F_n`` tip force, ``phi_a_v``
      actuator voltage; ``tip_m``, ``sensor_v``): H1 estimates with :func:`smartbeam.control.metrics.h1_estimate`.  The
      record of ``smartbeam-loop`` (``t_s,tip_m,sensor_v,control_v,fault``) does not hold its tip force: give
      its ``--seed`` (``loop_seed``) and the force is the contract's white noise (:mod:`smartbeam.control.noise`).

Every malformed file raises :class:`MeasurementError`, one line naming the file, the line or record and the field.
Repairs that keep the data usable (rows with NaN dropped, unsorted lines sorted, duplicated lines averaged) are
:class:`MeasurementWarning` s naming what was done; they are also kept in ``FRF.notes``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..errors import FileInputError

CHANNELS = {"phi_s/phi_a": "V/V", "w_tip/F": "m/N", "phi_s/F": "V/N"}
CSV_COLUMNS = ("f_hz", "phi_s/phi_a re", "phi_s/phi_a im", "w_tip/F re", "w_tip/F im")
MAX_FILE_BYTES = 1 << 30  # a measurement of 1e6 lines is 100 MB; this bounds what a wrong path makes us read
MIN_LINES = 16


class MeasurementError(FileInputError):
    """A measurement file or record that cannot be used; the message names the file, line/record and field
    (bad input: exit 2 on the command line)."""


class MeasurementWarning(UserWarning):
    """A repair of the data (what was done is in the message)."""


@dataclass(frozen=True)
class FRF:
    """Measured frequency responses on one grid: ``f_hz`` [Hz] ascending, unique, > 0; ``channels`` maps a name
    of :data:`CHANNELS` to its complex response on that grid; ``coherence`` the same for H1 estimates."""

    f_hz: np.ndarray
    channels: dict
    source: str = "<memory>"
    coherence: dict = field(default_factory=dict)
    notes: tuple = ()

    def __post_init__(self):
        for name in self.channels:
            if name not in CHANNELS:
                raise MeasurementError(f"{self.source}: channel '{name}': not one of {', '.join(CHANNELS)}")

    @property
    def n_lines(self) -> int:
        return self.f_hz.size

    def band(self, lo: float, hi: float) -> FRF:
        sel = (self.f_hz >= lo) & (self.f_hz <= hi)
        return FRF(self.f_hz[sel], {k: v[sel] for k, v in self.channels.items()}, self.source,
                   {k: v[sel] for k, v in self.coherence.items()}, self.notes)


def _note(notes: list, source: str, text: str) -> None:
    msg = f"{source}: {text}"
    notes.append(msg)
    warnings.warn(MeasurementWarning(msg), stacklevel=3)


def clean(f_hz, channels: dict, source: str, coherence=None, notes=None) -> FRF:
    """An :class:`FRF` of raw arrays, repaired where that is safe (warnings say what was done), refused where not:
    non-finite lines dropped, lines at f <= 0 dropped (H1 and the modal model are not defined at 0 Hz), unsorted
    lines sorted, lines at the same frequency averaged."""
    notes = list(notes or [])
    coherence = dict(coherence or {})
    f = np.asarray(f_hz, dtype=float)
    ch = {k: np.asarray(v, dtype=complex) for k, v in channels.items()}
    if not ch:
        raise MeasurementError(f"{source}: no channel: need at least one of {', '.join(CHANNELS)}")
    for k, v in ch.items():
        if v.shape != f.shape:
            raise MeasurementError(f"{source}: channel '{k}': {v.size} values for {f.size} frequencies")
    ok = np.isfinite(f)
    for v in ch.values():
        ok &= np.isfinite(v)
    if not ok.all():
        bad = np.flatnonzero(~ok)
        _note(notes, source, f"{bad.size} line(s) with NaN or infinite values dropped (first at index {bad[0]})")
    pos = f > 0
    if not pos[ok].all():
        _note(notes, source, f"{int((ok & ~pos).sum())} line(s) at f <= 0 Hz dropped (no response is defined there)")
    keep = ok & pos
    f = f[keep]
    ch = {k: v[keep] for k, v in ch.items()}
    coherence = {k: np.asarray(v, float)[keep] for k, v in coherence.items()}
    if f.size and np.any(np.diff(f) < 0):
        order = np.argsort(f, kind="stable")
        f = f[order]
        ch = {k: v[order] for k, v in ch.items()}
        coherence = {k: v[order] for k, v in coherence.items()}
        _note(notes, source, "frequencies not in ascending order: sorted")
    if f.size and np.any(np.diff(f) == 0):
        uf, inv, counts = np.unique(f, return_inverse=True, return_counts=True)
        ch = {k: np.bincount(inv, v.real) / counts + 1j * np.bincount(inv, v.imag) / counts for k, v in ch.items()}
        coherence = {k: np.bincount(inv, v) / counts for k, v in coherence.items()}
        _note(notes, source, f"{int((counts > 1).sum())} frequencies appear more than once: their lines averaged")
        f = uf
    if f.size < MIN_LINES:
        raise MeasurementError(f"{source}: {f.size} usable frequency lines: need at least {MIN_LINES}")
    return FRF(f, ch, source, coherence, tuple(notes))


def _read_text(path) -> list:
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise MeasurementError(f"{path}: cannot be read ({exc.strerror})") from None
    if len(data) > MAX_FILE_BYTES:
        raise MeasurementError(f"{path}: larger than {MAX_FILE_BYTES} bytes: not a measurement file")
    try:
        return data.decode("utf-8").splitlines()
    except UnicodeDecodeError as exc:
        raise MeasurementError(f"{path}: byte {exc.start}: not UTF-8 text (a CSV is expected)") from None


def _is_header(cells) -> bool:
    try:
        [float(c) for c in cells if c.strip()]
        return False
    except ValueError:
        return True


def _rows(path, lines):
    """(line number, cells) of the data lines; comments and blank lines skipped."""
    for i, ln in enumerate(lines, start=1):
        s = ln.strip()
        if not s or s.startswith("#"):
            continue
        yield i, [c.strip() for c in s.split(",")]


def read_frf_csv(path) -> FRF:
    """The FRF CSV (module docstring)."""
    rows = list(_rows(path, _read_text(path)))
    if not rows:
        raise MeasurementError(f"{path}: no data lines")
    cols = list(CSV_COLUMNS)
    if _is_header(rows[0][1]):
        line, cols = rows[0][0], [c.strip().strip('"') for c in rows[0][1]]
        known = {"f_hz", *(f"{c} {p}" for c in CHANNELS for p in ("re", "im"))}
        for j, c in enumerate(cols):
            if c not in known:
                if c in ("t_s", "tip_m", "sensor_v", "F_n", "phi_a_v"):
                    raise MeasurementError(f"{path}: line {line}: column '{c}' is a time record's, and a time "
                                           "record needs a t_s column")
                raise MeasurementError(f"{path}: line {line}: column {j + 1} '{c}': unknown; known: "
                                       f"{', '.join(sorted(known))}")
        if "f_hz" not in cols:
            raise MeasurementError(f"{path}: line {line}: field f_hz: the header names no frequency column")
        rows = rows[1:]
    ncol = len(cols)
    data = np.full((len(rows), ncol), np.nan)
    present = np.zeros((len(rows), ncol), dtype=bool)
    for r, (line, cells) in enumerate(rows):
        if len(cells) != ncol:
            raise MeasurementError(f"{path}: line {line}: {len(cells)} fields, expected {ncol} ({', '.join(cols)})")
        for j, c in enumerate(cells):
            if c == "":
                continue
            try:
                data[r, j] = float(c)
            except ValueError:
                raise MeasurementError(f"{path}: line {line}: field {cols[j]} = {c!r}: not a number") from None
            present[r, j] = True
    channels = {}
    for name in CHANNELS:
        jr, ji = (cols.index(f"{name} {p}") if f"{name} {p}" in cols else None for p in ("re", "im"))
        if (jr is None) != (ji is None):
            raise MeasurementError(f"{path}: field {name}: the header has only one of its re/im columns")
        if jr is None or not (present[:, jr].any() or present[:, ji].any()):
            continue
        both = present[:, jr] & present[:, ji]
        if not both.all():
            r = int(np.flatnonzero(~both)[0])
            raise MeasurementError(f"{path}: line {rows[r][0]}: field {name}: empty, while other lines give it "
                                   "(a channel is absent on every line or on none)")
        channels[name] = data[:, jr] + 1j * data[:, ji]
    jf = cols.index("f_hz")
    if not present[:, jf].all():
        r = int(np.flatnonzero(~present[:, jf])[0])
        raise MeasurementError(f"{path}: line {rows[r][0]}: field f_hz: empty")
    if not channels:
        raise MeasurementError(f"{path}: no channel has values: need {', '.join(CHANNELS)}")
    return clean(data[:, jf], channels, str(path))


def read_uff(path) -> FRF:
    """Dataset-58 records of a UFF file (module docstring), all on the same frequency grid."""
    import pyuff

    try:
        uff = pyuff.UFF(str(path))
        types = list(uff.get_set_types())
    except Exception as exc:  # noqa: BLE001 - pyuff raises bare Exceptions for files it cannot parse
        raise MeasurementError(f"{path}: not a readable UFF file ({exc})") from None
    f_ref, channels = None, {}
    for k, t in enumerate(types):
        if int(t) != 58:
            continue
        try:
            rec = uff.read_sets(k)
        except Exception as exc:  # noqa: BLE001
            raise MeasurementError(f"{path}: record {k + 1}: cannot be read ({exc})") from None
        name = str(rec.get("id1", "")).strip()
        if name not in CHANNELS:
            raise MeasurementError(f"{path}: record {k + 1}: field id1 = {name!r}: not a channel; use "
                                   f"{', '.join(CHANNELS)}")
        if name in channels:
            raise MeasurementError(f"{path}: record {k + 1}: field id1 = {name!r}: a second record of this channel")
        y = np.asarray(rec.get("data"))
        x = np.asarray(rec.get("x"), dtype=float)
        if not np.iscomplexobj(y):
            raise MeasurementError(f"{path}: record {k + 1}: field data: real values; an FRF record holds complex "
                                   "ones (ord_data_type 5 or 6)")
        if x.shape != y.shape:
            raise MeasurementError(f"{path}: record {k + 1}: field x: {x.size} abscissae for {y.size} values")
        if f_ref is None:
            f_ref = x
        elif x.shape != f_ref.shape or not np.allclose(x, f_ref, rtol=1e-9, atol=0.0):
            raise MeasurementError(f"{path}: record {k + 1}: field x: a frequency grid other than the first "
                                   "record's (every channel must be on one grid)")
        channels[name] = y
    if not channels:
        raise MeasurementError(f"{path}: no dataset-58 record (set types found: {sorted(set(map(int, types)))})")
    return clean(f_ref, channels, str(path))


def write_uff(path, frf: FRF) -> None:
    """``frf`` as ASCII UFF dataset-58 records (one per channel, ``id1`` its name), written by ``pyuff``.  The
    format gives the abscissae six digits (E13.5) and the values twelve (E20.11).  (pyuff 2.5's binary 58b
    writer keeps one record of several and leaves its files open: not used.)"""
    import os
    import tempfile

    import pyuff

    from ..fileio import atomic_write_bytes

    fd, tmp = tempfile.mkstemp(suffix=".uff")
    os.close(fd)
    os.unlink(tmp)
    try:
        uff = pyuff.UFF(tmp)
        sets = []
        for k, (name, h) in enumerate(frf.channels.items()):
            unit = CHANNELS[name]
            sets.append(pyuff.prepare_58(
                binary=0, id1=name, id2=f"smartbeam {unit}", id3="", id4="", id5="", func_type=4, rsp_node=k + 1,
                rsp_dir=3, ref_node=1, ref_dir=3, data=np.asarray(h, complex), x=np.asarray(frf.f_hz, float),
                abscissa_spec_data_type=18, ordinate_spec_data_type=8 if name == "w_tip/F" else 0,
                orddenom_spec_data_type=13, abscissa_axis_units_lab="Hz", ordinate_axis_units_lab=unit,
                spec_data_type=12))
        uff.write_sets(sets, mode="overwrite")
        with open(tmp, "rb") as fh:
            atomic_write_bytes(path, fh.read())
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


TIME_INPUTS = {"F_n": "F", "phi_a_v": "phi_a"}
TIME_OUTPUTS = {"tip_m": "w_tip", "sensor_v": "phi_s"}
LOOP_COLUMNS = ("t_s", "tip_m", "sensor_v", "control_v", "fault")


def read_time_csv(path, loop_seed: int | None = None, segment_s: float | None = None) -> FRF:
    """H1 estimates of a time record (module docstring).  ``segment_s`` is the Welch segment (default: the longest
    power of two within a quarter of the record, at most 2^17 samples); Hann window, half overlap."""
    from ..control.metrics import h1_estimate

    lines = _read_text(path)
    # Line numbers (1-based) of the header and the data lines; the lines are split into fields only to locate
    # an error: numpy's C parser reads the numbers (a 10 kHz record of minutes is millions of them).
    where = [i + 1 for i, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("#")]
    if not where or not _is_header(lines[where[0] - 1].split(",")):
        raise MeasurementError(f"{path}: line 1: a time record needs a header naming its columns (t_s, ...)")
    hline = where[0]
    cols = [c.strip() for c in lines[hline - 1].split(",")]
    where = where[1:]
    if "t_s" not in cols:
        raise MeasurementError(f"{path}: line {hline}: field t_s: no time column")
    try:
        data = np.loadtxt([lines[i - 1] for i in where], delimiter=",", dtype=float, ndmin=2)
        if data.shape[1] != len(cols):
            raise ValueError
    except ValueError:
        for line, cells in _rows(path, lines):
            if line == hline:
                continue
            if len(cells) != len(cols):
                raise MeasurementError(f"{path}: line {line}: {len(cells)} fields, expected {len(cols)}") from None
            for j, c in enumerate(cells):
                try:
                    float(c)
                except ValueError:
                    raise MeasurementError(f"{path}: line {line}: field {cols[j]} = {c!r}: not a number") from None
        raise
    if data.ndim != 2 or data.shape[0] < 256:
        raise MeasurementError(f"{path}: {data.shape[0]} samples: a time record needs at least 256")
    if not np.all(np.isfinite(data)):
        r, j = np.argwhere(~np.isfinite(data))[0]
        raise MeasurementError(f"{path}: line {where[r]}: field {cols[j]}: not finite (a time record cannot "
                               "skip samples)")
    t = data[:, cols.index("t_s")]
    steps = np.diff(t)
    if not (np.all(steps > 0) and np.ptp(steps) <= 1e-6 * np.mean(steps)):
        med = np.median(steps)
        off = np.flatnonzero(np.abs(steps - med) > 0.5e-6 * abs(med))  # the first sample off the grid
        k = int(off[0]) if off.size else int(np.argmax(np.abs(steps - med)))
        raise MeasurementError(f"{path}: line {where[k + 1]}: field t_s: the samples are not equally spaced")
    dt = float(np.mean(steps))
    col = {c: data[:, j] for j, c in enumerate(cols)}
    inputs = {k: v for k, v in col.items() if k in TIME_INPUTS}
    notes = []
    if tuple(cols) == LOOP_COLUMNS:
        if loop_seed is None:
            raise MeasurementError(f"{path}: a smartbeam-loop record holds no tip force: give the run's --seed "
                                   "(smartbeam identify --loop-seed N) to regenerate it")
        if np.any(col["control_v"] != 0.0):
            raise MeasurementError(f"{path}: field control_v: not zero: an open-loop record is needed (a closed "
                                   "loop's H1 from the force is the closed loop's response)")
        from ..control.noise import held_force

        try:
            from .._firmware import plant as compiled_plant
        except ImportError:
            raise MeasurementError(f"{path}: a smartbeam-loop record: its force's amplitude and hold are the "
                                   "compiled plant's, and the compiled module smartbeam._firmware is not "
                                   "installed (tools/setup.sh)") from None
        plant = compiled_plant()
        if abs(plant.ts_s - dt) > 1e-9 * dt:
            raise MeasurementError(f"{path}: field t_s: sample period {dt:g} s, the compiled plant's is "
                                   f"{plant.ts_s:g} s")
        # The force of step k as the loop draws it; whether row k already sees it is a one-sample delay, a
        # phase of omega * dt that moves no pole.
        inputs = {"F_n": held_force(loop_seed, t.size, plant.noise_hold_steps, plant.noise_std_n)}
        notes.append(f"{path}: tip force regenerated from seed {loop_seed} (the contract's white noise, "
                     f"{plant.noise_std_n:g} N held {plant.noise_hold_steps} samples)")
    active = {k: v for k, v in inputs.items() if np.any(v != 0.0)}
    if len(active) != 1:
        raise MeasurementError(f"{path}: {'no input column' if not active else 'two inputs active at once'} "
                               f"(inputs: {', '.join(TIME_INPUTS)}): give one record per driven input")
    (iname, u), = active.items()
    n = u.size
    # Default segments: the longest power of two within a quarter of the record (7 half-overlapping averages), at
    # most 2^17 samples: the window's leakage widens a lightly damped peak (the 30 s loop record's first mode,
    # 0.4 Hz wide: damping 28 % high with eighths, 9 % with quarters), more averages buy less than that costs.
    nper = int(round(segment_s / dt)) if segment_s else min(1 << 17, 1 << int(math.log2(max(n // 4, 256))))
    channels, coh = {}, {}
    for oname, label in TIME_OUTPUTS.items():
        if oname not in col:
            continue
        name = f"{label}/{TIME_INPUTS[iname]}"
        if name not in CHANNELS:
            continue
        f, H, c = h1_estimate(u, col[oname][:n], dt, nper)
        channels[name], coh[name] = H, c
    if not channels:
        raise MeasurementError(f"{path}: no output column (outputs: {', '.join(TIME_OUTPUTS)})")
    keep = f > 0  # an H1 has a 0 Hz line (the records' means): no response is identified there
    return clean(f[keep], {k: v[keep] for k, v in channels.items()}, str(path), {k: v[keep] for k, v in coh.items()},
                 notes)


def read_measurement(path, loop_seed: int | None = None) -> FRF:
    """Any of the formats above, told by the file's extension and header."""
    p = str(path)
    if p.lower().endswith((".uff", ".unv")):
        return read_uff(path)
    lines = _read_text(path)
    first = next((c for _, c in _rows(path, lines[:50])), None)
    if first is not None and "t_s" in first:
        return read_time_csv(path, loop_seed)
    return read_frf_csv(path)


def write_frf_csv(path, frf: FRF) -> None:
    """``frf`` as the FRF CSV (module docstring), with its header row; 17 significant digits."""
    from ..fileio import atomic_write_text

    names = [c for c in CHANNELS if c in frf.channels]
    cols = ["f_hz"] + [f"{c} {p}" for c in names for p in ("re", "im")]
    rows = [",".join(cols)]
    for i, f in enumerate(frf.f_hz):
        vals = [f] + [v for c in names for v in (frf.channels[c][i].real, frf.channels[c][i].imag)]
        rows.append(",".join(f"{v:.17g}" for v in vals))
    atomic_write_text(path, "\n".join(rows) + "\n")
