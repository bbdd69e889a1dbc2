#!/usr/bin/env python3
"""The processor-in-the-loop run of the firmware on a Cortex-M4F in QEMU, its comparison with the host and
its footprint and timing figures (issue 8).  ``bash tools/mcu-pil.sh`` builds and then calls ``run``.

    python3 tools/mcu_pil.py forces --steps N --seed S --plant smartbeam_plant.h --out pil_forces.h
    python3 tools/mcu_pil.py run --target build/mcu/target --host build/mcu/host [--json build/mcu/pil.json]
    python3 tools/mcu_pil.py table [build/mcu/pil.json]      the README's table from a finished run

``run`` does, in order:

1. the PIL application (firmware/mcu/pil.cpp) in float and in double under
   ``qemu-system-arm -machine mps2-an386 -icount shift=0`` and natively (the host build of the same file):
   every recorded sample (tip, sensor, applied voltage, fault; 4000 steps per controller) compared bit for bit;
2. the profile run under QEMU's instruction trace (``-singlestep -d exec,nochain``, filtered to the code a
   controller step can reach): the exact instruction count of every traced step and its mix, priced against
   the Cortex-M4 Technical Reference Manual's cycle table (:data:`CYCLES`) for the cycle estimate;
3. the footprint probes (firmware/mcu/footprint.cpp): flash and RAM of each controller as the difference of
   the sections (arm-none-eabi-size -A) against the empty program; the stack from the PIL run's painting;
4. ``nm`` for allocator symbols and the call graph of the disassembly for soft-double routines reachable from
   a float step.

It prints the table, then, as its last line, the issue's JSON; ``--check`` exits 1 naming every target missed.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

IDS = ("lqg_x_initial", "lqg_x_white_noise", "lqg_y_initial", "lqg_y_white_noise", "cgvf_initial",
       "cgvf_white_noise", "cavf_initial", "cavf_white_noise")
CLOCK_HZ = 168e6        # STM32F4 at full speed
PERIOD_S = 1e-4         # 10 kHz
# Targets of issue 8 for the float LQG-x controller; CGVF and CAVF in proportion to their work (below).
TARGETS = {"insn_per_step": 300, "flash_bytes": 3072, "ram_bytes": 600}
# The sign law's own instructions on the M4F (targets()), counted in the disassembly of the float
# Controller<float, 9>::step (arm-none-eabi-objdump -d): after the law test that both laws run (cbz), the sign
# law adds vcmpe v, #0; vmrs; vldr A; bgt (v > 0: a vmov and a branch back instead); ite; vmulpl; vnegmi: 7.
SIGN_LAW_INSN = 7


def fail(msg: str) -> None:
    print(f"mcu_pil.py: error: {msg}", file=sys.stderr)
    sys.exit(2)


# ---------------------------------------------------------------------------------------------- forces

def write_forces(steps: int, seed: int, plant_header: Path, out: Path) -> None:
    """pil_forces.h: the contract's held white-noise tip force for ``steps`` steps, in double and rounded to
    float (numpy's float32 cast rounds to nearest even, as C++'s static_cast<float> does)."""
    sys.path.insert(0, str(ROOT / "python"))
    import numpy as np
    from smartbeam.codegen import headers
    from smartbeam.control import noise

    m = headers.parse_header(plant_header.read_text())["macros"]
    f = noise.held_force(seed, steps, int(m["SB_PLANT_NOISE_HOLD_STEPS"]), float(m["SB_PLANT_NOISE_STD_N"]))
    lines = ["/* PIL force table written by tools/mcu_pil.py forces: do not edit. */",
             f"/* seed {seed}, {steps} steps, NOISE_STD_N and NOISE_HOLD_STEPS of {plant_header.name} */",
             "#ifndef PIL_FORCES_H", "#define PIL_FORCES_H", f"#define PIL_N_FORCES {steps}",
             f"static const double pil_forces_d[{steps}] __attribute__((unused)) = {{"]
    lines += [",\n".join("    " + ", ".join(headers.c_double(x) for x in f[i:i + 4]) for i in range(0, steps, 4))]
    lines += ["};", f"static const float pil_forces_f[{steps}] __attribute__((unused)) = {{"]
    lines += [",\n".join("    " + ", ".join(headers.c_float(x) for x in f[i:i + 4].astype(np.float32))
                         for i in range(0, steps, 4))]
    lines += ["};", "#endif", ""]
    tmp = out.with_suffix(".tmp")
    tmp.write_text("\n".join(lines))
    os.replace(tmp, out)


# ---------------------------------------------------------------------------------------- the ELF files

HEAP = re.compile(r"^(malloc|free|calloc|realloc|_malloc_r|_free_r|_calloc_r|_realloc_r|_sbrk|_sbrk_r|"
                  r"__malloc_\w+|_Zn[wa][jm]\w*|_Zd[la]Pv\w*|__cxa_allocate_exception)$")
SOFT_DOUBLE = re.compile(r"^(__aeabi_d\w+|__aeabi_[iul]*2d|__aeabi_f2d|__aeabi_l2d|__aeabi_ul2d|"
                         r"__(add|sub|mul|div|neg|extendsf|truncdf|float\w*|fix\w*)df\w*)$")
# Flash: what the image holds (the vector table, code, constants, the initial values of .data); RAM: .data and
# .bss (the stack is measured apart, by painting).
FLASH_SECTIONS = (".isr_vector", ".text", ".rodata", ".ARM.exidx", ".init_array", ".data")
RAM_SECTIONS = (".data", ".bss")


def tool(name: str) -> str:
    path = shutil.which(name)
    if not path:
        fail(f"{name} not found (Debian: gcc-arm-none-eabi, qemu-system-arm; see README, 'The MCU target')")
    return path


def sections(elf: Path) -> dict:
    out = subprocess.run([tool("arm-none-eabi-size"), "-A", str(elf)], capture_output=True, text=True,
                         check=True).stdout
    secs = {}
    for ln in out.splitlines():
        f = ln.split()
        if len(f) >= 3 and f[0].startswith(".") and f[1].isdigit():
            secs[f[0]] = int(f[1])
    return secs


def footprint(elf: Path) -> tuple:
    s = sections(elf)
    return sum(s.get(k, 0) for k in FLASH_SECTIONS), sum(s.get(k, 0) for k in RAM_SECTIONS)


def symbols(elf: Path) -> list:
    out = subprocess.run([tool("arm-none-eabi-nm"), str(elf)], capture_output=True, text=True, check=True).stdout
    return [ln.split()[-1] for ln in out.splitlines() if ln.split()]


class Disassembly:
    """Every instruction of an ELF (address -> mnemonic, size, function) and the direct call graph."""

    FUNC = re.compile(r"^([0-9a-f]+) <(.+)>:$")
    INSN = re.compile(r"^\s+([0-9a-f]+):\s+((?:[0-9a-f]{4} ?){1,2})\s+(\S+)\s*(.*)$")
    TARGET = re.compile(r"^([0-9a-f]+) <")

    def __init__(self, elf: Path):
        out = subprocess.run([tool("arm-none-eabi-objdump"), "-d", str(elf)], capture_output=True, text=True,
                             check=True).stdout
        self.insn = {}              # addr -> (mnemonic, size, operands, function)
        self.func_at = {}           # start addr -> name (mangled)
        self.calls = {}             # function -> set of functions it branches to (direct)
        self.indirect = {}          # function -> count of indirect branches other than returns
        func = None
        for ln in out.splitlines():
            m = self.FUNC.match(ln)
            if m:
                func = m.group(2)
                self.func_at[int(m.group(1), 16)] = func
                self.calls.setdefault(func, set())
                continue
            m = self.INSN.match(ln)
            if not m or func is None:
                continue
            addr = int(m.group(1), 16)
            size = len(m.group(2).replace(" ", "")) // 2
            mn, ops = m.group(3), m.group(4)
            if mn.startswith("."):
                continue  # literal pool
            self.insn[addr] = (mn, size, ops, func)
        for addr, (mn, size, ops, func) in self.insn.items():
            base = mn.split(".")[0]
            if base in ("bl", "b", "blx") or mn.startswith("b") and base[1:] in CONDS:
                t = self.TARGET.match(ops)
                if t:
                    tgt = self.func_at.get(int(t.group(1), 16))
                    if tgt is not None and tgt != func:
                        self.calls[func].add(tgt)
                elif base == "blx":
                    self.indirect[func] = self.indirect.get(func, 0) + 1
            elif base == "bx" and ops.strip() != "lr":
                self.indirect[func] = self.indirect.get(func, 0) + 1
        self.by_name = {v: k for k, v in self.func_at.items()}

    def reachable(self, roots) -> set:
        seen, todo = set(), list(roots)
        while todo:
            f = todo.pop()
            if f in seen:
                continue
            seen.add(f)
            todo += list(self.calls.get(f, ()))
        return seen

    def call_sites(self, callee: str) -> list:
        """Return addresses of every bl to ``callee``."""
        start = self.by_name[callee]
        return [a + s for a, (mn, s, ops, f) in self.insn.items()
                if mn.split(".")[0] == "bl" and ops.startswith(f"{start:x} <")]


CONDS = {"eq", "ne", "cs", "cc", "hs", "lo", "mi", "pl", "vs", "vc", "hi", "ls", "ge", "lt", "gt", "le"}


def demangle(names) -> dict:
    names = list(names)
    if not names:
        return {}
    out = subprocess.run([tool("arm-none-eabi-c++filt")], input="\n".join(names), capture_output=True, text=True,
                         check=True).stdout.splitlines()
    return dict(zip(names, out))


def step_functions(dis: Disassembly) -> dict:
    """{(kind, id): mangled name} of the PIL's per-header step wrappers (kind 'ctrl' or 'loop')."""
    dm = demangle(dis.by_name)
    found = {}
    for mangled, pretty in dm.items():
        for kind, key in (("ctrl", "pil_ctrl_step<smartbeam::builtin::"), ("loop", "pil_loop_step<smartbeam::builtin::")):
            if key in pretty:
                tag = pretty.split(key, 1)[1].split(",")[0].split(">")[0]
                found[(kind, TAG_IDS[tag])] = mangled
    return found


TAG_IDS = {"LqgXInitial": "lqg_x_initial", "LqgXWhiteNoise": "lqg_x_white_noise", "LqgYInitial": "lqg_y_initial",
           "LqgYWhiteNoise": "lqg_y_white_noise", "CgvfInitial": "cgvf_initial",
           "CgvfWhiteNoise": "cgvf_white_noise", "CavfInitial": "cavf_initial", "CavfWhiteNoise": "cavf_white_noise"}


# ---------------------------------------------------------------------------------------- cycle estimate

# Cycles per instruction on a Cortex-M4 with zero wait states (an STM32F4 at 168 MHz runs flash at 5 wait
# states behind its ART accelerator, which hides them for loop-free code in its cache lines): the Cortex-M4
# Technical Reference Manual (ARM DDI 0439B), Table 3-1 "Cortex-M4 instruction set summary", and its FPU
# chapter, Table 7-1 "FPU instruction set". P, the pipeline refill of a taken branch, is 1 to 3 in the TRM:
# taken as 3 (the upper end), so a branch-heavy estimate errs high.
P_REFILL = 3
CYCLES = {
    "vfma": 3, "vfms": 3, "vfnma": 3, "vfnms": 3, "vmla": 3, "vmls": 3, "vnmla": 3, "vnmls": 3,
    "vdiv": 14, "vsqrt": 14,
    "vldr": 2, "vstr": 2,
    "sdiv": 12, "udiv": 12,          # 2 to 12, data dependent: the upper end
    "mla": 2, "mls": 2,
    "ldrd": 3, "strd": 3,
}
LOAD_STORE_SINGLE = {"ldr", "ldrb", "ldrh", "ldrsb", "ldrsh", "str", "strb", "strh"}
MULTI = {"ldm", "ldmia", "ldmdb", "stm", "stmia", "stmdb", "push", "pop", "vldm", "vldmia", "vldmdb", "vstm",
         "vstmia", "vstmdb", "vpush", "vpop"}
BRANCHES = {"b", "bl", "bx", "blx", "cbz", "cbnz"} | {"b" + c for c in CONDS}


def _reglist_len(ops: str) -> int:
    m = re.search(r"\{([^}]*)\}", ops)
    if not m:
        return 1
    n = 0
    for part in m.group(1).split(","):
        part = part.strip()
        if "-" in part:
            a, b = part.split("-")
            n += int(b[1:]) - int(a[1:]) + 1
        elif part:
            n += 1
    return n


def cost(mn: str, ops: str, taken: bool, after_load_store: bool) -> int:
    """Cycles of one executed instruction (see CYCLES for the basis)."""
    base = mn.split(".")[0]
    if base in MULTI:
        n = _reglist_len(ops)
        if base.startswith("v") and ".f64" in mn or re.search(r"\{d", ops):
            n *= 2  # a D register is two words
        writes_pc = "pc" in ops and base in ("pop", "ldm", "ldmia")
        return 1 + n + (P_REFILL if writes_pc else 0)
    if base in LOAD_STORE_SINGLE:
        writes_pc = base == "ldr" and ops.startswith("pc")
        # neighbouring single loads and stores pipeline their address and data phases (TRM 3.3.2)
        return (1 if after_load_store else 2) + (P_REFILL if writes_pc else 0)
    if base in BRANCHES or base.startswith("b") and base[1:] in CONDS:
        return 1 + (P_REFILL if taken else 0)
    if base in CYCLES:
        return CYCLES[base]
    if base == "it" or base.startswith("it"):
        return 1
    if base in ("vmov",) and re.match(r"^r\d+, r\d+, d|^d\d+, r\d+, r\d+", ops):
        return 2
    # data processing, multiplies (MUL, UMULL, SMULL, ... are single-cycle on the M4), FPU add/sub/mul/abs/neg/
    # cmp/cvt/mov, VMRS/VMSR: 1
    return 1


# ---------------------------------------------------------------------------------------- QEMU

def qemu_cmd(elf: Path, *extra) -> list:
    return [tool("qemu-system-arm"), "-machine", "mps2-an386", "-nographic", "-monitor", "none", "-serial", "none",
            "-semihosting-config", "enable=on,target=native", "-icount", "shift=0", *extra, "-kernel", str(elf)]


def run_capture(cmd, timeout_s: float, what: str) -> str:
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        fail(f"{what} did not finish within {timeout_s:.0f} s")
    if r.returncode != 0:
        fail(f"{what} exited with status {r.returncode}: {(r.stdout + r.stderr)[-400:]}")
    if "\nE\n" not in r.stdout:
        fail(f"{what} did not reach its end marker: {r.stdout[-400:]}")
    return r.stdout


def parse_output(text: str) -> dict:
    out = {"records": {}, "summary": {}, "profile": {}}
    for ln in text.splitlines():
        f = ln.split()
        if not f:
            continue
        if f[0] == "R":
            out["records"].setdefault(f[1], []).append(tuple(f[3:7]))
        elif f[0] in ("S", "P"):
            keys = ("ctrl_ticks", "ctrl_max", "ctrl_min", "loop_ticks", "loop_max", "stack_bytes", "mismatches",
                    "steps")
            out["summary" if f[0] == "S" else "profile"][f[1]] = dict(zip(keys, map(int, f[2:10])))
        elif f[0] == "C":
            out["calibration"] = (int(f[1]), int(f[2]))
        elif f[0] == "O":
            out["overhead"] = (int(f[1]), int(f[2]))
    return out


def decode(hexbits: str) -> float:
    if len(hexbits) == 8:
        return struct.unpack(">f", bytes.fromhex(hexbits))[0]
    return struct.unpack(">d", bytes.fromhex(hexbits))[0]


def compare(target: dict, host: dict) -> dict:
    """Every recorded sample of the target against the host's: bit-identical count and the largest difference
    relative to the record's largest magnitude (per column), over all controllers."""
    n = same = 0
    worst = 0.0
    missing = sorted(set(host) ^ set(target))
    for cid in sorted(set(host) & set(target)):
        t, h = target[cid], host[cid]
        if len(t) != len(h):
            missing.append(cid)
            continue
        for col in range(4):
            hv = [decode(r[col]) if col < 3 else int(r[col]) for r in h]
            tv = [decode(r[col]) if col < 3 else int(r[col]) for r in t]
            scale = max((abs(v) for v in hv), default=0.0) or 1.0
            for a, b, ra, rb in zip(tv, hv, t, h):
                n += 1
                if ra[col] == rb[col]:
                    same += 1
                else:
                    d = abs(a - b) / scale if math.isfinite(a) and math.isfinite(b) else math.inf
                    worst = max(worst, d)
    return {"samples": n, "bit_identical": same, "max_rel_diff": worst, "missing": missing}


def profile_trace(elf: Path, steps: int, dis: Disassembly, wrappers: dict, timeout_s: float) -> dict:
    """Runs ``elf`` with "profile <steps>" under QEMU's per-instruction trace (streamed through a FIFO) and
    counts, for every call of every step wrapper, the instructions from its entry to its return to the caller,
    and their cycles (:func:`cost`). Returns {(kind, id): {"insn": [...], "cycles": [...], "mix": {...}}}."""
    entries = {dis.by_name[name]: key for key, name in wrappers.items()}
    returns = {}
    for key, name in wrappers.items():
        for r in dis.call_sites(name):
            returns[r] = key
    res = {key: {"insn": [], "cycles": [], "mix": {}} for key in wrappers}
    pc_re = re.compile(rb"\[[0-9a-f]+/([0-9a-f]+)/")
    with tempfile.TemporaryDirectory() as td:
        fifo = os.path.join(td, "trace")
        os.mkfifo(fifo)
        cmd = qemu_cmd(elf, "-singlestep", "-d", "exec,nochain", "-D", fifo, "-append", f"profile {steps}")
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL)
        t0 = time.monotonic()
        cur = None          # the (kind, id) being counted
        n = cyc = 0
        prev = None         # previous instruction's (addr, mnemonic, size, ops)
        after_ls = False
        mix = None
        with open(fifo, "rb") as fh:
            for line in fh:
                m = pc_re.search(line)
                if not m:
                    continue
                pc = int(m.group(1), 16)
                if cur is not None:
                    if prev is not None:  # price the previous instruction, now that we know where it went
                        a, mn, size, ops = prev
                        c = cost(mn, ops, pc != a + size, after_ls)
                        cyc += c
                        after_ls = mn.split(".")[0] in LOAD_STORE_SINGLE
                        base = mn.split(".")[0]
                        mix[base] = mix.get(base, 0) + 1
                    if returns.get(pc) == cur:
                        res[cur]["insn"].append(n)
                        res[cur]["cycles"].append(cyc)
                        cur = None
                        prev = None
                    else:
                        n += 1
                        ins = dis.insn.get(pc)
                        prev = (pc, ins[0], ins[1], ins[2]) if ins else (pc, "?", 2, "")
                        continue
                key = entries.get(pc)
                if key is not None:
                    cur, n, cyc, after_ls = key, 1, 0, False
                    mix = res[key]["mix"]
                    ins = dis.insn[pc]
                    prev = (pc, ins[0], ins[1], ins[2])
                if time.monotonic() - t0 > timeout_s:
                    proc.kill()
                    fail(f"the traced profile run of {elf.name} took longer than {timeout_s:.0f} s")
        out, err = proc.communicate(timeout=timeout_s)
        if proc.returncode != 0:
            fail(f"the traced profile run of {elf.name} exited with {proc.returncode}: {err.decode()[-300:]}")
    res["_systick"] = parse_output(out.decode())["profile"]
    return res


# ---------------------------------------------------------------------------------------- the run

def stats(v) -> dict:
    return {"mean": sum(v) / len(v), "worst": max(v), "best": min(v), "steps": len(v)} if v else {}


def header_nz(gen_dir: Path = ROOT / "firmware" / "generated") -> dict:
    """{id: NZ} of the generated controller headers the PIL was built from."""
    out = {}
    for cid in IDS:
        text = (gen_dir / f"smartbeam_{cid}.h").read_text()
        m = re.search(rf"#define SB_{cid.upper()}_NZ (\d+)", text)
        if not m:
            fail(f"smartbeam_{cid}.h has no SB_{cid.upper()}_NZ")
        out[cid] = int(m.group(1))
    return out


def run(target: Path, host: Path, json_path: Path, check: bool, profile_steps_float: int,
        profile_steps_double: int) -> int:
    t_start = time.monotonic()
    result = {"target": "cortex-m4f"}
    detail = {"float": {}, "double": {}}
    cmp_all = {}
    for scalar in ("float", "double"):
        elf = target / f"pil_{scalar}.elf"
        hexe = host / f"pil_host_{scalar}"
        for p in (elf, hexe):
            if not p.exists():
                fail(f"{p} is missing: build first (bash tools/mcu-pil.sh)")
        print(f"mcu-pil: QEMU mps2-an386, {elf.name} ...", file=sys.stderr, flush=True)
        tq = time.monotonic()
        tout = parse_output(run_capture(qemu_cmd(elf), 600, f"QEMU {elf.name}"))
        tq = time.monotonic() - tq
        hout = parse_output(run_capture([str(hexe)], 600, hexe.name))
        c = compare(tout["records"], hout["records"])
        cmp_all[scalar] = c
        print(f"mcu-pil: {scalar}: {c['bit_identical']} of {c['samples']} recorded values bit-identical with the "
              f"host, largest relative difference {c['max_rel_diff']:.3g} (QEMU {tq:.1f} s)", file=sys.stderr)
        dis = Disassembly(elf)
        wrappers = step_functions(dis)
        if len(wrappers) != 2 * len(IDS):
            fail(f"{elf.name}: found {len(wrappers)} step wrappers, expected {2 * len(IDS)}")
        # soft double reachable from each step (direct call graph; indirect branches listed)
        soft, indirect = {}, {}
        for key, name in wrappers.items():
            reach = dis.reachable([name])
            soft[key] = sorted(f for f in reach if SOFT_DOUBLE.match(f))
            indirect[key] = sum(dis.indirect.get(f, 0) for f in reach)
        heap = sorted(s for s in symbols(elf) if HEAP.match(s))
        steps = profile_steps_float if scalar == "float" else profile_steps_double
        print(f"mcu-pil: instruction trace of {steps} steps per controller ({scalar}) ...", file=sys.stderr, flush=True)
        tt = time.monotonic()
        prof = profile_trace(elf, steps, dis, wrappers, 900)
        tt = time.monotonic() - tt
        cal_ticks, cal_insn = tout["calibration"]
        insn_per_tick = cal_insn / cal_ticks
        ov_ticks, ov_calls = tout["overhead"]
        empty_fp = footprint(target / "fp_empty.elf")
        for cid in IDS:
            s = tout["summary"][cid]
            ctrl, loop = prof[("ctrl", cid)], prof[("loop", cid)]
            if len(ctrl["insn"]) != steps or len(loop["insn"]) != steps:
                fail(f"trace of {cid}: counted {len(ctrl['insn'])} controller and {len(loop['insn'])} loop steps, "
                     f"expected {steps}")
            fp_elf = target / f"fp_{cid}_{scalar}.elf"
            flash, ram = footprint(fp_elf)
            fp_soft = sorted(x for x in symbols(fp_elf) if SOFT_DOUBLE.match(x))
            fp_heap = sorted(x for x in symbols(fp_elf) if HEAP.match(x))
            ci, cc = stats(ctrl["insn"]), stats(ctrl["cycles"])
            systick_mean = (s["ctrl_ticks"] - ov_ticks / ov_calls * s["steps"]) * insn_per_tick / s["steps"]
            ps = prof["_systick"][cid]  # SysTick over the traced steps themselves
            systick_traced = (ps["ctrl_ticks"] - ov_ticks / ov_calls * ps["steps"]) * insn_per_tick / ps["steps"]
            # float: the trace is exact and the step has no data-dependent loop, so its traced steps (the
            # first one after a reset, the steady ones) are the figures; soft double: its library routines'
            # time depends on the operands, so the mean is SysTick's over the whole record, priced at the
            # traced steps' cycles per instruction.
            mean = ci["mean"] if scalar == "float" else systick_mean
            cyc = cc["mean"] if scalar == "float" else systick_mean * cc["mean"] / ci["mean"]
            worst = ci["worst"] if scalar == "float" else max(ci["worst"], (s["ctrl_max"] + 1) * insn_per_tick)
            cyc_worst = cc["worst"] if scalar == "float" else worst * cc["worst"] / ci["worst"]
            detail[scalar][cid] = {
                "insn_per_step": mean, "insn_worst": round(worst), "insn_best": ci["best"],
                "traced_steps": steps, "traced_insn_per_step": ci["mean"], "traced_insn_worst": ci["worst"],
                "cycles_per_step_est": cyc, "cycles_worst_est": round(cyc_worst),
                "share_of_period_est": cyc / CLOCK_HZ / PERIOD_S,
                "share_of_period_worst_est": cyc_worst / CLOCK_HZ / PERIOD_S,
                "mix": dict(sorted(ctrl["mix"].items(), key=lambda kv: -kv[1])),
                # SysTick over the whole record (PIL_N_STEPS steps): mean exact to 40/N instructions, the worst
                # step only to one tick (40 instructions) plus the timing's own cost
                "systick_insn_per_step": systick_mean, "systick_insn_per_traced_step": systick_traced,
                "systick_insn_worst_bound": (s["ctrl_max"] + 1) * insn_per_tick,
                "systick_steps": s["steps"],
                "loop_insn_per_step": stats(loop["insn"])["mean"], "loop_insn_worst": stats(loop["insn"])["worst"],
                "loop_cycles_per_step_est": stats(loop["cycles"])["mean"],
                "loop_systick_insn_per_step": (s["loop_ticks"] - ov_ticks / ov_calls * s["steps"]) * insn_per_tick / s["steps"],
                "flash_bytes": flash - empty_fp[0], "ram_bytes": ram - empty_fp[1],
                "stack_bytes": s["stack_bytes"], "replay_mismatches": s["mismatches"],
                "soft_double_reachable": soft[("ctrl", cid)], "loop_soft_double_reachable": soft[("loop", cid)],
                "indirect_branches_reachable": indirect[("ctrl", cid)] + indirect[("loop", cid)],
                "footprint_soft_double_symbols": fp_soft, "footprint_heap_symbols": fp_heap,
            }
        detail[scalar]["_run"] = {"heap_symbols": heap, "insn_per_systick_tick": insn_per_tick,
                                  "timing_overhead_insn": ov_ticks / ov_calls * insn_per_tick,
                                  "qemu_s": tq, "trace_s": tt, "comparison": c}
    f = detail["float"]
    result["controllers"] = {cid: {"insn_per_step": round(f[cid]["insn_per_step"]),
                                   "flash_bytes": f[cid]["flash_bytes"], "ram_bytes": f[cid]["ram_bytes"],
                                   "stack_bytes": f[cid]["stack_bytes"]} for cid in IDS}
    result["closed_loop_insn_per_step"] = round(f["lqg_x_initial"]["loop_insn_per_step"])
    result["max_rel_diff_vs_host"] = cmp_all["float"]["max_rel_diff"]
    heap = set(f["_run"]["heap_symbols"])
    for cid in IDS:
        heap |= set(f[cid]["footprint_heap_symbols"])
    result["heap_symbols"] = sorted(heap)
    result["soft_double_in_step"] = any(f[cid]["soft_double_reachable"] or f[cid]["loop_soft_double_reachable"]
                                        or f[cid]["footprint_soft_double_symbols"] for cid in IDS)
    full = {"summary": result, "detail": detail, "targets": targets(header_nz()), "basis": BASIS,
            "wall_s": time.monotonic() - t_start}
    json_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = json_path.with_suffix(".tmp")
    tmp.write_text(json.dumps(full, indent=1, sort_keys=False) + "\n")
    os.replace(tmp, json_path)
    print(table(full))
    problems = verdict(full)
    for p in problems:
        print(f"mcu-pil: NOT MET: {p}", file=sys.stderr)
    if not problems:
        print("mcu-pil: every target met; host and target records bit-identical", file=sys.stderr)
    print(json.dumps(result))
    return 1 if (check and problems) else 0


BASIS = ("instructions: QEMU's instruction trace of the controller's step as the application calls it (entry to "
         "return, the call's own instructions included); cycles: that instruction mix priced with the Cortex-M4 "
         "TRM cycle table (tools/mcu_pil.py CYCLES: zero wait states, taken branches 1 + 3, single loads/stores "
         "2, or 1 after another, VFMA 3, VLDR/VSTR 2), at 168 MHz, against the 100 us period of 10 kHz")


def targets(nz: dict) -> dict:
    """Issue 8's targets, for the NZ of each header (``nz``: id -> NZ). LQG-x (and LQG-y) as stated: 300
    instructions, 3 KB of flash, 600 B of RAM. CGVF and CAVF "in proportion": every step pays the same fixed part
    (input checks, window, law, saturation, step counter), and each coefficient it reads (NZ^2 + 4 NZ + 1 of
    them: PF, PGS, HF, Q, Z0, HGJ) adds a load and a multiply-add (2 instructions) and 4 bytes of flash and of
    RAM, each state 4 bytes of RAM; so a controller's targets are LQG-x's plus or minus those costs of the
    difference in size (equal NZ: equal targets).  The sign law (CAVF) does more work per step than the linear
    law: sign(v) and the product A sign(v), SIGN_LAW_INSN instructions counted in the disassembly, which its
    instruction target is credited; nothing else is."""
    def n_coef(n):
        return n * n + 4 * n + 1
    ref = nz["lqg_x_initial"]
    t = {}
    for cid in IDS:
        dc, ds = n_coef(nz[cid]) - n_coef(ref), nz[cid] - ref
        t[cid] = {"insn_per_step": TARGETS["insn_per_step"] + 2 * dc, "flash_bytes": TARGETS["flash_bytes"] + 4 * dc,
                  "ram_bytes": TARGETS["ram_bytes"] + 4 * (dc + ds)}
        if cid.startswith("cavf"):
            t[cid]["insn_per_step"] += SIGN_LAW_INSN
        if cid.startswith("lqg"):
            t[cid] = dict(TARGETS)
    return t


def verdict(full: dict) -> list:
    s, d = full["summary"], full["detail"]
    out = []
    for cid, tg in full["targets"].items():
        for k, lim in tg.items():
            v = s["controllers"][cid][k]
            if v > lim:
                out.append(f"{cid}: {k} {v} > {lim}")
    if s["heap_symbols"]:
        out.append(f"allocator symbols linked: {s['heap_symbols']}")
    if s["soft_double_in_step"]:
        out.append("a soft-double routine is reachable from a float step (or linked into a float footprint probe)")
    for scalar in ("float", "double"):
        c = d[scalar]["_run"]["comparison"]
        if c["missing"] or c["bit_identical"] != c["samples"] or c["samples"] == 0:
            out.append(f"{scalar}: {c['samples'] - c['bit_identical']} of {c['samples']} recorded values differ from "
                       f"the host (largest relative difference {c['max_rel_diff']:.3g}); missing {c['missing']}")
        for cid in IDS:
            if d[scalar][cid]["replay_mismatches"]:
                out.append(f"{scalar} {cid}: the controller replayed alone gave other outputs than in its loop")
            if d[scalar][cid]["indirect_branches_reachable"]:
                out.append(f"{scalar} {cid}: indirect branches reachable from the step: the call graph is not closed")
            # the exact trace and SysTick over the same steps must agree: SysTick counts 40 instructions at a
            # time (its mean over n steps is good to 40 / n), and around the call the harness loads the argument
            # the empty call it subtracts does not (a few instructions)
            a, b = d[scalar][cid]["traced_insn_per_step"], d[scalar][cid]["systick_insn_per_traced_step"]
            if abs(a - b) > 40.0 / d[scalar][cid]["traced_steps"] + 0.01 * a + 4:
                out.append(f"{scalar} {cid}: the trace's {a:.1f} and SysTick's {b:.1f} instructions per step disagree")
    return out


def table(full: dict) -> str:
    d = full["detail"]
    rows = ["| controller | Scalar | instructions per step (mean / worst) | est. cycles at 168 MHz (mean / worst) | "
            "share of 100 us | flash [B] | RAM [B] | stack [B] |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for cid in IDS:
        for scalar in ("float", "double"):
            x = d[scalar][cid]
            rows.append(f"| {cid} | {scalar}{' (soft)' if scalar == 'double' else ''} | "
                        f"{x['insn_per_step']:.0f} / {x['insn_worst']} | {x['cycles_per_step_est']:.0f} / "
                        f"{x['cycles_worst_est']} | {100 * x['share_of_period_est']:.2f} % | {x['flash_bytes']} | "
                        f"{x['ram_bytes']} | {x['stack_bytes']} |")
    lf, ld = d["float"]["lqg_x_initial"], d["double"]["lqg_x_initial"]
    rows.append(f"| closed loop LQG-x + 14-mode plant | float / double (soft) | {lf['loop_insn_per_step']:.0f} / "
                f"{ld['loop_insn_per_step']:.0f} (worst {lf['loop_insn_worst']} / {ld['loop_insn_worst']}) | "
                f"{lf['loop_cycles_per_step_est']:.0f} / {ld['loop_cycles_per_step_est']:.0f} | "
                f"{100 * lf['loop_cycles_per_step_est'] / CLOCK_HZ / PERIOD_S:.2f} % / "
                f"{100 * ld['loop_cycles_per_step_est'] / CLOCK_HZ / PERIOD_S:.2f} % | | | |")
    return "\n".join(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="mcu_pil.py", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    f = sub.add_parser("forces")
    f.add_argument("--steps", type=int, required=True)
    f.add_argument("--seed", type=int, required=True)
    f.add_argument("--plant", type=Path, required=True)
    f.add_argument("--out", type=Path, required=True)
    r = sub.add_parser("run")
    r.add_argument("--target", type=Path, default=ROOT / "build" / "mcu" / "target")
    r.add_argument("--host", type=Path, default=ROOT / "build" / "mcu" / "host")
    r.add_argument("--json", type=Path, default=ROOT / "build" / "mcu" / "pil.json")
    r.add_argument("--check", action="store_true", help="exit 1 when a target is missed or the records differ")
    r.add_argument("--profile-steps", type=int, default=200, help="traced steps per controller, float")
    r.add_argument("--profile-steps-double", type=int, default=10, help="traced steps per controller, double")
    t = sub.add_parser("table")
    t.add_argument("json", type=Path, nargs="?", default=ROOT / "build" / "mcu" / "pil.json")
    args = ap.parse_args(argv)
    if args.cmd == "forces":
        write_forces(args.steps, args.seed, args.plant, args.out)
        return 0
    if args.cmd == "run":
        return run(args.target, args.host, args.json, args.check, args.profile_steps, args.profile_steps_double)
    if not args.json.exists():
        fail(f"{args.json} not found: run bash tools/mcu-pil.sh first")
    full = json.loads(args.json.read_text())
    print(table(full))
    print(f"\nbasis: {full['basis']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
