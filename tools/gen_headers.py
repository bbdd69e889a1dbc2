#!/usr/bin/env python3
"""Generate the firmware's C headers: the build's entry point (CMake can call it) and a check for CI.

    python3 tools/gen_headers.py [smartbeam codegen options]      write the headers (default --out firmware/generated)
    python3 tools/gen_headers.py --check [options]                regenerate in memory and compare the whole
                                                                  text of every header in --out with it; exit
                                                                  1 and name the first differing line if any

Both also write (check) the step's contract header, firmware/include/smartbeam/contract.hpp, from
smartbeam.codegen.contract (no options: it depends on that description only).

The options are those of ``smartbeam codegen`` (--case, --rate, --controllers, --truth-cutoff, --out,
--designs, --kalman-detune, --delay-samples, --override-gate, --predictor, --cgvf-corner).  The committed
headers of the built-in case are

    python3 tools/gen_headers.py

(the shipped robust designs; every linear one passes the margin gate on the truth plant).  The package is imported from this source tree (python/), so a build regenerates with the code it
builds, installed or not.  Exit codes: 0 done, 1 --check found differences, 2 bad input, 3 a loop refused.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "python"))

from smartbeam.blas import pin_kernel  # noqa: E402  (before numpy loads: the committed bytes are the Haswell kernel's)

pin_kernel()


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    check = "--check" in argv
    argv = [a for a in argv if a != "--check"]
    if not any(a == "--out" or a.startswith("--out=") for a in argv):
        argv += ["--out", str(ROOT / "firmware" / "generated")]
    from smartbeam.codegen import command as codegen
    from smartbeam.codegen.contract import CONTRACT_HPP, contract_header
    from smartbeam.errors import InputError, RefusedError
    from smartbeam.fileio import atomic_write_text

    contract_path = ROOT / "firmware" / "include" / "smartbeam" / CONTRACT_HPP
    contract_text = contract_header()
    if not check:
        rc = codegen.main(argv)
        if rc == 0 and (not contract_path.exists() or contract_path.read_text() != contract_text):
            atomic_write_text(contract_path, contract_text)
            print(f"gen_headers.py: wrote {contract_path.relative_to(ROOT)}")
        return rc
    import argparse

    parser = argparse.ArgumentParser(prog="gen_headers.py --check")
    sub = parser.add_subparsers(dest="command")
    codegen.add_parser(sub)
    args = parser.parse_args(["codegen", *argv])
    try:
        opts = codegen.options_from_args(args)
        gen = codegen.generate(args.case, opts, codegen.parse_controllers(args.controllers), args.override_gate)
    except RefusedError as exc:
        print(f"gen_headers.py: {exc}", file=sys.stderr)
        return 3
    except (InputError, ValueError) as exc:
        print(f"gen_headers.py: error: {exc}", file=sys.stderr)
        return 2
    problems = codegen.text_differences(gen, args.out)
    # contract.hpp by the same whole-text comparison (its first differing line named), in its own folder
    problems += [f"{p} (from smartbeam.codegen.contract: run python3 tools/gen_headers.py, never edit it by hand)"
                 for p in codegen.text_differences(replace(gen, files={CONTRACT_HPP: contract_text}),
                                                   contract_path.parent)]
    for p in problems:
        print(f"gen_headers.py: {p}", file=sys.stderr)
    print(f"gen_headers.py --check: {len(gen.files)} headers in {args.out}: "
          + ("agree with a regeneration, byte for byte" if not problems
             else f"{len(problems)} differ from a regeneration"))
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
