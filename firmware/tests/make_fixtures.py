#!/usr/bin/env python3
"""Writes the C++ tests' fixture headers (firmware/tests/fixtures/), in the format of GENERATED_HEADERS.md.

Standard library only, so that it is independent of numpy/scipy and of the real generator (smartbeam.codegen.headers):
the fixtures are small, hand-chosen systems, and the reference sequences in smartbeam_fixture_reference.h come
from a second, independent implementation of the contract (the step algorithm, the plant, the loop and the
white noise) written here in plain Python floats. The C++ tests compare the firmware against them.

    python3 firmware/tests/make_fixtures.py        # rewrites the fixtures (deterministic: same bytes each run)
    python3 firmware/tests/make_fixtures.py --rng  # prints the RNG reference values hard-coded in test_noise.cpp
    python3 firmware/tests/make_fixtures.py --standin DIR  # made-up headers with the built-in names (see standin)
"""
import math
import os
import struct
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "fixtures")
MASK = (1 << 64) - 1


# ----------------------------------------------------------------------------------------------- the white noise
def splitmix64(seed, i):
    z = (seed + (i + 1) * 0x9E3779B97F4A7C15) & MASK
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
    return z ^ (z >> 31)


def uniform(seed, i):
    return ((splitmix64(seed, i) >> 11) + 0.5) * 2.0 ** -53


def normal(seed, j):
    return math.sqrt(-2.0 * math.log(uniform(seed, 2 * j))) * math.cos(2.0 * math.pi * uniform(seed, 2 * j + 1))


# ------------------------------------------------------------------------------------------------- the fixtures
def matvec(m, v):
    return [sum(m[i][j] * v[j] for j in range(len(v))) for i in range(len(m))]


class Ctrl:
    """The contract's step, transcribed line by line."""

    def __init__(self, d):
        self.d = d
        self.reset()

    def reset(self):
        self.z = [0.0] * self.d["nz"]
        self.k = 0
        self.fault = 0
        self.sat = 0

    def step(self, y):
        d = self.d
        if self.fault:
            return 0.0
        if not math.isfinite(y):
            self.fault = 1
            return 0.0
        if abs(y) > d["y_max"]:
            self.fault = 2
            return 0.0
        if self.k == 0:  # the first accepted sample starts the state: z = Z0 y
            self.z = [z0 * y for z0 in d.get("Z0", [0.0] * d["nz"])]
        zc = [a + g * y for a, g in zip(matvec(d["F"], self.z), d["G"])]
        v = sum(h * z for h, z in zip(d["H"], zc)) + d["J"] * y
        on = self.k >= d["start"] and (d["stop"] == -1 or self.k < d["stop"])
        if on:
            u = v if d["law"] == 0 else d["amp"] * (0.0 if v == 0 else math.copysign(1.0, v))
        else:
            u = 0.0
        if not math.isfinite(u):
            self.fault = 3
            return 0.0
        us = min(max(u, -d["u_max"]), d["u_max"])
        # The saturation watchdog, a leaky count: +1 per clipped step, -LEAK per other step (not below 0); fault 4
        # when it reaches SAT_WATCHDOG_STEPS.
        self.sat = self.sat + 1 if us != u else max(self.sat - d.get("leak", 1), 0)
        if self.sat >= d.get("watchdog", NO_WATCHDOG):
            self.fault = 4
            return 0.0
        self.z = [a + q * us + s * y for a, q, s in zip(matvec(d["P"], zc), d["Q"], d["S"])]
        self.k += 1
        return us


def zoh_mode(f_hz, zeta, b_acc, ts):
    """Exact ZOH of eta'' + 2 zeta w eta' + w^2 eta = b_acc . [u, F] (closed form for an underdamped mode)."""
    w = 2.0 * math.pi * f_hz
    s = zeta * w
    wd = w * math.sqrt(1.0 - zeta * zeta)
    e = math.exp(-s * ts)
    c, sn = math.cos(wd * ts), math.sin(wd * ts)
    ad = [[e * (c + s / wd * sn), e * sn / wd], [-e * w * w * sn / wd, e * (c - s / wd * sn)]]
    # Bd = A^-1 (Ad - I) B with A = [[0, 1], [-w^2, -2 zeta w]], B = [[0, 0], b_acc]
    a_inv = [[-2.0 * zeta * w / (w * w), -1.0 / (w * w)], [1.0, 0.0]]
    m = [[ad[0][0] - 1.0, ad[0][1]], [ad[1][0], ad[1][1] - 1.0]]
    am = [[sum(a_inv[i][k] * m[k][j] for k in range(2)) for j in range(2)] for i in range(2)]
    bd = [[am[i][1] * b_acc[j] for j in range(2)] for i in range(2)]
    return ad, bd


RATE = 5000.0
TS = 1.0 / RATE
# The fixtures' SAT_WATCHDOG_STEPS where a fixture does not set its own: longer than any of their records.
NO_WATCHDOG = 1000000

LINEAR = dict(  # a stable 3-state linear filter with every matrix populated, window from step 2 to forever
    id="fixture_linear", nz=3, law=0, amp=0.0, start=2, stop=-1, u_max=2.0, y_max=5.0,
    F=[[0.9, 0.05, 0.0], [-0.1, 0.8, 0.02], [0.01, 0.0, 0.7]], G=[0.3, -0.2, 0.1],
    H=[-1.5, 0.75, 2.0], J=0.25,
    P=[[0.95, 0.01, 0.0], [0.0, 0.9, 0.05], [-0.02, 0.0, 0.85]], Q=[0.05, -0.01, 0.02], S=[0.1, 0.0, -0.05],
    Z0=[0.5, -0.25, 1.0],  # a non-zero start state, so that the first-step rule is exercised
)
SIGN = dict(  # a 1-state sign law (A above U_MAX, so it saturates) that acts for steps 3 <= k < 10 only
    id="fixture_sign", nz=1, law=1, amp=1.5, start=3, stop=10, u_max=1.0, y_max=1.0,
    F=[[1.0]], G=[0.0], H=[1.0], J=0.0, P=[[0.5]], Q=[0.0], S=[1.0],
)
LQG = dict(  # an LQG-shaped 2-state loop on the fixture plant; U_MAX low enough to saturate in the initial run
    id="fixture_lqg", nz=2, law=0, amp=0.0, start=0, stop=-1, u_max=0.5, y_max=50.0,
    F=[[1.0, 0.0], [0.0, 1.0]], G=[0.0, 0.0], H=[-40.0, -0.35], J=0.0,
    P=[[0.98, 1.8e-4], [-11.0, 0.96]], Q=[0.0, 0.02], S=[0.01, 2.0],
)
PLANT = dict(
    id="fixture_plant", freq=[40.0, 260.0, 910.0], zeta=[0.02, 0.01, 0.005],
    b_acc=[[30.0, 8.0], [-55.0, 12.0], [90.0, -9.0]],  # per mode: modal acceleration per V and per N
    c_sensor=[[0.8, 0.002], [-1.1, 0.001], [0.6, -0.0004]],  # per mode: sensor V per eta, per eta'
    c_tip=[[0.012, 0.0], [-0.004, 0.0], [0.0015, 0.0]],
    x0=[0.05, 0.0, -0.004, 0.0, 0.0006, 0.0], noise_std=0.5, hold=3,
    D=[[0.004, 0.03], [2e-5, 1.5e-4]],  # feedthrough: rows sensor, tip; columns u [V], F [N] (on w_{k-1})
    initial_force=0.6,  # the tip force that held the initial field [N], seen by the first sample through D
)
# The rig's effects of the "effects" reference run: 3 samples of delay, a 10-bit ADC on +-0.1 V, an 8-bit DAC on
# +-U_MAX of fixture_lqg.
EFFECTS = dict(delay=3, adc=(10, 0.1), dac=(8, 0.5))


def fmt(x):
    return "%.17g" % x


def arr(name, vals, shape):
    body = ", ".join(fmt(v) for v in vals)
    return "static const double %s[%d] = {%s}; /* %s */\n" % (name, len(vals), body, shape)


def f32(x):
    """x rounded to the nearest float32 (IEEE round to nearest even), as a Python float."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


def farr(name, vals, shape):
    body = ", ".join("%.9gf" % f32(v) if any(c in "%.9g" % f32(v) for c in ".en") else "%.9g.0f" % f32(v)
                     for v in vals)
    return "static const float %s[%d] = {%s}; /* %s */\n" % (name, len(vals), body, shape)


def folded(d):
    """The contract's float arrays of the folded form: P F, P G + S, H F, H G + J summed in double, first term
    then l = 0, 1, ..., then rounded once to float; Q and Z0 rounded as they are."""
    n = d["nz"]
    F, G, H, P, S = d["F"], d["G"], d["H"], d["P"], d["S"]
    pf, pgs, hf = [], [], []
    for i in range(n):
        a, r = S[i], 0.0
        for l in range(n):
            a += P[i][l] * G[l]
            r += H[l] * F[l][i]
        pgs.append(a)
        hf.append(r)
        for j in range(n):
            m = 0.0
            for l in range(n):
                m += P[i][l] * F[l][j]
            pf.append(m)
    c = d["J"]
    for l in range(n):
        c += H[l] * G[l]
    return {"PF": pf, "PGS": pgs, "HF": hf, "HGJ": [c], "Q": d["Q"], "Z0": d.get("Z0", [0.0] * n)}


BANNER = "/* Test fixture written by firmware/tests/make_fixtures.py: do not edit; regenerate instead. */\n"


def controller_header(d):
    P, p = "SB_" + d["id"].upper(), "sb_" + d["id"]
    n = d["nz"]
    flat = lambda m: [x for row in m for x in row]  # noqa: E731
    s = BANNER + "#ifndef %s_H\n#define %s_H\n\n" % (P, P)
    s += '#define %s_GENERATOR_VERSION "fixture"\n#define %s_INPUT_HASH "sha256:fixture"\n' % (P, P)
    s += "#define %s_NZ %d\n#define %s_RATE_HZ %s\n#define %s_TS_S %s\n" % (P, n, P, fmt(RATE), P, fmt(TS))
    s += "#define %s_LAW %d\n#define %s_AMPLITUDE_V %s\n" % (P, d["law"], P, fmt(d["amp"]))
    s += "#define %s_ON_START_STEP %dL\n#define %s_ON_STOP_STEP (%dL)\n" % (P, d["start"], P, d["stop"])
    s += "#define %s_U_MAX_V %s\n#define %s_Y_MAX_V %s\n" % (P, fmt(d["u_max"]), P, fmt(d["y_max"]))
    s += "#define %s_SAT_WATCHDOG_STEPS %dL\n" % (P, d.get("watchdog", NO_WATCHDOG))
    s += "#define %s_SAT_WATCHDOG_LEAK %dL\n#define %s_INPUT_ID 0x0LL\n\n" % (P, d.get("leak", 1), P)
    s += arr(p + "_F", flat(d["F"]), "[NZ*NZ]") + arr(p + "_G", d["G"], "[NZ]") + arr(p + "_H", d["H"], "[NZ]")
    s += arr(p + "_J", [d["J"]], "[1]") + arr(p + "_P", flat(d["P"]), "[NZ*NZ]")
    s += arr(p + "_Q", d["Q"], "[NZ]") + arr(p + "_S", d["S"], "[NZ]")
    s += arr(p + "_Z0", d.get("Z0", [0.0] * n), "[NZ]")
    fo = folded(d)
    for nm in ("PF", "PGS", "HF", "HGJ", "Q", "Z0"):
        s += farr(p + "_" + nm + "_f", fo[nm], "[1]" if nm == "HGJ" else ("[NZ*NZ]" if nm == "PF" else "[NZ]"))
    return s + "\n#endif\n"


def plant_blocks(pl):
    return [zoh_mode(f, z, b, TS) for f, z, b in zip(pl["freq"], pl["zeta"], pl["b_acc"])]


def plant_header(pl):
    P, p = "SB_" + pl["id"].upper(), "sb_" + pl["id"]
    m = len(pl["freq"])
    blocks = plant_blocks(pl)
    ad = [x for a, _ in blocks for row in a for x in row]
    bd = [x for _, b in blocks for row in b for x in row]
    c = [x for row in pl["c_sensor"] for x in row] + [x for row in pl["c_tip"] for x in row]
    tip0 = sum(ct * x for ct, x in zip([x for row in pl["c_tip"] for x in row], pl["x0"]))
    s = BANNER + "#ifndef %s_H\n#define %s_H\n\n" % (P, P)
    s += '#define %s_GENERATOR_VERSION "fixture"\n#define %s_INPUT_HASH "sha256:fixture"\n' % (P, P)
    s += "#define %s_N_MODES %d\n#define %s_NX %d\n" % (P, m, P, 2 * m)
    s += "#define %s_RATE_HZ %s\n#define %s_TS_S %s\n" % (P, fmt(RATE), P, fmt(TS))
    s += "#define %s_NOISE_STD_N %s\n#define %s_NOISE_HOLD_STEPS %d\n" % (P, fmt(pl["noise_std"]), P, pl["hold"])
    s += "#define %s_INITIAL_TIP_M %s\n#define %s_INPUT_ID 0x0LL\n" % (P, fmt(tip0), P)
    s += "#define %s_INITIAL_FORCE_N %s\n\n" % (P, fmt(pl.get("initial_force", 0.0)))
    s += arr(p + "_Ad", ad, "[N_MODES*4]") + arr(p + "_Bd", bd, "[N_MODES*4]") + arr(p + "_C", c, "[2*NX]")
    d = [x for row in pl.get("D", [[0.0, 0.0], [0.0, 0.0]]) for x in row]
    s += arr(p + "_D", d, "[2*2]") + arr(p + "_x0_initial", pl["x0"], "[NX]")
    s += arr(p + "_freq_hz", pl["freq"], "[N_MODES]") + arr(p + "_zeta", pl["zeta"], "[N_MODES]")
    return s + "\n#endif\n"


def convert(x, bits, rng):
    """Mid-tread, saturating, round half away from zero: c = clamp(round(x / q)), q = rng / 2^(bits-1)."""
    if x != x:
        return x
    q = rng / 2.0 ** (bits - 1)
    v = x / q
    t = math.trunc(v)
    if abs(v - t) >= 0.5:
        t += 1 if v > 0 else -1
    c = min(max(t, -2 ** (bits - 1)), 2 ** (bits - 1) - 1)
    return c * q


def closed_loop(pl, ctrl_d, n, x0, seed, held_f=0.0, fx=None):
    """The contract's loop: y_k = C x_k + D w_{k-1}; c_k = step(adc(y_k[0])); u_k = dac(c_{k-N}); F_k;
    x_{k+1} = Ad x_k + Bd [u_k, F_k]; w_{-1} = [0, held_f]."""
    blocks = plant_blocks(pl)
    cs = [x for row in pl["c_sensor"] for x in row]
    ct = [x for row in pl["c_tip"] for x in row]
    d = pl.get("D", [[0.0, 0.0], [0.0, 0.0]])
    fx = fx or {}
    line = [0.0] * fx.get("delay", 0)
    x = list(x0)
    w = (0.0, held_f)
    ctrl = Ctrl(ctrl_d)
    rows = []
    for k in range(n):
        sensor = sum(a * b for a, b in zip(cs, x)) + (d[0][0] * w[0] + d[0][1] * w[1])
        tip = sum(a * b for a, b in zip(ct, x)) + (d[1][0] * w[0] + d[1][1] * w[1])
        c = ctrl.step(convert(sensor, *fx["adc"]) if "adc" in fx else sensor)
        if line:
            line.append(c)
            c = line.pop(0)
        u = convert(c, *fx["dac"]) if "dac" in fx else c
        f = 0.0 if seed is None else pl["noise_std"] * normal(seed, k // pl["hold"])
        nx = []
        for i, (ad, bd) in enumerate(blocks):
            e, ed = x[2 * i], x[2 * i + 1]
            nx += [ad[0][0] * e + ad[0][1] * ed + bd[0][0] * u + bd[0][1] * f,
                   ad[1][0] * e + ad[1][1] * ed + bd[1][0] * u + bd[1][1] * f]
        x = nx
        w = (u, f)
        rows.append((tip, sensor, u, ctrl.fault))
    return rows


def reference_header():
    # Controller sequences over a fixed, in-range input pattern (the faults are tested in C++ directly).
    ys = [0.5 * math.sin(0.37 * k) + 0.2 * math.cos(1.3 * k) for k in range(40)]
    lin = Ctrl(LINEAR)
    lin_u = [lin.step(y) for y in ys]
    sgn = Ctrl(SIGN)
    sgn_u = [sgn.step(y) for y in ys]
    s = BANNER + "#ifndef SB_FIXTURE_REFERENCE_H\n#define SB_FIXTURE_REFERENCE_H\n\n"
    s += "#define SB_FIXTURE_REFERENCE_N_CTRL %d\n" % len(ys)
    s += arr("sb_fixture_reference_ctrl_y", ys, "[N_CTRL] sensor samples")
    s += arr("sb_fixture_reference_linear_u", lin_u, "[N_CTRL] fixture_linear's applied voltage")
    s += arr("sb_fixture_reference_sign_u", sgn_u, "[N_CTRL] fixture_sign's applied voltage")
    n = 300
    runs = (("initial", PLANT["x0"], None, PLANT["initial_force"], None), ("noise", [0.0] * 6, 7, 0.0, None),
            ("effects", PLANT["x0"], 7, PLANT["initial_force"], EFFECTS))
    for name, x0, seed, held_f, fx in runs:
        rows = closed_loop(PLANT, LQG, n, x0, seed, held_f, fx)
        what = "" if fx is None else ", delay %d, ADC %d bits +-%g V, DAC %d bits +-%g V" % (
            fx["delay"], fx["adc"][0], fx["adc"][1], fx["dac"][0], fx["dac"][1])
        s += "\n/* closed loop fixture_lqg + fixture_plant, %s, %d steps%s */\n" % (name, n, what)
        for col, j in (("tip", 0), ("sensor", 1), ("u", 2)):
            s += arr("sb_fixture_reference_%s_%s" % (name, col), [r[j] for r in rows], "[N_LOOP]")
    s += "#define SB_FIXTURE_REFERENCE_N_LOOP %d\n#define SB_FIXTURE_REFERENCE_NOISE_SEED 7\n" % n
    s += "#define SB_FIXTURE_REFERENCE_EFFECTS_DELAY %d\n" % EFFECTS["delay"]
    s += "#define SB_FIXTURE_REFERENCE_EFFECTS_ADC_BITS %d\n#define SB_FIXTURE_REFERENCE_EFFECTS_ADC_RANGE %s\n" % (
        EFFECTS["adc"][0], fmt(EFFECTS["adc"][1]))
    s += "#define SB_FIXTURE_REFERENCE_EFFECTS_DAC_BITS %d\n#define SB_FIXTURE_REFERENCE_EFFECTS_DAC_RANGE %s\n" % (
        EFFECTS["dac"][0], fmt(EFFECTS["dac"][1]))
    # The converter alone, on values that hit its ties, its rails and beyond (ADC of the effects run).
    xs = [k * 0.5 * EFFECTS["adc"][1] / 2 ** (EFFECTS["adc"][0] - 1) for k in range(-2060, 2061, 7)]
    xs += [0.1, -0.1, 0.0999, -0.0999, 1e6, -1e6, 0.0, 1e-30]
    s += "#define SB_FIXTURE_REFERENCE_N_CONV %d\n" % len(xs)
    s += arr("sb_fixture_reference_conv_x", xs, "[N_CONV] converter inputs")
    s += arr("sb_fixture_reference_conv_y", [convert(x, *EFFECTS["adc"]) for x in xs], "[N_CONV] ADC outputs")
    return s + "\n#endif\n"


def write(name, text):
    path = os.path.join(OUT, name)
    tmp = path + ".tmp"
    with open(tmp, "w", newline="\n") as fh:
        fh.write(text)
    os.replace(tmp, path)


def rng_report():
    for seed in (0, 1, 1234567, 0xFFFFFFFFFFFFFFFF):
        print("seed %d:" % seed)
        for i in range(3):
            print("  splitmix64(i=%d) = 0x%016XULL  uniform = %s" % (i, splitmix64(seed, i), fmt(uniform(seed, i))))
        for j in (0, 1, 2, 1000):
            print("  g_%d = %s" % (j, fmt(normal(seed, j))))


def standin(out):
    """Headers with the built-in names and shapes (13-mode plant at 10 kHz, NZ = 8 LQG) but made-up numbers,
    to build and exercise smartbeam-loop, the benchmark and the bindings before the real generator has run:
    cmake -DSMARTBEAM_GENERATED_DIR=<out> ... Never commit them into firmware/generated/."""
    global RATE, TS
    RATE, TS = 10000.0, 1.0e-4
    os.makedirs(out, exist_ok=True)
    freq = [11.7, 73.0, 205.0, 402.0, 665.0, 993.0, 1387.0, 1847.0, 2372.0, 2960.0, 3200.0, 3618.0, 4340.0]
    m = len(freq)
    pl = dict(id="plant", freq=freq, zeta=[0.0171, 0.0072, 0.0042, 0.0041] + [0.005] * (m - 4),
              b_acc=[[0.5 * (-1) ** i, 20.0 * (-1) ** i] for i in range(m)],
              c_sensor=[[0.4 * (-1) ** i, 0.0] for i in range(m)], c_tip=[[0.003 / (i + 1), 0.0] for i in range(m)],
              x0=[1.5e-3 / 0.003 if i == 0 else 0.0 for i in range(2 * m)], noise_std=0.02, hold=10)
    text = plant_header(pl).replace("SB_PLANT_H", "SMARTBEAM_PLANT_H")
    with open(os.path.join(out, "smartbeam_plant.h"), "w") as fh:
        fh.write(text)
    n = 8
    eye = [[1.0 if i == j else 0.0 for j in range(n)] for i in range(n)]
    lqg = dict(nz=n, law=0, amp=0.0, start=0, stop=-1, u_max=300.0, y_max=50.0, F=eye, G=[0.0] * n,
               H=[-5.0 / (i + 1) for i in range(n)], J=0.0,
               P=[[0.99 if i == j else (0.001 if j == i + 1 else 0.0) for j in range(n)] for i in range(n)],
               Q=[1e-4] * n, S=[0.01 * (i + 1) for i in range(n)])
    cgvf = dict(nz=1, law=0, amp=0.0, start=0, stop=-1, u_max=300.0, y_max=50.0, F=[[1.0]], G=[0.0],
                H=[-0.4], J=-0.4, P=[[0.9]], Q=[0.0], S=[0.1])
    cavf = dict(nz=2, law=1, amp=250.0, start=0, stop=2000, u_max=300.0, y_max=50.0,
                F=[[1.0, 0.0], [0.0, 1.0]], G=[0.0, 0.0], H=[0.0, -1.0], J=0.0,
                P=[[0.99, 1e-4], [-5.0, 0.99]], Q=[0.0, 0.0], S=[0.0, 1.0])
    members = ["smartbeam_plant.h"]
    for name, d in (("lqg_x", lqg), ("lqg_y", lqg), ("cgvf", cgvf), ("cavf", cavf)):
        for scen in ("initial", "white_noise"):
            dd = dict(d, id=name + "_" + scen)
            members.append("smartbeam_%s.h" % dd["id"])
            with open(os.path.join(out, members[-1]), "w") as fh:
                fh.write(controller_header(dd))
    # The set header builtin.hpp includes (every stand-in is of the same made-up generation, id 0).
    with open(os.path.join(out, "smartbeam_generated.h"), "w") as fh:
        fh.write(BANNER + "#ifndef SMARTBEAM_GENERATED_H\n#define SMARTBEAM_GENERATED_H\n"
                 "#define SB_GENERATED_INPUT_ID 0x0LL\n" + "".join('#include "%s"\n' % m for m in members)
                 + "#endif\n")


def main():
    if "--rng" in sys.argv:
        rng_report()
        return
    if "--standin" in sys.argv:
        standin(sys.argv[sys.argv.index("--standin") + 1])
        return
    os.makedirs(OUT, exist_ok=True)
    for d in (LINEAR, SIGN, LQG):
        write("smartbeam_%s.h" % d["id"], controller_header(d))
    write("smartbeam_fixture_plant.h", plant_header(PLANT))
    write("smartbeam_fixture_reference.h", reference_header())


if __name__ == "__main__":
    main()
