#!/usr/bin/env python3
"""The processor-in-the-loop run of the firmware on a Cortex-M4F in QEMU, its comparison with the host and
its footprint and timing figures (issue 8).  ``bash tools/mcu-pil.sh`` builds and then calls ``run``.

    python3 tools/mcu_pil.py forces --steps N --seed S --plant smartbeam_plant.h --out pil_forces.h
    python3 tools/mcu_pil.py csteps --generated firmware/generated --out DIR   the C step headers of the set
    python3 tools/mcu_pil.py run --target build/mcu/target --host build/mcu/host [--json build/mcu/pil.json]
    python3 tools/mcu_pil.py table [build/mcu/pil.json]      the README's table from a finished run

``run`` does, in order:

1. the PIL application (firmware/mcu/pil.cpp) in float and in double under
   ``qemu-system-arm -machine mps2-an386 -icount shift=0`` and natively (the host build of the same file):
   every recorded sample (tip, sensor, applied voltage, fault; 4000 steps per controller) compared bit for bit;
2. the profile run under QEMU's translation-block log (``-d in_asm,exec,nochain``: every executed block and
   its instructions, :func:`executed_instructions`), filtered to the code a controller step can reach: the exact
   instruction count of every traced step (the first after a reset included: ``insn_per_step_max`` is the worst)
   and its mix, priced by a MODEL of the cycles (:data:`CYCLES`, the Cortex-M4 Technical Reference Manual's
   table: ``cycles_model``, not a measurement);
   the C++ step and the generated C step (pil_cstep.c, ``smartbeam codegen --c-step``) of every header, each
   its own row;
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
# Targets of issues 8 and 16 for the float step (targets(): every controller's worst step, LQG-x's mean, the
# footprint); no credits.
TARGETS = {"insn_per_step_max": 300, "lqg_x_insn_per_step": 220, "flash_bytes": 3072, "ram_bytes": 600}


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


# ---------------------------------------------------------------------------------------- C steps

def write_csteps(generated: Path, out: Path) -> None:
    """The generated C step header of every controller of the set in ``generated`` (the text ``smartbeam codegen
    --c-step`` writes, for that set's generation: its version and input hash read from the headers)."""
    sys.path.insert(0, str(ROOT / "python"))
    from smartbeam.codegen import cstep, headers

    out.mkdir(parents=True, exist_ok=True)
    for cid in IDS:
        m = headers.parse_header((generated / f"smartbeam_{cid}.h").read_text())["macros"]
        P = "SB_" + cid.upper()
        meta = headers.HeaderMeta(version=m[f"{P}_GENERATOR_VERSION"], input_hash=m[f"{P}_INPUT_HASH"],
                                  command="tools/mcu_pil.py csteps (the PIL's C steps of the committed set)")
        dst = out / cstep.step_file(cid)
        tmp = dst.with_suffix(".tmp")
        tmp.write_text(cstep.step_header(cid, meta))
        os.replace(tmp, dst)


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
    for name in dis.by_name:
        if name.startswith("pil_c_step_") and name[len("pil_c_step_"):] in IDS:
            found[("c", name[len("pil_c_step_"):])] = name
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
    out = {"records": {}, "summary": {}, "profile": {}, "c_summary": {}, "c_profile": {}}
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
        elif f[0] in ("Q", "PQ"):
            keys = ("ticks", "max", "min", "stack_bytes", "hash", "mismatches_vs_cpp", "steps")
            out["c_summary" if f[0] == "Q" else "c_profile"][f[1]] = dict(zip(keys, map(int, f[2:9])))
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


TB_EXEC = re.compile(rb"^Trace \d+: \S+ \[([0-9a-f]+)/([0-9a-f]+)/([0-9a-f]+)/([0-9a-f]+)\]")
TB_INSN = re.compile(rb"^0x([0-9a-f]+):")


TB_STOPPED = re.compile(rb"^Stopped execution of TB chain before \S+ \[([0-9a-f]+)\]")


def executed_instructions(lines):
    """The address of every instruction executed, in order, from QEMU's translation-block log
    (``-d in_asm,exec,nochain``): ``in_asm`` lists a block's instructions when it is translated ("IN:", then one
    "0x<addr>:" line per instruction), ``exec`` logs each execution of a block ("Trace N: ... [cs_base/pc/flags/
    cflags]"), and ``nochain`` makes QEMU log every execution (no direct jumps between blocks).  A block is
    translated just before its first execution, so a listing belongs to the next block executed; blocks are told
    apart by (pc, flags, cflags), because under -icount QEMU also translates shorter blocks at the same address
    to stop exactly at an instruction budget: then the block logged just before did not run ("Stopped execution
    of TB chain before ... [pc]") and is not counted.  A block otherwise runs from its first instruction to its
    last (QEMU ends one at every branch; an early exit comes only from an I/O access or an interrupt, which a
    controller step has neither), so each execution is its listed instructions: the count of the per-instruction
    -singlestep trace (removed in QEMU 9) at a tenth of the time."""
    blocks = {}
    latest = {}
    pending = None      # a listing not yet matched to its block
    cur = None
    last = None         # (pc, instructions) of the block logged last, counted once the next line shows it ran
    for line in lines:
        m = TB_INSN.match(line)
        if m:
            a = int(m.group(1), 16)
            if cur is None:
                cur = [a]
                pending = cur
            else:
                cur.append(a)
            continue
        cur = None
        m = TB_EXEC.match(line)
        if m:
            if last is not None:
                yield from last[1]
            pc = int(m.group(2), 16)
            key = (pc, m.group(3), m.group(4))
            if pending is not None and pending[0] == pc:
                blocks[key] = latest[pc] = pending
            pending = None
            block = blocks.get(key) or latest.get(pc)
            last = (pc, block if block is not None else [pc])  # never listed: count its first instruction
            continue
        m = TB_STOPPED.match(line)
        if m and last is not None and last[0] == int(m.group(1), 16):
            last = None  # it did not run
    if last is not None:
        yield from last[1]


def profile_trace(elf: Path, steps: int, dis: Disassembly, wrappers: dict, timeout_s: float,
                  singlestep: bool = False) -> dict:
    """Runs ``elf`` with "profile <steps>" under QEMU's per-instruction trace (streamed through a FIFO) and
    counts, for every call of every step wrapper, the instructions from its entry to its return to the caller,
    and their cycles (:func:`cost`). Returns {(kind, id): {"insn": [...], "cycles": [...], "mix": {...}}}.
    ``singlestep``: QEMU's per-instruction trace instead (-singlestep, QEMU < 9), the cross-check of --check-trace."""
    entries = {dis.by_name[name]: key for key, name in wrappers.items()}
    returns = {}
    for key, name in wrappers.items():
        for r in dis.call_sites(name):
            returns[r] = key
    res = {key: {"insn": [], "cycles": [], "mix": {}} for key in wrappers}
    with tempfile.TemporaryDirectory() as td:
        fifo = os.path.join(td, "trace")
        os.mkfifo(fifo)
        log = ["-singlestep", "-d", "exec,nochain"] if singlestep else ["-d", "in_asm,exec,nochain"]
        cmd = qemu_cmd(elf, *log, "-D", fifo, "-append", f"profile {steps}")
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL)
        t0 = time.monotonic()
        cur = None          # the (kind, id) being counted
        n = cyc = 0
        prev = None         # previous instruction's (addr, mnemonic, size, ops)
        after_ls = False
        mix = None
        with open(fifo, "rb") as fh:
            for pc in executed_instructions(fh):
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
    parsed = parse_output(out.decode())
    res["_systick"] = parsed["profile"]
    res["_systick_c"] = parsed["c_profile"]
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


def qemu_version() -> str:
    out = subprocess.run([tool("qemu-system-arm"), "--version"], capture_output=True, text=True, check=True).stdout
    return out.splitlines()[0].strip() if out else "?"


def _step_figures(scalar: str, traced: dict, systick: dict, systick_traced: dict, insn_per_tick: float,
                  ov_per_call: float) -> dict:
    """Instructions (and the cycle model's figures) of one step function from its traced steps and SysTick.
    float: the trace is exact and the step has no data-dependent loop, so its traced steps (the first one after a
    reset, the steady ones) are the figures; soft double: its library routines' time depends on the operands, so
    the mean is SysTick's over the whole record, priced at the traced steps' cycles per instruction."""
    ci, cc = stats(traced["insn"]), stats(traced["cycles"])
    systick_mean = (systick["ticks"] - ov_per_call * systick["steps"]) * insn_per_tick / systick["steps"]
    systick_tr = (systick_traced["ticks"] - ov_per_call * systick_traced["steps"]) * insn_per_tick / \
        systick_traced["steps"]
    mean = ci["mean"] if scalar == "float" else systick_mean
    cyc = cc["mean"] if scalar == "float" else systick_mean * cc["mean"] / ci["mean"]
    worst = ci["worst"] if scalar == "float" else max(ci["worst"], (systick["max"] + 1) * insn_per_tick)
    cyc_worst = cc["worst"] if scalar == "float" else worst * cc["worst"] / ci["worst"]
    return {
        "insn_per_step": mean, "insn_per_step_max": round(worst), "insn_best": ci["best"],
        "insn_first_step": traced["insn"][0],
        "traced_steps": ci["steps"], "traced_insn_per_step": ci["mean"], "traced_insn_worst": ci["worst"],
        "cycles_model_per_step": cyc, "cycles_model_worst": round(cyc_worst),
        "share_of_period_model": cyc / CLOCK_HZ / PERIOD_S,
        "share_of_period_model_worst": cyc_worst / CLOCK_HZ / PERIOD_S,
        "mix": dict(sorted(traced["mix"].items(), key=lambda kv: -kv[1])),
        # SysTick over the whole record (PIL_N_STEPS steps): mean exact to 40/N instructions, the worst step only
        # to one tick (40 instructions) plus the timing's own cost
        "systick_insn_per_step": systick_mean, "systick_insn_per_traced_step": systick_tr,
        "systick_insn_worst_bound": (systick["max"] + 1) * insn_per_tick, "systick_steps": systick["steps"],
    }


def run(target: Path, host: Path, json_path: Path, check: bool, profile_steps_float: int,
        profile_steps_double: int) -> int:
    t_start = time.monotonic()
    qv = qemu_version()
    print(f"mcu-pil: {qv}", file=sys.stderr)
    result = {"target": "cortex-m4f", "qemu": qv}
    detail = {"float": {}, "double": {}}
    cdetail = {"float": {}, "double": {}}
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
        c["c_step_hash_mismatch"] = sorted(cid for cid in IDS if tout["c_summary"].get(cid, {}).get("hash") !=
                                           hout["c_summary"].get(cid, {}).get("hash", -1))
        cmp_all[scalar] = c
        print(f"mcu-pil: {scalar}: {c['bit_identical']} of {c['samples']} recorded values bit-identical with the "
              f"host, largest relative difference {c['max_rel_diff']:.3g}; C step records equal to the host's: "
              f"{len(IDS) - len(c['c_step_hash_mismatch'])} of {len(IDS)} (QEMU {tq:.1f} s)", file=sys.stderr)
        dis = Disassembly(elf)
        wrappers = step_functions(dis)
        if len(wrappers) != 3 * len(IDS):
            fail(f"{elf.name}: found {len(wrappers)} step wrappers, expected {3 * len(IDS)}")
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
        ov = ov_ticks / ov_calls
        empty_fp = footprint(target / "fp_empty.elf")
        for cid in IDS:
            s = tout["summary"][cid]
            ctrl, loop, cst = prof[("ctrl", cid)], prof[("loop", cid)], prof[("c", cid)]
            if len(ctrl["insn"]) != steps or len(loop["insn"]) != steps or len(cst["insn"]) != steps:
                fail(f"trace of {cid}: counted {len(ctrl['insn'])} controller, {len(loop['insn'])} loop and "
                     f"{len(cst['insn'])} C steps, expected {steps}")
            fp_elf = target / f"fp_{cid}_{scalar}.elf"
            flash, ram = footprint(fp_elf)
            fp_soft = sorted(x for x in symbols(fp_elf) if SOFT_DOUBLE.match(x))
            fp_heap = sorted(x for x in symbols(fp_elf) if HEAP.match(x))
            st = {"ticks": s["ctrl_ticks"], "max": s["ctrl_max"], "steps": s["steps"]}
            pst = prof["_systick"][cid]
            d = _step_figures(scalar, ctrl, st, {"ticks": pst["ctrl_ticks"], "steps": pst["steps"]},
                              insn_per_tick, ov)
            d.update({
                "loop_insn_per_step": stats(loop["insn"])["mean"], "loop_insn_worst": stats(loop["insn"])["worst"],
                "loop_cycles_model_per_step": stats(loop["cycles"])["mean"],
                "loop_systick_insn_per_step": (s["loop_ticks"] - ov * s["steps"]) * insn_per_tick / s["steps"],
                "flash_bytes": flash - empty_fp[0], "ram_bytes": ram - empty_fp[1],
                "stack_bytes": s["stack_bytes"], "replay_mismatches": s["mismatches"],
                "soft_double_reachable": soft[("ctrl", cid)], "loop_soft_double_reachable": soft[("loop", cid)],
                "indirect_branches_reachable": indirect[("ctrl", cid)] + indirect[("loop", cid)],
                "footprint_soft_double_symbols": fp_soft, "footprint_heap_symbols": fp_heap,
            })
            detail[scalar][cid] = d
            q, pq = tout["c_summary"][cid], prof["_systick_c"][cid]
            cd = _step_figures(scalar, cst, q, pq, insn_per_tick, ov)
            cd.update({"stack_bytes": q["stack_bytes"], "mismatches_vs_cpp": q["mismatches_vs_cpp"],
                       "soft_double_reachable": soft[("c", cid)], "indirect_branches_reachable": indirect[("c", cid)]})
            cdetail[scalar][cid] = cd
        detail[scalar]["_run"] = {"heap_symbols": heap, "insn_per_systick_tick": insn_per_tick,
                                  "timing_overhead_insn": ov * insn_per_tick,
                                  "qemu_s": tq, "trace_s": tt, "comparison": c}
    f, cf = detail["float"], cdetail["float"]
    result["controllers"] = {cid: {"insn_per_step": round(f[cid]["insn_per_step"]),
                                   "insn_per_step_max": f[cid]["insn_per_step_max"],
                                   "cycles_model": round(f[cid]["cycles_model_per_step"]),
                                   "flash_bytes": f[cid]["flash_bytes"], "ram_bytes": f[cid]["ram_bytes"],
                                   "stack_bytes": f[cid]["stack_bytes"]} for cid in IDS}
    result["c_step"] = {cid: {"insn_per_step": round(cf[cid]["insn_per_step"]),
                              "insn_per_step_max": cf[cid]["insn_per_step_max"],
                              "cycles_model": round(cf[cid]["cycles_model_per_step"]),
                              "stack_bytes": cf[cid]["stack_bytes"],
                              "bit_identical_with_cpp": cf[cid]["mismatches_vs_cpp"] == 0} for cid in IDS}
    result["cycles_model"] = CYCLES_MODEL_LABEL
    result["closed_loop_insn_per_step"] = round(f["lqg_x_initial"]["loop_insn_per_step"])
    result["max_rel_diff_vs_host"] = cmp_all["float"]["max_rel_diff"]
    heap = set(f["_run"]["heap_symbols"])
    for cid in IDS:
        heap |= set(f[cid]["footprint_heap_symbols"])
    result["heap_symbols"] = sorted(heap)
    result["soft_double_in_step"] = any(f[cid]["soft_double_reachable"] or f[cid]["loop_soft_double_reachable"]
                                        or f[cid]["footprint_soft_double_symbols"] for cid in IDS)
    result["soft_double_in_c_step"] = any(cf[cid]["soft_double_reachable"] for cid in IDS)
    result["link_checks"] = link_checks(target)
    full = {"summary": result, "detail": detail, "c_step": cdetail, "targets": targets(header_nz()),
            "basis": BASIS, "cycles_model": {"label": CYCLES_MODEL_LABEL, "table": CYCLES, "p_refill": P_REFILL,
                                             "clock_hz": CLOCK_HZ},
            "wall_s": time.monotonic() - t_start}
    result["wall_s"] = round(full["wall_s"], 1)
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


LINK_CHECK_FORBIDDEN = re.compile(r"^(__assert_func|_malloc_r|_sbrk|_sbrk_r|malloc|printf|_printf_r|iprintf|"
                                  r"_vfprintf_r|__aeabi_d\w*|__aeabi_[iul]*2d|__aeabi_f2d)$")


def link_checks(target: Path) -> dict:
    """The link-check images of the build (firmware/mcu/CMakeLists.txt lc_*: float C++ and C steps at -Os and -O2,
    which the build itself already fails on a forbidden symbol): {image: forbidden symbols linked}; the negative
    control (-Os without NDEBUG) must show __assert_func."""
    out = {}
    for elf in sorted(target.glob("lc_*.elf")) + sorted(target.glob("liblc_negative_control.a")):
        name = elf.stem.replace("liblc_", "lc_")
        out[name] = sorted(set(x for x in symbols(elf) if LINK_CHECK_FORBIDDEN.match(x)))
    return out


CYCLES_MODEL_LABEL = ("a MODEL, not a measurement: the traced instruction mix priced with the Cortex-M4 TRM's "
                      "cycle table (tools/mcu_pil.py CYCLES; zero wait states, taken branch 1 + 3, single "
                      "loads/stores 2 or 1 after another, VFMA 3, VLDR/VSTR 2); by that table a separate VMUL and "
                      "VADD (2 cycles) beat one VFMA (3), which real cores need not bear out")
BASIS = ("instructions: QEMU's translation-block log (-d in_asm,exec,nochain) of the step as the application calls "
         "it (entry to return, the call's own instructions included), every traced step from reset, so the worst "
         "(insn_per_step_max) includes the first after a reset; cycles: " + CYCLES_MODEL_LABEL + ", at 168 MHz, "
         "against the 100 us period of 10 kHz")


def targets(nz: dict) -> dict:
    """The targets of issues 8 and 16 for the float step, per header (``nz``: id -> NZ): every controller's worst
    step (insn_per_step_max, the first after a reset included) at most 300 instructions, LQG-x's mean at most 220;
    no credits.  Flash and RAM (issue 8): LQG-x (and LQG-y) 3 KB and 600 B; CGVF and CAVF in proportion to the
    coefficients they read (NZ^2 + 4 NZ + 1 of them, 4 bytes each, and 4 bytes of RAM per state), so a
    controller's footprint targets are LQG-x's plus or minus those costs of the difference in size."""
    def n_coef(n):
        return n * n + 4 * n + 1
    ref = nz["lqg_x_initial"]
    t = {}
    for cid in IDS:
        dc, ds = n_coef(nz[cid]) - n_coef(ref), nz[cid] - ref
        t[cid] = {"insn_per_step_max": TARGETS["insn_per_step_max"],
                  "flash_bytes": TARGETS["flash_bytes"] + 4 * dc, "ram_bytes": TARGETS["ram_bytes"] + 4 * (dc + ds)}
        if cid.startswith("lqg"):
            t[cid]["flash_bytes"], t[cid]["ram_bytes"] = TARGETS["flash_bytes"], TARGETS["ram_bytes"]
        if cid.startswith("lqg_x"):
            t[cid]["insn_per_step"] = TARGETS["lqg_x_insn_per_step"]
    return t


def verdict(full: dict) -> list:
    s, d, cd = full["summary"], full["detail"], full["c_step"]
    out = []
    for cid, tg in full["targets"].items():
        for k, lim in tg.items():
            v = s["controllers"][cid][k]
            if v > lim:
                out.append(f"{cid}: {k} {v} > {lim}")
            # the C step (generated, plain C99): the worst-step target too; LQG-x's mean target is the firmware's
            if k == "insn_per_step_max" and s["c_step"][cid][k] > lim:
                out.append(f"{cid}: the C step's {k} {s['c_step'][cid][k]} > {lim}")
    if s["heap_symbols"]:
        out.append(f"allocator symbols linked: {s['heap_symbols']}")
    if s["soft_double_in_step"]:
        out.append("a soft-double routine is reachable from a float step (or linked into a float footprint probe)")
    if s["soft_double_in_c_step"]:
        out.append("a soft-double routine is reachable from a float C step")
    for img, syms in s["link_checks"].items():
        if img == "lc_negative_control":
            if "__assert_func" not in syms:
                out.append("link check negative control: __assert_func not linked, the check would not see it")
        elif syms:
            out.append(f"link check {img}: {syms}")
    if not any(k.startswith("lc_c") for k in s["link_checks"]) or not any(k.startswith("lc_cpp")
                                                                         for k in s["link_checks"]):
        out.append("link check images missing (firmware/mcu lc_*)")
    for scalar in ("float", "double"):
        c = d[scalar]["_run"]["comparison"]
        if c["missing"] or c["bit_identical"] != c["samples"] or c["samples"] == 0:
            out.append(f"{scalar}: {c['samples'] - c['bit_identical']} of {c['samples']} recorded values differ from "
                       f"the host (largest relative difference {c['max_rel_diff']:.3g}); missing {c['missing']}")
        if c["c_step_hash_mismatch"]:
            out.append(f"{scalar}: the C step's records differ from the host's: {c['c_step_hash_mismatch']}")
        for cid in IDS:
            if d[scalar][cid]["replay_mismatches"]:
                out.append(f"{scalar} {cid}: the controller replayed alone gave other outputs than in its loop")
            if scalar == "float" and cd[scalar][cid]["mismatches_vs_cpp"]:
                out.append(f"float {cid}: the C step differs from the C++ step in "
                           f"{cd[scalar][cid]['mismatches_vs_cpp']} samples")
            for what, x in (("", d[scalar][cid]), ("C step ", cd[scalar][cid])):
                if x["indirect_branches_reachable"]:
                    out.append(f"{scalar} {cid}: indirect branches reachable from the {what}step")
                # the exact trace and SysTick over the same steps must agree: SysTick counts 40 instructions at a
                # time (its mean over n steps is good to 40 / n), and around the call the harness does work the
                # empty call it subtracts does not (loads the argument; the compiler may schedule a few of the
                # loop's own instructions between the two SysTick reads: up to 8 seen around the C step)
                a, b = x["traced_insn_per_step"], x["systick_insn_per_traced_step"]
                if abs(a - b) > 40.0 / x["traced_steps"] + 0.01 * a + 10:
                    out.append(f"{scalar} {cid}: the {what}trace's {a:.1f} and SysTick's {b:.1f} instructions per "
                               f"step disagree")
    return out


def table(full: dict) -> str:
    d, cd = full["detail"], full["c_step"]
    rows = ["| controller | step | Scalar | instructions per step (mean / max) | cycles, model (mean / max) | "
            "share of 100 us (model) | flash [B] | RAM [B] | stack [B] |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for cid in IDS:
        for scalar in ("float", "double"):
            for step, x in (("C++", d[scalar][cid]), ("C", cd[scalar][cid])):
                fl = f"{x['flash_bytes']} | {x['ram_bytes']}" if step == "C++" else " | "
                rows.append(f"| {cid} | {step} | {scalar}{' (soft)' if scalar == 'double' else ''} | "
                            f"{x['insn_per_step']:.0f} / {x['insn_per_step_max']} | "
                            f"{x['cycles_model_per_step']:.0f} / {x['cycles_model_worst']} | "
                            f"{100 * x['share_of_period_model']:.2f} % | {fl} | {x['stack_bytes']} |")
    lf, ld = d["float"]["lqg_x_initial"], d["double"]["lqg_x_initial"]
    rows.append(f"| closed loop LQG-x + 14-mode plant | C++ | float / double (soft) | {lf['loop_insn_per_step']:.0f} / "
                f"{ld['loop_insn_per_step']:.0f} (max {lf['loop_insn_worst']} / {ld['loop_insn_worst']}) | "
                f"{lf['loop_cycles_model_per_step']:.0f} / {ld['loop_cycles_model_per_step']:.0f} | "
                f"{100 * lf['loop_cycles_model_per_step'] / CLOCK_HZ / PERIOD_S:.2f} % / "
                f"{100 * ld['loop_cycles_model_per_step'] / CLOCK_HZ / PERIOD_S:.2f} % | | | |")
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
    r.add_argument("--profile-steps", type=int, default=64,
                   help="traced steps per controller, float (the step has no data-dependent loop: 64 steps cover "
                        "the first after a reset and the steady ones)")
    r.add_argument("--profile-steps-double", type=int, default=10, help="traced steps per controller, double")
    cs = sub.add_parser("csteps")
    cs.add_argument("--generated", type=Path, default=ROOT / "firmware" / "generated")
    cs.add_argument("--out", type=Path, required=True)
    t = sub.add_parser("table")
    t.add_argument("json", type=Path, nargs="?", default=ROOT / "build" / "mcu" / "pil.json")
    args = ap.parse_args(argv)
    if args.cmd == "forces":
        write_forces(args.steps, args.seed, args.plant, args.out)
        return 0
    if args.cmd == "csteps":
        write_csteps(args.generated, args.out)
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
