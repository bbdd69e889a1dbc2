#!/usr/bin/env bash
# Processor-in-the-loop on a Cortex-M4F in QEMU (issue 8): builds the target (firmware/mcu, arm-none-eabi) and
# the host build of the same PIL application, runs it under qemu-system-arm -machine mps2-an386 -icount shift=0,
# compares every recorded sample with the host, measures instructions (trace), estimated cycles, flash, RAM and
# stack per controller, checks nm for allocator symbols and the call graph for soft-double routines reachable
# from a float step, prints the table and, as its LAST line, the one-line JSON. Full figures: build/mcu/pil.json.
#   bash tools/mcu-pil.sh [--check]     --check: exit 1 when a target is missed or the records differ
#   python3 tools/mcu_pil.py table      the table again, from build/mcu/pil.json
# Needs gcc-arm-none-eabi, libnewlib-arm-none-eabi, libstdc++-arm-none-eabi-newlib, qemu-system-arm (tools/setup.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
# --skip-if-no-toolchain (ctest): exit 77 (ctest's SKIP_RETURN_CODE) when the cross toolchain or QEMU is absent.
skip=0
args=()
for a in "$@"; do
  if [ "$a" = "--skip-if-no-toolchain" ]; then skip=1; else args+=("$a"); fi
done
for t in arm-none-eabi-g++ qemu-system-arm cmake python3; do
  if ! command -v "$t" >/dev/null 2>&1; then
    if [ "$skip" = 1 ]; then
      echo "SKIPPED: $t is not installed (Debian: gcc-arm-none-eabi libnewlib-arm-none-eabi libstdc++-arm-none-eabi-newlib qemu-system-arm; bash tools/setup.sh installs them)"
      exit 77
    fi
    echo "mcu-pil.sh: $t not found: run bash tools/setup.sh (README, 'The firmware on a microcontroller')" >&2
    exit 2
  fi
done
gen=(); command -v ninja >/dev/null 2>&1 && gen=(-G Ninja)
jobs="${SMARTBEAM_JOBS:-2}"
start=$(date +%s)
echo "mcu-pil: building the target (arm-none-eabi, Cortex-M4F) and the host build of the PIL app" >&2
cmake -S firmware/mcu -B build/mcu/target "${gen[@]}" -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_TOOLCHAIN_FILE="$PWD/firmware/mcu/arm-none-eabi-cortex-m4f.cmake" >/dev/null
cmake --build build/mcu/target -j "$jobs" >/dev/null
cmake -S firmware/mcu -B build/mcu/host "${gen[@]}" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build/mcu/host -j "$jobs" >/dev/null
echo "mcu-pil: built in $(( $(date +%s) - start )) s" >&2
python3 tools/mcu_pil.py run --target build/mcu/target --host build/mcu/host --json build/mcu/pil.json ${args[@]+"${args[@]}"}
