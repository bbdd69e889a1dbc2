"""The controller step's contract in one description, and the C++ header written from it.

Both implementations of the step come from here: the C++ firmware includes the generated
``firmware/include/smartbeam/contract.hpp`` (its ``Fault`` codes and names, the spec checks with their limits and
messages, the on-window, the saturation watchdog's parameters and leak, and the step itself, ``contract::step()``,
from the stages of STEP), and the C99 step (smartbeam.codegen.cstep) renders the same entries into its text.  An edit here changes both at the next ``python3 tools/gen_headers.py``; the
committed header is checked byte for byte by ``tools/gen_headers.py --check`` (ctest: generated_headers_up_to_date).

The conditions are written once, in a small C-like notation that both renderings share: ``{field}`` is a spec
field (``s.field`` in C++, the header's ``<P>_FIELD`` macro in C, real-valued fields cast to the step's real
type), ``NZ`` the compiled state dimension, ``isfinite``/``fabs`` the C names (``std::`` in C++).  A condition is
the refusal: true means the spec is refused with that message.

What stays in each implementation by hand: the step's arithmetic, STEP's four hooks (the start state, the law
input, the state update and the faulting step's kept state: the linear-algebra kernels of
firmware/include/smartbeam/arithmetic.hpp in the exact order, which cstep transcribes; proven bit-identical by
tests/test_cstep.py and the PIL).
"""

from __future__ import annotations

import re
import textwrap
from dataclasses import dataclass

CONTRACT_HPP = "contract.hpp"  # in firmware/include/smartbeam/


@dataclass(frozen=True)
class FaultCode:
    """One fault code: the C macro suffix (``<P>_FAULT_<macro>``), the C++ enumerator, the value, the name
    ``fault_name()`` returns, and when it is raised."""
    macro: str
    enum: str
    code: int
    name: str
    when: str


FAULTS = (
    FaultCode("NONE", "none", 0, "none", "no fault"),
    FaultCode("NON_FINITE_INPUT", "non_finite_input", 1, "non-finite input", "the sensor sample was NaN or +-inf"),
    FaultCode("INPUT_OUT_OF_RANGE", "input_out_of_range", 2, "input out of range", "abs(y) > Y_MAX"),
    FaultCode("NON_FINITE_STATE", "non_finite_state", 3, "non-finite state",
              "the law produced a non-finite voltage (diverged or poisoned state)"),
    FaultCode("SATURATED", "saturated", 4, "saturated too long",
              "the saturation watchdog's count reached SAT_WATCHDOG_STEPS"),
    FaultCode("INVALID_SPEC", "invalid_spec", 5, "invalid spec",
              "the controller was made from a spec it refused (permanent: reset keeps it)"),
)


@dataclass(frozen=True)
class Check:
    """A spec check: refused with ``message`` when ``cond`` holds.  ``targets``: where it applies ("cpp", "c")."""
    cond: str
    message: str
    targets: tuple = ("cpp", "c")


# The scalar checks both spec kinds (and the C step, on its header's macros) run first, in this order.
SCALAR_CHECKS = (
    Check("{nz} != NZ", "nz is not the compiled NZ", ("cpp",)),
    Check("NZ < 1", "nz is not the compiled NZ", ("c",)),  # (the C step is compiled against its own header)
    Check("{law} != 0 && {law} != 1", "law is not 0 or 1"),
    Check("!(isfinite({u_max_v}) && {u_max_v} > 0)", "u_max_v is not finite > 0"),
    Check("!({y_max_v} > 0)", "y_max_v is not > 0"),
    Check("!(isfinite({amplitude_v}) && {amplitude_v} >= 0)", "amplitude_v is not finite >= 0"),
    Check("{on_start_step} < 0", "on_start_step < 0"),
    Check("{on_stop_step} < -1", "on_stop_step < -1"),
    Check("{on_stop_step} != -1 && {on_stop_step} < {on_start_step}",
          "on window: on_stop_step is neither -1 nor >= on_start_step"),
    Check("{law} == 1 && !({amplitude_v} > 0)", "the sign law needs amplitude_v > 0"),
    Check("{sat_watchdog_steps} < 0", "sat_watchdog_steps < 0"),
    Check("{sat_watchdog_leak} < 0", "sat_watchdog_leak < 0"),
)
# The double (literal) spec's rate checks, after the scalar ones (not for the float folded spec: its rate is
# information only, and double arithmetic there would link the soft-double library into a float target).
RATE_CHECKS = (
    Check("!(isfinite({rate_hz}) && {rate_hz} > 0)", "rate_hz must be finite and > 0"),
    Check("!(isfinite({ts_s}) && {ts_s} > 0) || fabs({ts_s} * {rate_hz} - 1.0) > 1e-6", "ts_s must be 1 / rate_hz"),
)
# The arrays each spec kind's step reads, with their sizes, in the order their finiteness is checked.
LITERAL_ARRAYS = (("F", "NZ * NZ"), ("P", "NZ * NZ"), ("G", "NZ"), ("H", "NZ"), ("Q", "NZ"), ("S", "NZ"),
                  ("Z0", "NZ"), ("J", "1"))
FOLDED_ARRAYS = (("PF", "NZ * NZ"), ("PGS", "NZ"), ("HF", "NZ"), ("Q", "NZ"), ("Z0", "NZ"), ("HGJ", "1"))
NON_FINITE = "a non-finite number"
NULL_ARRAY = "a null array"
# Fields of a real type (cast to the step's real type in C, so that a float step compares in float).
REAL_FIELDS = ("u_max_v", "y_max_v", "amplitude_v")

# The law acts at step k when START <= k < STOP (STOP = -1: forever).
WINDOW = "{k} >= {on_start_step} && ({on_stop_step} == -1 || {k} < {on_stop_step})"
# The saturation watchdog's count after a step inside the limits: LEAK off, not below 0. (A clipped step adds 1;
# at SAT_WATCHDOG_STEPS it is fault 4, latched.)
WATCHDOG_LEAK = "{count} > {leak} ? {count} - {leak} : 0"
# The watchdog's parameters as the step compares them, from the header's SAT_WATCHDOG_STEPS and _LEAK (int64):
# a limit of 0 (none) becomes the largest count, so that the step needs no second compare and the count cannot
# overflow (a loop clipped for 2^31 - 1 steps, 2.5 days at 10 kHz, trips even then); larger values are clamped to
# it, the leak too (a negative one is refused by the spec checks above).
WATCHDOG_LIMIT = "{steps} >= 1 && {steps} < INT32_MAX ? INT32({steps}) : INT32_MAX"
WATCHDOG_LEAK_COUNT = "{leak} <= 0 ? 0 : ({leak} < INT32_MAX ? INT32({leak}) : INT32_MAX)"


def render(cond: str, field, lang: str) -> str:
    """``cond`` with its fields through ``field(name)``, NZ as ``nz`` (the compiled dimension's name in both
    texts: the C++ checks' argument, the C step's local), the math functions for ``lang``."""
    out = re.sub(r"\{(\w+)\}", lambda m: field(m.group(1)), cond)
    out = re.sub(r"\bNZ\b", "nz", out)
    if lang == "cpp":
        out = re.sub(r"\b(isfinite|fabs)\(", lambda m: "std::" + ("abs" if m.group(1) == "fabs" else "isfinite") + "(",
                     out)
        out = re.sub(r"\bINT32\(", "static_cast<std::int32_t>(", out)
    else:
        out = re.sub(r"\bINT32\(", "(int32_t)(", out)
    return out


def checks_for(lang: str, checks) -> tuple:
    return tuple(c for c in checks if lang in c.targets)


def _cpp_checks(checks, field="s.{}") -> str:
    return "".join(f"  if ({render(c.cond, field.format, 'cpp')}) return \"{c.message}\";\n"
                   for c in checks_for("cpp", checks))


def _cpp_arrays(arrays) -> str:
    null = " || ".join(f"!s.{a}" for a, _ in arrays)
    fin = " ||\n      ".join(f"!all_finite(s.{a}, {render(n, str, 'cpp')})" for a, n in arrays)
    return (f"  if ({null}) return \"{NULL_ARRAY}\";\n"
            f"  if ({fin})\n    return \"{NON_FINITE}\";\n")


def contract_header() -> str:
    """The text of firmware/include/smartbeam/contract.hpp: deterministic (no input but this module)."""
    enum = "\n".join(f"  {f.enum} = {f.code},  // {f.when}" for f in FAULTS)
    names = "\n".join(f"    case Fault::{f.enum}: return \"{f.name}\";" for f in FAULTS)
    window = render(WINDOW, {"k": "k", "on_start_step": "start", "on_stop_step": "stop"}.get, "cpp")
    leak = render(WATCHDOG_LEAK, {"count": "count", "leak": "leak"}.get, "cpp")
    limit = render(WATCHDOG_LIMIT, {"steps": "steps"}.get, "cpp")
    leak_count = render(WATCHDOG_LEAK_COUNT, {"leak": "leak"}.get, "cpp")
    return f"""// {CONTRACT_HPP}: GENERATED FILE, DO NOT EDIT.
//
// Generated by: python3 tools/gen_headers.py (from smartbeam.codegen.contract, the one description of the
// controller step's contract that the C99 step, smartbeam.codegen.cstep, is written from too). Checked by
// tools/gen_headers.py --check. The fault codes, the spec checks with their limits and messages, the on-window
// and the saturation watchdog's leak of firmware/GENERATED_HEADERS.md ("One step").
#pragma once

#include <cmath>
#include <cstdint>

namespace smartbeam {{

// Fault codes of the contract (the values are the contract's, also written to the CSV).
enum class Fault : std::uint8_t {{
{enum}
}};
constexpr int kFaultCodes = {len(FAULTS)};  // codes 0 .. kFaultCodes - 1

inline const char* fault_name(Fault f) noexcept {{
  switch (f) {{
{names}
  }}
  return "unknown";
}}

namespace contract {{

// The law acts at step k when start <= k < stop (stop = -1: forever).
inline bool in_window(std::int64_t k, std::int64_t start, std::int64_t stop) noexcept {{
  return {window};
}}

// The saturation watchdog's count after a step inside the limits (a clipped step adds 1 instead).
inline std::int32_t watchdog_leak(std::int32_t count, std::int32_t leak) noexcept {{
  return {leak};
}}

// The watchdog's limit and leak as the step compares them, from the header's SAT_WATCHDOG_STEPS and _LEAK: a
// limit of 0 (none) becomes INT32_MAX, so the step needs no second compare and the count cannot overflow;
// larger values are clamped to it. (constexpr: the controller's kNoWatchdog is watchdog_limit(0).)
constexpr std::int32_t watchdog_limit(std::int64_t steps) noexcept {{
  return {limit};
}}
constexpr std::int32_t watchdog_leak_count(std::int64_t leak) noexcept {{
  return {leak_count};
}}

// The spec checks run once, at construction: SMARTBEAM_COLD (types.hpp, which includes this header after it).
template <class T>
SMARTBEAM_COLD inline bool all_finite(const T* a, int n) noexcept {{
#if defined(__GNUC__)
#pragma GCC unroll 1
#endif
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(a[i])) return false;
  return true;
}}

// The scalar checks both spec kinds run first; nullptr when they pass.
template <class Spec>
SMARTBEAM_COLD inline const char* scalar_problem(const Spec& s, int nz) noexcept {{
{_cpp_checks(SCALAR_CHECKS)}  return nullptr;
}}

// The double spec's rate and arrays (the literal form's F, G, H, J, P, Q, S, Z0).
template <class Spec>
SMARTBEAM_COLD inline const char* literal_problem(const Spec& s, int nz) noexcept {{
{_cpp_checks(RATE_CHECKS)}{_cpp_arrays(LITERAL_ARRAYS)}  return nullptr;
}}

// The float folded spec's arrays.
template <class Spec>
SMARTBEAM_COLD inline const char* folded_problem(const Spec& s, int nz) noexcept {{
{_cpp_arrays(FOLDED_ARRAYS)}  return nullptr;
}}

{cpp_step()}
}}  // namespace contract
}}  // namespace smartbeam
"""


# --- The step's stages -----------------------------------------------------------------------------------------
# The contract's step (GENERATED_HEADERS.md, "One step") as statements, rendered into contract.hpp's
# contract::step() and into the C step's <p>_step(). A statement is a tuple:
#   ("if", cond, then, else, comment)   ("assign", target, expr, declare, comment)   ("trip", fault_expr)
#   ("return", expr)   ("do", text)   ("hook", NAME)
# In the expressions: {field} a controller field (STEP_FIELDS), y v u u_sat the step's locals, and the forms
# ZERO, FAULT(X), ISFINITE(x), INRANGE(x, r) (abs(x) <= r: false for a NaN and, r finite, an infinity),
# COPYSIGN(a, b), SIGN(x) (sign(0) = 0, a NaN stays NaN), IN_WINDOW, LEAK(count, leak) (WATCHDOG_LEAK).
# The hooks are each implementation's kernels, the arithmetic this description does not carry:
# START_STATE (z: the state the step starts from, Z0 y on the first accepted sample after a reset),
# LAW_INPUT (v from z and y), KEEP_STATE (the faulting step leaves the state it started from),
# NEXT_STATE (the new state from z, y and the applied voltage u_sat).
STEP: tuple = (
    ("if", "{fault} != FAULT(NONE)", (("return", "ZERO"),), (), "latched safe state until reset"),
    ("if", "!(INRANGE(y, {y_max}))",
     (("trip", "ISFINITE(y) ? FAULT(INPUT_OUT_OF_RANGE) : FAULT(NON_FINITE_INPUT)"),), (),
     "one compare on the normal path; only then which fault it is (the contract's order: 1 before 2)"),
    ("hook", "START_STATE"),
    ("hook", "LAW_INPUT"),
    ("assign", "u", "ZERO", True, "outside the on-window the law is silent (the state still updates)"),
    ("if", "IN_WINDOW",
     (("if", "{law} == 0", (("assign", "u", "v", False, ""),),
       (("assign", "u", "{amplitude} * SIGN(v)", False, ""),), "linear law, else the sign law"),), (), ""),
    ("assign", "u_sat", "u", True, ""),
    ("if", "!(INRANGE(u, {u_max}))",
     (("if", "!ISFINITE(u)", (("hook", "KEEP_STATE"), ("trip", "FAULT(NON_FINITE_STATE)")), (),
       "fault 3; the state is left at the one the step started from"),
      ("assign", "u_sat", "COPYSIGN({u_max}, u)", False, "clamped to +-U_MAX"),
      ("if", "++{sat} >= {sat_limit}", (("hook", "KEEP_STATE"), ("trip", "FAULT(SATURATED)")), (),
       ("the saturation watchdog: +1 per clipped step, -LEAK per other step (not below 0); fault 4 at "
        "SAT_WATCHDOG_STEPS: a loop clipped in most of its steps (a limit cycle at the limit) is not controlling"))),
     (("assign", "{sat}", "LEAK({sat}, {sat_leak})", False, ""),),
     "clamp, non-finite check and watchdog on one compare"),
    ("hook", "NEXT_STATE"),
    ("do", "++{k}"),
    ("return", "u_sat"),
)
STEP_FIELDS = ("fault", "y_max", "u_max", "k", "law", "amplitude", "sat", "sat_limit", "sat_leak", "on_start",
               "on_stop")
# The C++ names (contract::step's controller is `c`).
_CPP_FIELDS = {"fault": "c.fault_", "y_max": "c.y_max_", "u_max": "c.u_max_", "k": "c.k_",
               "law": "static_cast<int>(c.law_)", "amplitude": "c.amplitude_", "sat": "c.sat_count_",
               "sat_limit": "c.sat_limit_", "sat_leak": "c.sat_leak_", "on_start": "c.on_start_",
               "on_stop": "c.on_stop_"}
_CPP_HOOKS = {"START_STATE": "typename C::StateVector z = c.start_state(y);",
              "LAW_INPUT": "typename C::StateVector zc;  // the literal form's F z + G y; folded: unused\n"
                           "const Scalar v = c.law_input(z, y, zc);",
              "KEEP_STATE": "c.keep_state(z);",
              "NEXT_STATE": "c.next_state(z, zc, y, u_sat);"}


def _fault(macro: str, lang: str, P: str = "") -> str:
    f = next(f for f in FAULTS if f.macro == macro)
    return f"Fault::{f.enum}" if lang == "cpp" else f"{P}_FAULT_{f.macro}"


def step_expr(expr: str, lang: str, fields: dict, P: str = "", R: str = "") -> str:
    """An expression of STEP in C++ or C."""
    out = re.sub(r"\{(\w+)\}", lambda m: fields[m.group(1)], expr)
    out = re.sub(r"FAULT\((\w+)\)", lambda m: _fault(m.group(1), lang, P), out)
    if lang == "cpp":
        out = re.sub(r"INRANGE\((\w+), ([^()]+)\)", r"std::abs(\1) <= \2", out)
        out = re.sub(r"\bISFINITE\(", "std::isfinite(", out)
        out = re.sub(r"COPYSIGN\(([^,()]+), (\w+)\)", r"std::copysign(\1, \2)", out)
        out = re.sub(r"\bSIGN\((\w+)\)", r"C::sign(\1)", out)
        out = out.replace("IN_WINDOW", f"in_window({fields['k']}, {fields['on_start']}, {fields['on_stop']})")
        out = re.sub(r"LEAK\(([^,()]+), ([^,()]+)\)", r"watchdog_leak(\1, \2)", out)
        return out.replace("ZERO", "Scalar(0)")
    out = re.sub(r"INRANGE\((\w+), ([^()]+)\)", r"\1 <= \2 && \1 >= -\2", out)
    out = re.sub(r"\bISFINITE\(", "isfinite(", out)
    out = re.sub(r"COPYSIGN\(([^,()]+), (\w+)\)", rf"\2 > ({R})0 ? \1 : -\1", out)
    out = re.sub(r"\bSIGN\((\w+)\)", rf"(\1 > ({R})0 ? ({R})1 : (\1 < ({R})0 ? ({R})-1 : \1))", out)
    out = out.replace("IN_WINDOW", render(WINDOW, {"k": fields["k"], "on_start_step": fields["on_start"],
                                                   "on_stop_step": fields["on_stop"]}.get, "c"))
    out = re.sub(r"LEAK\(([^,()]+), ([^,()]+)\)",
                 lambda m: render(WATCHDOG_LEAK, {"count": m.group(1), "leak": m.group(2)}.get, "c"), out)
    return out.replace("ZERO", f"({R})0")


def step_lines(lang: str, fields: dict, hooks: dict, indent: str, P: str = "", R: str = "", stmts=None) -> list:
    """The lines of STEP (or ``stmts``) in C++ or C; ``hooks``: NAME -> text (lines) of each hook."""
    if set(fields) != set(STEP_FIELDS):  # pragma: no cover - a renderer out of step with the description
        raise AssertionError(f"fields {sorted(fields)} are not STEP_FIELDS")
    def comment(text):
        if not text:
            return []
        lines = textwrap.wrap(text, 114 - len(indent))
        if lang == "cpp":
            return [f"{indent}// {ln}" for ln in lines]
        return [f"{indent}{'/* ' if i == 0 else '   '}{ln}{' */' if i + 1 == len(lines) else ''}"
                for i, ln in enumerate(lines)]

    def e(x):
        return step_expr(x, lang, fields, P, R)

    out: list = []
    st: tuple
    for st in STEP if stmts is None else stmts:
        kind = st[0]
        if kind == "if":
            _, cond, then, other, note = st
            out += comment(note)
            out.append(f"{indent}if ({e(cond)}) {{")
            out += step_lines(lang, fields, hooks, indent + ("  " if lang == "cpp" else "    "), P, R, then)
            if other:
                out.append(f"{indent}}} else {{")
                out += step_lines(lang, fields, hooks, indent + ("  " if lang == "cpp" else "    "), P, R, other)
            out.append(f"{indent}}}")
        elif kind == "assign":
            _, target, expr, declare, note = st
            out += comment(note)
            decl = "Scalar " if declare and lang == "cpp" else ""
            out.append(f"{indent}{decl}{e(target)} = {e(expr)};")
        elif kind == "trip":
            if lang == "cpp":
                out.append(f"{indent}return c.trip({e(st[1])});")
            else:
                out += [f"{indent}{fields['fault']} = {e(st[1])};", f"{indent}return ({R})0;"]
        elif kind == "return":
            out.append(f"{indent}return {e(st[1])};")
        elif kind == "do":
            out.append(f"{indent}{e(st[1])};")
        elif kind == "hook":
            out += [f"{indent}{ln}" if ln and not ln.startswith("#") else ln for ln in hooks[st[1]].splitlines()]
        else:  # pragma: no cover - a typo in STEP
            raise AssertionError(f"unknown statement {kind!r}")
    return out


def cpp_step() -> str:
    """contract::step(): the C++ rendering of STEP."""
    body = "\n".join(step_lines("cpp", _CPP_FIELDS, _CPP_HOOKS, "  "))
    return f"""// One sample of the contract's step, in its order (GENERATED_HEADERS.md, "One step"), for a controller C that
// provides the state, the parameters and the kernels (smartbeam::Controller: start_state, law_input, keep_state,
// next_state, trip, sign). The C step (smartbeam.codegen.cstep) is written from the same stages.
template <class C>
inline typename C::scalar_type step(C& c, typename C::scalar_type y) noexcept {{
  using Scalar = typename C::scalar_type;
{body}
}}
"""
