"""PPF on mode 1 (smartbeam.discrete.resonant): the filter against its closed form, the prewarped Tustin map
against python-control's, and the law on the rig truth (the report's classical reference)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from smartbeam.control.lti import tf_ss, tustin
from smartbeam.discrete.resonant import ppf, ppf_continuous


def _fr(A, B, C, D, z):
    n = A.shape[0]
    return np.array([(C @ np.linalg.solve(zz * np.eye(n) - A, B) + D)[0, 0] for zz in np.atleast_1d(z)])


@pytest.mark.parametrize("washout", [0.0, 2 * math.pi * 1.0])
def test_ppf_filter_is_its_closed_form(washout):
    k, wf, zf = 12.0, 2 * math.pi * 14.0, 0.2
    A, B, C, D = ppf_continuous(k, wf, zf, washout)
    for w in (0.3, 5.0, wf, 300.0):
        s = 1j * w
        want = k * wf ** 2 / (s * s + 2 * zf * wf * s + wf * wf) * (s / (s + washout) if washout else 1.0)
        # a solve of a 2x2 or 3x3 system: rounding only
        assert _fr(A, B, C, D, s)[0] == pytest.approx(want, rel=1e-13)


@pytest.mark.parametrize("washout", [0.0, 2 * math.pi * 1.0])
def test_tustin_is_python_controls_prewarped_tustin(washout):
    control = pytest.importorskip("control")
    k, wf, zf, ts = -12.0, 2 * math.pi * 14.0, 0.2, 1e-4
    A, B, C, D = ppf_continuous(k, wf, zf, washout)
    ours = tustin(A, B, C, D, ts, wf)
    theirs = control.sample_system(control.ss(A, B, C, D), ts, method="tustin", prewarp_frequency=wf)
    z = np.exp(1j * np.array([1e-4, 1e-2, wf * ts, 0.5, 3.0]))
    # the same formulas (scipy's gbt, alpha 1/2): equal to rounding, relative 1e-12 over the band
    np.testing.assert_allclose(_fr(*ours, z), _fr(theirs.A, theirs.B, theirs.C, theirs.D, z), rtol=1e-12)
    # prewarped: the discrete response equals the continuous one at w_f (to rounding, 1e-10 of a 1e-4 s map)
    assert _fr(*ours, np.exp(1j * wf * ts))[0] == pytest.approx(_fr(A, B, C, D, 1j * wf)[0], rel=1e-10)


def test_ppf_refuses_a_bad_tuning():
    from smartbeam.errors import InputError
    from smartbeam.model.build import build

    with pytest.raises(InputError, match="PPF"):
        ppf(build(None), None, 1e4, 0.0, 1.2, 0.2)


@pytest.mark.parametrize("num, den", [([2 * 0.2 * 73.1, 0.0, 0.0], np.polymul([1.0, 2 * 0.2 * 73.1, 73.1 ** 2],
                                                                            [1 / (2 * math.pi * 2000), 1.0])),
                                      ([1.0], [1.0, 3.0]), ([2.0, 1.0], [4.0, 2.0, 1.0]), ([3.0], [2.0])])
def test_tf_ss_and_tustin_are_scipy_and_python_control_bit_for_bit(num, den):
    # the CAVF band-pass (paper.discrete_cavf) and small cases, a non-monic den among them: the same canonical
    # form as scipy.signal.tf2ss and the same prewarped map as python-control's sample_system, exactly (the
    # paper designs' headers are these bits)
    control = pytest.importorskip("control")
    sig = pytest.importorskip("scipy.signal")
    for ours, theirs in zip(tf_ss(num, den), sig.tf2ss(num, den)):
        np.testing.assert_array_equal(ours, np.atleast_2d(theirs))
    w = 73.1
    if len(den) > 1:
        sysd = control.sample_system(control.tf2ss(control.tf(num, den), method="scipy"), 1e-4, method="tustin",
                                     prewarp_frequency=w)
        for ours, theirs in zip(tustin(*tf_ss(num, den), 1e-4, w), (sysd.A, sysd.B, sysd.C, sysd.D)):
            np.testing.assert_array_equal(ours, theirs)
