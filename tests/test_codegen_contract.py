"""The step's contract in one description (smartbeam.codegen.contract): the C++ firmware's generated contract.hpp
and the C99 step's text both come from it, the committed header is the generator's, byte for byte."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from smartbeam.codegen import contract, cstep
from smartbeam.codegen.headers import HeaderMeta

ROOT = Path(__file__).resolve().parents[1]
INCLUDE = ROOT / "firmware" / "include" / "smartbeam"
META = HeaderMeta(version="0", input_hash="sha256:" + "ab" * 32, command="test")


def test_committed_contract_header_is_the_generators():
    text = contract.contract_header()
    assert text == contract.contract_header()  # deterministic: no input but the description
    assert text.splitlines()[0] == f"// {contract.CONTRACT_HPP}: GENERATED FILE, DO NOT EDIT."
    assert (INCLUDE / contract.CONTRACT_HPP).read_text() == text, \
        "firmware/include/smartbeam/contract.hpp is stale or hand-edited: run python3 tools/gen_headers.py"


def test_hand_written_firmware_has_no_second_copy():
    # The fault enum, its names and the spec messages live in the generated header only. (controller.hpp's
    # OpenController has its own one check, on the sensor range it is given: not a header spec's.)
    for name in ("types.hpp", "spec.hpp"):
        src = (INCLUDE / name).read_text()
        assert "enum class Fault" not in src
        for c in contract.SCALAR_CHECKS + contract.RATE_CHECKS:
            assert f'"{c.message}"' not in src, (name, c.message)
        for f in contract.FAULTS[1:]:
            assert f'"{f.name}"' not in src, (name, f.name)
    # ... and the step's control flow in contract::step() only: the controller gives it the kernels.
    ctrl = (INCLUDE / "controller.hpp").read_text()
    assert "return contract::step(*this, y);" in ctrl
    assert "return trip(" not in ctrl and "std::copysign(u_max_" not in ctrl and "++sat_count_" not in ctrl


def test_both_sides_render_every_entry():
    hpp = contract.contract_header()
    step = cstep.step_header("lqg_x_initial", META)
    for f in contract.FAULTS:
        assert f"  {f.enum} = {f.code}," in hpp
        assert f'case Fault::{f.enum}: return "{f.name}";' in hpp
        assert f"#define SB_LQG_X_INITIAL_FAULT_{f.macro} {f.code}\n" in step
    P, R = "SB_LQG_X_INITIAL", "sb_lqg_x_initial_real"
    fields = {"cpp": "s.{}".format,
              "c": lambda f: f"({R}){P}_{f.upper()}" if f in contract.REAL_FIELDS else f"{P}_{f.upper()}"}
    for c in contract.SCALAR_CHECKS + contract.RATE_CHECKS:
        for lang, text in (("cpp", hpp), ("c", step)):
            cond = contract.render(c.cond, fields[lang], lang)
            assert (f"if ({cond})" in text) == (lang in c.targets), (lang, cond)
            if lang in c.targets:
                assert f'return "{c.message}";' in text
    assert hpp.count(f'return "{contract.NON_FINITE}";') == 2
    assert step.count(f'return "{contract.NON_FINITE}";') == 2  # float and double branches
    assert "s->k >= SB_LQG_X_INITIAL_ON_START_STEP && (SB_LQG_X_INITIAL_ON_STOP_STEP == -1 || " \
           "s->k < SB_LQG_X_INITIAL_ON_STOP_STEP)" in step
    assert "s->sat = s->sat > sat_leak ? s->sat - sat_leak : 0;" in step
    assert "return k >= start && (stop == -1 || k < stop);" in hpp
    assert "return count > leak ? count - leak : 0;" in hpp
    assert "return steps >= 1 && steps < INT32_MAX ? static_cast<std::int32_t>(steps) : INT32_MAX;" in hpp
    assert "SB_LQG_X_INITIAL_SAT_WATCHDOG_STEPS >= 1 && SB_LQG_X_INITIAL_SAT_WATCHDOG_STEPS < INT32_MAX ? " \
           "(int32_t)(SB_LQG_X_INITIAL_SAT_WATCHDOG_STEPS) : INT32_MAX;" in step
    assert "SB_LQG_X_INITIAL_SAT_WATCHDOG_LEAK <= 0 ? 0 : (SB_LQG_X_INITIAL_SAT_WATCHDOG_LEAK < INT32_MAX ? " \
           "(int32_t)(SB_LQG_X_INITIAL_SAT_WATCHDOG_LEAK) : INT32_MAX);" in step


def test_an_edit_of_the_description_reaches_both(monkeypatch):
    # One description: a changed limit or message changes the C++ header and the C step alike.
    old = contract.SCALAR_CHECKS[3]
    assert old.message == "u_max_v is not finite > 0"
    new = dataclasses.replace(old, cond="!(isfinite({u_max_v}) && {u_max_v} > 1)", message="u_max_v is not > 1 V")
    monkeypatch.setattr(contract, "SCALAR_CHECKS", contract.SCALAR_CHECKS[:3] + (new,) + contract.SCALAR_CHECKS[4:])
    hpp = contract.contract_header()
    step = cstep.step_header("lqg_x_initial", META)
    assert 'if (!(std::isfinite(s.u_max_v) && s.u_max_v > 1)) return "u_max_v is not > 1 V";' in hpp
    assert "(sb_lqg_x_initial_real)SB_LQG_X_INITIAL_U_MAX_V > 1))" in step and '"u_max_v is not > 1 V"' in step
    assert old.message not in hpp and old.message not in step


def _stmts(stmts):
    for st in stmts:
        yield st
        if st[0] == "if":
            yield from _stmts(st[2])
            yield from _stmts(st[3])


def test_the_step_stages_are_rendered_on_both_sides():
    hpp = contract.contract_header()
    step = cstep.step_header("lqg_x_initial", META)
    flat = " ".join(hpp.split()).replace("// ", "")
    cflat = " ".join(step.split())
    for st in _stmts(contract.STEP):
        note = st[-1] if st[0] in ("if", "assign") else ""
        if note:  # every stage's comment in both texts (wrapped differently)
            assert note in flat and note in cflat, note
    # the stages in the same order on both sides: the faults as they are raised
    order = [f.enum for f in contract.FAULTS]
    cpp_faults = [ln.split("Fault::")[1].split(")")[0] for ln in hpp.splitlines() if "return c.trip(" in ln
                  and "?" not in ln]
    c_faults = [ln.split("FAULT_")[1].rstrip(";").lower() for ln in step.splitlines()
                if "s->fault = SB_LQG_X_INITIAL_FAULT_" in ln and "?" not in ln]
    assert cpp_faults == c_faults == ["non_finite_state", "saturated"]
    assert set(cpp_faults) <= set(order)
    for hook in ("START_STATE", "LAW_INPUT", "KEEP_STATE", "NEXT_STATE"):
        assert any(st == ("hook", hook) for st in _stmts(contract.STEP))


def test_an_edit_of_the_stages_reaches_both(monkeypatch):
    # Swapping the input check's two faults (a deliberate contract change) changes contract::step() and the C
    # step alike.
    stmts = list(contract.STEP)
    i = next(k for k, st in enumerate(stmts) if st[0] == "if" and "INRANGE(y" in st[1])
    kind, cond, _then, other, note = stmts[i]
    stmts[i] = (kind, cond, (("trip", "ISFINITE(y) ? FAULT(NON_FINITE_INPUT) : FAULT(INPUT_OUT_OF_RANGE)"),),
                other, note)
    monkeypatch.setattr(contract, "STEP", tuple(stmts))
    hpp = contract.contract_header()
    step = cstep.step_header("lqg_x_initial", META)
    assert "std::isfinite(y) ? Fault::non_finite_input : Fault::input_out_of_range" in hpp
    assert ("isfinite(y) ? SB_LQG_X_INITIAL_FAULT_NON_FINITE_INPUT : SB_LQG_X_INITIAL_FAULT_INPUT_OUT_OF_RANGE"
            in step)
