"""Identification and updating on a measurement the package did not make the easy way (issue 13): the FRFs of a
perturbed FE beam (core E -4 %, the actuator's coupling +8 %, damping 0.2-0.6 %) with 1 % complex noise, a 0.5 Hz
sensor high-pass and a 2000-line grid that falls on no mode (2.0011 Hz + k * 0.2241 Hz).

Tolerances (the issue's): frequencies 0.3 %, damping 15 %, the perturbed parameters 1 %.  The noise is seeded, so
the numbers are fixed; the margins they keep are printed in the failure messages."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from smartbeam.measured.identify import identify
from smartbeam.measured.synthetic import measure
from smartbeam.measured.update import update
from smartbeam.model.build import build
from smartbeam.model.case import load_case

DAMPING = (0.006, 0.004, 0.002, 0.003)


def perturbed(case, core_e=0.96, actuator=1.08, sensor=1.0, tip_mass=0.0, damping=DAMPING):
    scale = {"actuator": actuator, "sensor": sensor}
    return case.with_changes(core_material=replace(case.core_material, E=case.core_material.E * core_e),
                             patches=tuple(replace(p, coupling_scale=scale[p.role]) for p in case.patches),
                             tip_mass=tip_mass, damping=damping)


@pytest.fixture(scope="module")
def run():
    c0 = load_case()
    truth = perturbed(c0)
    frf = measure(truth, 2.0011, 450.0013, 2000, noise=0.01, highpass_hz=0.5, seed=13)
    idn = identify(frf)
    return c0, truth, frf, idn, update(c0, idn)


def test_frequencies_and_damping_recovered(run):
    c0, truth, frf, idn, _ = run
    bm = build(truth)
    assert len(idn.modes) == 4
    for m, f, z in zip(idn.modes, bm.modal.frequencies_hz, DAMPING):
        assert abs(m.frequency_hz / f - 1) < 0.003, (m.frequency_hz, f)
        assert abs(m.damping / z - 1) < 0.15, (m.damping, z)
        # The standard deviations are honest within a factor of a few: the error is not 10 sigma.
        assert abs(m.frequency_hz - f) < 5 * m.sigma_frequency_hz + 1e-6 * f


def test_perturbed_parameters_recovered(run):
    c0, truth, frf, idn, upd = run
    p = {q.name: q for q in upd.parameters}
    assert abs(p["core_E"].value / truth.core_material.E - 1) < 0.01, p["core_E"]
    assert abs(p["coupling_scale.actuator"].value / 1.08 - 1) < 0.01, p["coupling_scale.actuator"]
    # The sensor's scale is not separable from the actuator's with these two channels: held, and said so.
    assert p["coupling_scale.sensor"].status == "held" and p["coupling_scale.sensor"].value == 1.0
    assert any("not separable" in n for n in upd.notes)
    # No tip mass in the truth: the data do not ask for one.
    assert p["tip_mass"].status == "held"
    for z_true, q in zip(DAMPING, [p[f"damping[{j}]"] for j in range(4)]):
        assert abs(q.value / z_true - 1) < 0.15


def test_updated_model_matches_the_measurement(run):
    """Issue 13's done-when: the updated case's four frequencies within 0.5 % of the measured, its static
    actuator-to-sensor coupling within 3 %."""
    c0, truth, frf, idn, upd = run
    for r in upd.per_mode:
        assert abs(r["frequency_error_pct"]) < 0.5, r
        # The original case misses by 2 %: the test could fail.
        assert abs(r["original_hz"] / r["measured_hz"] - 1) > 0.015
    s = upd.fit["static"]["phi_s/phi_a"]
    assert abs(s["updated_error_pct"]) < 3.0
    assert abs(s["original"] / s["measured"] - 1) > 0.03


def test_refinement_is_measurably_better_than_lscf_lsfd(run):
    """The variable-projection refinement lowers the misfit to the noise level and the pole errors below LSCF's."""
    c0, truth, frf, idn, _ = run
    raw = identify(frf, refine=False)
    f_true = build(truth).modal.frequencies_hz
    err_raw = np.abs([m.frequency_hz for m in raw.modes] / f_true - 1)
    err_ref = np.abs([m.frequency_hz for m in idn.modes] / f_true - 1)
    z_raw = np.abs(np.array([m.damping for m in raw.modes]) / DAMPING - 1)
    z_ref = np.abs(np.array([m.damping for m in idn.modes]) / DAMPING - 1)
    assert idn.fit["rms_relative_misfit"] < raw.fit["rms_relative_misfit"]
    assert idn.fit["rms_relative_misfit"] < 1.05 * idn.fit["noise_estimate_relative"]
    assert err_ref.max() <= err_raw.max() and z_ref.max() < z_raw.max(), (err_raw, err_ref, z_raw, z_ref)


def test_a_tip_mass_is_found_when_the_data_ask_for_it():
    c0 = load_case()
    truth = perturbed(c0, tip_mass=0.002)  # 2 g, 3 % of the beam's mass
    idn = identify(measure(truth, 2.0011, 450.0013, 2000, noise=0.01, highpass_hz=0.5, seed=5))
    p = {q.name: q for q in update(c0, idn).parameters}
    assert p["tip_mass"].status == "fitted"
    assert abs(p["tip_mass"].value - 0.002) < 0.0002, p["tip_mass"]
    assert abs(p["core_E"].value / truth.core_material.E - 1) < 0.01


def test_a_phi_s_f_channel_separates_the_two_patches():
    """With the hammer's second channel (sensor voltage per tip force) the sensor's scale is determined on its
    own: the sensor perturbed by +8 % instead of the actuator, both recovered to 1 %."""
    c0 = load_case()
    truth = perturbed(c0, actuator=1.0, sensor=1.08)
    frf = measure(truth, 2.0011, 450.0013, 2000, noise=0.01, highpass_hz=0.5, seed=21,
                  channels=("phi_s/phi_a", "w_tip/F", "phi_s/F"))
    p = {q.name: q for q in update(c0, identify(frf)).parameters}
    assert p["coupling_scale.sensor"].status == "fitted"
    assert abs(p["coupling_scale.sensor"].value / 1.08 - 1) < 0.01, p["coupling_scale.sensor"]
    assert abs(p["coupling_scale.actuator"].value - 1) < 0.01, p["coupling_scale.actuator"]
    assert abs(p["core_E"].value / truth.core_material.E - 1) < 0.01


def test_a_logarithmic_grid_is_identified_as_well():
    """LSCF needs equal spacing: a log-spaced measurement is interpolated for the poles only, and the
    refinement on the measured lines gives the same accuracy (frequencies 0.3 %, damping 15 %)."""
    from smartbeam.measured.frf import clean
    from smartbeam.measured.response import case_frf

    truth = perturbed(load_case())
    f = np.geomspace(2.0011, 450.0013, 2000)
    H = case_frf(truth, f)
    rng = np.random.default_rng(1)
    noisy = {c: H[c] * (1 + 0.01 * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)) / np.sqrt(2))
             for c in ("phi_s/phi_a", "w_tip/F")}
    idn = identify(clean(f, noisy, "log.csv"))
    for m, ft, z in zip(idn.modes, build(truth).modal.frequencies_hz, DAMPING):
        assert abs(m.frequency_hz / ft - 1) < 0.003 and abs(m.damping / z - 1) < 0.15


def test_the_residues_are_measurably_better_than_sdypy_ema_lsfd(run):
    """sdypy-ema's own LSFD at the same LSCF poles (complex residues, a constant upper residual, lines unweighted)
    against ours (the pseudo-mode above the band, the high-pass's 1/s, lines over |H|, poles refined): the modal
    constants' largest error, per channel, at least halved.  (Measured: phi_s/phi_a 0.73 % against 0.29 %, where
    the high-pass's second-order term is left in both; w_tip/F 8.6 % against 0.07 %, mode 4 next to the fifth
    mode above the band that a constant upper residual cannot follow.)"""
    from sdypy.EMA.EMA import LSFD

    c0, truth, frf, idn, _ = run
    mm = build(truth).modal
    true = {"phi_s/phi_a": mm.c_sens * -mm.b_act, "w_tip/F": mm.t_tip * mm.f_tip}
    raw = identify(frf, refine=False)
    poles = np.array([2 * np.pi * m.frequency_hz * (-m.damping + 1j * np.sqrt(1 - m.damping ** 2))
                      for m in raw.modes])
    H = np.vstack([frf.channels[c] for c in frf.channels])
    A = np.asarray(LSFD(poles, H, frf.f_hz, True, True, 0, frf.f_hz.size, "receptance")[0])
    for k, c in enumerate(frf.channels):
        # r/(s - p) + conj: numerator 2 Re(r) s - 2 Re(r conj(p)), so a = -2 Re(r conj(p)).
        err_sdypy = np.max(np.abs(-2 * np.real(A[k] * np.conj(poles)) / true[c] - 1))
        err_ours = np.max(np.abs(np.array([m.a[c] for m in idn.modes]) / true[c] - 1))
        assert err_ours < err_sdypy / 2, (c, err_ours, err_sdypy)
