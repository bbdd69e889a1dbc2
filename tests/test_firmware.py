"""The bound C++ firmware (smartbeam._firmware) against the numpy reference of the same discrete matrices
(smartbeam.discrete.reference), sample by sample; the controller step API, faults and saturation; the plant alone;
the portable noise; folded vs literal forms; bad arguments.

The reference reads the committed headers (firmware/generated/, the numbers the module was compiled from; the
first test ties the installed module to them by the input hash and by matrices()), so both sides use the same
doubles.  (tests/test_codegen.py compares the reference with the `smartbeam-loop` executable; not repeated.)

Tolerances, each with its reason (u = unit roundoff: 2^-53 double, 2^-24 float).  Every comparison is
max |firmware - reference| over the record against the record's max |value|; for the voltage, against the
magnitude of the law input's terms (|H F| |z| + |H G + J| |y|, or the literal form's): a dot product's
rounding is relative to its terms, and CGVF's v is a difference of two ~1e5 V terms while u is clamped at 300 V.

* Conditioning factor kappa = sum_{k<n} rho^k (= (1 - rho^n)/(1 - rho) <= min(n, 1/(1 - rho))), rho the
  spectral radius of the linear dynamics that carry a rounding error along the record: the closed loop while
  the law is linear and unclamped; the plant's modes and the controller's own recursion P F while u is clamped
  or a sign (u then does not depend on a small error); the larger of the two when a stable loop saturates now
  and then.  Each step rounds every state component by about u (its coefficients were rounded by u too); a
  mode of radius rho carries that error k steps on as rho^k, so the state's accumulated relative error is at
  most about u kappa; the output adds its own rounding (coefficient, product, sum, input: OUTPUT_ROUNDINGS =
  4 u).  Bound: u (kappa + 4).  rho ~ 0.9995-0.9999 gives kappa ~ 740-3150 over 4000 steps.
* double: 1e-12 fixed.  The bound u (kappa + 4) is <= 3.5e-13 for every loop compared over its whole record
  (asserted in each test), so 1e-12 holds with margin; observed <= 5e-15 for the stable loops.  The rounding
  differs from numpy's because the firmware's default "folded" form re-associates the algebra
  (v = (H F) z + (H G + J) y, z = (P F) z + (P G + S) y + Q u_sat, P F formed once in double) and its sums run
  in another order; the errors do not grow because the loop carrying them is stable.
* float: the bound itself, u_float (kappa + 4), per loop: 4.5e-5 to 1.9e-4 over 4000 steps; observed
  1e-6 to 1.4e-5 (a random walk of roundings, not their worst case every step).  Float rounds the matrices,
  the initial state, the noise and every operation: all of that is ~u per step and inside the model.
* Every shipped loop is stable with the truth plant (the margin gate of smartbeam.analysis.margins; asserted here by
  the radius of each loop, with the rig's delay too), so kappa is that of the closed loop over the whole
  record; where a stable loop saturates now and then, the larger of it and the open-loop radius.  Every
  controller is also closed around the *design* plant from Python: the bound controller's step() against the
  reference controller, in the same Python plant, over the whole record, with the bound of that loop.
* The feedthrough D acts on the input held over the previous interval (y_k = C x_k + D w_{k-1}); both sides
  add (D_u u + D_F F) to C x in the same order, so it adds one rounding of the output (inside
  OUTPUT_ROUNDINGS).  The initial field holds w_{-1} = [0, SB_PLANT_INITIAL_FORCE_N] on both sides.
* The rig's effects (delay, ADC, DAC).  The delay is a permutation of exact values: same bound, with kappa of
  the delayed loop (smartbeam.analysis.loops.plant_matrices closed by the controller).  A converter is a
  staircase: where both sides' inputs fall on the same step it outputs the same double, which removes the
  error instead of carrying it; a difference of a few u can only matter within that much of a step's edge,
  which the double records (errors ~1e-15 of the scale, steps of 1e-4 to 1e-5 of the range) do not meet:
  asserted by the DAC's outputs being bit-equal.  In float the errors (~1e-5) do meet edges, a code flips now
  and then and the records part by a step: the float comparisons are made with the delay and D only.
* Sign law (CAVF): u is +-A or 0 and must agree exactly (any disagreement would be 2A).  It does: the
  reference's smallest |v| in the window is 5e-5 of its max, while the float estimator's observed error is
  ~1e-6 of its state (double: ~1e-15), so no sign flips.
* Controller alone (no plant): kappa of its own recursion P F.  Plant alone: the states bit-equal (the block
  plant's operand order is the reference's, the dense plant only adds exact zeros); its outputs within the
  bound of an n-term dot product, 2 n u sum |c_i x_i|.
* Noise: bit-equal (the same integer arithmetic and the same libm log/cos/sqrt).

Set SMARTBEAM_FIRMWARE_ERRORS=<file> to write the observed worst differences as JSON.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from smartbeam.codegen import headers
from smartbeam.control import noise
from smartbeam.control.noise import held_force
from smartbeam.discrete.reference import (FAULT_INPUT_OUT_OF_RANGE, FAULT_NON_FINITE_INPUT, Converter, OpenReference,
    ReferenceController, ReferencePlant, converters, run_loop)
from smartbeam.errors import InputError
from smartbeam.ids import ID_PARTS, LAW_SIGN
from smartbeam.discrete.contract import DiscreteController, DiscretePlant
from smartbeam.analysis.loops import closed_loop

fw = pytest.importorskip("smartbeam._firmware")
pytestmark = pytest.mark.skipif(not getattr(fw, "has_generated", False),
                                reason="the firmware module was built without the generated headers")

ROOT = Path(__file__).resolve().parents[1]
GENERATED = ROOT / "firmware" / "generated"
N_STEPS = 4000
SEED = 7
UNIT = {"float64": 2.0 ** -53, "float32": 2.0 ** -24}
NP_TYPE = {"float64": np.float64, "float32": np.float32}
DOUBLE_RTOL = 1e-12
OUTPUT_ROUNDINGS = 4     # an output's own rounding: its coefficient, product, sum and the input, ~u each
DTYPES = ("float64", "float32")
FORMS = ("folded", "literal")
NAMES = ("LQG-x", "LQG-y", "CGVF", "CAVF", "open")
SCENARIOS = ("initial", "white-noise")
LOOPS = [(n, s) for n in NAMES for s in SCENARIOS]
CONTROLLERS = [(n, s) for n in NAMES if n != "open" for s in SCENARIOS]

_OBSERVED: dict = {}


def header_id(name: str, scenario: str) -> str:
    return name.lower().replace("-", "_") + "_" + scenario.replace("-", "_")


# -------------------------------------------------------------------------------------------- the data

@dataclass(frozen=True)
class Committed:
    controllers: dict        # header id -> DiscreteController (from the header's numbers)
    plant: DiscretePlant     # the truth plant of smartbeam_plant.h
    x0: np.ndarray
    initial_force_n: float   # w_{-1} = [0, F0] of the initial field (the held force seen through D)
    noise_std_n: float
    noise_hold_steps: int
    input_hash: str
    generator_version: str
    macros: dict             # header id -> its macros


@pytest.fixture(scope="module")
def hdr() -> Committed:
    ctrls, macros = {}, {}
    for cid, (name, scenario) in ID_PARTS.items():
        text = (GENERATED / f"smartbeam_{cid}.h").read_text()
        ctrls[cid] = headers.controller_from_header(text, cid, name, scenario)
        macros[cid] = headers.parse_header(text)["macros"]
    text = (GENERATED / "smartbeam_plant.h").read_text()
    plant = headers.plant_from_header(text)
    h = headers.parse_header(text)
    m, a = h["macros"], h["arrays"]
    macros["plant"] = m
    if fw.input_hash != m["SB_PLANT_INPUT_HASH"]:
        pytest.fail(f"the installed smartbeam._firmware was built from other headers ({fw.input_hash}) than "
                    f"firmware/generated/ ({m['SB_PLANT_INPUT_HASH']}): reinstall (bash tools/setup.sh)")
    return Committed(controllers=ctrls, plant=plant, x0=a["sb_plant_x0_initial"],
                     initial_force_n=headers.plant_scenarios_from_header(text).initial_force_n,
                     noise_std_n=m["SB_PLANT_NOISE_STD_N"],
                     noise_hold_steps=m["SB_PLANT_NOISE_HOLD_STEPS"], input_hash=m["SB_PLANT_INPUT_HASH"],
                     generator_version=m["SB_PLANT_GENERATOR_VERSION"], macros=macros)


@pytest.fixture(scope="module")
def design():
    """The design plant (the controllers' 4-mode model) and its initial field: the environment of the
    design-plant loops (the same Python plant for the firmware's controller and the reference's)."""
    from smartbeam.codegen import command as codegen
    from smartbeam.discrete.contract import Options

    ds = codegen.generate(None, Options(), ids=("cgvf_initial",)).dset
    return ds.design, ds.x0_design


@pytest.fixture(scope="module", autouse=True)
def _write_observed():
    yield
    path = os.environ.get("SMARTBEAM_FIRMWARE_ERRORS")
    if path and _OBSERVED:
        # Under pytest-xdist each worker saw some of the tests: merge into what the others wrote, under a lock.
        from filelock import FileLock

        with FileLock(path + ".lock"):
            seen = json.loads(Path(path).read_text()) if os.environ.get("PYTEST_XDIST_WORKER") and \
                Path(path).is_file() else {}
            seen.update(_OBSERVED)
            Path(path).write_text(json.dumps(seen, indent=1, sort_keys=True) + "\n")


def _note(key: str, **vals) -> None:
    _OBSERVED[key] = {k: (float(v) if isinstance(v, (float, np.floating)) else v) for k, v in vals.items()}


# ------------------------------------------------------------------------------------ reference and bounds

class _Recording(ReferenceController):
    """The reference controller, also recording for every non-faulted step the law input v and the magnitude
    of its terms in either association, max(|H| (|F| |z| + |G| |y|) + |J| |y|, |H F| |z| + |H G + J| |y|):
    the scale of v's rounding (a dot product's error is a few u of the sum of its terms' magnitudes)."""

    def __init__(self, ctrl):
        super().__init__(ctrl)
        self.v = []
        self.w = []
        self.HF = np.abs(self.H @ self.F)
        self.HGJ = abs(float(self.H @ self.G) + self.J)

    def step(self, y):
        if self.fault == 0 and math.isfinite(y) and abs(y) <= self.y_max:
            self.v.append(float(self.H @ (self.F @ self.z + self.G * y)) + self.J * y)
            az, ay = np.abs(self.z), abs(y)
            literal = float(np.abs(self.H) @ (np.abs(self.F) @ az + np.abs(self.G) * ay)) + abs(self.J) * ay
            self.w.append(max(literal, float(self.HF @ az) + self.HGJ * ay))
        return super().step(y)

    def u_scale(self, u=()) -> float:
        return max(max(self.w, default=0.0), float(np.abs(u).max(initial=0.0)))


@dataclass(frozen=True)
class Ref:
    t: np.ndarray
    tip: np.ndarray
    sensor: np.ndarray
    u: np.ndarray
    fault: np.ndarray
    v: np.ndarray            # the law input
    w: np.ndarray            # the magnitude of its terms (the scale of the voltage's rounding)


_REF_CACHE: dict = {}


def reference(hdr, name, scenario, n=N_STEPS, plant=None, x0=None, rig=()) -> Ref:
    """The reference closed loop of the contract (truth plant by default), with the law inputs; ``rig``: the
    rig's options as fw.closed_loop takes them (pairs: delay_samples, adc_bits, adc_range_v, ...)."""
    key = (name, scenario, n, None if plant is None else plant.name, tuple(rig))
    if key in _REF_CACHE:
        return _REF_CACHE[key]
    pl = hdr.plant if plant is None else plant
    x_init = hdr.x0 if x0 is None else x0
    ctrl = None if name == "open" else hdr.controllers[header_id(name, scenario)]
    c = OpenReference() if name == "open" else _Recording(ctrl)
    fx = dict(rig)
    adc, dac = converters(ctrl, fx.get("adc_bits"), fx.get("adc_range_v"), fx.get("dac_bits"), fx.get("dac_range_v"))
    kw = dict(delay_samples=fx.get("delay_samples", 0), adc=adc, dac=dac)
    if scenario == "initial":
        r = run_loop(pl, c, n, x0=x_init, held_force_n=hdr.initial_force_n, **kw)
    else:
        r = run_loop(pl, c, n, force=held_force(SEED, n, hdr.noise_hold_steps, hdr.noise_std_n), **kw)
    v = np.zeros(n) if name == "open" else np.array(c.v)
    w = np.zeros(n) if name == "open" else np.array(c.w)
    out = Ref(t=r.t, tip=r.tip, sensor=r.sensor, u=r.u, fault=r.fault, v=v, w=w)
    _REF_CACHE[key] = out
    return out


def geometric(rho: float, n: int) -> float:
    """sum_{k<n} rho^k."""
    if rho == 1.0:
        return float(n)
    return float(math.expm1(n * math.log(rho)) / (rho - 1.0))        # (rho^n - 1)/(rho - 1), accurately


def plant_radius(pl: DiscretePlant) -> float:
    return float(max(np.abs(np.linalg.eigvals(b)).max() for b in pl.blocks_A))


@dataclass(frozen=True)
class Gain:
    """kappa = sum_{k<span} rho^k: the error gain over the compared span [0, span) (module docstring)."""

    rho: float
    span: int
    kappa: float
    what: str


def error_gain(pl: DiscretePlant, ctrl: DiscreteController | None, ref: Ref, delay_samples: int = 0) -> Gain:
    """kappa over the whole record: the open loop's or the sign law's linear parts, or the (stable) closed loop
    with its delay; where a stable linear loop saturates at times, the larger of it and the open-loop radius."""
    n = ref.u.size
    rho_pl = plant_radius(pl)
    if ctrl is None:
        return Gain(rho_pl, n, geometric(rho_pl, n), "open loop: the plant's modes")
    rho_open = max(rho_pl, float(np.abs(ctrl.own_poles()).max()))
    if ctrl.law == LAW_SIGN:
        return Gain(rho_open, n, geometric(rho_open, n), "sign law: the plant and the controller's own recursion")
    rho_cl = float(np.abs(np.linalg.eigvals(closed_loop(pl, ctrl, delay_samples)[0])).max())
    assert rho_cl < 1.0, f"{ctrl.id} with {pl.name}, delay {delay_samples}: unstable (radius {rho_cl}), no bound"
    sat = np.abs(ref.u) >= ctrl.u_max_v
    rho = max(rho_cl, rho_open) if sat.any() else rho_cl
    return Gain(rho, n, geometric(rho, n), "stable closed loop" + (", saturating at times" if sat.any() else ""))


def rel_err(a, ref, scale=None) -> float:
    a = np.asarray(a, dtype=float)
    ref = np.asarray(ref, dtype=float)
    s = float(np.abs(ref).max()) if scale is None else float(scale)
    d = float(np.abs(a - ref).max()) if ref.size else 0.0
    if s == 0.0:
        return 0.0 if d == 0.0 else math.inf
    return d / s


def loop_errors(got, ref: Ref, span: int) -> dict:
    """Relative errors of (tip, sensor, u) over [0, span); u against the scale of the law input's terms."""
    tip, sensor, u = (np.asarray(x, dtype=float)[:span] for x in got)
    vs = max(float(ref.w[:span].max(initial=0.0)), float(np.abs(ref.u[:span]).max(initial=0.0)))
    return {"tip": rel_err(tip, ref.tip[:span]), "sensor": rel_err(sensor, ref.sensor[:span]),
            "u": rel_err(u, ref.u[:span], vs)}


def bound(dtype: str, gain: Gain) -> float:
    """u (kappa + OUTPUT_ROUNDINGS): the error carried by the state plus the output's own rounding."""
    return UNIT[dtype] * (gain.kappa + OUTPUT_ROUNDINGS)


def tolerance(dtype: str, gain: Gain) -> float:
    if dtype == "float64":
        assert bound("float64", gain) <= DOUBLE_RTOL, gain   # the fixed tolerance covers the bound
        return DOUBLE_RTOL
    return bound("float32", gain)


# ------------------------------------------------------------------------------ the module and the headers

def test_module_is_built_from_the_committed_headers(hdr):
    assert fw.abi_version == 1 and fw.has_generated
    assert fw.input_hash == hdr.input_hash and fw.generator_version == hdr.generator_version
    assert list(fw.controller_names) == list(NAMES) and list(fw.scenarios) == list(SCENARIOS)
    assert (fw.FAULT_NONE, fw.FAULT_NON_FINITE_INPUT, fw.FAULT_INPUT_OUT_OF_RANGE,
            fw.FAULT_NON_FINITE_STATE) == (0, 1, 2, 3)
    for name, scenario in CONTROLLERS:
        cid = header_id(name, scenario)
        dc, m, P = hdr.controllers[cid], hdr.macros[cid], "SB_" + cid.upper()
        for dtype in DTYPES:
            T = NP_TYPE[dtype]
            for form in FORMS:
                c = fw.controller(name, scenario, dtype, form)
                assert type(c).__name__ == ("Controller_f64" if dtype == "float64" else "Controller_f32")
                info = c.info
                assert info["name"] == name and info["scenario"] == scenario and info["form"] == form
                assert info["symbol"] == "sb_" + cid and info["input_hash"] == hdr.input_hash
                assert info["dtype"] == dtype and info["nz"] == dc.nz and c.nz == dc.nz
                assert (info["law"], info["on_start_step"], info["on_stop_step"]) == \
                    (dc.law, dc.on_start_step, dc.on_stop_step)
                assert info["u_max_v"] == T(dc.u_max_v) and info["y_max_v"] == T(dc.y_max_v)
                assert info["amplitude_v"] == T(dc.amplitude_v)
                assert info["rate_hz"] == m[f"{P}_RATE_HZ"] and info["ts_s"] == m[f"{P}_TS_S"]
                mats = c.matrices()
                if form == "literal":  # the header's matrices, rounded
                    want = {k: getattr(dc, k).astype(T) for k in "FGHPQS"}
                    want["Z0"] = dc.z0.astype(T)
                    assert mats["J"] == T(dc.J[0])
                else:  # only what the folded step reads: the products, folded in double, rounded once
                    want = {k: v.astype(T) for k, v in headers.folded(dc).items() if k != "HGJ"}
                    assert mats["HGJ"] == T(headers.folded(dc)["HGJ"][0])
                    if dtype == "float32":  # and these are the header's float arrays, read as they are
                        fa = headers.parse_float_arrays((GENERATED / f"smartbeam_{cid}.h").read_text())
                        ff = headers.folded_float(dc)
                        assert set(fa) == {f"sb_{cid}_{k}_f" for k in ff}
                        for k, v in ff.items():
                            assert np.array_equal(fa[f"sb_{cid}_{k}_f"], v.ravel()), (cid, k)
                            if k != "HGJ":
                                assert np.array_equal(mats[k].ravel(), v.ravel()), (cid, k)
                assert set(mats) == set(want) | {"J" if form == "literal" else "HGJ"}
                for k, w in want.items():
                    assert mats[k].dtype == T and np.array_equal(mats[k].reshape(w.shape), w), (cid, dtype, k)
            # the per-header factories are the same controllers
            suffix = "f64" if dtype == "float64" else "f32"
            f = getattr(fw, f"{name.replace('-', '_')}_{scenario.replace('-', '_')}_{suffix}")
            assert f(form="literal").info == fw.controller(name, scenario, dtype, "literal").info
    o = fw.controller("open", "initial")
    assert o.info["nz"] == 0 and o.info["y_max_v"] == math.inf and o.matrices() == {} and o.state.size == 0


# ---------------------------------------------------------------------------------- the closed loop

# The rig's effects of the comparisons: a delay, and a 12-bit ADC on +-Y_MAX with a 16-bit DAC on +-U_MAX
# (the defaults' ranges; the open loop has neither default, so its ADC range is given).
RIGS = {"delay 2": (("delay_samples", 2),),
        "delay 1, ADC 12 bits, DAC 16 bits": (("delay_samples", 1), ("adc_bits", 12), ("dac_bits", 16)),
        "ADC 10 bits +-2 V": (("adc_bits", 10), ("adc_range_v", 2.0))}


def _fw_loop(name, scenario, dtype, form="folded", n=N_STEPS, rig=()):
    kw = {} if scenario == "initial" else {"seed": SEED}
    return fw.closed_loop(name, scenario, n_steps=n, dtype=dtype, form=form, **kw, **dict(rig))


def _compare_double(hdr, name, scenario, form, rig=(), key="", n=N_STEPS):
    ref = reference(hdr, name, scenario, n=n, rig=rig)
    t, tip, sensor, u, fault = _fw_loop(name, scenario, "float64", form, n, rig)
    assert t.dtype == np.float64 and tip.dtype == np.float64 and fault.dtype == np.uint8
    assert np.array_equal(t, ref.t) and np.array_equal(fault, ref.fault)
    assert not fault.any()
    ctrl = None if name == "open" else hdr.controllers[header_id(name, scenario)]
    gain = error_gain(hdr.plant, ctrl, ref, dict(rig).get("delay_samples", 0))
    tolerance("float64", gain)                     # asserts u (kappa + 4) <= 1e-12
    err = loop_errors((tip, sensor, u), ref, n)
    _note(f"truth/{name}/{scenario}/float64/{form}{key}", **err, tol=DOUBLE_RTOL, bound=bound("float64", gain),
          what=gain.what)
    for k, e in err.items():
        assert e <= DOUBLE_RTOL, (k, e, gain)
    if name == "CAVF":
        assert np.array_equal(u, ref.u)            # the sign law: exactly +-A or 0
    return ref, (t, tip, sensor, u, fault)


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("name, scenario", LOOPS)
def test_closed_loop_double_matches_the_reference(hdr, name, scenario, form):
    """fw.closed_loop (the executable's loop, truth plant, feedthrough on the held input) in double against the
    reference, sample by sample over the whole record: 1e-12 of the record's max |value| (module docstring)."""
    ref, _ = _compare_double(hdr, name, scenario, form)
    if scenario == "initial":
        # The first sample sees the released holding force through D: the FE static solve's tip.
        assert ref.tip[0] == pytest.approx(hdr.macros["plant"]["SB_PLANT_INITIAL_TIP_M"], rel=1e-12)
        pl = hdr.plant
        assert ref.tip[0] == pytest.approx(pl.C[1] @ hdr.x0 + pl.D[1, 1] * hdr.initial_force_n, rel=1e-12)
        assert abs(pl.D[1, 1] * hdr.initial_force_n) > 1e-6 * abs(ref.tip[0])   # and D matters there


@pytest.mark.parametrize("rig", list(RIGS))
@pytest.mark.parametrize("name, scenario", LOOPS)
def test_closed_loop_with_the_rig_matches_the_reference(hdr, name, scenario, rig):
    """fw.closed_loop with a computation delay and ADC/DAC quantisation against the reference loop with the
    same effects, double, sample by sample: 1e-12 (the delay: the delayed loop's kappa; the converters: the same
    output where both inputs fall on one step, asserted below by the bit-equal DAC outputs)."""
    opts = RIGS[rig]
    if name == "open" and "adc_range_v" not in dict(opts):                 # no Y_MAX / U_MAX to default to
        opts = opts + (("adc_range_v", 500.0), ("dac_range_v", 300.0))
    fx = dict(opts)
    ref, (t, tip, sensor, u, fault) = _compare_double(hdr, name, scenario, "folded", opts, "/" + rig)
    n_delay = fx.get("delay_samples", 0)
    assert not u[:n_delay].any()                                    # the delay line holds 0 V first
    if fx.get("dac_bits"):
        assert np.array_equal(u, ref.u)                             # the DAC's outputs are bit-equal
        ctrl = hdr.controllers.get(header_id(name, scenario))
        if ctrl is not None:
            q = ctrl.u_max_v / 2.0 ** (fx["dac_bits"] - 1)
            assert np.array_equal(np.round(u / q) * q, u)           # on the DAC's grid
    plain = reference(hdr, name, scenario)
    if name != "open":
        assert not np.array_equal(ref.u, plain.u)                   # the rig changes the loop


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("name, scenario", LOOPS)
def test_closed_loop_float_matches_the_reference(hdr, name, scenario, form):
    """fw.closed_loop in float against the (double) reference: u_float (kappa + 4) of the loop over the whole
    record (every shipped loop is stable with the truth plant)."""
    ref = reference(hdr, name, scenario)
    t, tip, sensor, u, fault = _fw_loop(name, scenario, "float32", form)
    assert t.dtype == np.float64 and tip.dtype == np.float32 and u.dtype == np.float32
    assert np.array_equal(t, ref.t) and np.array_equal(fault, ref.fault)
    ctrl = None if name == "open" else hdr.controllers[header_id(name, scenario)]
    gain = error_gain(hdr.plant, ctrl, ref)
    tol = tolerance("float32", gain)
    err = loop_errors((tip, sensor, u), ref, N_STEPS)
    _note(f"truth/{name}/{scenario}/float32/{form}", **err, tol=tol, kappa=gain.kappa, what=gain.what)
    for k, e in err.items():
        assert e <= tol, (k, e, tol, gain)
    if name == "CAVF":                             # the sign law: u exactly +-A or 0
        assert np.array_equal(u, ref.u)


@pytest.mark.parametrize("name, scenario", [("LQG-x", "white-noise"), ("LQG-y", "initial"), ("CGVF", "initial"),
                                            ("CAVF", "white-noise"), ("open", "initial")])
def test_closed_loop_float_with_a_delay_matches_the_reference(hdr, name, scenario):
    """The float loop with a 3-sample computation delay: the bound of the delayed loop (no converters in float:
    module docstring)."""
    rig = (("delay_samples", 3),)
    ref = reference(hdr, name, scenario, rig=rig)
    t, tip, sensor, u, fault = _fw_loop(name, scenario, "float32", rig=rig)
    assert np.array_equal(fault, ref.fault) and not u[:3].any()
    ctrl = None if name == "open" else hdr.controllers[header_id(name, scenario)]
    gain = error_gain(hdr.plant, ctrl, ref, 3)
    tol = tolerance("float32", gain)
    err = loop_errors((tip, sensor, u), ref, N_STEPS)
    _note(f"truth/{name}/{scenario}/float32/delay 3", **err, tol=tol, kappa=gain.kappa, what=gain.what)
    for k, e in err.items():
        assert e <= tol, (k, e, tol, gain)


def test_the_executables_default_duration_keeps_double_errors_small(hdr):
    """LQG-x and LQG-y over 2 s (20000 steps, the executable's default duration): stable loops, so kappa
    saturates at 1/(1 - rho): ~3.6e3 for LQG-y, ~1.2e4 over the record for LQG-x white noise, whose 0.1 Hz
    washout is a pole at 1 - 6e-5.  The errors stay within 1e-12 or the bound u (kappa + roundings), the larger
    (1.3e-12 for LQG-x; the errors measured are 2e-15 to 8e-15)."""
    n = 20000
    for name, scenario in (("LQG-x", "white-noise"), ("LQG-y", "initial")):
        ref = reference(hdr, name, scenario, n=n)
        kw = {} if scenario == "initial" else {"seed": SEED}
        t, tip, sensor, u, fault = fw.closed_loop(name, scenario, **kw)   # default: 2 s
        assert t.size == n and np.array_equal(fault, ref.fault) and not fault.any()
        gain = error_gain(hdr.plant, hdr.controllers[header_id(name, scenario)], ref)
        tol = max(DOUBLE_RTOL, bound("float64", gain))
        err = loop_errors((tip, sensor, u), ref, n)
        _note(f"truth/{name}/{scenario}/float64/folded/20000", **err)
        for k, e in err.items():
            assert e <= tol, (name, scenario, k, e, gain)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("name, scenario", CONTROLLERS)
def test_controller_in_a_loop_with_the_design_plant(hdr, design, name, scenario, dtype):
    """Every controller closed around the design plant (stable for all), the plant in Python: the bound
    controller's step() against the reference controller, full record."""
    dplant, dx0 = design
    ctrl = hdr.controllers[header_id(name, scenario)]
    ref = reference(hdr, name, scenario, plant=dplant, x0=dx0)
    c = fw.controller(name, scenario, dtype)
    if scenario == "initial":
        got = run_loop(dplant, c, N_STEPS, x0=dx0, held_force_n=hdr.initial_force_n)
    else:
        got = run_loop(dplant, c, N_STEPS, force=held_force(SEED, N_STEPS, hdr.noise_hold_steps, hdr.noise_std_n))
    assert np.array_equal(got.fault, ref.fault) and not got.fault.any()
    gain = error_gain(dplant, ctrl, ref)
    assert gain.rho < 1.0, gain
    tol = tolerance(dtype, gain)
    err = loop_errors((got.tip, got.sensor, got.u), ref, N_STEPS)
    _note(f"design/{name}/{scenario}/{dtype}", **err, tol=tol, kappa=gain.kappa, what=gain.what)
    for k, e in err.items():
        assert e <= tol, (k, e, tol, gain)


# --------------------------------------------------------------------------------- the controller alone

def _test_signal(n: int, dtype: str) -> np.ndarray:
    """A sensor signal within Y_MAX (modes 1 and 4 and a slow ramp), representable in dtype, so that the
    firmware and the reference see the same samples."""
    k = np.arange(n)
    y = 3.0 * np.sin(2 * np.pi * 11.64e-4 * k) + 0.4 * np.sin(2 * np.pi * 372.7e-4 * k + 0.3) + 1e-4 * k
    return y.astype(NP_TYPE[dtype]).astype(np.float64)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("name, scenario", CONTROLLERS + [("open", "initial")])
def test_step_run_and_the_reference_controller(hdr, name, scenario, dtype):
    """step() one sample at a time, run() over an array (from the current state, no reset) and
    run_with_faults() are the same arithmetic: bit-equal. Against the reference controller on the same
    samples (the controller alone, its own recursion P F stable): u and the state z within the tolerance of
    kappa = sum rho_own^k."""
    n = 2000
    y = _test_signal(n, dtype)
    a, b, c = (fw.controller(name, scenario, dtype) for _ in range(3))
    u_step = np.array([a.step(v) for v in y])
    u_run = b.run(y)
    assert u_run.dtype == NP_TYPE[dtype] and np.array_equal(u_step, u_run)
    u1, f1 = c.run_with_faults(y[: n // 2])
    u2, f2 = c.run_with_faults(y[n // 2:])
    assert np.array_equal(np.concatenate([u1, u2]), u_run) and f1.dtype == np.uint8 and not (f1.any() or f2.any())
    assert a.steps == b.steps == c.steps == n
    assert np.array_equal(a.state, b.state) and np.array_equal(b.state, c.state)
    if name == "open":
        assert not u_run.any() and a.fault == 0
        return
    ctrl = hdr.controllers[header_id(name, scenario)]
    r = _Recording(ctrl)
    u_ref = np.array([r.step(v) for v in y])
    rho = float(np.abs(ctrl.own_poles()).max())
    assert rho < 1.0
    gain = Gain(rho, n, geometric(rho, n), "the controller's own recursion")
    tol = tolerance(dtype, gain)
    e_u = rel_err(u_run, u_ref, r.u_scale(u_ref))
    e_z = rel_err(b.state, r.z, np.abs(r.z).max())
    _note(f"controller/{name}/{scenario}/{dtype}", u=e_u, z=e_z, tol=tol)
    assert e_u <= tol and e_z <= tol, (e_u, e_z, tol)
    assert b.steps == r.k
    if ctrl.law == LAW_SIGN:
        assert np.array_equal(u_run, u_ref)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("name", NAMES)
def test_fault_latch_and_reset(hdr, name, dtype):
    """A non-finite sample gives 0 V and fault 1, |y| > Y_MAX fault 2; latched (0 V, no state update, no
    step counted) until reset(), which zeroes the state and the counter. As the reference controller."""
    T = NP_TYPE[dtype]
    c = fw.controller(name, "white-noise", dtype)
    fresh = fw.controller(name, "white-noise", dtype)
    y_max = float(c.y_max_v)
    ys = [0.25, -0.5, 1.0]
    for y in ys:
        c.step(y)
    assert c.fault == fw.FAULT_NONE and c.fault_name == "none" and c.steps == 3
    z = np.array(c.state, copy=True)
    assert c.step(math.nan) == 0.0
    assert c.fault == fw.FAULT_NON_FINITE_INPUT == FAULT_NON_FINITE_INPUT and c.fault_name == "non-finite input"
    for y in (0.1, 2.0 * y_max if math.isfinite(y_max) else 1e30, math.inf):
        assert c.step(y) == 0.0 and c.fault == 1                     # latched: the first fault stays
    assert c.steps == 3 and np.array_equal(c.state, z)               # no update, no step counted
    u, f = c.run_with_faults(np.array([0.1, 0.2]))
    assert not u.any() and list(f) == [1, 1]
    c.reset()
    assert c.fault == 0 and c.steps == 0 and not np.any(c.state)
    assert c.step(0.3) == fresh.step(0.3) and c.steps == 1          # as good as new
    for bad in (math.inf, -math.inf):
        c.reset()
        assert c.step(bad) == 0.0 and c.fault == fw.FAULT_NON_FINITE_INPUT
    if name == "open":
        assert y_max == math.inf                                      # no header, no range: only non-finite trips
        c.reset()
        assert c.step(float(np.finfo(T).max)) == 0.0 and c.fault == 0
        o = (fw.Open_f64 if dtype == "float64" else fw.Open_f32)(y_max_v=1.0)
        assert o.step(1.0) == 0.0 and o.fault == 0 and o.step(-1.5) == 0.0 and o.fault == fw.FAULT_INPUT_OUT_OF_RANGE
        return
    assert y_max == T(hdr.controllers[header_id(name, "white-noise")].y_max_v)
    above = float(np.nextafter(T(y_max), T(np.inf)))
    for y in (above, -above):
        c.reset()
        c.step(y_max)                                                 # |y| == Y_MAX is in range
        assert c.fault == 0
        assert c.step(y) == 0.0 and c.fault == fw.FAULT_INPUT_OUT_OF_RANGE == FAULT_INPUT_OUT_OF_RANGE
        assert c.fault_name == "input out of range" and c.steps == 1
    # The reference agrees on the fault sequence of a record with a NaN in the middle.
    y = _test_signal(50, dtype)
    y[20] = math.nan
    c.reset()
    u, f = c.run_with_faults(y)
    r = ReferenceController(hdr.controllers[header_id(name, "white-noise")])
    fr = []
    for v in y:
        r.step(v)
        fr.append(r.fault)
    assert list(f) == fr and not u[20:].any() and c.steps == r.k == 20


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("name", ("LQG-x", "LQG-y", "CGVF"))
def test_saturation_clamps_and_feeds_back_the_applied_voltage(hdr, name, dtype):
    """A 100 V sensor oscillation at mode 1 (within Y_MAX) drives the law to |v| > 2 U_MAX: that step returns
    exactly +-U_MAX, and the state update uses the applied (clamped) voltage, as the reference does, not the
    requested one; the controller goes on as the reference, in and out of saturation."""
    T = NP_TYPE[dtype]
    ctrl = hdr.controllers[header_id(name, "initial")]
    c = fw.controller(name, "initial", dtype)
    r = _Recording(ctrl)
    n = 600
    k = np.arange(n)
    # 100 V: the rig designs' washout and roll-off (issue 15) take 312 steps to pass 2 U_MAX at 50 V
    y = (100.0 * np.sin(2 * np.pi * hdr.plant.freq_hz[0] * hdr.plant.ts_s * k)).astype(T).astype(float)
    assert np.abs(y).max() < ctrl.y_max_v
    rho = float(np.abs(ctrl.own_poles()).max())
    tol = tolerance(dtype, Gain(rho, n, geometric(rho, n), "own recursion"))
    u, u_ref = np.empty(n), np.empty(n)
    hit = None
    for i in range(n):
        z_before = r.z.copy()
        u_ref[i] = r.step(y[i])
        u[i] = c.step(y[i])
        if hit is None and abs(r.v[-1]) > 2 * ctrl.u_max_v:
            hit = i
            v = r.v[-1]
            assert u[i] == u_ref[i] == math.copysign(ctrl.u_max_v, v)
            scale = np.abs(r.z).max()
            assert rel_err(c.state, r.z, scale) <= tol
            if np.any(ctrl.Q):                     # the estimator is told the applied voltage
                zc = ctrl.F @ z_before + ctrl.G * y[i]
                z_requested = ctrl.P @ zc + ctrl.Q * v + ctrl.S * y[i]
                assert rel_err(z_requested, r.z, scale) > 1e3 * tol
    assert hit is not None and hit < n // 2
    sat = np.abs(u_ref) >= ctrl.u_max_v
    assert 0 < sat.sum() < n and np.array_equal(u[sat], u_ref[sat])
    assert np.abs(u).max() == ctrl.u_max_v
    assert rel_err(u, u_ref, r.u_scale(u_ref)) <= tol


@pytest.mark.parametrize("dtype", DTYPES)
def test_sign_law_window_and_sign_of_zero(hdr, dtype):
    """CAVF (initial: on for 1 <= k < 2000 with the rig's DC-blocked sensor, whose first sample of the held
    initial field is 0 V; pipeline.discretise_rig): u is exactly +-A in the window and 0 outside it while the
    state keeps updating; sign(0) = 0 (a zero state and sample give 0 V); in_window() as the contract says."""
    ctrl = hdr.controllers["cavf_initial"]
    c = fw.controller("CAVF", "initial", dtype)
    start, stop = ctrl.on_start_step, ctrl.on_stop_step
    assert (start, stop) == (1, 2000) and c.on_stop_step == stop
    for k in (0, 1, 2, stop - 1, stop, stop + 1, 10 ** 12):
        assert c.in_window(k) == ReferenceController(ctrl).in_window(k) == (start <= k < stop)
    assert c.step(0.0) == 0.0 and c.fault == 0 and c.steps == 1          # outside the window: 0 V
    assert c.step(0.0) == 0.0 and c.fault == 0 and c.steps == 2          # sign(0) = 0
    c.reset()
    y = _test_signal(stop + 200, dtype)
    u = c.run(y)
    r = ReferenceController(ctrl)
    assert np.array_equal(u, [r.step(v) for v in y])
    assert u[0] == 0.0
    assert set(np.unique(u[start:stop]).tolist()) <= {-ctrl.amplitude_v, ctrl.amplitude_v}
    assert not u[stop:].any()
    z1 = np.array(c.state, copy=True)
    c.step(1.0)
    assert not np.array_equal(c.state, z1)                               # outside the window: still estimating


# -------------------------------------------------------------------------------------------- the plant

@pytest.mark.parametrize("cls", ("Plant_f64", "DensePlant_f64", "Plant_f32"))
def test_plant_alone_matches_the_reference_plant(hdr, cls):
    """The bound plants driven by the same inputs as smartbeam.discrete.reference.ReferencePlant, from the initial
    field. Double: the states bit-equal (the block plant's operand order is the reference's; the dense plant's
    extra terms are exact zeros added); the outputs within the bound of a dot product of n terms,
    2 n u sum_i |c_i x_i|. Float: u_float * kappa of the plant's modes."""
    dtype = "float32" if cls.endswith("f32") else "float64"
    T = NP_TYPE[dtype]
    n = N_STEPS
    rng = np.random.default_rng(11)
    u_in = (100.0 * rng.standard_normal(n)).astype(T).astype(float)
    f_in = (0.02 * rng.standard_normal(n)).astype(T).astype(float)
    p = getattr(fw, cls)()
    assert (p.n_modes, p.nx) == (hdr.plant.n_modes, hdr.plant.nx) and p.dtype == dtype
    assert p.rate_hz == hdr.plant.rate_hz and p.ts_s == hdr.macros["plant"]["SB_PLANT_TS_S"]
    assert p.noise_std_n == hdr.noise_std_n and p.noise_hold_steps == hdr.noise_hold_steps
    assert p.initial_tip_m == hdr.macros["plant"]["SB_PLANT_INITIAL_TIP_M"] and np.array_equal(p.x0_initial, hdr.x0)
    # the rig truth (issue 15): the static residual reaches the sensor through the filters, the tip keeps its D
    assert p.initial_force_n == hdr.initial_force_n and np.array_equal(p.D, hdr.plant.D) and hdr.plant.D[1, 1] != 0.0
    assert not hdr.plant.D[0].any()
    p.reset_initial()
    assert np.array_equal(p.state, hdr.x0.astype(T)) and p.held == (0.0, T(hdr.initial_force_n))
    rp = ReferencePlant(hdr.plant)
    rp.reset(hdr.x0, 0.0, hdr.initial_force_n)
    sens, tip = p.run(u_in[: n // 2], f_in[: n // 2])
    s_ref, t_ref, x_ref = [], [], []
    for k in range(n):
        ys, yt = rp.output()
        s_ref.append(ys)
        t_ref.append(yt)
        x_ref.append(rp.state())
        rp.advance(u_in[k], f_in[k])
    ys_fw = [p.step(u_in[k], f_in[k]) for k in range(n // 2, n)]         # step() returns y_k, then advances
    sens = np.concatenate([sens, [s for s, _ in ys_fw]])
    tip = np.concatenate([tip, [t for _, t in ys_fw]])
    X = np.array(x_ref)
    W = np.column_stack([np.r_[0.0, u_in[:-1]], np.r_[hdr.initial_force_n, f_in[:-1]]])   # the held inputs
    C, D = hdr.plant.C, hdr.plant.D
    if dtype == "float64":
        assert np.array_equal(p.state, rp.state()) and p.held == (u_in[-1], f_in[-1])
        for row, got, want in ((0, sens, s_ref), (1, tip, t_ref)):
            # a dot product of n terms and the feedthrough's two terms added to it
            dot_bound = 2 * (hdr.plant.nx + 2) * UNIT["float64"] * (np.abs(X * C[row]).sum(axis=1) +
                                                                    np.abs(W * D[row]).sum(axis=1))
            assert np.all(np.abs(got - np.array(want)) <= dot_bound), row
        _note(f"plant/{cls}", sensor=rel_err(sens, s_ref), tip=rel_err(tip, t_ref))
    else:
        rho = plant_radius(hdr.plant)
        tol = bound("float32", Gain(rho, n, geometric(rho, n), "the plant's modes"))
        e = {"sensor": rel_err(sens, s_ref), "tip": rel_err(tip, t_ref),
             "state": rel_err(p.state, rp.state()),
             "output": max(rel_err(p.output()[0], rp.output()[0], np.abs(s_ref).max()),
                           rel_err(p.output()[1], rp.output()[1], np.abs(t_ref).max()))}
        _note(f"plant/{cls}", **e, tol=tol)
        assert max(e.values()) <= tol, (e, tol)
    # advance() / output() / reset(): the output sees the held input through D, from the next sample on
    p.reset()
    assert not np.any(p.state) and p.output() == (0.0, 0.0) and p.held == (0.0, 0.0)
    p.advance(1.0, 0.0)
    assert np.array_equal(p.state, hdr.plant.blocks_B[:, :, 0].reshape(-1).astype(T)) and p.held == (1.0, 0.0)
    cx = C @ p.state.astype(float)
    assert p.output() == pytest.approx((cx[0] + D[0, 0], cx[1] + D[1, 0]), rel=1e-6 if dtype == "float32" else 1e-13)
    p.reset(hdr.x0)
    assert np.array_equal(p.state, hdr.x0.astype(T)) and p.held == (0.0, 0.0)
    p.reset(hdr.x0, held_u=2.0, held_f=-0.25)
    assert p.held == (2.0, -0.25)
    p.reset(None, 0.0, 0.5)
    assert not np.any(p.state) and p.output() == pytest.approx((D[0, 1] * 0.5, D[1, 1] * 0.5), rel=1e-6)
    assert type(fw.plant(dtype, dense=cls.startswith("Dense"))).__name__ == cls


# ------------------------------------------------------------------------------ the rig and the augmented plant

def _converter_inputs(bits: int, range_v: float) -> np.ndarray:
    q = range_v / 2.0 ** (bits - 1)
    half = 2.0 ** (bits - 1)
    rng = np.random.default_rng(bits)
    ties = (np.arange(-min(half, 300), min(half, 300)) + 0.5) * q            # exact ties: half away from zero
    edges = np.array([-half - 0.5, -half, half - 1.5, half - 1, half - 0.5, half]) * q
    return np.concatenate([ties, edges, rng.standard_normal(2000) * range_v, rng.uniform(-1.5, 1.5, 2000) * range_v,
                           [0.0, -0.0, 1e-300, -1e-300, range_v, -range_v, 1e300, -1e300, np.inf, -np.inf, np.nan]])


def _float32_converter(x: np.ndarray, bits: int, range_v: float) -> np.ndarray:
    """The converter in float arithmetic, written with numpy's float32 (each operation rounded to float)."""
    f = np.float32
    x = x.astype(f)
    q = f(range_v / 2.0 ** (bits - 1))
    with np.errstate(invalid="ignore"):           # inf - inf: the clip below takes inf to the rail anyway
        v = x / q
        t = np.trunc(v)
        t = np.where(np.abs(v - t) >= f(0.5), t + np.sign(v), t)
    t = np.where(np.isinf(v), v, t)
    c = np.clip(t, f(-2.0 ** (bits - 1)), f(2.0 ** (bits - 1) - 1))
    return np.where(np.isnan(x), x, c * q).astype(f)


@pytest.mark.parametrize("bits, range_v", [(2, 1.0), (8, 300.0), (12, 500.0), (16, 0.1), (24, 7.3)])
def test_converter_is_bit_equal_to_the_reference(bits, range_v):
    """The firmware's ADC/DAC (rig.hpp) and smartbeam.discrete.reference.Converter: bit-equal in double, on ties,
    rails, beyond the range, +-inf and NaN; in float, bit-equal to the same steps in numpy's float32."""
    x = _converter_inputs(bits, range_v)
    ref = np.array([Converter(bits, range_v)(v) for v in x])
    got = fw.convert(x, bits, range_v)
    assert got.dtype == np.float64 and np.array_equal(got, ref, equal_nan=True)
    x32 = x[~(np.abs(x) > 1e38) | np.isinf(x)]                 # a finite double beyond float's range: no float
    got32 = fw.convert(x32, bits, range_v, "float32")
    assert got32.dtype == np.float32 and np.array_equal(got32, _float32_converter(x32, bits, range_v), equal_nan=True)
    c = Converter(bits, range_v)
    q, top = c.lsb, (2.0 ** (bits - 1) - 1) * c.lsb
    assert c(0.5 * q) == q and c(-0.5 * q) == -q and c(np.nextafter(0.5 * q, 0)) == 0.0   # half away from zero
    assert bits < 3 or c(2.5 * q) == 3 * q                                                # not to even
    assert c(range_v) == top and c(np.inf) == top and c(-np.inf) == -range_v              # two's complement rails
    assert math.isnan(c(math.nan))
    finite = np.isfinite(ref)
    assert np.array_equal(np.round(ref[finite] / q) * q, ref[finite])                      # on the grid


class _Prescribed:
    """A 'controller' that outputs a given sequence (for the plant's input-output map)."""

    def __init__(self, u):
        self.u, self.k, self.fault = u, 0, 0

    def step(self, y):
        self.k += 1
        return float(self.u[self.k - 1])


def _simulate(A, B, C, X0, inputs):
    X, out = X0.copy(), []
    for w in inputs:
        out.append(C @ X)
        X = A @ X + B @ w
    return np.array(out)


@pytest.mark.parametrize("delay", (0, 1, 4))
def test_augmented_plant_matches_the_reference_loop(hdr, delay):
    """smartbeam.analysis.loops.plant_matrices(plant, N), the plant with its held input and delay line as one system
    from [c, F] to [sensor, tip], against run_loop with the same controller outputs, the delay and the held
    initial force, sample by sample: 1e-12 of the record's peak (two sums of the same products in another
    order, along the plant's stable modes: kappa u < 1e-12 as in the loop tests)."""
    from smartbeam.analysis.loops import plant_matrices

    n = 3000
    rng = np.random.default_rng(5 + delay)
    c = 50.0 * rng.standard_normal(n)
    f = 0.02 * rng.standard_normal(n)
    r = run_loop(hdr.plant, _Prescribed(c), n, x0=hdr.x0, force=f, held_force_n=hdr.initial_force_n,
                 delay_samples=delay)
    assert np.array_equal(r.u, np.r_[np.zeros(delay), c[:n - delay]])          # u_applied_k = c_{k-N}
    X0 = np.r_[hdr.x0, 0.0, hdr.initial_force_n, np.zeros(delay)]
    A, B, C = plant_matrices(hdr.plant, delay)
    assert A.shape == (hdr.plant.nx + 2 + delay,) * 2 and B.shape == (A.shape[0], 2) and C.shape == (2, A.shape[0])
    y = _simulate(A, B, C, X0, np.column_stack([c, f]))
    assert rel_err(y[:, 0], r.sensor) <= 1e-12 and rel_err(y[:, 1], r.tip) <= 1e-12
    # The closed loop of the firmware's linear controller on this plant: the same spectrum either way.
    ctrl = hdr.controllers["lqg_x_white_noise"]
    from smartbeam.analysis.loops import closed_loop as cl_lead, controller_matrices
    Ak, Bk, Ck, Dk = controller_matrices(ctrl)
    bu, cy = B[:, :1], C[:1]
    A_cl = np.block([[A + bu @ Dk @ cy, bu @ Ck], [Bk @ cy, Ak]])
    assert np.allclose(np.sort_complex(np.linalg.eigvals(A_cl)), np.sort_complex(np.linalg.eigvals(cl_lead(hdr.plant, ctrl, delay)[0])),
                       atol=1e-10)


@pytest.mark.parametrize("name, delay", [("LQG-x", 0), ("LQG-y", 2), ("CGVF", 3)])
def test_the_delayed_linear_loop_is_the_reference_loop(hdr, name, delay):
    """The linear closed loop (margins.plant_matrices closed by the controller's linear form) driven by the white-noise
    force against run_loop with the reference controller and the delay, sample by sample: 1e-10 of the peak
    (the loop is stable and never saturates here, asserted; the two evaluate the same recursion in another
    association: u kappa ~ 1e-13, with margin)."""
    from smartbeam.analysis.loops import controller_matrices, plant_matrices

    ctrl = hdr.controllers[header_id(name, "white-noise")]
    n = 4000
    f = held_force(SEED, n, hdr.noise_hold_steps, hdr.noise_std_n)
    r = run_loop(hdr.plant, ctrl, n, force=f, delay_samples=delay)
    assert np.abs(r.u).max() < ctrl.u_max_v and not r.fault.any()
    Ak, Bk, Ck, Dk = controller_matrices(ctrl)
    A, B, C = plant_matrices(hdr.plant, delay)
    bu, bf, cy = B[:, :1], B[:, 1:], C[:1]
    A_cl = np.block([[A + bu @ Dk @ cy, bu @ Ck], [Bk @ cy, Ak]])
    assert np.abs(np.linalg.eigvals(A_cl)).max() < 1.0
    B_cl = np.vstack([bf, np.zeros((Ak.shape[0], 1))])
    C_cl = np.vstack([np.hstack([C, np.zeros((2, Ak.shape[0]))]), np.hstack([Dk @ cy, Ck])])
    y = _simulate(A_cl, B_cl, C_cl, np.zeros(A_cl.shape[0]), f[:, None])
    # the controller's output c_k; the record's u is the applied c_{k-N}
    assert rel_err(y[:, 0], r.sensor) <= 1e-10 and rel_err(y[:, 1], r.tip) <= 1e-10
    assert rel_err(y[:n - delay, 2], r.u[delay:]) <= 1e-10


@pytest.mark.parametrize("name", ("LQG-x", "LQG-y", "CGVF"))
def test_the_reports_quantisation_model_against_the_firmware_loop(hdr, name):
    """The report's figure for the ADC and DAC (smartbeam.studies.realbeam.quantisation_tip_std: each converter's
    rounding a white noise of variance LSB^2/12, at realbeam.QUANT_BITS on +-Y_MAX / +-U_MAX) against the
    firmware's loop with those converters: the same white-noise record with and without them (seed and force
    equal, 20 s), the tip's difference is the quantisation's response; its std against the model's extra part
    sqrt(model^2 - no-converter^2).  Within 25 %: the std of a record of ~70 first-mode correlation times has a
    statistical spread of ~10 %, and the white-noise model neglects the rounding's correlation with the signal
    (observed ratios 0.97 to 1.01 for this seed, 0.99 to 1.13 for seed 3, at 12 bits; at 8 bits the model
    underestimates 1.5 to 4 times, where the sensor moves by few LSBs per sample: not the report's case)."""
    from smartbeam.analysis.loops import stationary_std
    from smartbeam.studies.realbeam import QUANT_BITS, quantisation_tip_std

    cid = header_id(name, "white-noise")
    ctrl = hdr.controllers[cid]
    n = 200000
    adc = 2.0 * ctrl.y_max_v / 2 ** QUANT_BITS          # the report's LSBs, = range / 2^(bits - 1) of rig.hpp
    dac = 2.0 * ctrl.u_max_v / 2 ** QUANT_BITS
    var = hdr.noise_std_n ** 2
    base = stationary_std(hdr.plant, ctrl, hdr.noise_hold_steps, var)[0]
    model = quantisation_tip_std(hdr.plant, ctrl, hdr.noise_hold_steps, var, adc, dac)
    extra = math.sqrt(model ** 2 - base ** 2)
    plain = fw.closed_loop(name, "white-noise", seed=SEED, n_steps=n)
    quant = fw.closed_loop(name, "white-noise", seed=SEED, n_steps=n, adc_bits=QUANT_BITS, dac_bits=QUANT_BITS)
    assert not quant[4].any() and np.abs(quant[3]).max() < ctrl.u_max_v             # linear: no clamp, no fault
    q = ctrl.u_max_v / 2.0 ** (QUANT_BITS - 1)
    assert np.array_equal(np.round(quant[3] / q) * q, quant[3])                      # the DAC acted
    sim = float(np.std((quant[1] - plain[1])[n // 10:]))
    _note(f"quantisation/{name}", model_extra_m=extra, simulated_m=sim, ratio=sim / extra)
    assert sim == pytest.approx(extra, rel=0.25), (sim, extra)


def test_bad_rig_arguments_raise_clear_errors(hdr):
    with pytest.raises(ValueError, match=r"the delay must be an integer number of samples from 0 to 16"):
        fw.closed_loop("LQG-x", "initial", n_steps=5, delay_samples=17)
    with pytest.raises(ValueError, match=r"the delay must be"):
        fw.closed_loop("LQG-x", "initial", n_steps=5, delay_samples=-1)
    with pytest.raises(ValueError, match=r"the ADC bits must be an integer from 2 to 24"):
        fw.closed_loop("LQG-x", "initial", n_steps=5, adc_bits=1)
    with pytest.raises(ValueError, match=r"the DAC bits must be an integer from 2 to 24"):
        fw.closed_loop("LQG-x", "initial", n_steps=5, dac_bits=25)
    with pytest.raises(ValueError, match=r"the ADC range must be a finite number of volts > 0"):
        fw.closed_loop("LQG-x", "initial", n_steps=5, adc_bits=12, adc_range_v=-1.0)
    with pytest.raises(ValueError, match=r"the DAC range .*the open loop has no U_MAX"):
        fw.closed_loop("open", "initial", n_steps=5, dac_bits=12)
    with pytest.raises(ValueError, match=r"the ADC bits must be"):
        fw.convert(np.zeros(3), 30, 1.0)
    with pytest.raises(ValueError, match=r"x must be a 1-D array"):
        fw.convert(np.zeros((3, 2)), 12, 1.0)
    # The reference refuses the same.
    with pytest.raises(ValueError, match=r"delay_samples 17: must be an integer from 0 to 16"):
        run_loop(hdr.plant, None, 1, delay_samples=17)
    with pytest.raises(ValueError, match=r"converter bits 1: must be an integer from 2 to 24"):
        Converter(1, 1.0)
    with pytest.raises(ValueError, match=r"converter range inf V"):
        Converter(12, math.inf)
    with pytest.raises(ValueError, match=r"adc_range_v: the open loop has no default"):
        converters(None, adc_bits=12)
    assert converters(None) == (None, None)


# -------------------------------------------------------------------------------------------- the noise

def _splitmix64(seed: int, i: int) -> int:
    """The contract's splitmix64, in Python integers."""
    m = (1 << 64) - 1
    z = (seed + (i + 1) * 0x9E3779B97F4A7C15) & m
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & m
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & m
    return z ^ (z >> 31)


def test_held_forces_draws_the_python_reference_bits_by_either_generator(monkeypatch):
    """noise.held_forces (the study's records) is the stack of the Python held_force whether it draws through the
    compiled generator or, without the compiled module, through the Python one; a bad seed, hold or length is
    refused."""
    import smartbeam.compiled as compiled

    seeds = [0, 7, SEED, 2 ** 64 - 1]
    want = np.stack([noise.held_force(s, 2001, 10, 0.02) for s in seeds])
    assert np.array_equal(noise.held_forces(seeds, 2001, 10, 0.02), want)
    monkeypatch.setattr(compiled, "firmware", lambda: None)
    assert np.array_equal(noise.held_forces(seeds, 2001, 10, 0.02), want)
    for bad_seed, n, hold in ((-1, 100, 10), (2 ** 64, 100, 10), (3, 100, 0), (3, -1, 10)):
        with pytest.raises(InputError):
            noise.held_forces([bad_seed], n, hold, 0.02)


def test_noise_functions_are_bit_equal_to_smartbeam_noise(hdr):
    for seed in (0, 1, SEED, 2 ** 63, 2 ** 64 - 1):
        for i in (0, 1, 2, 1000, 2 ** 40, 2 ** 64 - 2):
            assert fw.splitmix64(seed, i) == _splitmix64(seed, i)
        assert np.array_equal(fw.uniforms(seed, 0, 2000), noise.uniforms(seed, 0, 2000))
        assert np.array_equal(fw.uniforms(seed, 12345, 7), noise.uniforms(seed, 12345, 7))
        assert np.array_equal(fw.normals(seed, 3000), noise.normals(seed, 3000))
        for n, hold in ((1003, 10), (17, 1), (0, 3)):
            assert np.array_equal(fw.held_force(seed, n, hold, 0.02), noise.held_force(seed, n, hold, 0.02))
    u = fw.uniforms(SEED, 0, 100000)
    assert u.min() > 0.0 and u.max() < 1.0
    # The white-noise scenario is that force: the seed path and a forces array agree to the bit.
    for dtype in DTYPES:
        f = noise.held_force(SEED, 1500, hdr.noise_hold_steps, hdr.noise_std_n)
        a = fw.closed_loop("LQG-x", "white-noise", seed=SEED, n_steps=1500, dtype=dtype)
        b = fw.closed_loop("LQG-x", "white-noise", forces=f, dtype=dtype)
        assert all(np.array_equal(x, y) for x, y in zip(a, b))
        d = fw.closed_loop("LQG-x", "white-noise", n_steps=1500, dtype=dtype)       # default seed 1
        e = fw.closed_loop("LQG-x", "white-noise", seed=1, n_steps=1500, dtype=dtype)
        assert all(np.array_equal(x, y) for x, y in zip(d, e)) and not np.array_equal(a[1], d[1])


# ------------------------------------------------------------------------------------ folded vs literal

@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("name, scenario", CONTROLLERS)
def test_folded_and_literal_forms_agree(hdr, name, scenario, dtype):
    """The same map in two associations: each form holds only what its step reads (the folded form the
    products of the literal form's matrices, the same Q and Z0); the same u, fault and state on the same
    samples and in the closed loop, within the rounding tolerance (double 1e-12; float u_float * kappa)."""
    fo, li = (fw.controller(name, scenario, dtype, f) for f in FORMS)
    mf, ml = fo.matrices(), li.matrices()
    assert set(mf) == {"PF", "PGS", "HF", "HGJ", "Q", "Z0"} and set(ml) == {"F", "G", "H", "J", "P", "Q", "S", "Z0"}
    assert np.array_equal(mf["Q"], ml["Q"]) and np.array_equal(mf["Z0"], ml["Z0"])
    if dtype == "float64":  # the literal matrices are the header's exactly: their products, to rounding
        F, P = ml["F"].reshape(-1, ml["G"].size), ml["P"].reshape(-1, ml["G"].size)
        assert np.allclose(mf["PF"].reshape(F.shape), P @ F, rtol=0, atol=1e-14 * np.abs(P @ F).max())
    ctrl = hdr.controllers[header_id(name, scenario)]
    y = _test_signal(2000, dtype)
    r = _Recording(ctrl)
    for v in y:
        r.step(v)
    rho = float(np.abs(ctrl.own_poles()).max())
    tol = tolerance(dtype, Gain(rho, y.size, geometric(rho, y.size), "own recursion"))
    uf, ff = fo.run_with_faults(y)
    ul, fl = li.run_with_faults(y)
    assert np.array_equal(ff, fl)
    e_u = rel_err(uf, ul, r.u_scale(ul))
    e_z = rel_err(fo.state, li.state, np.abs(li.state).max())
    assert e_u <= tol and e_z <= tol, (e_u, e_z, tol)
    if dtype == "float64":
        kw = {} if scenario == "initial" else {"seed": SEED}
        a = fw.closed_loop(name, scenario, n_steps=N_STEPS, form="folded", **kw)
        b = fw.closed_loop(name, scenario, n_steps=N_STEPS, form="literal", **kw)
        assert np.array_equal(a[4], b[4])
        vs = max(reference(hdr, name, scenario).w.max(), ctrl.u_max_v)
        for x, y_, s in ((a[1], b[1], None), (a[2], b[2], None), (a[3], b[3], vs)):
            assert rel_err(x, y_, s) <= DOUBLE_RTOL


# ------------------------------------------------------------------------------------------ bad arguments

def test_bad_arguments_raise_clear_errors():
    with pytest.raises(ValueError, match=r"controller 'PID': allowed LQG-x, LQG-y, CGVF, CAVF, open"):
        fw.controller("PID", "initial")
    with pytest.raises(ValueError, match=r"scenario 'sine': allowed initial, white-noise"):
        fw.controller("LQG-x", "sine")
    with pytest.raises(ValueError, match=r"dtype 'int32': allowed float64, float32"):
        fw.controller("LQG-x", "initial", "int32")
    with pytest.raises(ValueError, match=r"form 'fast': allowed folded, literal"):
        fw.controller("LQG-x", "initial", form="fast")
    # numpy's own spellings of a dtype are accepted; other numpy types are refused with the allowed ones.
    assert type(fw.controller("LQG-x", "initial", np.float32)).__name__ == "Controller_f32"
    assert type(fw.controller("LQG-x", "initial", np.dtype("float64"))).__name__ == "Controller_f64"
    assert fw.plant(np.float32).dtype == "float32"
    with pytest.raises(ValueError, match=r"dtype 'int32': allowed float64, float32"):
        fw.controller("LQG-x", "initial", np.int32)
    with pytest.raises(ValueError, match=r"allowed float64, float32"):
        fw.controller("LQG-x", "initial", object())
    with pytest.raises(ValueError, match=r"controller 'LQR-x'"):
        fw.closed_loop("LQR-x", "initial")
    with pytest.raises(ValueError, match=r"scenario 'impulse'"):
        fw.closed_loop("CGVF", "impulse")
    with pytest.raises(ValueError, match=r"dtype 'float16'"):
        fw.closed_loop("CGVF", "initial", dtype="float16")
    with pytest.raises(ValueError, match=r"dtype 'half'"):
        fw.plant("half")
    with pytest.raises(ValueError, match=r"give forces or seed, not both"):
        fw.closed_loop("LQG-x", "white-noise", forces=np.zeros(10), seed=3)
    with pytest.raises(ValueError, match=r"n_steps must be >= 0"):
        fw.closed_loop("LQG-x", "initial", n_steps=-1)
    with pytest.raises(ValueError, match=r"forces must be a 1-D array"):
        fw.closed_loop("LQG-x", "initial", forces=np.zeros((3, 2)))
    c = fw.controller("LQG-x", "initial")
    with pytest.raises(ValueError, match=r"y must be a 1-D array"):
        c.run(np.zeros((4, 2)))
    with pytest.raises(AttributeError):
        c.no_such_parameter
    p = fw.Plant_f64()
    with pytest.raises(ValueError, match=r"x0 must be a 1-D array of NX = 32 values"):
        p.reset(np.zeros(3))
    with pytest.raises(ValueError, match=r"u and F must have the same length"):
        p.run(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match=r"hold_steps must be >= 1"):
        fw.held_force(1, 10, 0, 1.0)
    with pytest.raises(ValueError, match=r"count must be >= 0"):
        fw.normals(1, -1)
    with pytest.raises(TypeError):
        fw.splitmix64(-1, 0)                                       # seeds are uint64
    # The names are forgiving in case and '-' / '_', as the executable's.
    assert fw.controller("lqg_x", "WHITE_NOISE").info["symbol"] == "sb_lqg_x_white_noise"
    assert fw.closed_loop("open", "white_noise", n_steps=5, seed=2, dtype="f32")[1].dtype == np.float32
    assert fw.closed_loop("cavf", "initial", n_steps=0)[0].size == 0
