"""The generated C99 step functions (smartbeam.codegen.cstep, ``smartbeam codegen --c-step``) against the C++ firmware and
the Python reference, sample by sample.

Each controller's ``smartbeam_<id>_step.h`` is compiled as strict C99 (warnings as errors, -Wconversion and
-Wdouble-promotion included: a float step with an implicit double would fail; no C++ and no Eigen on the include
path) into a driver that steps it over a sensor record and prints every output as its exact bits.

* Against the C++ firmware (smartbeam._firmware, built with the MCU's evaluation order, SMARTBEAM_EXACT_ORDER=1):
  bit-identical, every sample and every fault code: the double C step with ``Controller<double, NZ, literal>``,
  the float C step (``-DSB_STEP_FLOAT=1``, the header's float arrays) with ``Controller<float, NZ>`` (folded, made
  from the same float arrays).  Both evaluate the same operations on the same numbers in the same order; any
  difference is a drift of one from the other.
* Against the Python reference (smartbeam.discrete.reference.ReferenceController, double, numpy's own sums): the same
  fault codes at the same samples, voltages within 1e-9 of the record's largest (the reference sums with BLAS in
  another order: a few ulps, through the controllers' stable recursions).

Records: the scenario's closed loop, one with a NaN at 1/2, one out of range at 1/3, the sensor held at 400 V
(saturating: the watchdog's fault 4), and the records of two loops that must fault: a reversed actuator polarity
and a flipped law sign (the reference's closed loop on the truth plant, then its sensor record into C and C++).
"""

from __future__ import annotations

import shutil
import subprocess
import struct
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from smartbeam.codegen import command as codegen
from smartbeam.codegen import headers
from smartbeam.codegen.cstep import step_file, step_header
from smartbeam.discrete.contract import Options
from smartbeam.ids import CONTROLLER_IDS, ID_PARTS

fw = pytest.importorskip("smartbeam._firmware")
CC = shutil.which("cc") or shutil.which("gcc")
ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "firmware" / "generated"
N = 3000
N_WIRED = 6000  # the wrongly wired loops grow from the noise to the limit within 4500 steps (0.45 s)

# (and, its module fixtures being expensive, the whole file on one xdist worker: --dist loadgroup)
pytestmark = [pytest.mark.skipif(CC is None, reason="no C compiler"), pytest.mark.xdist_group("test_cstep")]

DRIVER = r"""
#include <stdio.h>
#include <string.h>
#include "smartbeam_%(cid)s_step.h"
/* argv[1]: binary file of doubles (the sensor record); prints the bits of u, the fault code, the watchdog's
   count per sample; first line: the spec problem or "ok". */
int main(int argc, char **argv) {
    FILE *f;
    double y;
    sb_%(cid)s_state s;
    const char *why = sb_%(cid)s_spec_problem();
    if (argc != 2 || (f = fopen(argv[1], "rb")) == NULL) return 2;
    printf("%%s\n", why ? why : "ok");
    sb_%(cid)s_reset(&s);
    while (fread(&y, sizeof y, 1, f) == 1) {
        const double u = (double)sb_%(cid)s_step(&s, (sb_%(cid)s_real)y);
        unsigned long long b;
        memcpy(&b, &u, sizeof b);
        printf("%%016llx %%d %%ld\n", b, s.fault, (long)s.sat);
    }
    fclose(f);
    return 0;
}
"""
FLAGS = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-Wshadow", "-Wconversion", "-Wdouble-promotion",
         "-O2"]


def _compile(d: Path, cid: str, real: str, data_dir: Path) -> Path:
    src = d / f"drive_{cid}.c"
    src.write_text(DRIVER % {"cid": cid})
    exe = d / f"drive_{cid}_{real}"
    defs = ["-DSB_STEP_FLOAT=1"] if real == "float" else []
    r = subprocess.run([CC, *FLAGS, *defs, f"-I{d}", f"-I{data_dir}", str(src), "-o", str(exe)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return exe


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
        for real in ("double", "float"):
            exes[cid, real] = _compile(d, cid, real, COMMITTED)
    return d, exes


def _run(exe, y, d, tag):
    """(u float64, fault, watchdog count, spec problem) of the C step over the record y."""
    path = d / f"y_{tag}.bin"
    np.asarray(y, dtype="<f8").tofile(path)
    out = subprocess.run([str(exe), str(path)], capture_output=True, text=True, timeout=60, check=True).stdout
    lines = out.splitlines()
    rows = [ln.split() for ln in lines[1:]]
    u = np.array([struct.unpack("<d", bytes.fromhex(r[0])[::-1])[0] for r in rows])
    return u, np.array([int(r[1]) for r in rows]), np.array([int(r[2]) for r in rows]), lines[0]


def _committed(cid):
    name, scenario = ID_PARTS[cid]
    return headers.controller_from_header((COMMITTED / f"smartbeam_{cid}.h").read_text(), cid, name, scenario)


def _records(cid):
    """The sensor record of the scenario's closed loop (the firmware's own); with a NaN at 1/2; out of range at
    1/3; and the sensor held at 400 V (a loop asking for more than U_MAX for good: the watchdog)."""
    name, scenario = ID_PARTS[cid]
    _, _, sensor, _, _ = fw.closed_loop(name, scenario, n_steps=N, seed=4 if scenario != "initial" else None)
    nan = sensor.copy()
    nan[N // 2] = np.nan
    oor = sensor.copy()
    oor[N // 3] = 1e6
    return {"record": sensor, "nan": nan, "out_of_range": oor, "held_400V": np.full(N, 400.0)}


def _reference(c, y):
    from smartbeam.discrete.reference import ReferenceController

    r = ReferenceController(c)
    u = np.array([r.step(v) for v in y])
    f = []
    r.reset()
    for v in y:
        r.step(v)
        f.append(r.fault)
    return u, np.array(f)


@pytest.mark.parametrize("cid", CONTROLLER_IDS)
def test_c_step_is_the_firmwares_step_bit_for_bit(built, cid):
    d, exes = built
    name, scenario = ID_PARTS[cid]
    c = _committed(cid)
    for tag, y in _records(cid).items():
        u, f, _, why = _run(exes[cid, "double"], y, d, f"{cid}_{tag}")
        assert why == "ok"
        u_cpp, f_cpp = fw.controller(name, scenario, dtype="float64", form="literal").run_with_faults(y)
        assert np.array_equal(f, f_cpp), tag
        assert np.array_equal(u, u_cpp), tag           # the same bits
        y32 = y.astype(np.float32)
        u32, f32, _, _ = _run(exes[cid, "float"], y32.astype(np.float64), d, f"{cid}_{tag}_f32")
        u32_cpp, f32_cpp = fw.controller(name, scenario, dtype="float32").run_with_faults(y32)
        assert np.array_equal(f32, f32_cpp), tag
        assert np.array_equal(u32, u32_cpp.astype(np.float64)), tag
        # the Python reference: same faults at the same samples, voltages to rounding
        u_ref, f_ref = _reference(c, y)
        assert np.array_equal(f, f_ref), tag
        assert np.max(np.abs(u - u_ref)) <= 1e-9 * max(np.max(np.abs(u_ref)), 1.0), tag
        if tag in ("nan", "out_of_range"):
            assert f[-1] in (1, 2) and np.all(u[np.argmax(f > 0):] == 0.0)   # latched safe state
        if tag == "held_400V" and c.law == 0:
            # 400 V is inside Y_MAX (500 V): every linear controller asks for more than U_MAX on it, for good
            # (CAVF's sign law gives its amplitude, 250 V < U_MAX: never clipped, no fault).
            k = int(np.argmax(f > 0))
            assert f[k] == 4 and np.all(f[k:] == 4) and np.all(u[k:] == 0.0), (tag, k)
            assert k < 2 * c.watchdog_steps
        elif tag == "held_400V":
            assert not f.any() and np.abs(u).max() <= c.amplitude_v


def _faulting_loop(kind: str, shipped):
    """The reference's closed loop of LQG-x (white noise) on the truth plant with the actuator's polarity reversed
    (Bd's voltage column and D's negated) or the law's sign flipped (H, J negated): positive feedback, which the
    clamp holds at the voltage limit until the watchdog stops it."""
    from smartbeam.discrete.reference import ReferenceController, run_loop
    from smartbeam.control.noise import held_force

    plant = shipped.truth
    c = shipped.controllers["lqg_x_white_noise"]
    if kind == "reversed_polarity":
        B = np.array(plant.blocks_B, dtype=float).copy()
        B[:, :, 0] *= -1.0
        D = np.array(plant.D, dtype=float).copy()
        D[:, 0] *= -1.0
        plant = replace(plant, blocks_B=B, D=D)
    else:
        c = replace(c, H=-np.asarray(c.H), J=-np.asarray(c.J))
    f = held_force(1, N_WIRED, shipped.noise_hold_steps, shipped.noise_std_n)
    return c, run_loop(plant, ReferenceController(c), N_WIRED, force=f)


@pytest.mark.parametrize("kind", ["reversed_polarity", "flipped_law_sign"])
def test_watchdog_stops_a_positive_feedback_loop_in_c_cpp_and_the_reference(ladder, kind, tmp_path):
    """A wrongly wired loop (the ladder design of LQG-x white noise, which reversed wiring destabilises; the rig
    design's washout and roll-off keep it stable even reversed, so nothing clips and there is nothing to stop): the reference faults 4 (the watchdog) within a few watchdog lengths; its sensor record
    fed to the C step (of the flipped controller's own header) and to the C++ firmware (as a user controller)
    gives the same fault at the same sample.  (Observed: fault 4 at steps 4497 and 836; the loop's clipped share
    over the whole run is only 3-5 %: it grows for thousands of steps before it reaches the limit.)"""
    c, run = _faulting_loop(kind, ladder)
    k = int(np.argmax(run.fault != 0))
    assert run.fault[k] == 4 and np.all(run.fault[k:] == 4), kind
    clipped = np.abs(run.u[:k]) == c.u_max_v
    assert clipped.sum() >= c.watchdog_steps - 1  # the count reached N: N clipped steps, the faulting one included
    meta = headers.HeaderMeta(version="test", input_hash="sha256:" + "0" * 64, command="test")
    cid = c.id
    (tmp_path / f"smartbeam_{cid}.h").write_text(headers.controller_header(c, meta))
    (tmp_path / step_file(cid)).write_text(step_header(cid, meta))
    y = run.sensor
    for real in ("double", "float"):
        exe = _compile(tmp_path, cid, real, tmp_path)
        u, f, _, why = _run(exe, y if real == "double" else y.astype(np.float32).astype(np.float64), tmp_path,
                            f"{kind}_{real}")
        assert why == "ok"
        if real == "double":
            assert np.array_equal(f, run.fault), kind
            assert np.max(np.abs(u - run.u)) <= 1e-9 * c.u_max_v
        else:
            assert f.max() == 4 and abs(int(np.argmax(f != 0)) - k) <= c.watchdog_steps // 10
    k_fw = fw.user_controller(c.F, c.G, c.H, c.J, c.P, c.Q, c.S, c.z0, u_max_v=c.u_max_v, y_max_v=c.y_max_v,
                              rate_hz=c.rate_hz, sat_watchdog_steps=c.watchdog_steps,
                              sat_watchdog_leak=c.watchdog_leak)
    u_fw, f_fw = k_fw.run_with_faults(y)
    assert np.array_equal(f_fw, run.fault), kind


def test_c_step_refuses_a_spec_as_the_firmware_does(gen, tmp_path):
    """A header the firmware would refuse (fault 5): the C step reports the firmware's message and stays at 0 V
    in fault 5 through a reset."""
    c = _committed("cgvf_initial")
    meta = headers.HeaderMeta(version="test", input_hash="sha256:" + "1" * 64, command="test")
    bad = replace(c, on_start_step=10, on_stop_step=5)
    (tmp_path / "smartbeam_cgvf_initial.h").write_text(headers.controller_header(bad, meta))
    (tmp_path / step_file("cgvf_initial")).write_text(step_header("cgvf_initial", meta))
    for real in ("double", "float"):
        u, f, _, why = _run(_compile(tmp_path, "cgvf_initial", real, tmp_path), np.ones(5), tmp_path, real)
        assert why == "on window: on_stop_step is neither -1 nor >= on_start_step"
        assert np.all(f == 5) and np.all(u == 0.0)


def test_step_headers_are_deterministic_and_carry_their_origin(gen):
    again = codegen.generate(None, Options(), override_gate=True, c_step=True)
    for cid in CONTROLLER_IDS:
        text = gen.files[step_file(cid)]
        assert text == again.files[step_file(cid)]
        assert gen.meta.input_hash in text and f"smartbeam {gen.meta.version}" in text and "--c-step" in text
        assert "Eigen" not in text.replace("no Eigen", "") and "#include <math.h>" in text
        assert "int64_t k;" in text and "SAT_WATCHDOG_LEAK" in text and "_PF_f" in text
    plain = codegen.generate(None, Options(), override_gate=True, ids="lqg_x_initial")
    assert not any(f.endswith("_step.h") for f in plain.files)


def test_codegen_command_writes_step_headers(tmp_path):
    from smartbeam.cli.app import main

    assert main(["codegen", "--controllers", "LQG-x", "--c-step", "--out", str(tmp_path)]) == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert "smartbeam_lqg_x_initial_step.h" in names and "smartbeam_lqg_x_white_noise_step.h" in names
    assert "smartbeam_cgvf_initial_step.h" not in names
