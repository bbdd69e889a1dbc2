"""Reading measurements (issue 13): UFF58 written by pyuff and the FRF CSV round-trip; hostile files give one
line naming the file, line/record and field, or a warning saying what was done."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from smartbeam.measured.frf import (
    FRF,
    MeasurementError,
    MeasurementWarning,
    read_frf_csv,
    read_measurement,
    read_uff,
    write_frf_csv,
    write_uff,
)
from smartbeam.measured.identify import identify
from smartbeam.measured.response import check_scale
from smartbeam.measured.synthetic import measure
from smartbeam.model.case import load_case


@pytest.fixture(scope="module")
def frf():
    return measure(load_case(), 2.0011, 450.0013, 400, noise=0.01, seed=3)


def test_uff58_written_by_pyuff_round_trips(frf, tmp_path):
    import pyuff

    path = tmp_path / "beam.uff"
    write_uff(path, frf)
    sets = pyuff.UFF(str(path)).read_sets()
    assert [s["id1"].strip() for s in sets] == list(frf.channels)
    back = read_uff(path)
    assert list(back.channels) == list(frf.channels)
    # ASCII 58: abscissae in E13.5 (6 digits, half a unit of the sixth is 5e-6 relative), values in E20.11.
    np.testing.assert_allclose(back.f_hz, frf.f_hz, rtol=5e-6)
    assert not np.array_equal(back.f_hz, frf.f_hz)  # the tolerance is needed: the format does round
    for c in frf.channels:
        np.testing.assert_allclose(back.channels[c], frf.channels[c], rtol=1e-11)
    assert read_measurement(path).n_lines == frf.n_lines


def test_uff_record_with_an_unknown_channel_is_named(frf, tmp_path):
    path = tmp_path / "bad.uff"
    write_uff(path, frf)
    lines = path.read_text().splitlines()
    k = [i for i, ln in enumerate(lines) if ln.strip() == "w_tip/F"][0]  # the second record's id1
    lines[k] = "accel/F".ljust(80)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(MeasurementError, match=r"bad.uff: record 2: field id1 = 'accel/F': not a channel"):
        read_uff(path)


def test_csv_round_trips_and_may_lack_a_channel(frf, tmp_path):
    path = tmp_path / "beam.csv"
    write_frf_csv(path, frf)
    back = read_frf_csv(path)
    for c in frf.channels:
        np.testing.assert_array_equal(back.channels[c], frf.channels[c])  # 17 digits: exact
    # No header, positional columns, the tip channel left empty on every row.
    text = "\n".join(f"{float(f)!r},{float(h.real)!r},{float(h.imag)!r},," for f, h in zip(frf.f_hz, frf.channels["phi_s/phi_a"]))
    (tmp_path / "one.csv").write_text("# only the patch pair\n" + text + "\n")
    one = read_frf_csv(tmp_path / "one.csv")
    assert list(one.channels) == ["phi_s/phi_a"]


@pytest.mark.parametrize("body, match", [
    ("f_hz,w_tip/F re,w_tip/F im\n1,2,3\n1.5,x,3\n", r"line 3: field w_tip/F re = 'x': not a number"),
    ("f_hz,w_tip/F re,w_tip/F im\n1,2,3\n1.5,2\n", r"line 3: 2 fields, expected 3"),
    ("f_hz,w_tip/F re,w_tip/F imag\n1,2,3\n", r"line 1: column 3 'w_tip/F imag': unknown"),
    ("1,2,3,4,5\n2,3,4,,\n", r"line 2: field w_tip/F: empty, while other lines give it"),
    ("t_s,tip_m,sensor_v,control_v,fault\n" + "".join(f"{k * 1e-4},0,0,0,0\n" for k in range(300)),
     r"holds no tip force: give the run's --seed"),
])
def test_malformed_csv_names_file_line_and_field(tmp_path, body, match):
    path = tmp_path / "m.csv"
    path.write_text(body)
    with pytest.raises(MeasurementError, match=match) as exc:
        read_measurement(path)
    assert str(exc.value).startswith(str(path)) and "\n" not in str(exc.value)


def _warned(fn):
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        out = fn()
    return out, [str(x.message) for x in w if issubclass(x.category, MeasurementWarning)]


def test_nan_rows_unsorted_and_duplicated_lines_are_repaired_and_said(frf, tmp_path):
    rng = np.random.default_rng(1)
    order = rng.permutation(frf.n_lines)
    f = np.concatenate([frf.f_hz[order], frf.f_hz[:5]])
    ch = {c: np.concatenate([h[order], h[:5]]) for c, h in frf.channels.items()}
    ch["w_tip/F"][10] = np.nan
    path = tmp_path / "hostile.csv"
    write_frf_csv(path, FRF(f, ch, "x"))
    back, msgs = _warned(lambda: read_frf_csv(path))
    assert any("1 line(s) with NaN" in m for m in msgs), msgs
    assert any("not in ascending order: sorted" in m for m in msgs), msgs
    assert any("5 frequencies appear more than once: their lines averaged" in m for m in msgs), msgs
    assert back.n_lines == frf.n_lines - (1 if frf.f_hz[order[10]] not in frf.f_hz[:5] else 0)
    assert np.all(np.diff(back.f_hz) > 0)
    assert len(back.notes) == 3
    # Still identifiable: the repairs lost nothing that matters.
    idn, _ = _warned(lambda: identify(back))
    assert len(idn.modes) == 4


def test_one_mode_only_is_identified_with_a_warning():
    frf = measure(load_case(), 5.0, 30.0, 400, noise=0.01, seed=4)
    idn, msgs = _warned(lambda: identify(frf))
    assert len(idn.modes) == 1 and abs(idn.modes[0].frequency_hz / 11.6438 - 1) < 0.003
    assert any("one mode only" in m for m in msgs)


def test_no_resonance_is_a_clear_error():
    frf = measure(load_case(), 20.0, 60.0, 200, noise=0.01, seed=4)
    with pytest.raises(MeasurementError, match="no mode stabilises"):
        identify(frf)


@pytest.mark.parametrize("factor, hint", [(1e3, "milli-units"), (1e-3, "kilo-units"), (1e6, "micro-units")])
def test_a_channel_in_the_wrong_unit_is_refused(frf, factor, hint):
    bad = FRF(frf.f_hz, {**frf.channels, "w_tip/F": frf.channels["w_tip/F"] * factor}, "mm.csv")
    with pytest.raises(MeasurementError, match=rf"mm.csv: channel w_tip/F: its level is .* the channel.s unit is m/N; is it "
                                               rf"in {hint}"):
        check_scale(bad, load_case())
    check_scale(frf, load_case())  # the right unit passes


def test_a_channel_with_the_opposite_sign_is_refused(frf):
    from smartbeam.measured.update import update

    flipped = FRF(frf.f_hz, {**frf.channels, "phi_s/phi_a": -frf.channels["phi_s/phi_a"]}, "flipped.csv")
    idn, _ = _warned(lambda: identify(flipped))
    with pytest.raises(MeasurementError, match=r"flipped.csv: channel phi_s/phi_a: its modal constants have the "
                                               r"opposite sign to the case model's in 4 of 4 modes"):
        update(load_case(), idn)


@pytest.mark.parametrize("mutate, match", [
    (lambda rows: rows.__setitem__(100, "0.0099,1,2,x"), r"line 101: field sensor_v = 'x': not a number"),
    (lambda rows: rows.__setitem__(100, "0.0099,1,2"), r"line 101: 3 fields, expected 4"),
    (lambda rows: rows.__setitem__(100, "0.0099,1,nan,2"), r"line 101: field tip_m: not finite"),
    (lambda rows: rows.__setitem__(100, "0.0199,1,2,3"), r"line 101: field t_s: the samples are not equally"),
])
def test_malformed_time_record_names_line_and_field(tmp_path, mutate, match):
    rows = ["t_s,F_n,tip_m,sensor_v"] + [f"{k * 1e-4!r},{float(np.sin(k))!r},{float(np.cos(k))!r},0.5"
                                         for k in range(1000)]
    mutate(rows)
    path = tmp_path / "rec.csv"
    path.write_text("\n".join(rows) + "\n")
    with pytest.raises(MeasurementError, match=match):
        read_measurement(path)
