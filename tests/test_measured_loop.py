"""A record of the compiled firmware loop (smartbeam-loop, open loop under white noise) identifies the compiled
plant's modes (issue 13): to 0.5 % in frequency against the modes the plant header lists.

The executable is the installed one (next to the Python interpreter, or SMARTBEAM_LOOP); the record holds no tip
force, which the reader regenerates from the run's seed (the contract's white noise)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from smartbeam.measured.frf import read_time_csv
from smartbeam.measured.identify import identify

ROOT = Path(__file__).resolve().parents[1]


def _loop_exe():
    exe = os.environ.get("SMARTBEAM_LOOP") or shutil.which("smartbeam-loop") or str(
        Path(sys.executable).parent / "smartbeam-loop")
    return exe if Path(exe).exists() else None


def _header_modes(path: Path):
    """(f [Hz], zeta) of the modes a plant header's comment lists ('   1:     11.644 Hz, zeta 0.0171, ...')."""
    rows = re.findall(r"^\s*\*\s+\d+:\s+([0-9.]+) Hz, zeta ([0-9.]+), (\S+?)[,\s]", path.read_text(), re.MULTILINE)
    return [(float(f), float(z)) for f, z, kind in rows if kind.startswith("flexural")]


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    exe = _loop_exe()
    if exe is None:
        pytest.skip("smartbeam-loop is not installed (tools/setup.sh builds it)")
    out = tmp_path_factory.mktemp("loop") / "open.csv"
    subprocess.run([exe, "--controller", "open", "--scenario", "white-noise", "--duration", "30", "--seed", "7",
                    "--out", str(out)], check=True, capture_output=True, text=True)
    return out


def test_loop_record_identifies_the_compiled_plant(record):
    frf = read_time_csv(record, loop_seed=7)
    assert set(frf.channels) == {"w_tip/F", "phi_s/F"}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        idn = identify(frf.band(2.0, 450.0))
    plant = _header_modes(ROOT / "firmware" / "generated" / "smartbeam_plant.h")[:4]
    assert len(plant) == 4 and len(idn.modes) == 4
    for m, (f, z) in zip(idn.modes, plant):
        assert abs(m.frequency_hz / f - 1) < 0.005, (m.frequency_hz, f)
    # The README's damping figures: the H1 of 6.6 s Hann segments (0.15 Hz lines) widens mode 1's 0.4 Hz
    # half-power band by leakage (9 % high); the others within 3 %.  The 15 % holds for all four.
    z_err = [m.damping / z - 1 for m, (f, z) in zip(idn.modes, plant)]
    assert 0.0 < z_err[0] < 0.15 and max(abs(e) for e in z_err[1:]) < 0.03, z_err
    # The force really is the record's: with a wrong seed the coherence collapses.
    wrong = read_time_csv(record, loop_seed=8)
    assert np.nanmedian(wrong.coherence["w_tip/F"]) < 0.1 < np.nanmedian(frf.coherence["w_tip/F"])


def test_a_users_time_record_with_its_force_column_gives_the_same_h1(record, tmp_path):
    """A user's record names its input (F_n) and outputs (tip_m, sensor_v): the same H1 as the loop record with
    its regenerated force (the same arrays through the same estimator, to the CSV's 17 digits)."""
    from smartbeam._firmware import plant
    from smartbeam.control.noise import held_force

    data = np.loadtxt(record, delimiter=",", skiprows=1)
    p = plant()
    force = held_force(7, data.shape[0], p.noise_hold_steps, p.noise_std_n)
    user = tmp_path / "user.csv"
    np.savetxt(user, np.column_stack([data[:, 0], force, data[:, 1], data[:, 2]]), fmt="%.17g", delimiter=",",
               header="t_s,F_n,tip_m,sensor_v", comments="")
    a, b = read_time_csv(record, loop_seed=7), read_time_csv(user)
    np.testing.assert_array_equal(a.f_hz, b.f_hz)
    for c in a.channels:
        np.testing.assert_allclose(b.channels[c], a.channels[c], rtol=1e-12)
