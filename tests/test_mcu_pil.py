"""tools/mcu_pil.py without the cross toolchain: the comparison that backs "bit for bit", the cycle table, the
targets in proportion, the verdict, and mcu-pil.sh's skip when the toolchain is absent. The PIL run itself is
ctest's test_mcu_pil (firmware/tests/CMakeLists.txt)."""

from __future__ import annotations

import importlib.util
import os
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import pytest


ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("mcu_pil", ROOT / "tools" / "mcu_pil.py")
mcu_pil = importlib.util.module_from_spec(spec)
sys.modules["mcu_pil"] = mcu_pil
spec.loader.exec_module(mcu_pil)


def _hex(x: float) -> str:
    return struct.pack(">f", x).hex()


def _records(vals):
    return {"lqg_x_initial": [(_hex(a), _hex(b), _hex(c), "0") for a, b, c in vals]}


def test_compare_counts_every_differing_bit():
    vals = [(1e-3 * k, -0.5 * k, 3.0 * k) for k in range(50)]
    same = mcu_pil.compare(_records(vals), _records(vals))
    assert same["samples"] == 200 and same["bit_identical"] == 200 and same["max_rel_diff"] == 0.0
    # one ulp of one sample: found, and measured against the column's peak
    bumped = list(vals)
    a, b, c = bumped[7]
    c1 = struct.unpack(">f", (struct.unpack(">I", struct.pack(">f", c))[0] + 1).to_bytes(4, "big"))[0]
    bumped[7] = (a, b, c1)
    d = mcu_pil.compare(_records(bumped), _records(vals))
    assert d["bit_identical"] == 199
    assert 0 < d["max_rel_diff"] <= 2.0 ** -23
    # a -0.0 against 0.0 is a different bit pattern, so it is a difference too
    z = mcu_pil.compare(_records([(-0.0, 0.0, 0.0)]), _records([(0.0, 0.0, 0.0)]))
    assert z["samples"] == 4 and z["bit_identical"] == 3  # tip, sensor, u, fault
    # a missing controller is reported, not silently skipped
    assert mcu_pil.compare({}, _records(vals))["missing"] == ["lqg_x_initial"]


# (mnemonic and operands as arm-none-eabi-objdump prints them, branch taken, after a load/store, cycles, why).
# Each row is one rule of the Cortex-M4 TRM (ARM DDI 0439B, Table 3-1 and the FPU's Table 7-1) in the forms the
# disassembly has (.n / .w encodings, .f32 / .f64 suffixes, register lists), so a failure names the form.
P = mcu_pil.P_REFILL
CYCLE_RULES = [
    ("vfma.f32", "s14, s15, s11", False, False, 3, "FPU multiply-accumulate: 3"),
    ("vmla.f32", "s0, s1, s2", False, False, 3, "FPU multiply-accumulate: 3"),
    ("vmul.f32", "s14, s0, s13", False, False, 1, "FPU multiply: 1"),
    ("vadd.f32", "s0, s0, s1", False, False, 1, "FPU add: 1"),
    ("vdiv.f32", "s0, s1, s2", False, False, 14, "FPU divide: 14"),
    ("vldr", "s13, [r0, #60]", False, False, 2, "FPU single load: 2"),
    ("vstr", "s13, [r0, #60]", False, False, 2, "FPU single store: 2"),
    ("ldr", "r1, [r0, #68]", False, False, 2, "single load: 2"),
    ("ldr.w", "r1, [r0, #1024]", False, False, 2, "single load, 32-bit encoding: 2"),
    ("ldr", "r4, [r0, #64]", False, True, 1, "pipelined behind a load/store: 1 (TRM 3.3.2)"),
    ("str", "r4, [r0, #64]", False, True, 1, "pipelined behind a load/store: 1 (TRM 3.3.2)"),
    ("ldr", "pc, [sp], #4", False, False, 2 + P, "a load into pc refills the pipeline"),
    ("ldrd", "r2, r3, [r0]", False, False, 3, "double-word load: 1 + 2"),
    ("bne.n", "4a4 <x>", True, False, 1 + P, "conditional branch taken: 1 + P"),
    ("bne.n", "4a4 <x>", False, False, 1, "conditional branch not taken: 1"),
    ("b.w", "4a4 <x>", True, False, 1 + P, "branch, 32-bit encoding, taken: 1 + P"),
    ("cbz", "r3, 4a4 <x>", False, False, 1, "compare and branch not taken: 1"),
    ("push", "{r4, r5, lr}", False, False, 1 + 3, "push of N registers: 1 + N"),
    ("pop", "{r4, r5, pc}", True, False, 1 + 3 + P, "pop into pc: 1 + N + P"),
    ("vpush", "{d8-d9}", False, False, 1 + 4, "two D registers are four words: 1 + 4"),
    ("vpop", "{s16-s17}", False, False, 1 + 2, "two S registers: 1 + 2"),
    ("adds", "r3, #1", False, False, 1, "data processing: 1"),
    ("mla", "r0, r1, r2, r3", False, False, 2, "multiply-accumulate (integer): 2"),
    ("sdiv", "r0, r1, r2", False, False, 12, "divide, 2 to 12 data dependent: the upper end"),
    ("ite", "mi", False, False, 1, "IT: 1"),
]


@pytest.mark.parametrize("mn,ops,taken,after_ls,cycles,why", CYCLE_RULES,
                         ids=[f"{r[0]} {r[1]}{' taken' if r[2] else ''}{' after-ls' if r[3] else ''}"
                              for r in CYCLE_RULES])
def test_cycle_table_is_the_trm_one(mn, ops, taken, after_ls, cycles, why):
    assert 1 <= P <= 3  # the TRM's range of the pipeline refill
    assert mcu_pil.cost(mn, ops, taken, after_ls) == cycles, why


def test_targets_are_the_worst_step_and_lqg_x_mean_without_credits():
    t = mcu_pil.targets({cid: 9 for cid in mcu_pil.IDS})
    for cid, v in t.items():
        want = {"insn_per_step_max": 300, "flash_bytes": 3072, "ram_bytes": 600}
        if cid.startswith("lqg_x"):
            want["insn_per_step"] = 220
        assert v == want, cid   # the same NZ: the same footprint targets; CAVF no longer credited its sign law
    nz = {cid: 8 for cid in mcu_pil.IDS}
    nz["cgvf_initial"] = 1
    t = mcu_pil.targets(nz)
    # NZ = 1 reads 6 coefficients against 97: 91 fewer, 4 bytes each; 7 states fewer; the instruction target stays
    assert t["cgvf_initial"] == {"insn_per_step_max": 300, "flash_bytes": 3072 - 364, "ram_bytes": 600 - 392}


def test_translation_block_log_counts_what_ran():
    """in_asm lists a block when translated, exec logs each run; a block QEMU stopped before it ran (the icount
    budget: a shorter block at the same address follows) is not counted."""
    log = [b"----------------", b"IN: f", b"0x00000400:  b580       push     {r7, lr}",
           b"0x00000402:  af00       add      r7, sp, #0", b"0x00000404:  e7fe       b.n      0x404", b"",
           b"Trace 0: 0x7f00 [00800400/00000400/00000010/ff020200] f",
           b"Trace 0: 0x7f00 [00800400/00000400/00000010/ff020200] f",
           b"Stopped execution of TB chain before 0x7f00 [00000400] f",
           b"----------------", b"IN: f", b"0x00000400:  b580       push     {r7, lr}", b"",
           b"Trace 0: 0x7f40 [00800400/00000400/00000010/ff020201] f",
           b"Trace 0: 0x7f00 [00800400/00000400/00000010/ff020200] f"]
    assert list(mcu_pil.executed_instructions(log)) == [0x400, 0x402, 0x404, 0x400, 0x400, 0x402, 0x404]


def _full(**over):
    ctrl = {"insn_per_step": 205, "insn_per_step_max": 223, "flash_bytes": 2824, "ram_bytes": 600, "stack_bytes": 68}
    cst = {"insn_per_step": 258, "insn_per_step_max": 260, "stack_bytes": 24}
    det = {"replay_mismatches": 0, "indirect_branches_reachable": 0, "traced_insn_per_step": 205.1,
           "systick_insn_per_traced_step": 206.2, "traced_steps": 200}
    cdet = {"mismatches_vs_cpp": 0, "indirect_branches_reachable": 0, "traced_insn_per_step": 258.0,
            "systick_insn_per_traced_step": 256.0, "traced_steps": 200}
    run = {"comparison": {"samples": 10, "bit_identical": 10, "max_rel_diff": 0.0, "missing": [],
                          "c_step_hash_mismatch": []}}
    full = {"summary": {"controllers": {cid: dict(ctrl) for cid in mcu_pil.IDS},
                        "c_step": {cid: dict(cst) for cid in mcu_pil.IDS}, "heap_symbols": [],
                        "soft_double_in_step": False, "soft_double_in_c_step": False,
                        "link_checks": {"lc_cpp_lqg_x_initial_Os": [], "lc_c_lqg_x_initial_Os": [],
                                        "lc_negative_control": ["__assert_func"]}},
            "detail": {s: {**{cid: dict(det) for cid in mcu_pil.IDS}, "_run": run} for s in ("float", "double")},
            "c_step": {s: {cid: dict(cdet) for cid in mcu_pil.IDS} for s in ("float", "double")},
            "targets": mcu_pil.targets({cid: 9 for cid in mcu_pil.IDS})}
    for k, v in over.items():
        full["summary"][k] = v
    return full


def test_verdict_names_what_is_missed():
    assert mcu_pil.verdict(_full()) == []
    f = _full(heap_symbols=["malloc"], soft_double_in_step=True)
    f["summary"]["controllers"]["lqg_x_initial"]["insn_per_step"] = 221
    f["summary"]["controllers"]["cavf_initial"]["insn_per_step_max"] = 301
    f["summary"]["c_step"]["cgvf_initial"]["insn_per_step_max"] = 320
    f["summary"]["link_checks"]["lc_c_lqg_x_initial_Os"] = ["__aeabi_d2f"]
    f["summary"]["link_checks"]["lc_negative_control"] = []
    f["c_step"]["float"]["lqg_y_initial"]["mismatches_vs_cpp"] = 3
    f["detail"]["float"]["_run"]["comparison"] = {"samples": 10, "bit_identical": 9, "max_rel_diff": 1e-7,
                                                  "missing": [], "c_step_hash_mismatch": ["cavf_initial"]}
    out = "\n".join(mcu_pil.verdict(f))
    for want in ("lqg_x_initial: insn_per_step 221 > 220", "cavf_initial: insn_per_step_max 301 > 300",
                 "cgvf_initial: the C step's insn_per_step_max 320 > 300", "__aeabi_d2f", "negative control",
                 "C step differs from the C++ step in 3", "C step's records differ", "malloc", "soft-double",
                 "1 of 10 recorded values differ"):
        assert want in out, want


def test_script_skips_only_without_the_toolchain(tmp_path):
    # a PATH with bash and the basics but no arm-none-eabi-g++ and no qemu-system-arm
    bindir = tmp_path / "bin"
    bindir.mkdir()
    for tool in ("bash", "cmake", "python3", "dirname", "date", "tail", "mkdir"):
        p = shutil.which(tool)
        if p:
            os.symlink(p, bindir / tool)
    env = {"PATH": str(bindir), "HOME": str(tmp_path)}
    r = subprocess.run([str(bindir / "bash"), str(ROOT / "tools" / "mcu-pil.sh"), "--check", "--skip-if-no-toolchain"],
                       capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 77 and r.stdout.startswith("SKIPPED: arm-none-eabi-g++ is not installed")
    r = subprocess.run([str(bindir / "bash"), str(ROOT / "tools" / "mcu-pil.sh")], capture_output=True, text=True,
                       env=env, timeout=60)
    assert r.returncode == 2 and "arm-none-eabi-g++ not found" in r.stderr
