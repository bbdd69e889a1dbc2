"""The optional C99 step function of a controller header: ``smartbeam_<id>_step.h`` (``smartbeam codegen --c-step``).

For a C-only MCU project: the contract's step algorithm (firmware/GENERATED_HEADERS.md, "One step") in plain
C99 over the arrays of ``smartbeam_<id>.h``, no Eigen and no C++, no heap, no libm call (``isfinite`` is the
<math.h> macro), fixed loops of NZ.  Per controller ``<p>`` (e.g. ``sb_lqg_x_initial``)::

    <p>_state s;  <p>_reset(&s);           /* z = 0, k = 0, fault = 0 */
    double u = <p>_step(&s, y);            /* sensor sample y [V] -> applied voltage [V] */
    s.fault, s.k                           /* latched fault code (1, 2, 3), completed steps */

The arithmetic type is ``SB_STEP_REAL`` (default double; ``-DSB_STEP_REAL=float`` on a single-precision FPU);
the header's double arrays are converted to it when they are read.  The algorithm is the contract's literal
form (zc = F z + G y; v = H zc + J y; z = P zc + Q u_sat + S y), with the sums in index order; the tests
compare it sample by sample with the C++ firmware (smartbeam._firmware, literal form).

The numbers stay in ``smartbeam_<id>.h``; the step file carries the generator version and the input hash of the
generation it was written with, and refuses (``#error``) to build beside a controller header of another
generation (the contract's set check on ``<P>_INPUT_ID``).
"""

from __future__ import annotations

from ..errors import InputError
from .headers import HeaderMeta, _banner, _guard, input_id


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
        f"The contract's step algorithm for {data} in plain C99 (no Eigen, no C++, no heap, no libm call).",
        f"  {p}_state s; {p}_reset(&s); u = {p}_step(&s, y);   y: sensor sample [V], u: applied voltage [V]",
        "  s.fault: 0 none, 1 non-finite input, 2 input out of range, 3 non-finite state (latched until reset);",
        "  s.k: completed steps since the reset (the on/off window's k).",
        "SB_STEP_REAL: the arithmetic type (default double; define it as float for a single-precision FPU).",
    ])
    R = "SB_STEP_REAL"
    return f"""{banner}
#ifndef {guard}
#define {guard}

#include <math.h>

#include "{data}"

/* The set check (GENERATED_HEADERS.md): this step file belongs to the generation of its controller header. */
#if !defined({P}_INPUT_ID) || {P}_INPUT_ID != {input_id(meta.input_hash)}
#error "{fname} was written for another generation than {data}: regenerate both with smartbeam codegen --c-step"
#endif

#ifndef {R}
#define {R} double
#endif

#define {P}_FAULT_NONE 0
#define {P}_FAULT_NON_FINITE_INPUT 1
#define {P}_FAULT_INPUT_OUT_OF_RANGE 2
#define {P}_FAULT_NON_FINITE_STATE 3

typedef struct {{
    {R} z[{P}_NZ];  /* controller state (for the LQG: x[k+1|k]) */
    long k;  /* completed steps since the reset */
    int fault;  /* latched fault code, 0: none */
}} {p}_state;

/* Zero the state and the step counter, clear the fault (the only way out of a fault). */
static inline void {p}_reset({p}_state *s) {{
    int i;
    for (i = 0; i < {P}_NZ; ++i) s->z[i] = ({R})0;
    s->k = 0;
    s->fault = {P}_FAULT_NONE;
}}

/* One sample, the contract's order: checks, start state, correction, law, window, non-finite check,
   saturation, update with the applied voltage. */
static inline {R} {p}_step({p}_state *s, {R} y) {{
    {R} zc[{P}_NZ];
    {R} v, u, u_sat;
    const {R} u_max = ({R}){P}_U_MAX_V;
    int i, j;
    if (s->fault != {P}_FAULT_NONE) return ({R})0;
    if (!isfinite(y)) {{ s->fault = {P}_FAULT_NON_FINITE_INPUT; return ({R})0; }}
    if (y > ({R}){P}_Y_MAX_V || y < -({R}){P}_Y_MAX_V) {{ s->fault = {P}_FAULT_INPUT_OUT_OF_RANGE; return ({R})0; }}
    if (s->k == 0) {{  /* the first accepted sample after a reset starts the state */
        for (i = 0; i < {P}_NZ; ++i) s->z[i] = ({R}){p}_Z0[i] * y;
    }}
    for (i = 0; i < {P}_NZ; ++i) {{  /* zc = F z + G y */
        {R} acc = ({R})0;
        for (j = 0; j < {P}_NZ; ++j) acc += ({R}){p}_F[i * {P}_NZ + j] * s->z[j];
        zc[i] = acc + ({R}){p}_G[i] * y;
    }}
    v = ({R})0;  /* v = H zc + J y */
    for (i = 0; i < {P}_NZ; ++i) v += ({R}){p}_H[i] * zc[i];
    v += ({R}){p}_J[0] * y;
    u = ({R})0;  /* outside the window the law is silent; the state still updates */
    if (s->k >= {P}_ON_START_STEP && ({P}_ON_STOP_STEP == -1 || s->k < {P}_ON_STOP_STEP)) {{
        if ({P}_LAW == 0) {{
            u = v;
        }} else {{  /* sign law, sign(0) = 0; a NaN stays NaN (then fault 3) */
            u = v > ({R})0 ? ({R}){P}_AMPLITUDE_V : (v < ({R})0 ? -({R}){P}_AMPLITUDE_V : v * ({R}){P}_AMPLITUDE_V);
        }}
    }}
    if (!isfinite(u)) {{ s->fault = {P}_FAULT_NON_FINITE_STATE; return ({R})0; }}
    u_sat = u > u_max ? u_max : (u < -u_max ? -u_max : u);
    for (i = 0; i < {P}_NZ; ++i) {{  /* z = P zc + Q u_sat + S y */
        {R} acc = ({R})0;
        for (j = 0; j < {P}_NZ; ++j) acc += ({R}){p}_P[i * {P}_NZ + j] * zc[j];
        s->z[i] = acc + ({R}){p}_Q[i] * u_sat + ({R}){p}_S[i] * y;
    }}
    ++s->k;
    return u_sat;
}}

#endif /* {guard} */
"""
