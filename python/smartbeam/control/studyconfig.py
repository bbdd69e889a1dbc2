"""The ``[study]`` table of a case file: the control study's scenarios and each design's parameters.

    [study]                      duration, dt, settling_record [s], initial_tip [m], noise_variance [N^2],
                                 noise_hold [s], seeds, first_seed, voltage_limit [V], saturate, lqg_sensor_noise
    [study.kalman]               plant_noise [N^2], sensor_noise [V^2]
    [study.initial]              one table per design: CGVF = {gain}, CAVF = {amplitude, on, off, filter},
    [study.white-noise]          LQR-y = {qy = [q_phi, q_dphi], R}, LQR-x = {scale, modes = [1-based], R}

The LQG designs reuse their LQR's parameters with the Kalman estimator.

Noise units.  ``noise_variance`` [N^2] is the variance of each held sample of the simulated tip force (held over
``noise_hold`` [s]); the Kalman design's ``plant_noise`` and ``sensor_noise`` are the paper's E[w w^T] and
E[v v^T], used as the intensities W [N^2 s] and V [V^2 s] of the continuous Kalman-Bucy problem.  Only W/V sets
the gain; the simulated sensor noise (``lqg_sensor_noise``) is held samples of variance ``sensor_noise``, so the
simulated noises have intensities noise_hold * (noise_variance, sensor_noise), in the design's ratio when
noise_variance = plant_noise (the paper's case).  Every field is checked like the rest
of the case (smartbeam.model.case.CaseError names the field, the value and what is allowed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from ..errors import CaseError, InputError
from ..model.case import Case

SCENARIOS = ("initial", "white-noise")
DESIGNS = ("CGVF", "CAVF", "LQR-y", "LQR-x")
LOOPS = ("open", "CGVF", "CAVF", "LQR-y", "LQG-y", "LQR-x", "LQG-x")


MAX_SAMPLES = 2e7  # white-noise samples over all records
# Peak memory of a study per white-noise sample (the records, their spectra and the lifted simulation's states),
# for the message that refuses a larger one.  Measured (peak RSS, /usr/bin/time -v, `smartbeam study --seeds N`):
# 313 MB at 4e5 samples, 661 MB at 2e6, i.e. 223 B per sample above a 0.23 GB base; 270 B per sample covers both
# (5.4 GB at 2e7, the figure issue 9 reports; the measured slope predicts 4.7 GB there).
BYTES_PER_SAMPLE = 270


@dataclass(frozen=True)
class StudyConfig:
    """The validated ``[study]`` table (module docstring; the defaults are the paper's study).

    Parameters
    ----------
    duration : float, optional
        The length of each white-noise record [s].
    dt : float, optional
        The simulation step [s].
    settling_record : float, optional
        The length of the initial-field record [s].
    initial_tip : float, optional
        The initial field's tip deflection [m].
    noise_variance : float, optional
        The variance of each held sample of the tip force [N^2].
    noise_hold : float, optional
        How long each sample is held [s], a whole number of steps.
    seeds : int, optional
        The number of white-noise records, >= 2.
    first_seed : int, optional
        The first record's seed.
    voltage_limit : float, optional
        The actuator's voltage limit [V].
    saturate : bool, optional
        Clip every loop at the voltage limit.
    lqg_sensor_noise : bool, optional
        Add the Kalman design's sensor noise to the LQG loops' measurement.
    plant_noise : float, optional
        The Kalman design's plant-noise intensity W [N^2 s].
    sensor_noise : float, optional
        Its sensor-noise intensity V [V^2 s].
    designs : dict, optional
        Scenario -> design name -> parameter dict.
    """

    duration: float = 2.0
    dt: float = 1e-4
    settling_record: float = 5.0
    initial_tip: float = 1.5e-3
    noise_variance: float = 4e-4
    noise_hold: float = 1e-3
    seeds: int = 20
    first_seed: int = 1
    voltage_limit: float = 300.0
    saturate: bool = False
    lqg_sensor_noise: bool = False
    plant_noise: float = 4e-4
    sensor_noise: float = 1.0
    designs: dict = field(default_factory=dict)  # scenario -> design name -> parameter dict

    @property
    def hold_steps(self) -> int:
        """The steps each noise sample is held, noise_hold / dt."""
        return int(round(self.noise_hold / self.dt))

    def steps(self, seconds: float) -> int:
        """Steps in a length of time, rounded up to whole hold intervals.

        Parameters
        ----------
        seconds : float
            The time [s].

        Returns
        -------
        int
            A multiple of :attr:`hold_steps`.
        """
        m = self.hold_steps
        return int(math.ceil(round(seconds / self.dt, 6) / m)) * m

    def with_duration(self, duration: float) -> "StudyConfig":
        """A copy with another white-noise record length, checked as ``--duration`` is.

        Parameters
        ----------
        duration : float
            The record length [s], > 0.

        Returns
        -------
        StudyConfig
            The copy.

        Raises
        ------
        InputError
            A duration <= 0, or records too large for memory.
        """
        if not duration > 0:
            raise InputError(f"--duration {duration!r}: must be > 0 s")
        new = replace(self, duration=float(duration))
        new.check_size("--duration")
        return new

    def check_size(self, where: str) -> None:
        """Refuse records that would not fit in memory, before any work.

        Every white-noise record is held as (seeds x steps) arrays of a few signals, and the lifted simulation
        keeps a state per hold interval.

        Parameters
        ----------
        where : str
            The field or option the message names (``"--duration"``, ``"study.settling_record"``).

        Raises
        ------
        InputError
            More than MAX_SAMPLES samples.
        """
        samples = self.seeds * self.duration / self.dt + self.settling_record / self.dt
        if samples > MAX_SAMPLES:
            what = (f"{self.seeds} records of {self.duration:g} s" if where != "study.settling_record"
                    else f"an initial-field record of {self.settling_record:g} s")
            raise InputError(f"{where}: {what} at dt = {self.dt:g} s make {samples:.3g} samples; at most "
                             f"{MAX_SAMPLES:.0e} fit in memory (about {MAX_SAMPLES * BYTES_PER_SAMPLE / 1e9:.1f} GB): "
                             "shorten the records or use fewer seeds")


# Ranges of the design weights and noise intensities: far outside them the Riccati equations are beyond double
# precision (scipy then fails with a message that names no field, or returns a loop that is not stable).
WEIGHT_RANGE = (1e-12, 1e12)
SCALE_RANGE = (1e-12, 1e20)


def _num(d, key, where, default, positive=True, allow_inf=False, bounds=None):
    v = d.get(key, default)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v) or (math.isinf(v) and not allow_inf):
        raise CaseError(f"{where}.{key}", v, "must be a finite number" + (" or inf" if allow_inf else ""))
    if positive and not v > 0:
        raise CaseError(f"{where}.{key}", v, "must be > 0")
    if bounds is not None and not bounds[0] <= v <= bounds[1]:
        raise CaseError(f"{where}.{key}", v, f"must lie in [{bounds[0]:g}, {bounds[1]:g}] (beyond that the design "
                        "equations exceed double precision)")
    return float(v)


def _int(d, key, where, default, minimum):
    v = d.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise CaseError(f"{where}.{key}", v, f"must be an integer >= {minimum}")
    return v


def _bool(d, key, where, default):
    v = d.get(key, default)
    if not isinstance(v, bool):
        raise CaseError(f"{where}.{key}", v, "must be true or false")
    return v


def _known(d, where, known):
    for k in d:
        if k not in known:
            raise CaseError(f"{where}.{k}", d[k], f"unknown field; known: {', '.join(sorted(known))}")


def _design(name, d, where, n_modes):
    if not isinstance(d, dict):
        raise CaseError(where, d, "must be a table")
    if name == "CGVF":
        _known(d, where, {"gain"})
        return {"gain": _num(d, "gain", where, None)}
    if name == "CAVF":
        _known(d, where, {"amplitude", "on", "off", "filter", "bandpass_damping"})
        on = _num(d, "on", where, 0.0, positive=False)
        off = _num(d, "off", where, math.inf, allow_inf=True)
        if not off > on or on < 0:
            raise CaseError(f"{where}.off", off, f"the window needs 0 <= on < off (on = {on})")
        filt = d.get("filter", "ideal")
        if filt not in ("ideal", "bandpass"):
            raise CaseError(f"{where}.filter", filt, "allowed: 'ideal', 'bandpass'")
        bd = _num(d, "bandpass_damping", where, 0.2)
        return {"amplitude": _num(d, "amplitude", where, None), "on": on, "off": off, "filter": filt,
                "bandpass_damping": bd}
    if name == "LQR-y":
        _known(d, where, {"qy", "R"})
        qy = d.get("qy", [1.0, 1.0])
        if (not isinstance(qy, list) or len(qy) != 2 or
                not all(isinstance(q, (int, float)) and not isinstance(q, bool) and q >= 0 for q in qy) or sum(qy) == 0):
            raise CaseError(f"{where}.qy", qy, "must be two weights >= 0 (phi_s, phi_s'), not both zero")
        if any(q > WEIGHT_RANGE[1] or 0 < q < WEIGHT_RANGE[0] for q in qy):
            raise CaseError(f"{where}.qy", qy, f"each weight must be 0 or lie in [{WEIGHT_RANGE[0]:g}, "
                            f"{WEIGHT_RANGE[1]:g}]")
        return {"qy": [float(q) for q in qy], "R": _num(d, "R", where, None, bounds=WEIGHT_RANGE)}
    _known(d, where, {"scale", "modes", "R"})
    modes = d.get("modes", [1])
    if (not isinstance(modes, list) or not modes or
            not all(isinstance(m, int) and not isinstance(m, bool) and 1 <= m <= n_modes for m in modes)):
        raise CaseError(f"{where}.modes", modes, f"must be a non-empty list of mode numbers in 1..{n_modes}")
    return {"scale": _num(d, "scale", where, 1e10, bounds=SCALE_RANGE), "modes": list(modes),
            "R": _num(d, "R", where, None, bounds=WEIGHT_RANGE)}


def study_config(case: Case) -> StudyConfig:
    """The validated study configuration of a case.

    Parameters
    ----------
    case : Case
        A validated case (:func:`smartbeam.load_case`); its ``[study]`` table is read.  Every field has the
        paper's default except the designs, which the table must give for both scenarios.

    Returns
    -------
    StudyConfig
        Durations and sample period [s], initial tip [m], noise variance [N^2] held over ``noise_hold`` [s],
        voltage limit [V], seeds, Kalman intensities, and the designs per scenario.

    Raises
    ------
    CaseError
        A field is missing, unknown or out of range (the message names it).
    """
    raw = case.extra.get("study")
    if raw is None:
        raise CaseError("study", None, "is missing: the control study needs a [study] table (see the built-in case)")
    if not isinstance(raw, dict):
        raise CaseError("study", raw, "must be a table")
    w = "study"
    _known(raw, w, {"duration", "dt", "settling_record", "initial_tip", "noise_variance", "noise_hold", "seeds",
                    "first_seed", "voltage_limit", "saturate", "lqg_sensor_noise", "kalman", *SCENARIOS})
    kal = raw.get("kalman", {})
    if not isinstance(kal, dict):
        raise CaseError("study.kalman", kal, "must be a table")
    _known(kal, "study.kalman", {"plant_noise", "sensor_noise"})
    cfg = StudyConfig(
        duration=_num(raw, "duration", w, 2.0), dt=_num(raw, "dt", w, 1e-4),
        settling_record=_num(raw, "settling_record", w, 5.0), initial_tip=_num(raw, "initial_tip", w, 1.5e-3),
        noise_variance=_num(raw, "noise_variance", w, 4e-4), noise_hold=_num(raw, "noise_hold", w, 1e-3),
        seeds=_int(raw, "seeds", w, 20, 2), first_seed=_int(raw, "first_seed", w, 1, 0),
        voltage_limit=_num(raw, "voltage_limit", w, 300.0), saturate=_bool(raw, "saturate", w, False),
        lqg_sensor_noise=_bool(raw, "lqg_sensor_noise", w, False),
        plant_noise=_num(kal, "plant_noise", "study.kalman", 4e-4, bounds=WEIGHT_RANGE),
        sensor_noise=_num(kal, "sensor_noise", "study.kalman", 1.0, bounds=WEIGHT_RANGE),
    )
    ratio = cfg.noise_hold / cfg.dt
    if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
        raise CaseError("study.noise_hold", cfg.noise_hold, f"must be a whole multiple of study.dt = {cfg.dt:g} s")
    if cfg.dt > 1.0 / (20.0 * max(1.0, 400.0)):
        raise CaseError("study.dt", cfg.dt, "must be <= 1/(20 * 400 Hz) = 1.25e-4 s to resolve the 4th mode")
    designs: dict[str, dict[str, dict]] = {}
    for sc in SCENARIOS:
        tab = raw.get(sc)
        if not isinstance(tab, dict):
            raise CaseError(f"study.{sc}", tab, f"is missing: a table with the designs {', '.join(DESIGNS)}")
        _known(tab, f"study.{sc}", set(DESIGNS))
        designs[sc] = {}
        for name in DESIGNS:
            if name not in tab:
                raise CaseError(f"study.{sc}.{name}", None, "is missing")
            designs[sc][name] = _design(name, tab[name], f"study.{sc}.{name}", case.modes)
    cfg = replace(cfg, designs=designs)
    # The longer record is the one too large: name that field.
    field_name, value = (("study.settling_record", cfg.settling_record) if cfg.settling_record > cfg.duration
                         else ("study.duration", cfg.duration))
    try:
        cfg.check_size(field_name)
    except ValueError as exc:
        raise CaseError(field_name, value, str(exc).split(": ", 1)[1]) from None
    return cfg
