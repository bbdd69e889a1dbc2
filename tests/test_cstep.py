"""The generated C99 step functions (smartbeam.codegen.cstep, ``smartbeam codegen --c-step``) against the C++ firmware.

Each controller's ``smartbeam_<id>_step.h`` is compiled as strict C99 (warnings as errors, no C++ and no Eigen
on the include path) into a driver that steps it over a sensor record; the result is compared sample by
sample with the bound C++ firmware (smartbeam._firmware, the contract's literal form) on the same record.

Tolerance: the applied voltage within 1e-12 of the record's largest voltage, fault codes exactly.  Both are
double precision on the same header numbers and the same operations; they differ only in the order of the
NZ-term sums (the firmware pairs even and odd columns), i.e. rounding of a few ulps, propagated through the
controller's own stable recursion (observed: 1e-15 relative).
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from smartbeam.codegen import command as codegen
from smartbeam.codegen.cstep import step_file
from smartbeam.ids import CONTROLLER_IDS, ID_PARTS
from smartbeam.discrete.contract import Options

fw = pytest.importorskip("smartbeam._firmware")
CC = shutil.which("cc") or shutil.which("gcc")
ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "firmware" / "generated"
N = 3000

# (and, its module fixtures being expensive, the whole file on one xdist worker: --dist loadgroup)
pytestmark = [pytest.mark.skipif(CC is None, reason="no C compiler"), pytest.mark.xdist_group("test_cstep")]

DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include "smartbeam_%(cid)s_step.h"
/* argv[1]: binary file of doubles (the sensor record); prints u and the fault code per sample. */
int main(int argc, char **argv) {
    FILE *f;
    double y;
    sb_%(cid)s_state s;
    if (argc != 2 || (f = fopen(argv[1], "rb")) == NULL) return 2;
    sb_%(cid)s_reset(&s);
    while (fread(&y, sizeof y, 1, f) == 1) {
        double u = (double)sb_%(cid)s_step(&s, (SB_STEP_REAL)y);
        printf("%%.17g %%d\n", u, s.fault);
    }
    fclose(f);
    return 0;
}
"""


@pytest.fixture(scope="module")
def gen():
    return codegen.generate(None, Options(), override_gate=True, c_step=True)


@pytest.fixture(scope="module")
def built(gen, tmp_path_factory):
    """Driver executables, double and float, per controller: the step headers of this generation over the
    committed data headers (the numbers the bindings were compiled from)."""
    d = tmp_path_factory.mktemp("cstep")
    exes = {}
    for cid in CONTROLLER_IDS:
        (d / step_file(cid)).write_text(gen.files[step_file(cid)])
        src = d / f"drive_{cid}.c"
        src.write_text(DRIVER % {"cid": cid})
        for real in ("double", "float"):
            exe = d / f"drive_{cid}_{real}"
            r = subprocess.run([CC, "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-Wshadow",
                                f"-DSB_STEP_REAL={real}", "-O2", f"-I{d}", f"-I{COMMITTED}", str(src), "-o", str(exe)],
                               capture_output=True, text=True, timeout=120)
            assert r.returncode == 0, r.stderr
            exes[cid, real] = exe
    return d, exes


def _run(exe, y, d, tag):
    path = d / f"y_{tag}.bin"
    np.asarray(y, dtype="<f8").tofile(path)
    out = subprocess.run([str(exe), str(path)], capture_output=True, text=True, timeout=60, check=True).stdout
    a = np.array([ln.split() for ln in out.splitlines()], dtype=float).reshape(-1, 2)
    return a[:, 0], a[:, 1].astype(int)


def _records(cid):
    """The sensor record of the scenario's closed loop (the firmware's own), one with a NaN at 1/2 and one
    out of range at 1/3: the faults must latch at the same sample."""
    from smartbeam import _firmware

    name, scenario = ID_PARTS[cid]
    _, _, sensor, _, _ = _firmware.closed_loop(name, scenario, n_steps=N, seed=4 if scenario != "initial" else None)
    nan = sensor.copy()
    nan[N // 2] = np.nan
    oor = sensor.copy()
    oor[N // 3] = 1e6
    return {"record": sensor, "nan": nan, "out_of_range": oor}


@pytest.mark.parametrize("cid", CONTROLLER_IDS)
def test_c_step_matches_the_cpp_firmware_sample_by_sample(built, cid):
    d, exes = built
    name, scenario = ID_PARTS[cid]
    for tag, y in _records(cid).items():
        ref = fw.controller(name, scenario, dtype="float64", form="literal")
        u_ref, f_ref = ref.run_with_faults(y)
        u, f = _run(exes[cid, "double"], y, d, f"{cid}_{tag}")
        assert u.shape == u_ref.shape == (N,)
        assert np.array_equal(f, f_ref), tag
        scale = max(np.max(np.abs(u_ref)), 1.0)
        assert np.max(np.abs(u - u_ref)) <= 1e-12 * scale, tag
        if tag != "record":
            assert f[-1] in (1, 2) and np.all(u[np.argmax(f > 0):] == 0.0)   # latched safe state


@pytest.mark.parametrize("cid", ["lqg_x_initial", "cgvf_white_noise", "cavf_initial"])
def test_c_step_in_float_follows_the_firmware_in_float(built, cid):
    """SB_STEP_REAL=float against Controller_f32 (literal): same faults; voltages within 1e-3 of the largest.
    Both round every operation to float (2^-24 = 6e-8) in different sum orders; the estimators' recursion
    (pole radius up to 0.9997) accumulates that over thousands of samples, far below 1e-3."""
    d, exes = built
    name, scenario = ID_PARTS[cid]
    y = _records(cid)["record"].astype(np.float32).astype(np.float64)
    u_ref, f_ref = fw.controller(name, scenario, dtype="float32", form="literal").run_with_faults(y.astype(np.float32))
    u, f = _run(exes[cid, "float"], y, d, f"{cid}_f32")
    assert np.array_equal(f, f_ref)
    assert np.max(np.abs(u - u_ref)) <= 1e-3 * max(np.max(np.abs(u_ref)), 1.0)


def test_step_headers_are_deterministic_and_carry_their_origin(gen):
    again = codegen.generate(None, Options(), override_gate=True, c_step=True)
    for cid in CONTROLLER_IDS:
        text = gen.files[step_file(cid)]
        assert text == again.files[step_file(cid)]
        assert gen.meta.input_hash in text and f"smartbeam {gen.meta.version}" in text and "--c-step" in text
        assert "Eigen" not in text.replace("no Eigen", "") and "#include <math.h>" in text
    plain = codegen.generate(None, Options(), override_gate=True, ids="lqg_x_initial")
    assert not any(f.endswith("_step.h") for f in plain.files)


def test_codegen_command_writes_step_headers(tmp_path):
    from smartbeam.cli.app import main

    assert main(["codegen", "--controllers", "LQG-x", "--c-step", "--out", str(tmp_path)]) == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert "smartbeam_lqg_x_initial_step.h" in names and "smartbeam_lqg_x_white_noise_step.h" in names
    assert "smartbeam_cgvf_initial_step.h" not in names
