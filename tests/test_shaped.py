"""The shaped designs' output filters (smartbeam.discrete.shaped.butter_ss / shaping_ss), written out in numpy to
keep scipy.signal and python-control off the study's import path: the same bits as the library calls they
replace, and the closed forms of a Butterworth low-pass and a washout."""

from __future__ import annotations

import math

import numpy as np
import pytest

from smartbeam.discrete.shaped import butter_ss, shaping_ss

CASES = [(order, f) for order in (1, 2, 3, 4) for f in (40.0, 60.0, 137.3, 2000.0)]


def _response(A, B, C, D, s):
    n = A.shape[0]
    return (C @ np.linalg.solve(s * np.eye(n) - A, B) + D)[0, 0] if n else D[0, 0]


@pytest.mark.parametrize("order,f", CASES)
def test_butter_ss_is_scipy_bit_for_bit(order, f):
    sig = pytest.importorskip("scipy.signal")
    b, a = sig.butter(order, 2 * math.pi * f, analog=True)
    for ours, theirs in zip(butter_ss(order, f), sig.tf2ss(b, a)):
        np.testing.assert_array_equal(ours, theirs)       # exact: the headers' bytes depend on these bits


@pytest.mark.parametrize("order,f", CASES)
@pytest.mark.parametrize("washout_hz", [0.0, 0.5, 3.0])
def test_shaping_ss_is_python_control_series_bit_for_bit(order, f, washout_hz):
    control = pytest.importorskip("control")
    sig = pytest.importorskip("scipy.signal")
    sys = control.ss(*sig.tf2ss(*sig.butter(order, 2 * math.pi * f, analog=True)))
    if washout_hz > 0:
        w = 2 * math.pi * washout_hz
        sys = control.series(control.ss([[-w]], [[1.0]], [[-w]], [[1.0]]), sys)
    for ours, theirs in zip(shaping_ss(order, f, washout_hz), (sys.A, sys.B, sys.C, sys.D)):
        np.testing.assert_array_equal(ours, theirs)


@pytest.mark.parametrize("order,f", CASES)
def test_butterworth_closed_form(order, f):
    # |H(jw)|^2 = 1 / (1 + (w/wc)^(2n)): unit DC gain, -3 dB at wc, -20 n dB/decade; rtol 1e-12: a solve
    # of an order <= 4 companion matrix at a few frequencies, float rounding only.
    A, B, C, D = butter_ss(order, f)
    wc = 2 * math.pi * f
    for ratio in (0.0, 0.3, 1.0, 3.0, 10.0):
        h = _response(A, B, C, D, 1j * ratio * wc)
        assert abs(h) ** 2 == pytest.approx(1.0 / (1.0 + ratio ** (2 * order)), rel=1e-12)


def test_washout_blocks_dc_and_passes_the_band():
    # s/(s + w_w) in series with the roll-off: exactly 0 at DC (no static feedback), and between the corners
    # the product of the two closed forms.  Tolerances: at DC the response is D + C (-A)^-1 B, the washout's
    # 1 - w_w (1 / w_w), terms of size 1, so 1e-15 absolute is a few units of rounding (measured 0); in the band
    # a 3x3 solve, float rounding only, rtol 1e-12 (measured 1.6e-16).
    A, B, C, D = shaping_ss(2, 60.0, 3.0)
    assert A.shape == (3, 3)
    assert abs(_response(A, B, C, D, 0.0)) < 1e-15
    w = 2 * math.pi * 20.0
    ww, wc = 2 * math.pi * 3.0, 2 * math.pi * 60.0
    expected = (1j * w / (1j * w + ww)) * (wc ** 2 / ((1j * w) ** 2 + math.sqrt(2) * wc * 1j * w + wc ** 2))
    assert _response(A, B, C, D, 1j * w) == pytest.approx(expected, rel=1e-12)


def test_order_zero_is_unity_or_washout_alone():
    # the washout alone: a 1x1 solve, 1 - w / (s + w), rounding of terms up to w / |s| ~ 2.5 times the result's
    # size; rtol 1e-14 is 20x that (measured 3.4e-16)
    A, B, C, D = shaping_ss(0, 60.0)
    assert A.shape == (0, 0) and D[0, 0] == 1.0
    A, B, C, D = shaping_ss(0, 60.0, 2.0)
    w = 2 * math.pi * 2.0
    s = 1j * 5.0
    assert _response(A, B, C, D, s) == pytest.approx(s / (s + w), rel=1e-14)
