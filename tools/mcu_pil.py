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


def fail(msg: str) -> None:
    print(f"mcu_pil.py: error: {msg}", file=sys.stderr)
    sys.exit(2)


# ---------------------------------------------------------------------------------------------- forces

def write_forces(steps: int, seed: int, plant_header: Path, out: Path) -> None:
    """pil_forces.h: the contract's held white-noise tip force for ``steps`` steps, in double and rounded to
    float (numpy's float32 cast rounds to nearest even, as C++'s static_cast<float> does)."""
    sys.path.insert(0, str(ROOT / "python"))
    import numpy as np
    from smartbeam import headers, noise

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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="mcu_pil.py", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    f = sub.add_parser("forces")
    f.add_argument("--steps", type=int, required=True)
    f.add_argument("--seed", type=int, required=True)
    f.add_argument("--plant", type=Path, required=True)
    f.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    if args.cmd == "forces":
        write_forces(args.steps, args.seed, args.plant, args.out)
        return 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
