"""The optional C99 step function of a controller header: ``smartbeam_<id>_step.h`` (``smartbeam codegen --c-step``).

For a C-only MCU project: the contract's step (firmware/GENERATED_HEADERS.md, "One step") in plain C99 over the
arrays of ``smartbeam_<id>.h``, no Eigen and no C++, no heap, no libm call, fixed loops of NZ.  It is the firmware's
step, not a sketch of it: the same spec checks (a refused spec is fault 5, kept through a reset), the same input
checks, window and law, the saturation watchdog (the leaky count of SAT_WATCHDOG_STEPS and SAT_WATCHDOG_LEAK), the
same fault codes (1-5), a 64-bit step counter, and the same arithmetic in the same order as the C++ controller's
exact-order kernels (firmware/include/smartbeam/arithmetic.hpp, SMARTBEAM_EXACT_ORDER = 1).  Its fault codes, spec
checks, watchdog parameters and stages are rendered from smartbeam.codegen.contract, the description the C++
firmware's generated contract.hpp (contract::step()) comes from; its kernels (``_c_hooks``) are transcribed here:

* ``-DSB_STEP_FLOAT=1`` (a single-precision FPU): the folded form over the header's float arrays ``<p>_PF_f``,
  ``<p>_PGS_f``, ``<p>_HF_f``, ``<p>_HGJ_f``, ``<p>_Q_f``, ``<p>_Z0_f`` (the numbers the C++ float controller
  copies), every operation in float, multiply-adds fused by ``fmaf`` where ``SB_STEP_FMA`` (default: the target has
  a float FMA, ``__ARM_FEATURE_FMA``; GCC inlines it as VFMA.F32); nothing of the double arrays is read, so no
  soft-double routine is linked.  Bit-identical with ``Controller<float, NZ>`` (folded) built with the same
  SMARTBEAM_FMA.
* default: the literal form in double over the header's double arrays, bit-identical with
  ``Controller<double, NZ, Form::literal>`` in exact order.

Per controller ``<p>`` (e.g. ``sb_lqg_x_initial``)::

    <p>_state s;  <p>_reset(&s);           /* checks the spec; z = 0, k = 0, fault = 0 (or 5: refused) */
    <p>_real u = <p>_step(&s, y);          /* sensor sample y [V] -> applied voltage [V] */
    s.fault, s.k, s.sat                    /* latched fault code, completed steps, the watchdog's count */
    <p>_spec_problem()                     /* why the spec is refused, or NULL (the firmware's messages) */

The numbers stay in ``smartbeam_<id>.h``; the step file carries the generator version and the input hash of the
generation it was written with, and refuses (``#error``) to build beside a controller header of another
generation (the contract's set check on ``<P>_INPUT_ID``).  Compile it as ISO C (``-std=c99``: GCC does not
contract ``a * b + c`` into an FMA there; ``-ffp-contract=off`` in a GNU mode), never with ``-ffast-math`` or
``-ffinite-math-only`` (refused: the fault checks need NaN).
"""

from __future__ import annotations

from ..errors import InputError
from . import contract
from .headers import HeaderMeta, _banner, _guard, input_id


def _c_checks(checks, P: str, R: str, indent: str = "    ") -> str:
    """The contract's checks over the header's macros: real-valued fields cast to the step's real type."""
    def field(name):
        macro = f"{P}_{name.upper()}"
        return f"({R}){macro}" if name in contract.REAL_FIELDS else macro

    out = []
    for c in contract.checks_for("c", checks):
        cond = contract.render(c.cond, field, 'c')
        line = f"{indent}if ({cond}) return \"{c.message}\";"
        if len(line) > 116:  # (the generated text keeps the project's line length)
            line = f"{indent}if ({cond})\n{indent}    return \"{c.message}\";"
        out.append(line)
    return "\n".join(out)


def _c_arrays(arrays, p: str, suffix: str) -> str:
    terms = [f"!{p}_all_finite({p}_{a}{suffix}, {contract.render(n, str, 'c')})" for a, n in arrays]
    lines, cur = [], "    if ("
    for i, t in enumerate(terms):
        piece = t + (" ||" if i + 1 < len(terms) else ")")
        if len(cur) + len(piece) + 1 > 116 and cur.strip() != "if (":
            lines.append(cur.rstrip())
            cur = "        "
        cur += piece + " "
    lines.append(cur.rstrip())
    return "\n".join(lines) + f"\n        return \"{contract.NON_FINITE}\";"


def _c_hooks(P: str, p: str, R: str) -> dict:
    """The C step's kernels (contract.STEP's hooks): the arithmetic of the C++ exact-order kernels
    (firmware/include/smartbeam/arithmetic.hpp), transcribed; -DSB_STEP_FLOAT=1 the folded form over the float
    arrays, else the literal form over the double arrays."""
    F = "#if defined(SB_STEP_FLOAT) && SB_STEP_FLOAT"
    return {
        "START_STATE": f"""{P}_UNROLL for (i = 0; i < {P}_NZ; ++i)  /* the first accepted sample after a reset starts the state */
{F}
    z[i] = s->k == 0 ? {p}_Z0_f[i] * y : s->z[i];
#else
    z[i] = s->k == 0 ? ({R}){p}_Z0[i] * y : s->z[i];
#endif""",
        "LAW_INPUT": f"""{F}
v = {p}_HGJ_f[0] * y;  /* v = (H F) z + (H G + J) y, term by term */
{P}_UNROLL for (j = 0; j < {P}_NZ; ++j) v = {P}_MADD({p}_HF_f[j], z[j], v);
#else
{{
    {R} zc[{P}_NZ];
    {P}_UNROLL for (i = 0; i < {P}_NZ; ++i) {{  /* zc = F z + G y */
        {R} acc = ({R})0;
        {P}_UNROLL for (j = 0; j < {P}_NZ; ++j) acc += {p}_F[i * {P}_NZ + j] * z[j];
        zc[i] = acc + {p}_G[i] * y;
    }}
    v = ({R})0;  /* v = H zc + J y */
    {P}_UNROLL for (i = 0; i < {P}_NZ; ++i) v += {p}_H[i] * zc[i];
    v += {p}_J[0] * y;
    {P}_UNROLL for (i = 0; i < {P}_NZ; ++i) {{  /* P zc (the update's product, before the voltage is known) */
        {R} acc = ({R})0;
        {P}_UNROLL for (j = 0; j < {P}_NZ; ++j) acc += {p}_P[i * {P}_NZ + j] * zc[j];
        zn[i] = acc;
    }}
}}
#endif""",
        "KEEP_STATE": f"{P}_UNROLL for (i = 0; i < {P}_NZ; ++i) s->z[i] = z[i];",
        "NEXT_STATE": f"""{F}
/* z = (P F) z + (P G + S) y + Q u_sat, column by column of P F (row-major in the header) */
{P}_UNROLL for (i = 0; i < {P}_NZ; ++i) zn[i] = {P}_MADD({p}_PGS_f[i], y, {p}_Q_f[i] * u_sat);
{P}_UNROLL for (j = 0; j < {P}_NZ; ++j)
    {P}_UNROLL for (i = 0; i < {P}_NZ; ++i) zn[i] = {P}_MADD({p}_PF_f[i * {P}_NZ + j], z[j], zn[i]);
#else
{P}_UNROLL for (i = 0; i < {P}_NZ; ++i) zn[i] = zn[i] + {p}_Q[i] * u_sat + {p}_S[i] * y;  /* z = P zc + Q u_sat + S y */
#endif
{P}_UNROLL for (i = 0; i < {P}_NZ; ++i) s->z[i] = zn[i];""",
    }


def step_file(cid: str) -> str:
    return f"smartbeam_{cid}_step.h"


def step_header(cid: str, meta: HeaderMeta) -> str:
    """The text of ``smartbeam_<cid>_step.h`` (the module docstring); deterministic in (cid, meta)."""
    if not cid.isidentifier() or cid.lower() != cid:
        raise InputError(f"controller id {cid!r} is not a lower-case C identifier")
    fname, data = step_file(cid), f"smartbeam_{cid}.h"
    P, p = "SB_" + cid.upper(), "sb_" + cid
    guard = _guard(fname)
    banner = _banner(fname, meta, [
        f"The contract's step for {data} in plain C99 (no Eigen, no C++, no heap, no libm call): the firmware's "
        "step, with its spec checks, saturation watchdog, fault codes and arithmetic order.",
        f"  {p}_state s; {p}_reset(&s); u = {p}_step(&s, y);   y: sensor sample [V], u: applied voltage [V]",
        "  s.fault: " + ", ".join(f"{f.code} {f.name}" for f in contract.FAULTS)
        + " (latched until reset; 5 for good); s.k: completed steps since the reset.",
        "-DSB_STEP_FLOAT=1: float, the folded form over the header's float arrays (a single-precision FPU);",
        "default: double, the literal form over its double arrays.",
    ])
    faults = "\n".join(f"#define {P}_FAULT_{f.macro} {f.code}" for f in contract.FAULTS)
    R = f"{p}_real"
    scalar_checks = _c_checks(contract.SCALAR_CHECKS, P, R)
    rate_checks = _c_checks(contract.RATE_CHECKS, P, R)
    literal_arrays = _c_arrays(contract.LITERAL_ARRAYS, p, "")
    folded_arrays = _c_arrays(contract.FOLDED_ARRAYS, p, "_f")
    fields = {"fault": "s->fault", "y_max": "y_max", "u_max": "u_max", "k": "s->k", "law": f"{P}_LAW",
              "amplitude": f"({R}){P}_AMPLITUDE_V", "sat": "s->sat", "sat_limit": "sat_limit",
              "sat_leak": "sat_leak", "on_start": f"{P}_ON_START_STEP", "on_stop": f"{P}_ON_STOP_STEP"}
    body = "\n".join(contract.step_lines("c", fields, _c_hooks(P, p, R), "    ", P, R))
    sat_limit = contract.render(contract.WATCHDOG_LIMIT, {"steps": f"{P}_SAT_WATCHDOG_STEPS"}.get, "c")
    sat_leak = contract.render(contract.WATCHDOG_LEAK_COUNT, {"leak": f"{P}_SAT_WATCHDOG_LEAK"}.get, "c")
    return f"""{banner}
#ifndef {guard}
#define {guard}

#include <float.h>
#include <math.h>
#include <stddef.h>
#include <stdint.h>

#include "{data}"

/* The set check (GENERATED_HEADERS.md): this step file belongs to the generation of its controller header. */
#if !defined({P}_INPUT_ID) || {P}_INPUT_ID != {input_id(meta.input_hash)}
#error "{fname} was written for another generation than {data}: regenerate both with smartbeam codegen --c-step"
#endif
#ifdef SB_STEP_REAL
#error "SB_STEP_REAL is not used: -DSB_STEP_FLOAT=1 selects the float step (over the header's float arrays)"
#endif
#if defined(__FAST_MATH__) || (defined(__FINITE_MATH_ONLY__) && __FINITE_MATH_ONLY__)
#error "the fault checks need IEEE NaN/inf semantics: no -ffast-math, -ffinite-math-only or -Ofast"
#endif

{faults}

#if defined(SB_STEP_FLOAT) && SB_STEP_FLOAT
typedef float {R};
#define {P}_STEP_ABS_MAX FLT_MAX
#ifndef SB_STEP_FMA
#if defined(__ARM_FEATURE_FMA) && defined(__ARM_FP) && (__ARM_FP & 4)
#define SB_STEP_FMA 1
#else
#define SB_STEP_FMA 0
#endif
#endif
#else
typedef double {R};
#define {P}_STEP_ABS_MAX DBL_MAX
#endif

typedef struct {{
    {R} z[{P}_NZ];  /* controller state (for the LQG: x[k+1|k]) */
    int64_t k;  /* completed steps since the reset (64 bits: no wrap in 29 million years at 10 kHz) */
    int32_t sat;  /* the saturation watchdog's count */
    int fault;  /* latched fault code, 0: none */
}} {p}_state;

/* A range of +inf means every finite value: the largest finite number (so that the single compares of the step
   still catch an infinite sample or output); a constant expression, folded by the compiler. */
#define {P}_STEP_RANGE(x) ((x) < (double){P}_STEP_ABS_MAX ? ({R})(x) : ({R}){P}_STEP_ABS_MAX)

static inline int {p}_all_finite(const {R} *a, int n) {{
    int i;
    for (i = 0; i < n; ++i)
        if (!isfinite(a[i])) return 0;
    return 1;
}}

/* Why the spec is refused (the firmware's spec_problem() messages), or NULL. */
static inline const char *{p}_spec_problem(void) {{
    const int nz = {P}_NZ;
{scalar_checks}
#if defined(SB_STEP_FLOAT) && SB_STEP_FLOAT
{folded_arrays}
#else
{rate_checks}
{literal_arrays}
#endif
    return NULL;
}}

/* Zero the state, the step counter and the watchdog's count, clear the fault (the only way out of a fault);
   a refused spec stays refused (fault 5). */
static inline void {p}_reset({p}_state *s) {{
    int i;
    for (i = 0; i < {P}_NZ; ++i) s->z[i] = ({R})0;
    s->k = 0;
    s->sat = 0;
    s->fault = {p}_spec_problem() == NULL ? {P}_FAULT_NONE : {P}_FAULT_INVALID_SPEC;
}}

/* The step's loops are over NZ: unrolled (GCC, Clang), so that the coefficients' offsets are constants and the
   state lives in registers, as the C++ step's are. */
#if defined(__GNUC__)
#define {P}_UNROLL _Pragma("GCC unroll 16")
#else
#define {P}_UNROLL
#endif

#if defined(SB_STEP_FLOAT) && SB_STEP_FLOAT && SB_STEP_FMA
#define {P}_MADD(a, b, c) fmaf((a), (b), (c))  /* one rounding; VFMA.F32 on a Cortex-M4F */
#else
#define {P}_MADD(a, b, c) ((a) * (b) + (c))
#endif

/* One sample, the contract's order: checks, start state, law input, window and law, non-finite check,
   saturation and watchdog, update with the applied voltage (the stages of smartbeam.codegen.contract.STEP, which
   the C++ firmware's contract::step() is written from too). */
static inline {R} {p}_step({p}_state *s, {R} y) {{
    const {R} y_max = {P}_STEP_RANGE({P}_Y_MAX_V), u_max = {P}_STEP_RANGE({P}_U_MAX_V);
    const int32_t sat_limit =  /* the watchdog's limit (none: INT32_MAX) and leak, as the contract clamps them */
        {sat_limit};
    const int32_t sat_leak =
        {sat_leak};
    {R} z[{P}_NZ], zn[{P}_NZ];
    {R} v, u, u_sat;
    int i, j;
{body}
}}

#endif /* {guard} */
"""
